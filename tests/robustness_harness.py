"""Shared machinery of the bad-input battery (``tests/test_robustness_*.py``).

A case is a command line plus the files it reads, written into the case's own folder. Each case
runs in-process through :func:`bellmanrl.cli.main.main` with stdout and stderr captured and
``tracemalloc`` measuring the peak of Python and NumPy allocations; :func:`assert_clean` then
checks the promise of the command line: exit status 2, exactly one ``bellmanrl: error:`` line
on stderr, no traceback, nothing outside the case folder changed, memory bounded.
"""

from __future__ import annotations

import contextlib
import io
import os
import tracemalloc
from dataclasses import dataclass, field
from pathlib import Path

from bellmanrl.cli.main import main

#: Peak traced allocation a rejected input may cost (bytes).
PEAK_LIMIT = 256 * 2**20


@dataclass(frozen=True)
class Case:
    """One bad input: ``argv`` (``{d}`` is the case folder) and the files to write first."""

    name: str
    argv: tuple[str, ...]
    files: dict = field(default_factory=dict)

    def __str__(self) -> str:
        return self.name


@dataclass
class Outcome:
    """What one run of the command line did."""

    status: int
    stdout: str
    stderr: str
    peak: int


def write_files(folder: Path, files: dict) -> None:
    """Write ``{relative name: str | bytes | callable(path)}`` under ``folder``."""
    for rel, content in files.items():
        target = folder / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        if callable(content):
            content(target)
        elif isinstance(content, bytes):
            target.write_bytes(content)
        else:
            target.write_text(content, encoding="utf-8")


def run_cli(argv: list[str]) -> Outcome:
    """Run ``bellmanrl ARGV`` in this process; argparse's SystemExit counts as a status."""
    out, err = io.StringIO(), io.StringIO()
    tracemalloc.start()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                status = main(argv)
            except SystemExit as exc:
                status = exc.code if isinstance(exc.code, int) else 2
            except BaseException:  # a crash: recorded as a traceback on stderr
                import traceback

                traceback.print_exc(file=err)
                status = -1
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    return Outcome(int(status), out.getvalue(), err.getvalue(), peak)


def tree_state(root: Path) -> dict[str, tuple[int, int]]:
    """``{path: (size, mtime_ns)}`` of every file under ``root`` (for 'nothing else changed')."""
    state = {}
    for dirpath, _, names in os.walk(root):
        for n in names:
            p = os.path.join(dirpath, n)
            try:
                st = os.stat(p)
            except OSError:
                continue
            state[p] = (st.st_size, st.st_mtime_ns)
    return state


def problems(outcome: Outcome) -> list[str]:
    """What the outcome breaks of the one-line-error promise (empty when clean)."""
    found = []
    lines = [ln for ln in outcome.stderr.splitlines() if ln.strip()]
    errors = [ln for ln in lines if ln.startswith("bellmanrl: error:")]
    if outcome.status != 2:
        found.append(f"exit status {outcome.status}, expected 2")
    if len(errors) != 1:
        found.append(f"{len(errors)} 'bellmanrl: error:' lines")
    if "Traceback" in outcome.stderr:
        found.append("a traceback")
    if len(lines) != len(errors):
        found.append("other lines on stderr")
    if outcome.peak > PEAK_LIMIT:
        found.append(f"peak traced memory {outcome.peak / 2**20:.0f} MiB")
    return found


def check_case(case: Case, tmp_path: Path, watched: Path | None = None) -> Outcome:
    """Write the case's files, run it from its folder, and assert every promise holds."""
    folder = tmp_path / "case"
    folder.mkdir()
    write_files(folder, case.files)
    argv = [a.replace("{d}", str(folder)) for a in case.argv]
    before = tree_state(watched) if watched else None
    own_before = {p: s for p, s in tree_state(folder).items()}
    cwd = os.getcwd()
    os.chdir(folder)
    try:
        outcome = run_cli(argv)
    finally:
        os.chdir(cwd)
    found = problems(outcome)
    if watched is not None and tree_state(watched) != before:
        found.append(f"files under {watched} changed")
    changed_inputs = [p for p, s in own_before.items() if tree_state(folder).get(p) != s]
    if changed_inputs:
        found.append(f"input files changed: {changed_inputs}")
    assert not found, f"{case.name}: {'; '.join(found)}\nstderr (end):\n" + "\n".join(outcome.stderr.splitlines()[-4:])
    return outcome
