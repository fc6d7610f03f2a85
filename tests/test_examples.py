"""The lecture's exercises in examples/ run end to end (small budgets, in a subprocess)."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run_example(name: str, *args: str) -> str:
    proc = subprocess.run([sys.executable, str(ROOT / "examples" / name), *args], capture_output=True, text=True,
                          timeout=300, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc.stdout


def test_frozenlake_policies_become_optimal():
    out = run_example("frozenlake_policies.py", "--quick")
    for name in ("adversarial", "careful", "go-get-it", "random-looking"):
        assert f"{name}:" in out
    assert out.count("-> optimal") == 4
    assert "V*(start) = 0.823529" in out  # slippery 4x4, gamma 1
    assert "every stable policy matches value iteration" in out


def test_mc_vs_td_prediction(tmp_path):
    out = run_example("mc_vs_td_prediction.py", "--quick", "--out", str(tmp_path))
    assert "exact v_pi: [0.1667, 0.3333, 0.5, 0.6667, 0.8333]" in out
    assert (tmp_path / "mc_vs_td_prediction.png").stat().st_size > 10_000


def test_exploration_comparison(tmp_path):
    out = run_example("exploration_comparison.py", "--quick", "--out", str(tmp_path))
    lines = [ln for ln in out.splitlines() if ln.startswith(("q-learning", "sarsa"))]
    assert len(lines) == 10  # 2 algorithms x 5 strategies
    assert "optimum V*(start) = 0.5420" in out
    assert (tmp_path / "exploration_comparison.png").stat().st_size > 10_000


def test_target_network_example_shows_q_diverging_without_a_target(tmp_path):
    out = run_example("target_network.py", "--quick", "--out", str(tmp_path))
    with_t, without = (ln for ln in out.splitlines() if "target network:" in ln)
    q = [float(ln.split("max-Q at the end ")[1].split()[0]) for ln in (with_t, without)]
    assert with_t.startswith("target network") and without.startswith("no target network")
    assert q[0] < 100 < q[1], out  # 1 / (1 - gamma) = 100 bounds every return; only the moving target passes it
    assert (tmp_path / "target_network.png").stat().st_size > 10_000
