"""Many seeds of one deep-RL config: the seed list, the parent run folder, and training them together.

A result in RL is believable over seeds, not from one run. This module trains K seeds of one
config with as little extra cost as the machine allows:

* :func:`parse_seeds` reads ``--seeds K`` (seeds ``S .. S+K-1``) or ``--seeds 0,3,7``.
* :func:`train_many` trains them: by the algorithm's ``train_seeds`` when it has one (K stacked
  networks, batched arithmetic; see :mod:`bellmanrl.deep.registry`), else by ``train`` seed after
  seed -- and over worker processes when the machine has cores to spare (``workers="auto"``: two
  workers for K >= 2 on a machine with at least two cores, each with one torch thread). Seeds are
  split into contiguous groups, one a worker; each worker trains its group as above.
* A parent folder holds ``seeds.toml`` (the manifest: algorithm, seeds, shared config) and one
  complete single-run folder ``seed-S/`` per seed (:func:`prepare_runs`), so ``evaluate``,
  ``record``, ``plot`` and resume work on each seed as on any run; :func:`resume_runs` reopens
  every seed of a parent after a kill and :func:`evaluate_seeds` reports every seed and the mean
  over seeds with a Student-t 95% interval (:func:`bellmanrl.stats.t_interval`).

Why worker processes and not only batching: with the zoo's 256x256 Q networks the arithmetic
itself is most of a seed's time, so K seeds on one core cost about K times one; only a second
core takes time off. Workers are forked (on Linux) before any torch arithmetic has run, so they
start without importing anything again.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any, Callable

from bellmanrl.errors import BellmanRLError, CheckpointError, ConfigError

MANIFEST_NAME = "seeds.toml"
MANIFEST_FORMAT = "bellmanrl-seeds"


class WorkerError(BellmanRLError):
    """A worker process training seeds died or raised an error that could not be sent back."""


# --------------------------------------------------------------------------- the seed list


def parse_seeds(text: str | int, start: int = 0) -> list[int]:
    """``"K"`` -> ``[start, ..., start+K-1]``; ``"0,3,7"`` -> ``[0, 3, 7]``.

    Raises
    ------
    ConfigError
        ``K < 1``, an entry that is not a whole number, a negative seed or a seed given twice.
    """
    raw = str(text).strip()
    if "," not in raw:
        try:
            k = int(raw)
        except ValueError:
            raise ConfigError(f"--seeds takes a count K or a list like 0,3,7; got {raw!r}") from None
        if k < 1:
            raise ConfigError(f"--seeds K needs K >= 1, got {k}")
        if start < 0:
            raise ConfigError(f"seeds must be >= 0, got --seed {start}")
        return list(range(start, start + k))
    seeds = []
    for part in raw.split(","):
        part = part.strip()
        try:
            seeds.append(int(part))
        except ValueError:
            raise ConfigError(f"--seeds: {part!r} is not a whole number (give a count K or a list like 0,3,7)") from None
    negative = [s for s in seeds if s < 0]
    if negative:
        raise ConfigError(f"--seeds: seeds must be >= 0, got {negative[0]}")
    dup = sorted({s for s in seeds if seeds.count(s) > 1})
    if dup:
        raise ConfigError(f"--seeds: seed {dup[0]} is given twice (each seed is one run)")
    return seeds


def seed_configs(config, seeds: list[int]) -> list:
    """One config per seed: ``config`` with its ``seed`` replaced."""
    return [dataclasses.replace(config, seed=int(s)) for s in seeds]


def check_seed_configs(configs: list, runs: list, resume_states: list | None) -> list:
    """Check the inputs of a ``train_seeds``: one config a seed, identical but for ``seed``, seeds
    distinct, one run (and one resume state or None) a config; return the resume states as a list."""
    if not configs:
        raise ConfigError("train_seeds needs at least one config")
    if len(runs) != len(configs):
        raise ConfigError(f"train_seeds got {len(configs)} configs but {len(runs)} runs")
    resume_states = list(resume_states) if resume_states is not None else [None] * len(configs)
    if len(resume_states) != len(configs):
        raise ConfigError(f"train_seeds got {len(configs)} configs but {len(resume_states)} resume states")
    base = dataclasses.replace(configs[0], seed=0)
    for c in configs[1:]:
        if type(c) is not type(configs[0]) or dataclasses.replace(c, seed=0) != base:
            raise ConfigError("the configs of seeds trained together must be identical except for seed")
    seeds = [c.seed for c in configs]
    if len(set(seeds)) != len(seeds):
        raise ConfigError(f"the seeds trained together must be distinct, got {seeds}")
    return resume_states


def resolve_workers(workers: int | str, n_seeds: int) -> int:
    """``"auto"``: 2 workers for two or more seeds on a machine with at least 2 cores, else 1; an int as given."""
    if workers == "auto" or workers is None:
        return 2 if n_seeds >= 2 and (os.cpu_count() or 1) >= 2 else 1
    try:
        n = int(workers)
    except (TypeError, ValueError):
        raise ConfigError(f"--workers takes 'auto' or a count >= 1, got {workers!r}") from None
    if n < 1:
        raise ConfigError(f"--workers must be >= 1, got {n}")
    return min(n, n_seeds)


# --------------------------------------------------------------------------- parent folders


def seed_dir(parent: str | Path, seed: int) -> Path:
    """The run folder of ``seed`` inside a parent folder."""
    return Path(parent) / f"seed-{int(seed)}"


def is_parent(path: str | Path) -> bool:
    """Whether ``path`` is a parent folder of seeds (holds ``seeds.toml``)."""
    return (Path(path) / MANIFEST_NAME).is_file()


def write_manifest(parent: Path, algo: str, seeds: list[int], config) -> None:
    """``seeds.toml``: what the parent holds, written before any seed starts."""
    import tomli_w

    from bellmanrl.deep.registry import config_to_dict
    from bellmanrl.deep.run import atomic_write_bytes

    shared = {k: v for k, v in config_to_dict(config).items() if v is not None and k != "seed"}
    data = {"format": MANIFEST_FORMAT, "algo": algo, "seeds": [int(s) for s in seeds], "config": shared}
    parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(parent / MANIFEST_NAME, tomli_w.dumps(data).encode("utf-8"))


def read_manifest(parent: str | Path) -> dict[str, Any]:
    """The manifest of a parent folder (``algo``, ``seeds``, ``config``); CheckpointError when it is not one."""
    from bellmanrl.textfiles import parse_toml, read_text

    path = Path(parent) / MANIFEST_NAME
    if not path.is_file():
        raise CheckpointError(f"{parent} is not a folder of seeds (no {MANIFEST_NAME})")
    data = parse_toml(read_text(path, CheckpointError), path, CheckpointError)
    seeds = data.get("seeds")
    if data.get("format") != MANIFEST_FORMAT or not isinstance(seeds, list) or not seeds \
            or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds) or not isinstance(data.get("algo"), str):
        raise CheckpointError(f"{path} is damaged or not a bellmanrl seeds manifest")
    return data


def seed_dirs(parent: str | Path) -> list[Path]:
    """The ``seed-S/`` folders of a parent, in the manifest's order."""
    return [seed_dir(parent, s) for s in read_manifest(parent)["seeds"]]


def prepare_runs(parent: str | Path, algo: str, configs: list, *, overwrite: bool = False, **run_kwargs) -> list:
    """Write the manifest and return one :class:`~bellmanrl.deep.run.Run` per config, in ``parent/seed-S/``."""
    from bellmanrl.deep.run import Run

    parent = Path(parent)
    from bellmanrl.paths import check_output_dir

    check_output_dir(parent, "--run-dir")
    if is_parent(parent) and not overwrite:
        raise ConfigError(f"run folder {parent} already holds seeds; use --resume {parent}, another --run-dir, "
                          f"or --overwrite to start them again")
    runs = [Run(seed_dir(parent, c.seed), algo=algo, config=c, overwrite=overwrite, **run_kwargs) for c in configs]
    write_manifest(parent, algo, [c.seed for c in configs], configs[0])
    return runs


def resume_runs(parent: str | Path, total_timesteps: int | None = None, **run_kwargs):
    """Reopen every unfinished seed of ``parent``: ``(module, configs, runs, states, done)``.

    A seed with a checkpoint continues from it (``states[i]``); a seed killed before its first
    checkpoint starts again from step 0 (``states[i] = None``); ``done`` lists the seeds already at
    their total. ``total_timesteps`` extends every seed's total.
    """
    from bellmanrl.deep.registry import config_from_dict, get_algorithm
    from bellmanrl.deep.run import CHECKPOINT_NAME, Run

    manifest = read_manifest(parent)
    module = get_algorithm(manifest["algo"])
    base = config_from_dict(module.Config, dict(manifest["config"]))
    if total_timesteps is not None:
        base = dataclasses.replace(base, total_timesteps=int(total_timesteps))
    configs, runs, states, done = [], [], [], []
    for seed in manifest["seeds"]:
        d = seed_dir(parent, seed)
        if (d / CHECKPOINT_NAME).exists():
            run, state, _, config = Run.resume(d, **run_kwargs)
            config = dataclasses.replace(config, total_timesteps=base.total_timesteps)
            run.config = config
            if int(state["step"]) >= config.total_timesteps:
                run.close()
                done.append(seed)
                continue
        else:
            config = dataclasses.replace(base, seed=int(seed))
            run, state = Run(d, algo=module.NAME, config=config, overwrite=True, **run_kwargs), None
        configs.append(config)
        runs.append(run)
        states.append(state)
    return module, configs, runs, states, done


# --------------------------------------------------------------------------- training


def _run_spec(run) -> dict:
    """What a worker process needs to rebuild ``run`` (a Run is rebuilt there, not pickled: it owns files)."""
    return {"run_dir": run.run_dir, "algo": run.algo, "config": run.config, "checkpoint_every": run.checkpoint_every,
            "tensorboard": run._tensorboard, "save_replay": run.save_replay, "overwrite": run._overwrite,
            "_resume_from": run._resume_from}


def _train_group(module, configs, runs, resume_states, progress, env_fn) -> list:
    """Train one group of seeds in this process: ``train_seeds`` per resume step, or ``train`` one by one."""
    if not hasattr(module, "train_seeds"):
        return [module.train(c, r, resume_state=s, progress=progress and i == 0, env_fn=env_fn)
                for i, (c, r, s) in enumerate(zip(configs, runs, resume_states))]
    results: list = [None] * len(configs)
    by_step: dict[int, list[int]] = {}
    for i, s in enumerate(resume_states):  # batched seeds run in lock step, so they start at one step
        by_step.setdefault(int(s["step"]) if s is not None else 0, []).append(i)
    for j, idx in enumerate(by_step.values()):
        out = module.train_seeds([configs[i] for i in idx], [runs[i] for i in idx],
                                 resume_states=[resume_states[i] for i in idx], progress=progress and j == 0,
                                 env_fn=env_fn)
        for i, r in zip(idx, out):
            results[i] = r
    return results


def _worker(algo: str, configs, specs, resume_states, progress, env_fn) -> list:
    """A worker process: rebuild its runs and train its group of seeds with one torch thread."""
    from bellmanrl.deep.registry import get_algorithm
    from bellmanrl.deep.run import Run

    module = get_algorithm(algo)
    configs = [dataclasses.replace(c, torch_threads=1) if hasattr(c, "torch_threads") else c for c in configs]
    runs = [Run(sp.pop("run_dir"), **sp) for sp in specs]
    results = _train_group(module, configs, runs, resume_states, progress, env_fn)
    for r in results:  # final states come back through a pipe: keep them small
        if r is not None and r.run_dir is not None:
            r.state = None
    return results


def train_many(module, configs: list, runs: list, *, resume_states: list | None = None, progress: bool = False,
               env_fn: Callable | None = None, workers: int | str = 1) -> list:
    """Train one run per config (one a seed) and return their :class:`~bellmanrl.deep.run.TrainResult`, in order.

    ``runs[i]`` logs seed i (its own folder, or ``Run(None)`` in memory). With more than one
    worker (``workers="auto"`` or a count) the seeds are split into contiguous groups trained in
    forked processes, which rebuild the runs from their settings: the ``Run`` objects passed in
    are then only templates and their in-memory logs stay empty -- read the results (or the
    folders). A result's ``state`` (the final checkpoint) comes back only for in-memory runs.
    """
    if len(configs) != len(runs) or not configs:
        raise ConfigError(f"train_many needs one run per config, got {len(configs)} configs and {len(runs)} runs")
    resume_states = list(resume_states) if resume_states is not None else [None] * len(configs)
    n_workers = resolve_workers(workers, len(configs))
    if n_workers == 1:
        return _train_group(module, configs, runs, resume_states, progress, env_fn)
    import multiprocessing as mp

    ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
    bounds = [round(i * len(configs) / n_workers) for i in range(n_workers + 1)]
    groups = [list(range(bounds[i], bounds[i + 1])) for i in range(n_workers)]
    procs = []
    for j, g in enumerate(groups):
        here, there = ctx.Pipe(duplex=False)
        args = (there, module.NAME, [configs[i] for i in g], [_run_spec(runs[i]) for i in g],
                [resume_states[i] for i in g], progress and j == 0, env_fn)
        p = ctx.Process(target=_worker_main, args=args, daemon=True)
        p.start()
        there.close()
        procs.append((p, here))
    out, error = [], None
    for p, here in procs:
        try:
            kind, value = here.recv()
        except EOFError:
            kind, value = "error", WorkerError(f"a worker process training seeds died (exit code {p.join() or p.exitcode})")
        p.join()
        if kind == "error" and error is None:
            error = value
        out.append(value if kind == "ok" else [])
    if error is not None:
        raise error
    return [r for group in out for r in group]


def _worker_main(conn, *args) -> None:
    """Entry point of a worker process: send back its results, or the error that stopped it."""
    try:
        conn.send(("ok", _worker(*args)))
    except BaseException as exc:  # noqa: BLE001 - the parent re-raises it
        try:
            conn.send(("error", exc))
        except Exception:  # an exception that does not pickle
            conn.send(("error", WorkerError(f"{type(exc).__name__}: {exc}")))
    finally:
        conn.close()


# --------------------------------------------------------------------------- evaluation


def evaluate_seeds(parent: str | Path, episodes: int = 20, deterministic: bool = True, seed: int | None = None,
                   env_kwargs: dict | None = None, gym_packages=()) -> dict:
    """Evaluate every seed of ``parent``: per-seed reports and the mean over seeds with a t 95% interval.

    Each seed is evaluated as ``bellmanrl evaluate seed-S/`` would (``seed`` None: episodes from
    that run's ``seed + 10000``; give ``seed`` to evaluate every seed on the same episodes). The
    interval is over the per-seed means, the spread a new seed would land in.
    """
    from bellmanrl.deep.evaluation import evaluate
    from bellmanrl.stats import t_interval

    manifest = read_manifest(parent)
    per_seed = []
    for s in manifest["seeds"]:
        out = evaluate(seed_dir(parent, s), episodes=episodes, deterministic=deterministic, seed=seed,
                       env_kwargs=env_kwargs, gym_packages=gym_packages)
        out["seed"] = int(s)
        per_seed.append(out)
    iv = t_interval([o["mean"] for o in per_seed])
    return {"algo": manifest["algo"], "env_id": per_seed[0]["env_id"], "seeds": [o["seed"] for o in per_seed],
            "episodes": episodes, "deterministic": deterministic, "mean": iv.mean,
            "ci95": [iv.low, iv.high], "interval": iv.describe(), "per_seed": per_seed}
