"""``bellmanrl tour``: a guided run through what the toolkit can do.

Each family has one section here, in the module named after it (``bellmanrl.tour.planning``
for ``bellmanrl.planning``, ...): a function ``section(ctx: TourContext) -> TourSection`` that
computes something real, saves its figures into ``ctx.run_dir`` and returns a short text.
The tour runs them in the order of :data:`SECTIONS` (the order a learner meets the field),
writes ``summary.txt`` beside the figures and prints where everything is. The tour sits
above every family (it uses them all), so no family imports it.
"""

from __future__ import annotations

import importlib
import time
from dataclasses import dataclass, field
from pathlib import Path

from bellmanrl.runs import new_run_dir

#: Sections in tour order, as ``"module:function"``.
SECTIONS: list[str] = [
    "bellmanrl.tour.envs:section",
    "bellmanrl.tour.planning:section",
    "bellmanrl.tour.tabular:section",
    "bellmanrl.tour.maintenance:section",
    "bellmanrl.tour.deep:section",
    "bellmanrl.tour.experiments:section",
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
    """A fresh ``runs/tour-YYYYmmdd-HHMMSS`` folder name (suffixed if it exists), not yet created."""
    return new_run_dir("tour", root=root, create=False)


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
