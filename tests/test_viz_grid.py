"""Figures: they draw what they say (cells, arrows, marks), save PNGs, never open a window."""

import numpy as np
import pytest
from matplotlib.patches import FancyArrow

from bellmanrl.envs import make_mdp
from bellmanrl.errors import ShapeError
from bellmanrl.mdp import uniform_random
from bellmanrl.viz import plot_residuals, plot_value_grid, plot_value_sequence, save_figure


def arrows(ax):
    return [p for p in ax.patches if isinstance(p, FancyArrow)]


def test_value_grid_marks_terminals_solids_and_arrows(tmp_path):
    m = make_mdp("bellmanrl/RussellNorvig4x3-v0")
    V = np.linspace(0, 1, m.n_states)
    policy = np.full(m.n_states, 3)  # up everywhere
    fig = plot_value_grid(m, V, policy, title="R&N")
    ax = fig.axes[0]
    assert len(arrows(ax)) == 9  # 11 states minus 2 terminals
    for arrow in arrows(ax):  # "up" points toward smaller image y
        xy = arrow.get_xy()
        assert xy[:, 1].min() < xy[:, 1].max() and np.ptp(xy[:, 0]) < 0.2
    texts = [t.get_text() for t in ax.texts]
    assert "+" in texts and "-" in texts and f"{V[0]:.2f}" in texts
    img = ax.images[0].get_array()
    assert np.ma.is_masked(img[1, 1]) and img.shape == (3, 4)  # the solid cell is masked
    path = save_figure(fig, tmp_path / "sub" / "rn.png")
    assert path.stat().st_size > 5000 and path.read_bytes()[:4] == b"\x89PNG"


def test_stochastic_policy_draws_one_arrow_per_action():
    m = make_mdp("bellmanrl/FrozenLake-v0")
    fig = plot_value_grid(m, np.zeros(16), uniform_random(16, 4))
    assert len(arrows(fig.axes[0])) == 11 * 4  # 16 cells, 5 terminal


def test_value_sequence_small_multiples():
    m = make_mdp("bellmanrl/SuttonGrid4x4-v0")
    history = [np.full(16, -float(k)) for k in range(12)]
    fig = plot_value_sequence(m, history, ks=[0, 1, 2, 3, 10])
    titles = [ax.get_title() for ax in fig.axes if ax.get_title()]
    assert titles == ["k = 0", "k = 1", "k = 2", "k = 3", "k = 10"]
    default = plot_value_sequence(m, history)
    assert [ax.get_title() for ax in default.axes if ax.get_title()][-1] == "k = 11"
    with pytest.raises(ShapeError):
        plot_value_sequence(m, history, ks=[20])


def test_residuals_log_scale(tmp_path):
    fig = plot_residuals([1.0, 0.1, 0.01, 0.0], threshold=1e-3)
    ax = fig.axes[0]
    assert ax.get_yscale() == "log"
    y = ax.lines[0].get_ydata()
    assert y[:3].tolist() == [1.0, 0.1, 0.01] and 0 < y[3] < 1e-300
    save_figure(fig, tmp_path / "res.png")


def test_value_grid_rejects_wrong_length():
    with pytest.raises(ShapeError, match="16 states"):
        plot_value_grid(make_mdp("bellmanrl/FrozenLake-v0"), np.zeros(5))


def test_no_pyplot_and_envs_import_stays_light():
    import subprocess
    import sys

    code = (
        "import sys, numpy as np\n"
        "import bellmanrl.envs\n"
        "assert 'torch' not in sys.modules and 'matplotlib' not in sys.modules, 'envs imports too much'\n"
        "from bellmanrl.viz import plot_value_grid\n"
        "plot_value_grid(bellmanrl.envs.make_mdp('bellmanrl/FrozenLake-v0'), np.zeros(16))\n"
        "assert 'matplotlib.pyplot' not in sys.modules\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
