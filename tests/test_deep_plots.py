"""Learning-curve figures of deep runs: what `plot` refuses, where lines stop, what the band may reach."""

from __future__ import annotations

import numpy as np
import pytest
import tomli_w

from bellmanrl.deep import evaluation as ev
from bellmanrl.deep.run import EPISODE_HEADER
from bellmanrl.errors import ConfigError


def _fake_run(path, seed, steps, returns, algo="dqn", env_id="CartPole-v1", resumes=()):
    path.mkdir(parents=True)
    (path / "config.toml").write_text(tomli_w.dumps({"format": "bellmanrl-run", "algo": algo,
                                                     "config": {"env_id": env_id, "seed": seed}}))
    rows = "".join(f"{s},{i + 1},{r},{10},{0.0}\n" for i, (s, r) in enumerate(zip(steps, returns)))
    (path / "episodes.csv").write_text(",".join(EPISODE_HEADER) + "\n" + rows)
    if resumes:
        (path / "resumes.txt").write_text("".join(f"{k}\n" for k in resumes))
    return path


def test_plot_refuses_to_average_runs_that_share_a_seed(tmp_path, capsys):
    from bellmanrl.cli.main import main

    a = _fake_run(tmp_path / "a", 0, [10, 20, 30], [1.0, 2.0, 3.0])
    b = _fake_run(tmp_path / "b", 0, [10, 20, 30], [1.0, 2.0, 3.0])
    assert main(["plot", str(a), str(b), "--out", str(tmp_path / "x.png")]) == 2
    assert "both have seed 0" in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()
    c = _fake_run(tmp_path / "c", 1, [10, 20, 30], [1.0, 2.0, 3.0])
    assert main(["plot", str(a), str(c), "--out", str(tmp_path / "y.png")]) == 0
    assert (tmp_path / "y.png").stat().st_size > 1000


def test_plot_titles_the_figure_with_algorithm_and_env_and_draws_cartpoles_500(tmp_path, monkeypatch):
    from bellmanrl.cli.main import main

    seen = {}
    monkeypatch.setattr(ev, "plot_learning_curves", lambda curves, out, **kw: seen.update(kw, curves=curves))
    a = _fake_run(tmp_path / "a", 0, [10, 20, 30], [1.0, 2.0, 3.0], resumes=[15])
    assert main(["plot", str(a), "--out", str(tmp_path / "z.png")]) == 0
    assert seen["title"] == "dqn on CartPole-v1" and seen["optimum"] == 500.0
    assert list(seen["curves"][0][3]) == [15]  # the resume step travels with the curve


def test_no_line_across_a_resume_gap():
    steps = np.array([10.0, 20.0, 30.0, 70.0, 80.0])
    gaps = ev._gaps(steps, [35])
    assert gaps == [(30.0, 70.0)]
    x, y = ev._broken(steps, np.arange(5.0), gaps)
    assert np.isnan(y[3]) and 30.0 < x[3] < 70.0  # a NaN lifts the pen between 30 and 70
    assert np.array_equal(y[~np.isnan(y)], np.arange(5.0))
    assert ev._gaps(steps, [5, 90]) == []  # a resume before the first or after the last episode leaves no gap


def test_band_stays_within_the_returns_seen_and_below_the_optimum(tmp_path, monkeypatch):
    bands = []
    import matplotlib.axes

    real = matplotlib.axes.Axes.fill_between
    monkeypatch.setattr(matplotlib.axes.Axes, "fill_between",
                        lambda self, x, lo, hi, **kw: (bands.append((np.asarray(lo), np.asarray(hi))),
                                                       real(self, x, lo, hi, **kw))[1])
    steps = np.arange(1, 41) * 10
    # two seeds of a success rate: returns 0 or 1, very different between the seeds
    r1 = np.r_[np.zeros(20), np.ones(20)]
    r2 = np.r_[np.ones(5), np.zeros(35)]
    ev.plot_learning_curves([("s", steps, r1), ("s", steps, r2)], tmp_path / "b.png", window=5, optimum=0.9)
    lo, hi = bands[0]
    assert lo.min() >= 0.0 and hi.max() <= 0.9  # an unclipped t band of 2 seeds reaches far outside [0, 1]


def test_record_reports_the_frames_the_file_holds(tmp_path):
    import imageio.v2 as imageio

    frames = [np.zeros((8, 8, 3), np.uint8)] * 3 + [np.full((8, 8, 3), 255, np.uint8)]
    imageio.mimsave(tmp_path / "a.gif", frames, duration=50, loop=0)
    assert ev.frames_in_file(tmp_path / "a.gif") == 2  # the writer merged three identical frames


def test_plot_of_one_run_given_twice_plots_it_once(tmp_path, capsys):
    from bellmanrl.cli.main import main

    a = _fake_run(tmp_path / "a", 0, [10, 20, 30], [1.0, 2.0, 3.0])
    assert main(["plot", str(a), str(a), "--out", str(tmp_path / "w.png")]) == 0
    io = capsys.readouterr()
    assert "(1 run)" in io.out and "given twice" in io.err
    with pytest.raises(ConfigError):
        ev.plot_learning_curves([("x", [], [])], tmp_path / "e.png")


def test_a_resume_records_its_step(tmp_path):
    import dataclasses

    from bellmanrl.deep import dqn
    from bellmanrl.deep.run import Run, read_resumes

    cfg = dqn.Config(env_id="CartPole-v1", total_timesteps=400, learning_starts=100, hidden=(8,), log_interval=5000)
    dqn.train(cfg, Run(tmp_path / "r", algo="dqn", config=cfg, tensorboard=False, checkpoint_every=200))
    assert read_resumes(tmp_path / "r") == []
    run, state, module, config = Run.resume(tmp_path / "r", tensorboard=False)
    module.train(dataclasses.replace(config, total_timesteps=600), run, resume_state=state)
    assert read_resumes(tmp_path / "r") == [400]
