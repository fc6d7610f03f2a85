"""Start-up cost: what a command imports, checked in a fresh process through ``sys.modules`` (no timing).

Each heavy module a command does not need is paid on every start (``bellmanrl --help`` used to
load SciPy's sparse linear algebra and special functions; a deep run on CartPole loaded the
whole tabular family to find that CartPole has no exact model). ``benchmarks/bench_startup.py``
measures the seconds.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: Modules no start-up imports: each one is imported where it is used.
NEVER_AT_START = ("torch", "numba", "matplotlib", "scipy.sparse.linalg", "scipy.sparse.csgraph", "scipy.special",
                  "scipy.stats", "scipy.optimize", "tensorboard", "optuna", "ray", "bellmanrl.tabular", "bellmanrl.planning",
                  "bellmanrl.deep.dqn", "bellmanrl.deep.ppo", "bellmanrl.experiments.tune")


def _imported(code: str) -> set[str]:
    probe = code + "\nimport sys\nprint('\\n'.join(sorted(sys.modules)))\n"
    out = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True, check=True,
                         env={"PYTHONPATH": str(ROOT / "src"), "PATH": "/usr/bin:/bin"})
    return set(out.stdout.split())


@pytest.mark.parametrize("code", [
    "import bellmanrl",
    # what `bellmanrl --help` runs: the parser with every subcommand
    "import bellmanrl.cli.main as m\ntry:\n    m.main(['--help'])\nexcept SystemExit:\n    pass",
])
def test_start_up_imports_only_what_it_needs(code):
    mods = _imported(code)
    assert "gymnasium" in mods  # sanity: the probe saw the package's own imports
    heavy = sorted(m for m in NEVER_AT_START if m in mods)
    assert not heavy, f"{code.splitlines()[0]!r} imports {heavy}"


def test_deep_exact_report_needs_the_tabular_family_only_for_a_model():
    # CartPole carries no exact model: asking for its exact report must not import the tabular family
    code = ("from types import SimpleNamespace\nfrom bellmanrl.deep.evaluation import exact_report\n"
            "assert exact_report(None, SimpleNamespace(env_id='CartPole-v1')) is None")
    mods = _imported(code)
    assert "bellmanrl.tabular" not in mods and "scipy.special" not in mods


def test_planning_imports_the_lp_solver_only_for_linear_programming():
    # `bellmanrl solve` imports the planning family; scipy.optimize (HiGHS) is for its LP solver only
    mods = _imported("import bellmanrl.planning")
    assert "numba" in mods and not {"scipy.optimize", "torch", "matplotlib"} & mods
