"""``bellmanrl tour``: a guided run through what the toolkit can do.

Each family contributes one section: a function ``section(ctx: TourContext) -> TourSection``
that computes something real, saves its figures into ``ctx.run_dir`` and returns a short
text. The tour runs them in the order of :data:`SECTIONS` (the order a learner meets the
field), writes ``summary.txt`` beside the figures and prints where everything is.
"""

from __future__ import annotations

import datetime as _dt
import importlib
import time
from dataclasses import dataclass, field
from pathlib import Path

#: Sections in tour order, as ``"module:function"``.
SECTIONS: list[str] = [
    "bellmanrl.envs.tour:section",
    "bellmanrl.planning.tour:section",
    "bellmanrl.tabular.tour:section",
    "bellmanrl.maintenance.tour:section",
    "bellmanrl.deep.tour:section",
    "bellmanrl.experiments.tour:section",
]


@dataclass(frozen=True)
class TourContext:
    """What a section gets: where to write, a seed, and whether to keep budgets minimal."""

    run_dir: Path
    seed: int = 0
    quick: bool = False


@dataclass
class TourSection:
    """What a section returns: a title, a few lines of text and the figure files it wrote."""

    title: str
    text: str
    figures: list[Path] = field(default_factory=list)
    seconds: float = 0.0


def default_run_dir(root: Path | str = "runs") -> Path:
    """A fresh ``runs/tour-YYYYmmdd-HHMMSS`` folder (suffixed if it exists)."""
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    base = Path(root) / f"tour-{stamp}"
    path, k = base, 1
    while path.exists():
        path = Path(f"{base}-{k}")
        k += 1
    return path


def run_tour(run_dir: Path | None = None, seed: int = 0, quick: bool = False, echo=print) -> list[TourSection]:
    """Run every section, write ``summary.txt`` and return the sections."""
    run_dir = Path(run_dir) if run_dir is not None else default_run_dir()
    run_dir.mkdir(parents=True, exist_ok=True)
    ctx = TourContext(run_dir=run_dir, seed=seed, quick=quick)
    done: list[TourSection] = []
    summary = run_dir / "summary.txt"
    for spec in SECTIONS:
        module_name, func_name = spec.split(":")
        func = getattr(importlib.import_module(module_name), func_name)
        t0 = time.perf_counter()
        sec = func(ctx)
        sec.seconds = time.perf_counter() - t0
        done.append(sec)
        echo(f"\n== {sec.title} ({sec.seconds:.1f} s)\n{sec.text}")
        for fig in sec.figures:
            echo(f"   figure: {fig}")
        summary.write_text(_render(done), encoding="utf-8")  # rewritten after each section
    echo(f"\nTour finished: summary and figures in {run_dir.resolve()}")
    echo(f"   summary: {summary.resolve()}")
    return done


def _render(sections: list[TourSection]) -> str:
    lines = ["bellmanrl tour", "=" * 14, ""]
    for sec in sections:
        lines += [f"## {sec.title}  ({sec.seconds:.1f} s)", sec.text.rstrip(), ""]
        lines += [f"figure: {f.name}" for f in sec.figures]
        lines.append("")
    return "\n".join(lines)
