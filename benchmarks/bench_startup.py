"""Start-up cost of the ``bellmanrl`` process: import, ``--help``, a one-step training run, a solve.

What a user waits for before the first step: each command runs as its own process, timed from
start to exit (wall clock, and CPU seconds, which a loaded machine disturbs less). With
``--baseline SRC`` the same commands also run against another source tree (e.g. an older
checkout's ``src``), in the same run, interleaved, so the two columns share the machine's load.
Which heavy modules each command imported is read from the process itself (``sys.modules``).

Run: ``.venv/bin/python benchmarks/bench_startup.py [--baseline OLD/src] [--repeats 5] [--json PATH]``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _record import BenchmarkRecord

ROOT = Path(__file__).resolve().parents[1]
#: Modules whose import a command should pay only when it needs them.
HEAVY = ("torch", "numba", "gymnasium", "scipy.sparse", "scipy.sparse.linalg", "scipy.special", "scipy.optimize",
         "matplotlib", "tensorboard", "optuna", "ray", "bellmanrl.tabular")

#: name, bellmanrl arguments (None: only ``import bellmanrl``)
COMMANDS = [
    ("import bellmanrl", None),
    ("bellmanrl --help", ["--help"]),
    ("bellmanrl train dqn --env CartPole-v1 --timesteps 1", ["train", "dqn", "--env", "CartPole-v1", "--timesteps", "1",
                                                             "--quiet", "--overwrite", "--run-dir", "{tmp}/dqn"]),
    ("bellmanrl train ppo --env CartPole-v1 --timesteps 1", ["train", "ppo", "--env", "CartPole-v1", "--timesteps", "1",
                                                             "--quiet", "--overwrite", "--run-dir", "{tmp}/ppo"]),
    ("bellmanrl solve FrozenLake-v1", ["solve", "FrozenLake-v1"]),
]

_PROBE = (
    "import sys, runpy\n"
    "args = sys.argv[1:]\n"
    "try:\n"
    "    if args == ['--import-only']:\n"
    "        import bellmanrl\n"
    "    else:\n"
    "        sys.argv = ['bellmanrl', *args]\n"
    "        runpy.run_module('bellmanrl', run_name='__main__')\n"
    "except SystemExit as exc:\n"
    "    if exc.code not in (0, None):\n"
    "        raise\n"
    "finally:\n"
    "    heavy = {HEAVY!r}\n"
    "    sys.stderr.write('\\nHEAVY ' + ' '.join(m for m in heavy if m in sys.modules) + '\\n')\n"
)


def run_once(src: Path, args: list[str] | None, tmp: str) -> tuple[float, float, list[str]]:
    """Wall seconds, CPU seconds (user + system of the child) and heavy modules of one process."""
    argv = ["--import-only"] if args is None else [a.format(tmp=tmp) for a in args]
    env = dict(os.environ, PYTHONPATH=str(src))
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", _PROBE.format(HEAVY=HEAVY), *argv], cwd=tmp, env=env,
                          capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise RuntimeError(f"{argv} failed under {src}:\n{proc.stderr[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    heavy = proc.stderr.rsplit("HEAVY", 1)[-1].split()
    return wall, cpu, heavy


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", metavar="SRC", help="another source tree to time in the same run (its src folder)")
    ap.add_argument("--repeats", type=int, default=5, help="runs of each command; the fastest counts")
    ap.add_argument("--json", metavar="PATH", help="also write the figures as JSON (benchmarks/_record.py)")
    args = ap.parse_args()
    record = BenchmarkRecord("bench_startup")
    trees = [("now", ROOT / "src")] + ([("baseline", Path(args.baseline).resolve())] if args.baseline else [])
    one, five, _ = os.getloadavg()
    print(f"bench_startup: load average {one:.1f} (1 min), {five:.1f} (5 min) on {os.cpu_count()} cores; "
          f"best of {args.repeats} runs")
    with tempfile.TemporaryDirectory() as tmp:
        for label, src in trees:  # warm both trees once (bytecode, Numba's cache)
            for _, cmd in COMMANDS:
                run_once(src, cmd, tmp)
        for name, cmd in COMMANDS:
            best = {label: [float("inf"), float("inf"), []] for label, _ in trees}
            for _ in range(args.repeats):
                for label, src in trees:  # interleaved: both see the same load
                    wall, cpu, heavy = run_once(src, cmd, tmp)
                    b = best[label]
                    b[0], b[1], b[2] = min(b[0], wall), min(b[1], cpu), heavy
            row = {"command": name}
            for label, _ in trees:
                wall, cpu, heavy = best[label]
                row[f"{label}_wall_s"] = round(wall, 2)
                row[f"{label}_cpu_s"] = round(cpu, 2)
                row[f"{label}_imports"] = " ".join(heavy) or "-"
            line = f"{name:55s} now {row['now_wall_s']:5.2f} s wall {row['now_cpu_s']:5.2f} s CPU [{row['now_imports']}]"
            if args.baseline:
                line += (f" | baseline {row['baseline_wall_s']:5.2f} s wall {row['baseline_cpu_s']:5.2f} s CPU "
                         f"[{row['baseline_imports']}] -> {row['baseline_cpu_s'] / max(row['now_cpu_s'], 1e-9):.1f}x")
            print(line)
            record.add(**row)
    if args.json:
        print(f"wrote {record.write(args.json)}")
    else:
        print(json.dumps(record.rows, indent=1))


if __name__ == "__main__":
    main()
