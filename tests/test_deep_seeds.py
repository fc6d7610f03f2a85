"""Many seeds at once: the seed list, batched DQN against single runs, NaN isolation, parent folders, resume."""

from __future__ import annotations

import csv
import dataclasses
import json
import math

import gymnasium as gym
import numpy as np
import pytest
import torch

from bellmanrl.cli.main import main
from bellmanrl.deep import dqn, dqn_seeds, seeds
from bellmanrl.deep.run import Run, load_checkpoint, read_episodes, read_resumes
from bellmanrl.errors import ConfigError

from killed_run import Killed

SMALL = dqn.Config(env_id="CartPole-v1", total_timesteps=1500, learning_starts=500, train_freq=64, gradient_steps=16,
                   batch_size=32, buffer_size=5000, hidden=(64, 64), target_update_interval=100, log_interval=500,
                   learning_rate=1e-3)


# --------------------------------------------------------------------------- the seed list


def test_parse_seeds_count_and_list():
    assert seeds.parse_seeds("3") == [0, 1, 2]
    assert seeds.parse_seeds("3", start=5) == [5, 6, 7]
    assert seeds.parse_seeds("0,3,7") == [0, 3, 7]
    assert seeds.parse_seeds(" 4 , 2 ") == [4, 2]


@pytest.mark.parametrize("text, words", [("0", "K >= 1"), ("a,b", "'a' is not a whole number"),
                                         ("1,1", "seed 1 is given twice"), ("-1,2", "must be >= 0"),
                                         ("x", "a count K or a list")])
def test_parse_seeds_refuses_bad_input(text, words):
    with pytest.raises(ConfigError, match=words):
        seeds.parse_seeds(text)


@pytest.mark.parametrize("value", ["0", "a,b", "2,2", "-3,1"])
def test_cli_bad_seeds_is_one_error_line(value, capsys):
    assert main(["train", "dqn", f"--seeds={value}", "--timesteps", "100"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("bellmanrl: error: --seeds")


def test_workers_auto_and_counts(monkeypatch):
    monkeypatch.setattr("os.cpu_count", lambda: 2)
    assert seeds.resolve_workers("auto", 10) == 2
    assert seeds.resolve_workers("auto", 1) == 1
    assert seeds.resolve_workers(4, 3) == 3
    monkeypatch.setattr("os.cpu_count", lambda: 1)
    assert seeds.resolve_workers("auto", 10) == 1
    with pytest.raises(ConfigError, match="--workers"):
        seeds.resolve_workers("many", 3)


# --------------------------------------------------------------------------- batched DQN against single runs


def _one_phase(config):
    """The config cut to exactly one training phase: it ends at the first phase after learning_starts."""
    return dataclasses.replace(config, total_timesteps=(config.learning_starts // config.train_freq + 1) * config.train_freq)


def test_k1_batched_matches_single_run_through_a_training_phase():
    """Same streams, same minibatches, same targets, same clipped Adam: the weights after a phase agree
    to float rounding, and every episode of the run is the same."""
    c = _one_phase(dataclasses.replace(SMALL, seed=3))
    single = dqn.train(c, Run(None))
    batched = dqn.train_seeds([c], [Run(None)])[0]
    np.testing.assert_array_equal(single.episode_returns, batched.episode_returns)
    for name, w in single.state["model"].items():
        torch.testing.assert_close(batched.state["model"][name], w, rtol=1e-4, atol=1e-5)
    torch.testing.assert_close(batched.state["optimizer"]["exp_avg"], single.state["optimizer"]["exp_avg"],
                               rtol=1e-4, atol=1e-6)
    assert batched.state["optimizer"]["step"] == single.state["optimizer"]["step"] == c.gradient_steps
    assert batched.state["n_updates"] == single.state["n_updates"]


def test_k1_batched_episodes_equal_single_run_before_rounding_can_differ():
    """Over a whole small run: identical episodes at least up to learning_starts (later ones may part by
    float rounding of the batched products, which a learner amplifies)."""
    c = dataclasses.replace(SMALL, seed=1)
    single = dqn.train(c, Run(None))
    batched = dqn.train_seeds([c], [Run(None)])[0]
    before = single.episode_steps <= c.learning_starts + c.train_freq
    n = int(before.sum())
    assert n >= 5
    np.testing.assert_array_equal(single.episode_returns[:n], batched.episode_returns[:n])
    assert batched.steps == single.steps == c.total_timesteps


def test_batched_seeds_do_not_leak_into_each_other():
    """Each seed of a batch of three ends a phase with the weights it has when batched alone."""
    cs = seeds.seed_configs(_one_phase(SMALL), [0, 4, 9])
    together = dqn.train_seeds(cs, [Run(None) for _ in cs])
    for c, r in zip(cs, together):
        alone = dqn.train_seeds([c], [Run(None)])[0]
        np.testing.assert_array_equal(alone.episode_returns, r.episode_returns)
        for name, w in alone.state["model"].items():
            torch.testing.assert_close(r.state["model"][name], w, rtol=1e-4, atol=1e-5)


def test_checkpoint_of_a_batched_seed_resumes_as_a_single_run():
    """A seed's checkpoint from the batched path is a single run's checkpoint: train() continues it."""
    c = dataclasses.replace(SMALL, seed=2, total_timesteps=900)
    r = dqn.train_seeds([c, dataclasses.replace(c, seed=5)], [Run(None), Run(None)])[0]
    more = dqn.train(dataclasses.replace(c, total_timesteps=1100), Run(None), resume_state=r.state)
    assert more.steps == 1100


def test_configs_of_a_batch_must_differ_only_by_seed():
    with pytest.raises(ConfigError, match="identical except for seed"):
        dqn.train_seeds([SMALL, dataclasses.replace(SMALL, seed=1, learning_rate=0.5)], [Run(None), Run(None)])
    with pytest.raises(ConfigError, match="must be distinct"):
        dqn.train_seeds([SMALL, SMALL], [Run(None), Run(None)])


def test_unsupported_variants_fall_back_to_single_runs():
    c = dataclasses.replace(SMALL, dueling=True, total_timesteps=300)
    assert dqn_seeds.supports(c) is not None
    rs = dqn.train_seeds(seeds.seed_configs(c, [0, 1]), [Run(None), Run(None)])
    single = dqn.train(c, Run(None))
    np.testing.assert_array_equal(rs[0].episode_returns, single.episode_returns)  # it is the single run


def test_seeds_per_group_keeps_each_group_in_cache(monkeypatch):
    monkeypatch.setattr(dqn_seeds, "cache_bytes", lambda: 2 * 1024 ** 2)
    zoo = dataclasses.replace(SMALL, hidden=(256, 256))
    assert dqn_seeds.seeds_per_group(zoo, None, 10) == 1  # 67,586 parameters: 1.35 MB a seed
    assert dqn_seeds.seeds_per_group(SMALL, None, 10) == 10  # 4,610 parameters: 92 kB a seed


@pytest.mark.slow
def test_batched_and_single_returns_come_from_one_distribution():
    """Six batched seeds against six single runs of the same seeds: a two-sample test on the mean
    return of each run's last 20 episodes does not tell them apart."""
    from scipy.stats import mannwhitneyu

    c = dataclasses.replace(SMALL, total_timesteps=6000, learning_starts=1000)
    cs = seeds.seed_configs(c, list(range(100, 106)))
    batched = [r.mean_return(20) for r in dqn.train_seeds(cs, [Run(None) for _ in cs])]
    single = [dqn.train(ci, Run(None)).mean_return(20) for ci in cs]
    assert mannwhitneyu(batched, single).pvalue > 0.05
    assert abs(np.mean(batched) - np.mean(single)) < 0.5 * max(np.std(single), np.std(batched)) + 20


# --------------------------------------------------------------------------- one seed diverging


class _PoisonedCartPole(gym.Wrapper):
    """CartPole whose rewards become NaN after ``after`` steps -- in the run whose env was first reset with seed 1."""

    after = 700

    def __init__(self):
        super().__init__(gym.make("CartPole-v1"))
        self.poisoned, self.steps = False, 0

    def reset(self, *, seed=None, options=None):
        if seed is not None and self.steps == 0:
            self.poisoned = seed == 1
        return self.env.reset(seed=seed, options=options)

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(action)
        self.steps += 1
        return obs, (math.nan if self.poisoned and self.steps > self.after else r), term, trunc, info


def test_a_diverging_seed_stops_alone_with_its_last_good_checkpoint(tmp_path):
    cs = seeds.seed_configs(SMALL, [0, 1, 2])
    runs = seeds.prepare_runs(tmp_path / "p", "dqn", cs, checkpoint_every=640, tensorboard=False)
    out = seeds.train_many(dqn, cs, runs, env_fn=_PoisonedCartPole, workers=1)
    assert [r.stop_reason for r in (out[0], out[2])] == ["done", "done"]
    assert out[0].steps == out[2].steps == SMALL.total_timesteps
    assert "became nan" in out[1].stop_reason and out[1].steps < SMALL.total_timesteps
    state = load_checkpoint(tmp_path / "p" / "seed-1")
    assert state["step"] == 640  # the checkpoint before the first non-finite loss
    assert all(torch.isfinite(w).all() for w in state["model"].values())
    assert load_checkpoint(tmp_path / "p" / "seed-2")["step"] == SMALL.total_timesteps


# --------------------------------------------------------------------------- parent folders through the CLI


@pytest.fixture(scope="module")
def parent(tmp_path_factory):
    d = tmp_path_factory.mktemp("seeds") / "dqn3"
    assert main(["train", "dqn", "--env", "CartPole-v1", "--timesteps", "700", "--seeds", "3", "--seed", "4",
                 "--set", "hidden=[32,32]", "--set", "learning_starts=300", "--set", "train_freq=100",
                 "--set", "gradient_steps=10", "--workers", "1", "--run-dir", str(d), "--quiet",
                 "--no-tensorboard"]) == 0
    return d


def test_parent_holds_manifest_and_complete_seed_folders(parent):
    manifest = seeds.read_manifest(parent)
    assert manifest["seeds"] == [4, 5, 6] and manifest["algo"] == "dqn" and "seed" not in manifest["config"]
    for s in (4, 5, 6):
        d = parent / f"seed-{s}"
        assert {"checkpoint.pt", "config.toml", "episodes.csv", "scalars.jsonl"} <= {p.name for p in d.iterdir()}
        assert load_checkpoint(d)["config"]["seed"] == s


def test_evaluate_parent_reports_every_seed_and_the_mean(parent, capsys):
    assert main(["evaluate", str(parent), "--episodes", "3", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    means = [o["mean"] for o in out["per_seed"]]
    assert out["seeds"] == [4, 5, 6] and len(means) == 3
    assert out["mean"] == pytest.approx(np.mean(means))
    lo, hi = out["ci95"]
    assert lo <= out["mean"] <= hi
    assert main(["evaluate", str(parent), "--episodes", "2"]) == 0
    text = capsys.readouterr().out
    assert "seed 5: mean return" in text and "mean over seeds" in text


def test_seed_folders_evaluate_record_and_plot(parent, tmp_path, capsys):
    assert main(["evaluate", str(parent / "seed-5"), "--episodes", "2", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["episodes"] == 2
    gif = tmp_path / "ep.gif"
    assert main(["record", str(parent / "seed-6"), "--out", str(gif), "--max-steps", "20"]) == 0
    assert gif.stat().st_size > 0
    png = tmp_path / "curve.png"
    assert main(["plot", str(parent), "--out", str(png)]) == 0
    assert "3 runs" in capsys.readouterr().out and png.stat().st_size > 0


def test_train_into_an_existing_parent_needs_resume_or_overwrite(parent, capsys):
    assert main(["train", "dqn", "--seeds", "2", "--timesteps", "100", "--run-dir", str(parent), "--quiet"]) == 2
    assert "already holds seeds" in capsys.readouterr().err


# --------------------------------------------------------------------------- resume after a kill


def test_resume_after_a_kill_continues_every_seed(tmp_path):
    parent = tmp_path / "killed"
    cs = seeds.seed_configs(SMALL, [0, 1])
    runs = seeds.prepare_runs(parent, "dqn", cs, checkpoint_every=512, tensorboard=False)
    log_episode = runs[1].log_episode

    def die_past_1100(step, ret, length):
        log_episode(step, ret, length)
        if step > 1100:
            raise Killed

    runs[1].log_episode = die_past_1100
    with pytest.raises(Killed):
        seeds.train_many(dqn, cs, runs, workers=1)
    for r in runs:
        r.close()
    assert load_checkpoint(parent / "seed-0")["step"] == 1024
    assert main(["train", "--resume", str(parent), "--workers", "1", "--quiet", "--no-tensorboard"]) == 0
    for s in (0, 1):
        d = parent / f"seed-{s}"
        assert load_checkpoint(d)["step"] == SMALL.total_timesteps
        assert read_resumes(d) == [1024]
        ep = read_episodes(d)
        assert np.all(np.diff(ep["step"]) >= 0)
        with open(d / "episodes.csv", newline="") as fh:
            numbers = [int(row["episode"]) for row in csv.DictReader(fh)]
        assert numbers == list(range(1, len(numbers) + 1))  # no duplicate, no gap


def test_two_workers_write_the_same_folders(tmp_path):
    cs = seeds.seed_configs(dataclasses.replace(SMALL, total_timesteps=400), [0, 1])
    runs = seeds.prepare_runs(tmp_path / "w2", "dqn", cs, tensorboard=False)
    out = seeds.train_many(dqn, cs, runs, workers=2)
    alone = dqn.train(cs[1], Run(None))
    np.testing.assert_array_equal(out[1].episode_returns, alone.episode_returns)
    assert load_checkpoint(tmp_path / "w2" / "seed-1")["step"] == 400


# --------------------------------------------------------------------------- compare and tune


def test_run_seeds_scores_batched_deep_seeds_as_run_seed_does():
    """A deep algorithm's seeds trained together score what each scores alone (same episodes here:
    the tiny network batches, and the budget ends before rounding can part them)."""
    from bellmanrl.experiments.objectives import ObjectiveSpec, run_seed, run_seeds, run_trial

    fixed = {"total_timesteps": 400, "hidden": [32, 32], "learning_starts": 300, "train_freq": 50,
             "gradient_steps": 5, "batch_size": 16}
    spec = ObjectiveSpec("dqn", "CartPole-v1", seeds=3, fixed=fixed)
    together = run_seeds(spec, {}, [0, 1, 2])
    for seed, out in zip([0, 1, 2], together):
        alone = run_seed(spec, {}, seed)
        assert out.measure == "return" and out.env_steps == alone.env_steps == 400
        np.testing.assert_array_equal(out.curve[:5], alone.curve[:5])
    reports = []
    trial = run_trial(spec, {}, report=lambda k, v: reports.append(k))
    assert trial.seed_values == pytest.approx([o.value for o in together])
    assert reports == [1, 2]  # the first seed alone (a pruner may stop after it), then the others together


def test_compare_groups_deep_seeds_and_keeps_one_row_per_seed(tmp_path):
    from bellmanrl.experiments.compare import Entry, compare
    from bellmanrl.experiments.objectives import ObjectiveSpec

    fixed = {"total_timesteps": 300, "hidden": [16, 16], "learning_starts": 200, "train_freq": 50,
             "gradient_steps": 2, "batch_size": 16}
    spec = ObjectiveSpec("dqn", "CartPole-v1", seeds=3, fixed=fixed)
    lines = []
    res = compare([Entry("dqn", "dqn", {})], spec, run_dir=tmp_path / "cmp", echo=lines.append)
    row = res.rows[0]
    assert row["seeds"] == 3 and len(row["values"]) == 3
    assert sorted(ln.split(":")[0] for ln in lines) == ["dqn seed 0", "dqn seed 1", "dqn seed 2"]


# --------------------------------------------------------------------------- Python agents


def test_agent_with_seeds_learns_evaluates_saves_and_loads(tmp_path):
    import bellmanrl

    tiny = dict(hidden=[32, 32], learning_starts=200, train_freq=50, gradient_steps=5)
    agent = bellmanrl.DQN("CartPole-v1", seeds=[3, 8], workers=1, **tiny).learn(300)
    assert agent.seeds == [3, 8] and [a.num_timesteps for a in agent.agents] == [300, 300]
    alone = bellmanrl.DQN("CartPole-v1", seed=8, **tiny).learn(300)
    assert agent.seed_agent(8).episode_returns == alone.episode_returns  # the seed is the single run
    out = agent.evaluate(episodes=2, seed=10_000)
    assert [o["seed"] for o in out["per_seed"]] == [3, 8]
    assert out["mean"] == pytest.approx(np.mean([o["mean"] for o in out["per_seed"]]))
    with pytest.raises(ConfigError, match="pick the one that acts"):
        agent.predict(np.zeros(4))
    assert isinstance(agent.seed_agent(3).predict(np.zeros(4))[0], int)
    agent.save(tmp_path / "two")
    assert seeds.read_manifest(tmp_path / "two")["seeds"] == [3, 8]
    back = bellmanrl.DQN.load(tmp_path / "two")
    assert back.seeds == [3, 8] and back.seed_agent(8).episode_returns == alone.episode_returns
    agent.learn(100)  # continues every seed
    assert [a.num_timesteps for a in agent.agents] == [400, 400]


def test_record_on_a_parent_names_a_seed_folder(parent, tmp_path, capsys):
    assert main(["record", str(parent), "--out", str(tmp_path / "x.gif")]) == 2
    assert "record one of them" in capsys.readouterr().err
