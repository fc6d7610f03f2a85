"""The learned rows of the maintenance comparison: train each learner kind, return its controllers.

Four kinds, each trained once per seed and then played in the simulator like every heuristic:

- tabular learners on the exact model of one machine (Q-learning with epsilon decay,
  Q-learning with UCB exploration, SARSA), by the compiled fast path of
  :func:`bellmanrl.tabular.learn`;
- one Q-learner on the joint action of the centralized wrapper of several machines
  (:class:`~bellmanrl.maintenance.multi.CentralizedMaintenanceEnv`, the generic path with
  action masks);
- independent Q-learners, one table per machine (:mod:`bellmanrl.maintenance.iql`);
- DQN and PPO (:mod:`bellmanrl.deep`) on the vector observation of one machine, configured
  by :func:`bellmanrl.deep.registry.resolve_config` like every other deep run.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from bellmanrl.maintenance.config import MaintenanceConfig
from bellmanrl.maintenance.policies import Controller

__all__ = [
    "DEEP_ENV",
    "DEEP_OVERRIDES",
    "central_controller",
    "deep_controller",
    "deep_table",
    "learn_central",
    "learn_tabular",
    "single_learners",
    "train_deep",
]

#: The environment the deep rows train on: one machine, the vector observation.
DEEP_ENV = "bellmanrl/MaintenanceVector-v0"

#: Config fields of the deep rows beyond their defaults (the rest comes from the registry).
DEEP_OVERRIDES: dict[str, dict[str, Any]] = {
    "dqn": dict(learning_starts=1000, target_update_interval=1000, exploration_fraction=0.3, learning_rate=5e-4),
    "ppo": {},
}


def _epsilon_decay(episodes: int) -> float:
    """Per-episode factor that takes epsilon from 1 to 0.05 over 80 % of the run."""
    return 0.05 ** (1.0 / max(1, int(0.8 * episodes)))


def single_learners(config: MaintenanceConfig, train_episodes: int, seed: int):
    """The tabular learners of the one-machine table: ``[(row name, algorithm, TabularConfig), ...]``."""
    from bellmanrl.tabular import TabularConfig

    common = dict(episodes=train_episodes, alpha=0.1, gamma=config.gamma, max_steps=config.horizon, seed=seed)
    eps = TabularConfig(epsilon=1.0, epsilon_decay=_epsilon_decay(train_episodes), epsilon_min=0.05, **common)
    ucb = TabularConfig(exploration="ucb", ucb_c=1.0, **common)
    return [("q-learning", "q-learning", eps), ("q-learning-ucb", "q-learning", ucb), ("sarsa", "sarsa", eps)]


def learn_tabular(algo: str, mdp, tab, seeds: int):
    """Train ``algo`` on the exact model for ``seeds`` seeds (the compiled path where it applies)."""
    from bellmanrl.tabular import learn

    return learn(algo, mdp, tab, seeds=seeds, path="auto")


def learn_central(config: MaintenanceConfig, train_episodes: int, seeds: int, seed: int):
    """Q-learning with epsilon decay on the centralized wrapper (generic path, action masks)."""
    from bellmanrl.maintenance.multi import CentralizedMaintenanceEnv
    from bellmanrl.tabular import TabularConfig, learn

    tab = TabularConfig(episodes=train_episodes, alpha=0.1, gamma=config.gamma, epsilon=1.0,
                        epsilon_decay=_epsilon_decay(train_episodes), epsilon_min=0.05,
                        max_steps=config.horizon, use_action_mask=True, seed=seed)
    return learn("q-learning", lambda: CentralizedMaintenanceEnv(config), tab, seeds=seeds, path="generic")


def central_controller(config: MaintenanceConfig, res, k: int) -> Controller:
    """Seed ``k``'s greedy joint policy, among valid joint actions (unseen observation: all wait)."""
    from bellmanrl.maintenance.multi import CentralizedMaintenanceEnv

    helper = CentralizedMaintenanceEnv(config)
    index = {s: i for i, s in enumerate(res.states)}
    Q = res.Q_per_seed[k]

    def control(observations, system, rng):
        i = index.get(helper.observe(system))
        if i is None:
            return [0] * system.M
        valid = np.flatnonzero(helper.joint_mask(system))
        return helper.split_action(int(valid[int(np.argmax(Q[i][valid]))]))

    return control


def train_deep(name: str, config: MaintenanceConfig, total_timesteps: int, seed: int):
    """Train DQN or PPO on :data:`DEEP_ENV`; return ``act(obs_batch, deterministic)``.

    The config comes from :func:`bellmanrl.deep.registry.resolve_config` (defaults < preset <
    :data:`DEEP_OVERRIDES` and the run's budget, seed and discount), as for ``bellmanrl train``.
    """
    from bellmanrl.deep.registry import resolve_config

    overrides = dict(DEEP_OVERRIDES.get(name, {}), total_timesteps=total_timesteps, seed=seed, gamma=config.gamma)
    module, cfg = resolve_config(name, DEEP_ENV, overrides=overrides)
    result = module.train(cfg)
    return module.make_policy(result.state, cfg)


def deep_table(model, act) -> np.ndarray:
    """A deep policy's greedy action in every model state (one batched forward pass)."""
    obs = np.asarray(model.states, dtype=np.float32)
    return np.asarray(act(obs, True), dtype=np.int64).reshape(-1)


def deep_controller(act) -> Controller:
    """A deep policy as a controller of one machine: its greedy action on the vector observation."""
    def control(observations, system, rng):
        return [int(np.asarray(act(np.asarray(observations[0], dtype=np.float32)[None], True)).reshape(-1)[0])]

    return control
