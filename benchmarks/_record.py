"""What a benchmark script writes with ``--json PATH``: when and where it ran, then its rows.

The documentation renders these files (``docs/benchmarks/data/*.json``) into its tables, so
a figure on the site is always one a script measured, with its date and machine::

    {"meta": {"benchmark", "command", "started", "finished", "load_start", "load_end",
              "machine": {"cpu", "cpus", "python", "platform", "numpy"}},
     "rows": [{...}, ...]}

Times are UTC, ``YYYY-MM-DD HH:MM``. Rows are flat dicts of numbers and strings, one per
measurement, with the same keys the script prints.
"""

from __future__ import annotations

import json
import os
import platform
import sys
from datetime import datetime, timezone
from pathlib import Path


def _now() -> str:
    return datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M")


def _load() -> float | None:
    try:
        return round(os.getloadavg()[0], 2)
    except (AttributeError, OSError):
        return None


def machine() -> dict:
    """The CPU model, CPU count and software versions that the figures depend on."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import numpy

    return {"cpu": cpu, "cpus": os.cpu_count(), "python": platform.python_version(),
            "platform": platform.platform(), "numpy": numpy.__version__}


class BenchmarkRecord:
    """Collects a script's rows and writes them, with the run's metadata, as one JSON file."""

    def __init__(self, benchmark: str):
        self.benchmark = benchmark
        self.started = _now()
        self.load_start = _load()
        self.rows: list[dict] = []

    def add(self, **row) -> dict:
        self.rows.append(row)
        return row

    def write(self, path: str | Path) -> Path:
        meta = {"benchmark": self.benchmark, "command": " ".join(["python", *sys.argv]),
                "started": self.started, "finished": _now(), "load_start": self.load_start,
                "load_end": _load(), "machine": machine()}
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps({"meta": meta, "rows": self.rows}, indent=1) + "\n")
        return path


def parse_recorded(ap, benchmark: str):
    """``ap.parse_args()`` after adding the ``--json PATH`` option; returns ``(args, BenchmarkRecord(benchmark))``.

    Every benchmark script offers ``--json`` the same way, and starts its record (and its clock) here.
    """
    ap.add_argument("--json", metavar="PATH", help="also write the figures as JSON (benchmarks/_record.py)")
    return ap.parse_args(), BenchmarkRecord(benchmark)
