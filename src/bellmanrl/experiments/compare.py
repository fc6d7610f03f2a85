"""Multi-seed comparison of algorithms: a table with 95% intervals and overlaid learning curves.

Each (algorithm, seed) pair is one independent work item, so the comparison runs as fast as
the backend is wide: ``--jobs J`` local processes or Ray tasks on a cluster. Every algorithm
sees the same seeds (``base_seed .. base_seed + K - 1``), scored as in
:mod:`bellmanrl.experiments.objectives` (exact greedy value where a model exists, final
return otherwise).

An entry of the algorithm list is a *label*: an algorithm name, or the name of a table in the
``--params`` TOML file that says which algorithm to run with which parameters, so the same
algorithm can be compared against itself (defaults against tuned values)::

    [tuned]
    algo = "q-learning"
    alpha = 0.42
    epsilon = 0.05

    [q-learning]      # a table named like an algorithm changes that algorithm's parameters
    episodes = 3000
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from bellmanrl.errors import ConfigError
from bellmanrl.experiments import results as res
from bellmanrl.experiments.backends import Backend, map_unordered
from bellmanrl.experiments.objectives import ObjectiveSpec, SeedOutcome, algorithm_family, known_optimum, run_seeds
from bellmanrl.paths import check_output_dir
from bellmanrl.textfiles import parse_toml, read_text
from bellmanrl.progress import Progress
from bellmanrl.runs import new_run_dir
from bellmanrl.stats import METHODS, interval


@dataclass(frozen=True)
class Entry:
    """One line of the comparison: a label, the algorithm it runs and its parameters."""

    label: str
    algo: Any
    """An algorithm name, ``"module:function"`` or a callable objective."""
    params: Mapping[str, Any] = field(default_factory=dict)


@dataclass
class CompareResult:
    """What a comparison produced."""

    rows: list[dict[str, Any]]
    """Per label: ``algo``, ``mean``, ``ci95`` ``[low, high]``, ``seeds`` (count), ``values``, ..."""
    interval: str
    """Which interval ``ci95`` is, e.g. ``"t-based 95%"``."""
    env: str
    run_dir: Path
    wall_seconds: float
    files: list[Path] = field(default_factory=list)
    summary: str = ""

    def to_json(self) -> dict[str, Any]:
        """The ``--json`` object."""
        return {
            "env": self.env,
            "interval": self.interval,
            "rows": self.rows,
            "run_dir": str(self.run_dir),
            "wall_seconds": self.wall_seconds,
        }


def read_entries(labels: list[str], params_file: str | Path | None = None) -> list[Entry]:
    """Resolve labels to entries using the optional ``--params`` file (see the module docstring)."""
    tables: dict[str, Any] = {}
    if params_file is not None:
        path = Path(params_file)
        tables = parse_toml(read_text(path, ConfigError), f"--params {path}", ConfigError)
        for name, table in tables.items():
            if not isinstance(table, Mapping):
                raise ConfigError(f"--params {path}: {name!r} must be a table [{name}] of parameters")
    if not labels:
        raise ConfigError("give at least one algorithm")
    if len(set(labels)) != len(labels):
        raise ConfigError(f"an algorithm is listed twice: {','.join(labels)}")
    entries = []
    for label in labels:
        table = dict(tables.get(label, {}))
        algo = table.pop("algo", label)
        if label in tables and "algo" in tables[label]:
            # A data file names algorithms from the registry only: "module:function" would import
            # and run code named by a file someone may have sent (custom objectives stay with the
            # command line's ALGO and the Python API, where the user types them).
            if not isinstance(algo, str) or ":" in algo:
                raise ConfigError(f"--params {params_file}: [{label}] algo = {str(algo)[:60]!r}: a --params file may "
                                  "only name a registered algorithm (custom 'module:function' objectives are given "
                                  "as ALGO on the command line or through the Python API)")
        algo = str(algo)
        algorithm_family(algo)  # UnknownAlgorithmError now, not in every worker
        entries.append(Entry(label, algo, table))
    return entries


def _run_item(spec: ObjectiveSpec, params: dict[str, Any], seeds: tuple[int, ...]):
    """A work item: one algorithm and some of its seeds (a deep algorithm trains them together)."""
    return run_seeds(spec, params, list(seeds))


def _work_items(entries, specs, spec: ObjectiveSpec, outcomes, jobs: int) -> list[tuple]:
    """``(label, (spec, params, seeds))`` per item: one seed each, except a deep algorithm's unfinished seeds,
    split into at most ``jobs`` groups trained together (:func:`~bellmanrl.experiments.objectives.run_seeds`)."""
    items = []
    for e in entries:
        todo = [s for s in spec.seed_list() if (e.label, s) not in outcomes]
        if not todo:
            continue
        if algorithm_family(e.algo) == "deep":
            n = min(max(int(jobs), 1), len(todo))
            bounds = [round(i * len(todo) / n) for i in range(n + 1)]
            groups = [tuple(todo[bounds[i]:bounds[i + 1]]) for i in range(n)]
        else:
            groups = [(s,) for s in todo]
        items += [(e.label, (specs[e.label], dict(e.params), g)) for g in groups]
    return items


def compare(
    entries: list[Entry],
    spec: ObjectiveSpec,
    *,
    ci: str = "t",
    backend: Backend = Backend(),
    run_dir: str | Path | None = None,
    echo: Callable[[str], None] | None = None,
    command: list[str] | None = None,
    progress: Progress | None = None,
) -> CompareResult:
    """Run every entry for ``spec.seeds`` seeds and summarize with 95% intervals.

    ``spec`` supplies the environment, seeds, budget and fixed parameters; its ``algo`` is
    replaced by each entry's. ``ci`` is ``"t"`` (Student-t) or ``"bootstrap"`` (percentile,
    seeded): see :mod:`bellmanrl.stats`. ``echo`` gets a line per finished (algorithm,
    seed); ``progress`` is told how many of them are done (its ``total`` is the caller's to
    set: entries x seeds).
    """
    if ci not in METHODS:
        raise ConfigError(f"--ci must be one of {', '.join(METHODS)}, got {ci!r}")
    t0 = time.perf_counter()
    labels = [e.label for e in entries]
    run_dir = Path(run_dir) if run_dir is not None else new_run_dir("compare", "+".join(labels), spec.env)
    check_output_dir(run_dir, "--run-dir")
    run_dir.mkdir(parents=True, exist_ok=True)
    specs = {e.label: replace(spec, algo=e.algo) for e in entries}
    res.write_json(
        run_dir / "settings.json",
        {
            "command": command,
            "kind": "compare",
            "entries": [{"label": e.label, "algo": _name(e.algo), "params": dict(e.params)} for e in entries],
            "objective": {**spec.settings(), "algo": None},
            "interval": ci,
            "backend": {"kind": backend.kind, "jobs": backend.jobs, "ray_address": backend.ray_address},
            "versions": res.versions(),
        },
    )
    signatures = {e.label: _signature(e, spec) for e in entries}
    outcomes: dict[tuple[str, int], Any] = read_finished_seeds(run_dir / PARTIAL_NAME, signatures)
    labelled = _work_items(entries, specs, spec, outcomes, backend.jobs)
    items = [item for _, item in labelled]
    n_todo = sum(len(item[2]) for item in items)
    if outcomes and echo:
        echo(f"resuming: {len(outcomes)} of {len(outcomes) + n_todo} seeds already finished in {run_dir / PARTIAL_NAME}")
    errors: dict[tuple[str, int], str] = {}
    for i, outs, exc in map_unordered(_run_item, items, backend):
        label, seeds = labelled[i][0], items[i][2]
        for k, seed in enumerate(seeds):
            key = (label, seed)
            if exc is not None:
                errors[key] = f"{type(exc).__name__}: {exc}"
                if echo:
                    echo(f"{key[0]} seed {key[1]}: failed ({errors[key]})")
            else:
                out = outs[k]
                outcomes[key] = out
                append_finished_seed(run_dir / PARTIAL_NAME, key, signatures[key[0]], out)
                if echo:
                    echo(f"{key[0]} seed {key[1]}: {out.value:.6g} ({out.seconds:.1f} s)")
        if progress is not None:
            progress.update(len(outcomes) + len(errors), **({"failed": len(errors)} if errors else {}))
    wall = time.perf_counter() - t0
    return _finish(entries, spec, outcomes, errors, ci, run_dir, wall)


#: Each finished seed, one JSON line, written as it finishes: a killed comparison resumes from it.
PARTIAL_NAME = "seeds.partial.jsonl"


def _signature(entry: Entry, spec: ObjectiveSpec) -> str:
    """What a finished seed was computed for: the algorithm, its parameters and the objective."""
    import json

    from bellmanrl.jsonable import to_jsonable

    return json.dumps(to_jsonable({"algo": _name(entry.algo), "params": dict(entry.params),
                                   "objective": {**spec.settings(), "algo": None}}), sort_keys=True)


def append_finished_seed(path: Path, key: tuple[str, int], signature: str, out: SeedOutcome) -> None:
    """Append one finished seed to ``path`` and flush it to disk before the next one is reported."""
    import json
    import os

    line = json.dumps({"label": key[0], "seed": int(key[1]), "signature": signature, "value": float(out.value),
                       "measure": out.measure, "curve": [float(x) for x in np.asarray(out.curve).ravel()],
                       "env_steps": int(out.env_steps), "seconds": float(out.seconds)})
    cut = False  # a line cut short by a kill must not swallow this one
    if path.is_file() and path.stat().st_size:
        with open(path, "rb") as fh:
            fh.seek(-1, os.SEEK_END)
            cut = fh.read(1) != b"\n"
    with open(path, "a", encoding="utf-8") as fh:
        fh.write(("\n" if cut else "") + line + "\n")
        fh.flush()
        os.fsync(fh.fileno())


def read_finished_seeds(path: Path, signatures: dict[str, str]) -> dict[tuple[str, int], SeedOutcome]:
    """The seeds ``path`` records as finished for these very entries (a half-written last line is skipped)."""
    import json

    found: dict[tuple[str, int], SeedOutcome] = {}
    if not path.is_file():
        return found
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except UnicodeDecodeError:
        raise ConfigError(f"{path} is damaged (not text); remove it to start the comparison again") from None
    for line in lines:
        try:
            d = json.loads(line)
            key, sig = (str(d["label"]), int(d["seed"])), d["signature"]
            out = SeedOutcome(float(d["value"]), str(d["measure"]), np.asarray(d["curve"], dtype=float),
                              int(d["env_steps"]), float(d["seconds"]))
        except (ValueError, KeyError, TypeError):
            continue  # a line cut short by a kill
        if signatures.get(key[0]) == sig:
            found[key] = out
    return found


def _finish(entries, spec: ObjectiveSpec, outcomes, errors, ci: str, run_dir: Path, wall: float) -> CompareResult:
    seed_rows, curve_rows, rows = [], [], []
    curves: dict[str, list[np.ndarray]] = {}
    ci_name = None
    for e in entries:
        values, seeds_ok, measure = [], [], None
        for seed in spec.seed_list():
            out = outcomes.get((e.label, seed))
            if out is None:
                seed_rows.append({"algo": e.label, "seed": seed, "value": None, "error": errors.get((e.label, seed))})
                continue
            values.append(out.value)
            seeds_ok.append(seed)
            measure = out.measure
            seed_rows.append(
                {"algo": e.label, "seed": seed, "value": out.value, "measure": out.measure,
                 "env_steps": out.env_steps, "seconds": round(out.seconds, 4), "error": None}
            )
            curves.setdefault(e.label, []).append(out.curve)
            curve_rows += [{"algo": e.label, "seed": seed, "episode": k, "return": float(r)} for k, r in enumerate(out.curve)]
        row: dict[str, Any] = {"algo": e.label, "algorithm": _name(e.algo), "params": dict(e.params), "seeds": len(values)}
        if values:
            iv = interval(values, ci, seed=spec.base_seed)
            ci_name = iv.describe()
            row.update(mean=iv.mean, ci95=[iv.low, iv.high], half_width=iv.half_width, values=values, seed_ids=seeds_ok, measure=measure)
        else:
            row.update(mean=None, ci95=None, half_width=None, values=[], seed_ids=[], measure=None)
        failed = [errors[(e.label, s)] for s in spec.seed_list() if (e.label, s) in errors]
        if failed:
            row["failed"] = len(failed)
            row["errors"] = failed[:3]
        rows.append(row)
    ci_name = ci_name or ("t-based 95%" if ci == "t" else "percentile bootstrap 95%")
    measures = {r["measure"] for r in rows if r["measure"]}
    optimum = known_optimum(spec, next(iter(measures))) if len(measures) == 1 else None
    files = [res.write_csv(run_dir / "seeds.csv", seed_rows, ["algo", "seed", "value", "measure", "env_steps", "seconds", "error"])]
    if curve_rows:
        files.append(res.write_csv(run_dir / "curves.csv", curve_rows, ["algo", "seed", "episode", "return"]))
        files.append(res.plot_curves(run_dir / "curves.png", curves, f"learning curves on {spec.env} (band: t-based 95% over seeds)"))
    files.append(res.plot_comparison(run_dir / "comparison.png", rows, f"{spec.env}: mean over seeds, {ci_name} interval",
                                     optimum=optimum))
    lines = [f"bellmanrl compare on {spec.env}: {len(entries)} algorithm(s) x {spec.seeds} seeds in {wall:.1f} s", ""]
    lines += format_table(rows, ci_name).splitlines()
    if measures:
        lines += ["", "values: " + "; ".join(_MEASURE_WORDS.get(m, m) for m in sorted(measures))]
    if optimum is not None:
        lines.append(f"optimum: {optimum:.6g} (the best value a seed can reach)")
    for r in rows:
        for err in r.get("errors", []):
            lines.append(f"{r['algo']}: a seed failed: {err}")
    text = res.write_run_summary(run_dir, lines, files)
    result = CompareResult(rows, ci_name, spec.env, run_dir, wall, files, text)
    res.write_json(run_dir / "result.json", result.to_json())
    return result


def _name(algo: Any) -> str:
    return f"{algo.__module__}:{algo.__qualname__}" if callable(algo) else str(algo)


_MEASURE_WORDS = {
    "exact": "exact value of each seed's greedy policy (v_pi . initial, problem's discount)",
    "return": "mean return of the last 10% of training episodes (or the learner's final_returns)",
    "custom": "custom objective",
}


def format_table(rows: list[dict[str, Any]], ci_name: str) -> str:
    """The human table: algorithm, mean, interval, seeds."""
    width = max([9] + [len(r["algo"]) for r in rows])
    head = f"{'algorithm':<{width}}  {'mean':>10}  {ci_name + ' interval':>28}  seeds"
    out = [head, "-" * len(head)]
    for r in rows:
        if r["mean"] is None:
            out.append(f"{r['algo']:<{width}}  {'-':>10}  {'(every seed failed)':>28}  0")
            continue
        lo, hi = r["ci95"]
        iv = f"[{lo:.4g}, {hi:.4g}]" if np.isfinite(lo) else "(needs >= 2 seeds)"
        out.append(f"{r['algo']:<{width}}  {r['mean']:>10.4g}  {iv:>28}  {r['seeds']}")
    return "\n".join(out)
