"""``bellmanrl solve``: text and JSON output, model files, plots and one-line errors."""

import json
import subprocess
import sys

import numpy as np
import pytest

from bellmanrl.cli.main import main


def run(capsys, *argv):
    code = main(["solve", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_json_output_fields_and_values(capsys):
    code, out, _ = run(capsys, "bellmanrl/RussellNorvig4x3-v0", "--algo", "policy-iteration", "--json")
    assert code == 0
    data = json.loads(out)
    for key in ("V", "Q", "policy", "iterations", "converged", "residual"):
        assert key in data
    assert data["converged"] is True and len(data["V"]) == 11 and len(data["Q"][0]) == 4
    assert all(isinstance(a, int) for a in data["policy"])
    assert data["V"][0] == pytest.approx(0.812, abs=5e-4)


def test_lecture_tables_from_the_command_line(capsys):
    code, out, _ = run(capsys, "bellmanrl/FrozenLake-v0", "--gamma", "1", "--algo", "evaluate",
                       "--policy", "LUUU L.L. UDL. .RD.", "--show-k", "1,2", "--theta", "1e-10", "--json")
    assert code == 0
    vk = json.loads(out)["v_k"]
    assert vk["1"][14] == pytest.approx(1 / 3) and vk["2"][14] == pytest.approx(4 / 9) and vk["2"][13] == pytest.approx(1 / 9)


def test_human_output_shows_grid_and_arrows(capsys):
    code, out, _ = run(capsys, "bellmanrl/FrozenLake-v0", "--algo", "value-iteration", "--gamma", "0.99")
    assert code == 0
    assert "converged after" in out and "residual" in out
    assert "  ← ↑ ↑ ↑\n  ← H ← H\n  ↑ ↓ ← H\n  H → ↓ G" in out
    assert "0.542 0.499 0.471 0.457" in out


def test_not_converged_exits_one_and_says_so(capsys):
    code, out, _ = run(capsys, "bellmanrl/FrozenLake-v0", "--max-iter", "2")
    assert code == 1 and "NOT converged" in out


def test_model_file_and_plot(tmp_path, capsys):
    model = tmp_path / "two.json"
    model.write_text(json.dumps({
        "states": ["a", "b"], "actions": ["stay", "go"], "gamma": 0.5, "terminal": ["b"],
        "transitions": [["a", "stay", "a", 1.0, 1.0], ["a", "go", "b", 1.0, 3.0]],
    }))
    png = tmp_path / "v.png"
    code, out, _ = run(capsys, str(model), "--algo", "modified-policy-iteration", "--json", "--plot", str(png))
    assert code == 0, out
    data = json.loads(out)
    # V(a) = max(1 + 0.5 V(a), 3) -> staying forever is worth 2, going 3.
    assert data["V"] == pytest.approx([3.0, 0.0]) and data["policy"][0] == 1
    assert png.stat().st_size > 1000


@pytest.mark.parametrize("argv, message", [
    (["nosuch-env"], "unknown environment"),
    (["bellmanrl/FrozenLake-v0", "--gamma", "1.5"], "gamma"),
    (["bellmanrl/FrozenLake-v0", "--algo", "evaluate", "--policy", "LLQ"], "not a move"),
    (["bellmanrl/FrozenLake-v0", "--algo", "evaluate", "--policy", "LLL"], "3 moves"),
    (["bellmanrl/SuttonGrid4x4-v0", "--algo", "evaluate", "--policy", "R" * 16], "never reaches a terminal"),
    (["bellmanrl/FrozenLake-v0", "--theta", "-1"], "epsilon"),
    (["bellmanrl/FrozenLake-v0", "--env-kwarg", "nokey"], "key=value"),
    (["bellmanrl/FrozenLake-v0", "--policy", "random"], "--policy"),
])
def test_user_errors_are_one_line(capsys, argv, message):
    code, out, err = run(capsys, *argv)
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("bellmanrl: error:") and message in err
    assert "Traceback" not in err


def test_end_to_end_subprocess():
    proc = subprocess.run([sys.executable, "-m", "bellmanrl.cli.main", "solve", "bellmanrl/SuttonGrid4x4-v0",
                           "--algo", "evaluate", "--policy", "random", "--json"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    V = np.array(json.loads(proc.stdout)["V"]).reshape(4, 4)
    np.testing.assert_allclose(V[0], [0, -14, -20, -22], atol=1e-6)
