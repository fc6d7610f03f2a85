"""The run folder every tuning or comparison writes, so results outlive the terminal.

Layout (one folder per call; ``runs/<kind>-<algo>-<env>-<stamp>`` unless ``--run-dir``)::

    settings.json     resolved settings: command, objective, space, backend, versions
    study.db          (tune) the Optuna study, SQLite, when no --storage is given
    trials.csv        (tune) one row per trial of the study, earlier calls' included
    seeds.csv         (compare) one row per (algorithm, seed)
    curves.csv        (compare) one row per (algorithm, seed, episode): the learning curves
    *.png             figures
    summary.txt       a short text summary, also printed

Figures are made by :func:`bellmanrl.viz.figure.new_figure` (the Agg canvas, no pyplot), so
runs work on machines without a display (and inside Ray workers).
"""

from __future__ import annotations

import csv
import json
import platform
import sys
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from bellmanrl.jsonable import to_jsonable
from bellmanrl.stats import mean_band, moving_average


def versions() -> dict[str, str]:
    """Versions of what produced the numbers, for the settings file."""
    out = {"python": sys.version.split()[0], "platform": platform.platform()}
    for name in ("bellmanrl", "numpy", "optuna", "ray", "gymnasium"):
        mod = sys.modules.get(name)
        if mod is not None:
            out[name] = str(getattr(mod, "__version__", "?"))
    return out


def write_json(path: Path, obj: Any) -> Path:
    """Write ``obj`` as indented JSON (NumPy values converted)."""
    path.write_text(json.dumps(to_jsonable(obj), indent=2, sort_keys=False) + "\n", encoding="utf-8")
    return path


def write_csv(path: Path, rows: Sequence[Mapping[str, Any]], columns: Sequence[str] | None = None) -> Path:
    """Write dict rows as CSV; columns default to the union of keys in first-seen order."""
    if columns is None:
        seen: dict[str, None] = {}
        for row in rows:
            for k in row:
                seen.setdefault(k, None)
        columns = list(seen)
    with open(path, "w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(columns), extrasaction="ignore")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: _cell(row.get(k)) for k in columns})
    return path


def _cell(v: Any) -> Any:
    if v is None:
        return ""
    if isinstance(v, (dict, list, tuple)):
        return json.dumps(to_jsonable(v))
    if isinstance(v, np.generic):
        return v.item()
    return v


def read_csv(path: Path) -> list[dict[str, str]]:
    """Read a CSV written by :func:`write_csv` (values stay strings)."""
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


# --------------------------------------------------------------------------- figures


def plot_history(
    path: Path,
    numbers: Sequence[int],
    values: Sequence[float],
    title: str,
    pruned: Sequence[tuple[int, float]] = (),
    optimum: float | None = None,
) -> Path:
    """Optimization history: each finished trial's value, the best so far (maximizing),
    pruned trials at the running mean they were stopped with, and the optimum (the best
    value any trial can reach) as a dashed line where it is known."""
    from matplotlib.ticker import MaxNLocator

    from bellmanrl.viz.figure import new_figure

    fig = new_figure(6.4, 4.0, layout="tight")
    ax = fig.add_subplot()
    if pruned:
        pn, pv = zip(*pruned)
        ax.scatter(pn, pv, s=22, marker="x", color="0.55", label="pruned (running mean)", zorder=2)
    n = np.asarray(numbers)
    v = np.asarray(values, dtype=float)
    order = np.argsort(n)
    n, v = n[order], v[order]
    ax.scatter(n, v, s=18, color="tab:blue", label="trial value", zorder=3)
    if v.size:
        ax.step(n, np.maximum.accumulate(v), where="post", color="tab:red", label="best so far")
    if optimum is not None:
        ax.axhline(optimum, color="k", ls="--", lw=1, label=f"optimum ({optimum:.4g})")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))  # trials are counted, not measured
    ax.set_xlabel("trial number")
    ax.set_ylabel("objective (higher is better)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=9)
    fig.savefig(path, dpi=110)
    return path


def plot_importance(path: Path, importances: Mapping[str, float], title: str, caveat: str = "") -> Path:
    """Parameter importances (PED-ANOVA) as horizontal bars, most important on top; ``caveat``
    (too few trials, say) is written in red under the title."""
    from bellmanrl.viz.figure import new_figure

    names = list(importances)[::-1]
    vals = [importances[k] for k in names]
    fig = new_figure(6.4, 0.5 * len(names) + 1.5, layout="tight")
    ax = fig.add_subplot()
    ax.barh(names, vals, color="tab:green")
    ax.set_xlabel("importance (PED-ANOVA, normalized to sum 1)")
    ax.set_title(title if not caveat else f"{title}\n{caveat}", color="black" if not caveat else "tab:red", fontsize=10)
    ax.set_xlim(0, max(1e-9, max(vals)) * 1.1)
    fig.savefig(path, dpi=110)
    return path


def plot_curves(
    path: Path,
    curves: Mapping[str, Sequence[np.ndarray]],
    title: str,
    band: float = 0.95,
    window: int | None = None,
) -> Path:
    """Overlay of learning curves: per algorithm the mean over seeds of the smoothed episode
    return, with a t-based band of the given coverage around it, clipped to the range of
    the returns."""
    from bellmanrl.viz.figure import new_figure

    fig = new_figure(7.0, 4.2, layout="tight")
    ax = fig.add_subplot()
    for algo, per_seed in curves.items():
        per_seed = [np.asarray(c, dtype=float) for c in per_seed if np.size(c)]
        if not per_seed:
            continue
        length = min(c.size for c in per_seed)
        M = np.stack([c[:length] for c in per_seed])
        w = window or max(1, length // 50)
        M = np.atleast_2d(moving_average(M, w))
        x = np.arange(M.shape[1]) + w
        # a mean of episode returns cannot leave the range of the returns (a success rate stays in [0, 1])
        mean, low, high = mean_band(M, band, lower=float(min(c.min() for c in per_seed)),
                                    upper=float(max(c.max() for c in per_seed)))
        (line,) = ax.plot(x, mean, label=f"{algo} ({len(per_seed)} seeds)")
        if M.shape[0] > 1:
            ax.fill_between(x, low, high, color=line.get_color(), alpha=0.2)
    ax.set_xlabel("episode")
    ax.set_ylabel("episode return (moving average)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="best")
    fig.savefig(path, dpi=110)
    return path


def plot_comparison(path: Path, rows: Sequence[Mapping[str, Any]], title: str, optimum: float | None = None) -> Path:
    """Per algorithm: every seed's value as a dot and the mean with its interval as a bar;
    the optimum, where it is known, as a dashed line."""
    from bellmanrl.viz.figure import new_figure

    fig = new_figure(6.4, 0.6 * len(rows) + 1.8, layout="tight")
    ax = fig.add_subplot()
    for y, r in enumerate(rows):
        vals = np.asarray(r.get("values") or [], dtype=float)
        ax.scatter(vals, np.full(vals.size, y), s=16, color="0.5", zorder=2)
        if r.get("mean") is not None:
            lo, hi = r["ci95"]
            if np.isfinite(lo) and np.isfinite(hi):
                ax.errorbar(r["mean"], y, xerr=[[r["mean"] - lo], [hi - r["mean"]]], fmt="o", color="tab:red", capsize=5, zorder=3)
            else:
                ax.plot(r["mean"], y, "o", color="tab:red", zorder=3)
    if optimum is not None:
        ax.axvline(optimum, color="k", ls="--", lw=1, label=f"optimum ({optimum:.4g})")
        ax.legend(loc="best", fontsize=8)
    ax.set_yticks(range(len(rows)), [r["algo"] for r in rows])
    ax.invert_yaxis()
    ax.set_xlabel("value per seed (grey), mean and interval (red)")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3, axis="x")
    fig.savefig(path, dpi=110)
    return path


def write_summary(path: Path, lines: Iterable[str]) -> str:
    """Write the text summary and return it."""
    text = "\n".join(lines).rstrip() + "\n"
    path.write_text(text, encoding="utf-8")
    return text


def write_run_summary(run_dir: Path, lines: list[str], files: list[Path]) -> str:
    """End ``lines`` with the run folder and the files it holds, write them to its ``summary.txt``
    (added to ``files``) and return the text: the last lines of every study's summary."""
    lines.append(f"run folder: {run_dir.resolve()}")
    summary_path = run_dir / "summary.txt"
    files.append(summary_path)
    lines += [f"  {p.name}" for p in files]
    return write_summary(summary_path, lines)
