"""Run folders users can trust: logs, TensorBoard, atomic checkpoints, resume, NaN stop, progress.

A run folder holds::

    config.toml      the resolved config (``algo`` and a ``[config]`` table), read back as data
    episodes.csv     step,episode,return,length,seconds -- one row per finished episode
    scalars.jsonl    one JSON object per logged training statistic row ({"step": ..., "loss": ...})
    tb/              TensorBoard event files (``tensorboard --logdir RUN_DIR/tb``), Stable-Baselines3's tag names
    checkpoint.pt    the latest good checkpoint, replaced atomically (write temp, ``os.replace``)
    resumes.txt      the step of every resume, one a line (absent for a run never resumed)

Rows are appended and flushed as they happen, so a killed run leaves readable logs. A checkpoint
records how many rows each log had when it was taken; resuming cuts the logs back to those
counts (and TensorBoard purges later events), so a resumed run's logs have neither duplicates
nor gaps. TensorBoard tags are the ones dashboards built for Stable-Baselines3 read
(:func:`tensorboard_tag`): at every statistics row ``rollout/ep_rew_mean`` and
``rollout/ep_len_mean`` (last 100 episodes), ``time/fps``, and each statistic under ``train/``
(``rollout/exploration_rate`` for DQN's epsilon); each finished episode also goes to
``episode/return`` and ``episode/length``. Checkpoints hold only tensors and plain types and load with
``torch.load(..., weights_only=True)``; anything else is a :class:`CheckpointError`.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import shutil
import sys
import time
import tomllib
import warnings
import zipfile
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from bellmanrl.atomicfiles import atomic_write_bytes, clean_stale_temporaries  # noqa: F401 - re-exported
from bellmanrl.errors import BellmanRLError, CheckpointError, ConfigError
from bellmanrl.paths import check_output_dir
from bellmanrl.progress import Progress

CHECKPOINT_FORMAT = "bellmanrl-checkpoint"
CHECKPOINT_VERSION = 1
CHECKPOINT_NAME = "checkpoint.pt"
EPISODES_NAME = "episodes.csv"
SCALARS_NAME = "scalars.jsonl"
CONFIG_NAME = "config.toml"
RESUMES_NAME = "resumes.txt"
#: What a run writes into its folder (all that ``--overwrite`` removes).
RUN_FILES = (CHECKPOINT_NAME, EPISODES_NAME, SCALARS_NAME, CONFIG_NAME, RESUMES_NAME, "tb")
EPISODE_HEADER = ["step", "episode", "return", "length", "seconds"]
#: Episodes in the ``rollout/ep_rew_mean`` window (Stable-Baselines3's ``stats_window_size``).
STATS_WINDOW = 100
#: Statistics whose Stable-Baselines3 tag is not under ``train/``.
_TAG_GROUPS = {"exploration_rate": "rollout"}


def tensorboard_tag(key: str) -> str:
    """The TensorBoard tag of a logged statistic, as Stable-Baselines3 names it.

    A key with a ``/`` is already a tag; ``exploration_rate`` is ``rollout/exploration_rate``;
    every other statistic (``loss``, ``value_loss``, ``approx_kl`` ...) is ``train/KEY``.
    """
    if "/" in key:
        return key
    return f"{_TAG_GROUPS.get(key, 'train')}/{key}"


# --------------------------------------------------------------------------- threads and RNGs


def set_torch_threads(n: int | None) -> int:
    """Set torch's intra-op threads to ``n`` (None: leave torch's choice) and flush denormals; return the thread count.

    Small MLPs run fastest on one or two threads: more threads cost more in synchronisation
    than they gain on 64x256 matrices. Benchmarks set the same count for every library.

    Denormal floats (nonzero, below 1.2e-38 in float32) are treated as zero on this thread
    from here on (``torch.set_flush_denormal(True)``, the CPU's flush-to-zero and
    denormals-are-zero modes). Why: Adam's second moment of a weight whose gradient stays zero
    (a dead ReLU unit, an unused input) decays by ``beta2`` every step, through the denormal
    range, where each multiply, square root and division takes the slow microcoded path. On
    DQN's LunarLander run that made the clip-plus-Adam step 7x slower (244 vs 33 us). Values
    that small carry nothing a float32 network uses; like any change of rounding, flushing them
    can change the course of a run (a seed still gives one run).
    """
    import torch

    if n is not None:
        if n < 1:
            raise ConfigError(f"torch_threads must be >= 1, got {n}")
        if torch.get_num_threads() != n:
            torch.set_num_threads(n)
    torch.set_flush_denormal(True)
    return torch.get_num_threads()


def capture_rng(generators: dict[str, np.random.Generator], torch_global: bool = True) -> dict[str, Any]:
    """RNG states as plain data: each NumPy generator's bit-generator state, and torch's CPU state."""
    out: dict[str, Any] = {"numpy": {name: g.bit_generator.state for name, g in generators.items()}}
    if torch_global:
        import torch

        out["torch"] = torch.get_rng_state()
    return out


def restore_rng(state: dict[str, Any], generators: dict[str, np.random.Generator]) -> None:
    """Put back the states captured by :func:`capture_rng` into ``generators`` (and torch)."""
    saved = state.get("numpy", {})
    missing = set(generators) - set(saved)
    if missing:
        raise CheckpointError(f"checkpoint lacks RNG state for {', '.join(sorted(missing))}")
    for name, g in generators.items():
        g.bit_generator.state = saved[name]
    if "torch" in state:
        import torch

        torch.set_rng_state(state["torch"])


# --------------------------------------------------------------------------- results


@dataclass
class TrainResult:
    """What ``train`` returns: the episodes of the whole run, counters and why it stopped."""

    episode_returns: np.ndarray
    episode_lengths: np.ndarray
    episode_steps: np.ndarray
    steps: int
    seconds: float
    stop_reason: str = "done"
    run_dir: Path | None = None
    state: dict | None = None
    scalars: list[dict] = field(default_factory=list)

    def mean_return(self, last: int = 20) -> float:
        """Mean return of the last ``last`` episodes (NaN when there are none)."""
        r = self.episode_returns[-last:]
        return float(r.mean()) if r.size else float("nan")


# --------------------------------------------------------------------------- checkpoints


def save_checkpoint(path: Path, state: dict) -> None:
    """Serialize ``state`` with torch.save and replace ``path`` atomically."""
    import torch

    buf = io.BytesIO()
    torch.save(state, buf)
    atomic_write_bytes(Path(path), buf.getvalue())


def load_checkpoint(path: str | Path) -> dict:
    """Load a bellmanrl checkpoint with weights-only unpickling.

    Raises
    ------
    CheckpointError
        Missing file, corrupt or truncated data, a pickle that needs arbitrary code
        (refused by weights-only loading), or a file that is not a bellmanrl checkpoint.
    """
    import pickle

    import torch

    path = Path(path)
    if path.is_dir():
        path = path / CHECKPOINT_NAME
    if not path.is_file():
        raise CheckpointError(f"no checkpoint at {path}")
    if not zipfile.is_zipfile(path):
        raise CheckpointError(f"{path} is corrupt or not a checkpoint (not a PyTorch zip archive)")
    try:
        with warnings.catch_warnings():  # torch's own warnings about a refused pickle would precede our one line
            warnings.simplefilter("ignore")
            state = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
        detail = [ln for ln in lines if "Unsupported" in ln or "global" in ln.lower()]
        first = (detail or lines or [type(exc).__name__])[0]
        raise CheckpointError(f"{path} is not a safe bellmanrl checkpoint (weights-only loading refused it: {first})") from exc
    except (RuntimeError, EOFError, zipfile.BadZipFile, ValueError, OSError, KeyError, AttributeError, TypeError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise CheckpointError(f"{path} is corrupt or not a checkpoint ({first})") from exc
    if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{path} is a PyTorch file but not a bellmanrl checkpoint (no '{CHECKPOINT_FORMAT}' marker)")
    version = state.get("format_version", -1)
    if isinstance(version, bool) or not isinstance(version, int):
        raise CheckpointError(f"{path} has format_version {str(version)[:40]!r}, not an integer; it is damaged or foreign")
    if version > CHECKPOINT_VERSION:
        raise CheckpointError(f"{path} was written by a newer bellmanrl (format {version})")
    for key in ("algo", "config", "step"):
        if key not in state:
            raise CheckpointError(f"{path} lacks {key!r}; it is damaged or foreign")
    step = state["step"]
    if isinstance(step, bool) or not isinstance(step, int) or step < 0:
        raise CheckpointError(f"{path} has step {str(step)[:40]!r}, not a count of steps; it is damaged or foreign")
    if not isinstance(state["config"], dict):
        raise CheckpointError(f"{path} has a config that is not a table; it is damaged or foreign")
    if not isinstance(state["algo"], str):
        raise CheckpointError(f"{path} names no algorithm; it is damaged or foreign")
    counts = state.get("log_counts", {})
    if not isinstance(counts, dict) or not all(isinstance(v, int) and not isinstance(v, bool) and v >= 0
                                               for v in counts.values()):
        raise CheckpointError(f"{path} has log counts that are not counts; it is damaged or foreign")
    return state


def load_run(run_dir: str | Path):
    """Open a run folder for evaluation: ``(algorithm module, config, checkpoint state)``."""
    from bellmanrl.deep.registry import config_from_dict, get_algorithm

    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise CheckpointError(f"run folder {run_dir} does not exist")
    if not (run_dir / CHECKPOINT_NAME).exists() and (run_dir / EPISODES_NAME).exists():
        raise CheckpointError(f"run folder {run_dir} holds a run stopped before its first checkpoint, so it cannot be "
                              f"resumed; start it again with --run-dir {run_dir} --overwrite")
    state = load_checkpoint(run_dir / CHECKPOINT_NAME)
    module = get_algorithm(str(state["algo"]))
    try:
        # a field the saved config lacks was added after the run: it trained with the field's old meaning
        config = config_from_dict(module.Config, {**getattr(module.Config, "ADDED_FIELDS", {}), **dict(state["config"])})
    except BellmanRLError as exc:
        raise CheckpointError(f"{run_dir / CHECKPOINT_NAME}: its config is not valid: {exc}") from None
    try:  # the networks must fit the weights: a damaged checkpoint fails here, not mid-run
        module.make_policy(state, config)
    except BellmanRLError:
        raise
    except (KeyError, RuntimeError, ValueError, TypeError, AttributeError, IndexError) as exc:
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:200]
        raise CheckpointError(f"{run_dir / CHECKPOINT_NAME}: its weights do not fit its config ({first})") from None
    return module, config, state


# --------------------------------------------------------------------------- the run


class Run:
    """Where a training run writes; ``Run(None)`` keeps everything in memory (tests, tour).

    Parameters
    ----------
    run_dir
        Folder to write into (created). ``None`` writes nothing.
    algo, config
        Algorithm name and its Config (saved as ``config.toml`` and inside checkpoints).
    checkpoint_every
        Environment steps between checkpoints (``0``: only at the end).
    tensorboard
        Write TensorBoard event files under ``tb/``.
    save_replay
        Whether algorithms with a replay buffer include it in checkpoints (bigger files,
        exact continuation of learning on resume).
    echo
        Where one-line messages go (NaN stop); default stderr.
    """

    def __init__(self, run_dir: str | Path | None, *, algo: str = "", config: Any = None,
                 checkpoint_every: int = 10_000, tensorboard: bool = True, save_replay: bool = False,
                 echo: Callable[[str], None] | None = None, overwrite: bool = False,
                 _resume_from: dict | None = None):
        self.run_dir = Path(run_dir) if run_dir is not None else None
        self.algo = algo
        self.config = config
        self.checkpoint_every = int(checkpoint_every)
        self.save_replay = bool(save_replay)
        self.echo = echo or (lambda msg: print(msg, file=sys.stderr))
        self.should_stop = False
        self.stop_reason = "done"
        self.returns: list[float] = []
        self.lengths: list[int] = []
        self.ep_steps: list[int] = []
        self.scalars: list[dict] = []
        self._recent = deque(maxlen=STATS_WINDOW)
        self._recent_len = deque(maxlen=STATS_WINDOW)
        self._next_ckpt = self.checkpoint_every if self.checkpoint_every > 0 else math.inf
        self._last_ckpt_step = -1
        self._progress: Progress | None = None
        self._t0 = time.perf_counter()
        self._seconds_before = 0.0
        self._start_step = 0
        self._tb = None
        self._ep_fh = None
        self._sc_fh = None
        self._tensorboard = bool(tensorboard)
        self._resume_from = _resume_from
        self._overwrite = bool(overwrite)
        if self.run_dir is None:
            return
        check_output_dir(self.run_dir, "--run-dir")
        clean_stale_temporaries(self.run_dir)
        if _resume_from is None:
            holds = [n for n in RUN_FILES if (self.run_dir / n).exists()]
            if holds and not self._overwrite:
                if (self.run_dir / CHECKPOINT_NAME).exists():
                    raise ConfigError(f"run folder {self.run_dir} already holds a run; use --resume {self.run_dir}, "
                                      f"another --run-dir, or --overwrite to start it again")
                raise ConfigError(f"run folder {self.run_dir} holds a run stopped before its first checkpoint; "
                                  f"start it again with --overwrite, or use another --run-dir")
        else:
            self._check_logs(_resume_from)

    def _open(self) -> None:
        """Create the folder and open the logs (at :meth:`start`, so a config error writes nothing)."""
        if self.run_dir is None or self._ep_fh is not None:
            return
        _resume_from, tensorboard = self._resume_from, self._tensorboard
        self.run_dir.mkdir(parents=True, exist_ok=True)
        if _resume_from is None and self._overwrite:
            for name in RUN_FILES:  # only our own files: anything else the user keeps there stays
                target = self.run_dir / name
                if target.is_dir():
                    shutil.rmtree(target)
                elif target.exists():
                    target.unlink()
        if _resume_from is not None:
            self._cut_logs(_resume_from)
            self._write_config()  # a resume may extend total_timesteps: config.toml says so
        if _resume_from is None:
            self._write_config()
            self._ep_fh = open(self.run_dir / EPISODES_NAME, "w", newline="", encoding="utf-8")
            self._ep_fh.write(",".join(EPISODE_HEADER) + "\n")
            self._ep_fh.flush()
            self._sc_fh = open(self.run_dir / SCALARS_NAME, "w", encoding="utf-8")
        else:
            self._ep_fh = open(self.run_dir / EPISODES_NAME, "a", newline="", encoding="utf-8")
            self._sc_fh = open(self.run_dir / SCALARS_NAME, "a", encoding="utf-8")
        if tensorboard:
            try:
                from torch.utils.tensorboard import SummaryWriter
            except ImportError:  # tensorboard not installed: logs still go to CSV/JSONL
                SummaryWriter = None
            if SummaryWriter is not None:
                purge = int(_resume_from["step"]) + 1 if _resume_from is not None else None
                self._tb = SummaryWriter(log_dir=str(self.run_dir / "tb"), purge_step=purge)

    # ------------------------------------------------------------------ construction helpers

    @classmethod
    def resume(cls, run_dir: str | Path, **kwargs) -> tuple["Run", dict, Any, Any]:
        """Reopen ``run_dir`` to continue it: ``(run, checkpoint state, module, config)``."""
        module, config, state = load_run(run_dir)
        run = cls(run_dir, algo=str(state["algo"]), config=config, _resume_from=state, **kwargs)
        return run, state, module, config

    def _write_config(self) -> None:
        import tomli_w

        from bellmanrl.deep.registry import config_to_dict

        data = {"format": "bellmanrl-run", "algo": self.algo}
        if self.config is not None:
            data["config"] = {k: v for k, v in config_to_dict(self.config).items() if v is not None}
        atomic_write_bytes(self.run_dir / CONFIG_NAME, tomli_w.dumps(data).encode("utf-8"))

    def _check_logs(self, state: dict) -> None:
        """Before anything is written: the episode log must hold every row the checkpoint counted."""
        n_ep = int(state.get("log_counts", {}).get("episodes", 0))
        ep_path = self.run_dir / EPISODES_NAME
        have = 0
        if ep_path.exists():
            try:
                with open(ep_path, newline="", encoding="utf-8") as fh:
                    have = sum(1 for row in csv.reader(fh) if len(row) == len(EPISODE_HEADER)) - 1
            except (UnicodeDecodeError, csv.Error) as exc:
                raise CheckpointError(f"{ep_path} is damaged ({exc}); the run cannot be resumed") from None
        if have < n_ep:
            raise CheckpointError(f"{ep_path} has {max(have, 0)} episodes but the checkpoint expects {n_ep}")
        self._start_step = int(state["step"])
        self._seconds_before = float(state.get("seconds", 0.0))
        self._last_ckpt_step = int(state["step"])

    def _cut_logs(self, state: dict) -> None:
        """Cut logs back to the rows the checkpoint knew, and reload them into memory (at :meth:`start`)."""
        counts = state.get("log_counts", {})
        n_ep = int(counts.get("episodes", 0))
        n_sc = int(counts.get("scalars", 0))
        ep_path = self.run_dir / EPISODES_NAME
        rows = []
        if ep_path.exists():
            with open(ep_path, newline="", encoding="utf-8") as fh:
                reader = csv.reader(fh)
                next(reader, None)
                for row in reader:
                    if len(row) == len(EPISODE_HEADER):
                        rows.append(row)
        if len(rows) < n_ep:
            raise CheckpointError(f"{ep_path} has {len(rows)} episodes but the checkpoint expects {n_ep}")
        rows = rows[:n_ep]
        text = ",".join(EPISODE_HEADER) + "\n" + "".join(",".join(r) + "\n" for r in rows)
        atomic_write_bytes(ep_path, text.encode("utf-8"))
        for r in rows:
            self.ep_steps.append(int(r[0]))
            self.returns.append(float(r[2]))
            self.lengths.append(int(r[3]))
            self._recent.append(float(r[2]))
            self._recent_len.append(int(r[3]))
        sc_path = self.run_dir / SCALARS_NAME
        lines = []
        if sc_path.exists():
            for line in sc_path.read_text(encoding="utf-8").splitlines():
                try:
                    lines.append(json.loads(line))
                except json.JSONDecodeError:
                    break  # a half-written last line of a killed run
        lines = lines[:n_sc]
        atomic_write_bytes(sc_path, "".join(json.dumps(d) + "\n" for d in lines).encode("utf-8"))
        self.scalars = lines
        # the resume itself: episodes in progress at the checkpoint were never logged, so a plot
        # must not join the last episode before this step to the first one after it
        step = int(state["step"])
        kept = [k for k in read_resumes(self.run_dir) if k < step]
        atomic_write_bytes(self.run_dir / RESUMES_NAME, "".join(f"{k}\n" for k in [*kept, step]).encode("utf-8"))
        self._start_step = int(state["step"])
        self._seconds_before = float(state.get("seconds", 0.0))
        self._last_ckpt_step = int(state["step"])

    # ------------------------------------------------------------------ used by train()

    def start(self, total_timesteps: int, progress: bool = False, start_step: int | None = None) -> None:
        """Begin (or continue) the loop: start the clock and, with ``progress``, the progress report.

        The report is a tqdm bar on a terminal and a status line every few seconds otherwise
        (:class:`bellmanrl.progress.Progress`); it is refreshed in :meth:`maybe_checkpoint`.
        """
        self._open()
        if start_step is not None:
            self._start_step = int(start_step)
        self._t0 = time.perf_counter()
        self.total_timesteps = int(total_timesteps)
        if self.checkpoint_every > 0:
            k = self._start_step // self.checkpoint_every + 1
            self._next_ckpt = k * self.checkpoint_every
        if progress:
            env_id = getattr(self.config, "env_id", None)
            desc = " ".join(str(x) for x in ("train", self.algo, env_id) if x)
            self._progress = Progress(desc, total=self.total_timesteps, unit="step", initial=self._start_step)

    @property
    def seconds(self) -> float:
        """Training wall time, summed over resumed segments."""
        return self._seconds_before + time.perf_counter() - self._t0

    def log_episode(self, step: int, ret: float, length: int) -> None:
        """Record one finished episode (``step``: global env steps when it ended)."""
        ret = float(ret)
        self.returns.append(ret)
        self.lengths.append(int(length))
        self.ep_steps.append(int(step))
        self._recent.append(ret)
        self._recent_len.append(int(length))
        if self._ep_fh is not None:
            self._ep_fh.write(f"{int(step)},{len(self.returns)},{ret!r},{int(length)},{self.seconds:.3f}\n")
            self._ep_fh.flush()
        if self._tb is not None:
            self._tb.add_scalar("episode/return", ret, int(step))
            self._tb.add_scalar("episode/length", int(length), int(step))

    def log_scalars(self, step: int, values: dict[str, float]) -> None:
        """Record training statistics at ``step`` (losses, exploration rate, learning rate ...).

        Keys follow Stable-Baselines3's names where it has one (``loss``, ``value_loss``,
        ``entropy_loss``, ``explained_variance``, ``n_updates`` ...); TensorBoard gets them under
        :func:`tensorboard_tag`, beside the rollout means and ``time/fps`` of this moment.
        """
        row = {"step": int(step)}
        row.update({k: float(v) for k, v in values.items()})
        self.scalars.append(row)
        if self._sc_fh is not None:
            self._sc_fh.write(json.dumps(row) + "\n")
            self._sc_fh.flush()
        if self._tb is not None:
            step = int(step)
            if self._recent:
                self._tb.add_scalar("rollout/ep_rew_mean", float(np.mean(self._recent)), step)
                self._tb.add_scalar("rollout/ep_len_mean", float(np.mean(self._recent_len)), step)
            self._tb.add_scalar("time/fps", self.fps(step), step)
            for k, v in values.items():
                self._tb.add_scalar(tensorboard_tag(k), float(v), step)

    def fps(self, step: int) -> float:
        """Environment steps per second of this segment (a resumed run counts from its checkpoint)."""
        return (int(step) - self._start_step) / max(time.perf_counter() - self._t0, 1e-9)

    def check_finite(self, step: int, value: float, name: str = "loss") -> bool:
        """False (and stop the run with a message) when ``value`` is NaN or infinite."""
        if math.isfinite(value):
            return True
        if not self.should_stop:
            self.should_stop = True
            self.stop_reason = f"{name} became {value} at step {step}; stopped, last good checkpoint kept"
            self.echo(f"bellmanrl: {self.stop_reason}")
        return False

    def maybe_checkpoint(self, step: int, state_fn: Callable[[], dict]) -> bool:
        """Refresh the progress report; write a checkpoint when one is due. True if one was written."""
        p = self._progress
        if p is not None and p.due():
            p.update(int(step), **self._progress_fields())
        if self.should_stop or step < self._next_ckpt:
            return False
        self.checkpoint(step, state_fn())
        while self._next_ckpt <= step:
            self._next_ckpt += self.checkpoint_every
        return True

    def _progress_fields(self) -> dict[str, Any]:
        """Episodes so far and the mean return of the last 20, as the summary of ``train`` counts them."""
        last = list(self._recent)[-20:]
        return {"episodes": len(self.returns), "return": float(np.mean(last))} if last else {"episodes": 0}

    def checkpoint(self, step: int, state: dict) -> None:
        """Write ``state`` plus the run's fields as the checkpoint (atomically)."""
        from bellmanrl.deep.registry import config_to_dict

        if self.run_dir is None:
            self._last_state = state
            return
        full = dict(state)
        full.update({
            "format": CHECKPOINT_FORMAT,
            "format_version": CHECKPOINT_VERSION,
            "algo": self.algo,
            "config": config_to_dict(self.config) if self.config is not None else {},
            "step": int(step),
            "seconds": float(self.seconds),
            "log_counts": {"episodes": len(self.returns), "scalars": len(self.scalars)},
        })
        save_checkpoint(self.run_dir / CHECKPOINT_NAME, full)
        self._last_ckpt_step = int(step)
        if self._tb is not None:
            self._tb.flush()

    def finish(self, step: int, state_fn: Callable[[], dict]) -> TrainResult:
        """End the run: final checkpoint (not after a NaN stop), close files, return the result."""
        state = None
        if not self.should_stop or self.stop_reason == "interrupted":
            state = state_fn()
            if self._last_ckpt_step != step or self.run_dir is None:
                self.checkpoint(step, state)
        if self._progress is not None:
            self._progress.close(int(step), **self._progress_fields())
        self.close()
        return TrainResult(
            episode_returns=np.asarray(self.returns, dtype=np.float64),
            episode_lengths=np.asarray(self.lengths, dtype=np.int64),
            episode_steps=np.asarray(self.ep_steps, dtype=np.int64),
            steps=int(step), seconds=self.seconds, stop_reason=self.stop_reason,
            run_dir=self.run_dir, state=state, scalars=list(self.scalars),
        )

    def close(self) -> None:
        """Close the log files, the TensorBoard writer and the progress report (safe to call twice)."""
        if self._progress is not None:
            self._progress.close()
        for fh in (self._ep_fh, self._sc_fh):
            if fh is not None and not fh.closed:
                fh.close()
        if self._tb is not None:
            self._tb.close()
            self._tb = None


# --------------------------------------------------------------------------- reading logs


def read_episodes(run_dir: str | Path) -> dict[str, np.ndarray]:
    """``episodes.csv`` of a run as arrays ``step``, ``return``, ``length``."""
    path = Path(run_dir) / EPISODES_NAME
    if not path.is_file():
        raise CheckpointError(f"{run_dir} has no {EPISODES_NAME}; is it a bellmanrl run folder?")
    from array import array

    # typed arrays, not lists of Python numbers: 24 bytes a row however long the log is
    steps, rets, lens = array("q"), array("d"), array("q")
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            reader = csv.reader(fh)
            header = next(reader, None)
            if header != EPISODE_HEADER:
                raise CheckpointError(f"{path} does not start with the header {','.join(EPISODE_HEADER)}")
            for n, row in enumerate(reader, start=2):
                if len(row) != len(EPISODE_HEADER):
                    continue  # a half-written last line of a killed run
                try:
                    step, ret, length = int(row[0]), float(row[2]), int(row[3])
                    if not math.isfinite(ret) and not math.isnan(ret):
                        raise ValueError("an infinite return")
                    steps.append(step)
                    rets.append(ret)
                    lens.append(length)
                except (ValueError, OverflowError):
                    raise CheckpointError(f"{path}: line {n} is damaged ({','.join(row)[:80]!r})") from None
    except (UnicodeDecodeError, csv.Error) as exc:
        raise CheckpointError(f"{path} is damaged or not a text file ({str(exc)[:100]})") from None
    return {"step": np.frombuffer(steps, dtype=np.int64).copy(), "return": np.frombuffer(rets, dtype=np.float64).copy(),
            "length": np.frombuffer(lens, dtype=np.int64).copy()}


def read_resumes(run_dir: str | Path) -> list[int]:
    """Steps at which the run was resumed (``resumes.txt``; empty for a run never resumed)."""
    path = Path(run_dir) / RESUMES_NAME
    if not path.is_file():
        return []
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise CheckpointError(f"{path} is damaged or not a text file") from None
    return [int(line) for line in text.split() if line.strip().isdigit() and len(line) < 20]


def read_run_config(run_dir: str | Path) -> dict[str, Any]:
    """``config.toml`` of a run as data (``algo`` and ``config``)."""
    from bellmanrl.textfiles import parse_toml, read_text

    path = Path(run_dir) / CONFIG_NAME
    if not path.exists():
        raise FileNotFoundError(2, "No such file or directory", str(path))
    return parse_toml(read_text(path, CheckpointError), path, CheckpointError)
