"""Every shipped preset resolves to a valid config and trains on its environment.

Every algorithm ships tuned presets, and zoo ones where rl-baselines3-zoo has them, for
CartPole-v1, Acrobot-v1, LunarLander-v3 and Pendulum-v1 (continuous; the DQN family has none;
the zoo has no REINFORCE, one-step actor-critic, C51 or Rainbow). Each table is loaded through ``resolve_config`` (so a
misspelt or ill-typed field fails here), then trained for a budget shrunk to seconds: rollout
lengths and step counts are cut, every other hyperparameter is the preset's own. The trained
checkpoint then acts on a fresh environment.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from bellmanrl.deep.evaluation import run_episodes
from bellmanrl.deep.registry import algorithm_names, load_presets, resolve_config

REQUIRED = {"CartPole-v1", "Acrobot-v1", "LunarLander-v3", "Pendulum-v1"}
#: rl-baselines3-zoo tunes Stable-Baselines3's algorithms only; REINFORCE and the one-step
#: actor-critic are not among them, so they ship tuned tables only (``--preset zoo`` says so).
HAS_ZOO = {"dqn", "qrdqn", "a2c", "ppo"}
DISCRETE_ONLY = {"dqn", "c51", "qrdqn", "rainbow"}


def _cases():
    for algo in algorithm_names():
        for kind, table in load_presets(algo).items():
            for env_id in sorted(table):
                yield pytest.param(algo, kind, env_id, id=f"{algo}-{kind}-{env_id}")


def test_every_algorithm_has_both_presets_for_the_required_environments():
    for algo in algorithm_names():
        presets = load_presets(algo)
        need = REQUIRED - ({"Pendulum-v1"} if algo in DISCRETE_ONLY else set())
        for kind in ("zoo", "tuned") if algo in HAS_ZOO else ("tuned",):
            missing = need - set(presets.get(kind, {}))
            assert not missing, f"{algo} has no {kind} preset for {sorted(missing)}"


def _small(config) -> dict:
    """Overrides that shrink a run to a few hundred steps while keeping the preset's other values."""
    names = {f.name for f in dataclasses.fields(config)}
    small = {"total_timesteps": 256, "seed": 0}
    if "n_steps" in names:
        small["n_steps"] = min(config.n_steps, 16)
        if "batch_size" in names:
            small["batch_size"] = min(config.batch_size, config.n_envs * small["n_steps"])
    if "learning_starts" in names:
        small["learning_starts"] = min(config.learning_starts, 64)
        small["train_freq"] = min(config.train_freq, 64)
        # -1 (as many gradient steps as environment steps, the zoo's QR-DQN tables) counts as more than 4
        small["gradient_steps"] = 4 if config.gradient_steps > 4 or config.gradient_steps < 0 else config.gradient_steps
    if "batch_episodes" in names:
        small["batch_episodes"] = min(config.batch_episodes, 2)
        small["total_timesteps"] = 1
    return small


@pytest.mark.parametrize("algo,kind,env_id", list(_cases()))
def test_preset_trains_and_its_policy_acts(algo, kind, env_id):
    module, config = resolve_config(algo, env_id, preset=kind)
    assert config.env_id == env_id
    _, small = resolve_config(algo, env_id, preset=kind, overrides=_small(config))
    res = module.train(small)
    assert res.state["step"] >= 1
    rets, lengths = run_episodes(module.make_policy(res.state, small), env_id, 1, 0, deterministic=True,
                                 max_steps=200)
    assert np.isfinite(rets).all() and lengths[0] >= 1


def test_qrdqn_zoo_tables_clip_no_gradient_as_sb3_contrib_does():
    # sb3-contrib's QRDQN defaults to max_grad_norm=None and the zoo sets none; SB3's DQN clips at 10.
    for env_id in load_presets("qrdqn")["zoo"]:
        assert resolve_config("qrdqn", env_id, preset="zoo")[1].max_grad_norm == 0, env_id
    for env_id in load_presets("dqn")["zoo"]:
        assert resolve_config("dqn", env_id, preset="zoo")[1].max_grad_norm == 10, env_id


#: Per-step reward range of the environments with categorical presets whose rewards are bounded.
REWARD_RANGE = {"CartPole-v1": (0.0, 1.0), "Acrobot-v1": (-1.0, 0.0)}


@pytest.mark.parametrize("algo", ["c51", "rainbow"])
def test_categorical_presets_support_every_discounted_return(algo):
    # With rewards in [r_lo, r_hi] every discounted return lies in [r_lo, r_hi] / (1 - gamma):
    # a support inside that range would clip returns the environment can give.
    for env_id in sorted(set(load_presets(algo)["tuned"]) & set(REWARD_RANGE)):
        config = resolve_config(algo, env_id)[1]
        r_lo, r_hi = REWARD_RANGE[env_id]
        horizon = 1.0 / (1.0 - config.gamma)
        assert config.v_min <= r_lo * horizon + 1e-9 and config.v_max >= r_hi * horizon - 1e-9, env_id


def _lunar_discounted_returns(policy: str, seed: int, gamma: float) -> np.ndarray:
    """``G_t`` from every state of one LunarLander-v3 episode under a random, an idle (no engine)
    or Gymnasium's hand-written landing policy (``heuristic``)."""
    import gymnasium as gym
    from gymnasium.envs.box2d.lunar_lander import heuristic

    from bellmanrl.deep.policy_gradient_math import reward_to_go

    env = gym.make("LunarLander-v3")
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    rewards = []
    done = False
    while not done:
        if policy == "random":
            action = int(rng.integers(env.action_space.n))
        elif policy == "idle":
            action = 0
        else:
            action = heuristic(env.unwrapped, obs)
        obs, r, terminated, truncated, _ = env.step(action)
        rewards.append(r)
        done = terminated or truncated
    env.close()
    return reward_to_go(np.array(rewards), gamma)


@pytest.mark.parametrize("algo", ["c51", "rainbow"])
def test_lunar_lander_support_holds_the_returns_of_crashing_and_landing_policies(algo):
    # LunarLander's per-step reward has no small bound (a crash is -100 at once, the shaping
    # follows the lander's distance and speed), so the support is checked against the returns
    # that matter: those of the random policy the run starts with, of a lander that falls
    # (about -100) and of one that lands (about +60 to +160 from each state). A support of
    # [-100, 100] would clip the first and the last.
    config = resolve_config(algo, "LunarLander-v3")[1]
    returns = np.concatenate([_lunar_discounted_returns(policy, seed, config.gamma)
                              for policy in ("random", "idle", "heuristic") for seed in (0, 1, 2)])
    assert config.v_min <= returns.min() and returns.max() <= config.v_max, (returns.min(), returns.max())
    assert returns.max() > 100 and returns.min() < -100  # the episodes reach both ends
