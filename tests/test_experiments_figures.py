"""Tuning and comparison figures draw the optimum where it is known and flag thin importances."""

import numpy as np
import pytest
from matplotlib.axes import Axes

from bellmanrl.experiments import results as res
from bellmanrl.experiments.objectives import ObjectiveSpec, known_optimum
from bellmanrl.experiments.tune import IMPORTANCE_MIN_TRIALS, importance_caveat, tune
from bellmanrl.experiments.spaces import space_from_dict


def half(params, seed, spec):
    return params["x"] / 2


def test_known_optimum_is_v_star_for_exact_scores_and_cartpoles_500_for_returns():
    spec = ObjectiveSpec("q-learning", "FrozenLake-v1")
    assert known_optimum(spec, "exact") == pytest.approx(14 / 17, abs=1e-9)  # slippery 4x4, gamma = 1
    assert known_optimum(ObjectiveSpec("dqn", "CartPole-v1"), "return") == 500.0
    assert known_optimum(ObjectiveSpec("dqn", "Acrobot-v1"), "return") is None
    assert known_optimum(spec, "custom") is None


def test_history_and_comparison_draw_the_optimum(tmp_path, monkeypatch):
    lines = []
    monkeypatch.setattr(Axes, "axhline", lambda self, y, **kw: lines.append(("h", y)))
    monkeypatch.setattr(Axes, "axvline", lambda self, x, **kw: lines.append(("v", x)))
    res.plot_history(tmp_path / "h.png", [0, 1], [0.5, 0.7], "t", optimum=0.82)
    rows = [{"algo": "a", "values": [0.5, 0.6], "mean": 0.55, "ci95": [0.4, 0.7]}]
    res.plot_comparison(tmp_path / "c.png", rows, "t", optimum=0.82)
    res.plot_history(tmp_path / "h2.png", [0, 1], [0.5, 0.7], "t")
    assert lines == [("h", 0.82), ("v", 0.82)]


def test_importance_warns_below_twenty_trials(tmp_path):
    assert importance_caveat(IMPORTANCE_MIN_TRIALS) == ""
    assert "only 5 complete trials" in importance_caveat(5)
    space = space_from_dict({"x": {"low": 0.0, "high": 1.0}, "y": {"low": 0.0, "high": 1.0}}, "s")
    out = tune(ObjectiveSpec(f"{__name__}:half", "FrozenLake-v1", seeds=1), space, 6, run_dir=tmp_path, seed=0)
    (line,) = [x for x in out.summary.splitlines() if x.startswith("importance:")]
    assert "only 6 complete trials" in line and "noise" in line


def test_comparison_curves_band_stays_within_the_returns(tmp_path, monkeypatch):
    bands = []
    real = Axes.fill_between
    monkeypatch.setattr(Axes, "fill_between", lambda self, x, lo, hi, **kw: (bands.append((np.asarray(lo), np.asarray(hi))),
                                                                           real(self, x, lo, hi, **kw))[1])
    curves = {"a": [np.r_[np.zeros(50), np.ones(50)], np.r_[np.ones(10), np.zeros(90)]]}  # 0/1 episode returns
    res.plot_curves(tmp_path / "c.png", curves, "t", window=5)
    lo, hi = bands[0]
    assert lo.min() >= 0.0 and hi.max() <= 1.0  # an unclipped t band of two seeds leaves [0, 1]
