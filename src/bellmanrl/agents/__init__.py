"""Agents you drive from Python, shaped like Stable-Baselines3's: construct, ``learn``, ``predict``,
``save``, ``load``, ``evaluate``.

>>> from bellmanrl import PPO, QLearning                                   # doctest: +SKIP
>>> agent = PPO("CartPole-v1", seed=0).learn(20_000)                       # doctest: +SKIP
>>> action, _ = agent.predict(obs)                                         # doctest: +SKIP
>>> agent.save("runs/ppo-cartpole")     # a run folder: bellmanrl evaluate  # doctest: +SKIP

- :mod:`bellmanrl.agents.deep`: :class:`DQN`, :class:`C51`, :class:`QRDQN`, :class:`Rainbow`, :class:`PPO`, :class:`A2C`, :class:`REINFORCE`,
  :class:`ActorCritic` over :mod:`bellmanrl.deep` (torch is imported when one is used);
- :mod:`bellmanrl.agents.tabular`: :class:`QLearning`, :class:`SARSA`, :class:`ExpectedSARSA`,
  :class:`DoubleQLearning`, :class:`MonteCarloControl` over :func:`bellmanrl.tabular.learn`.
"""

from bellmanrl.agents.deep import A2C, C51, DQN, PPO, QRDQN, REINFORCE, ActorCritic, DeepAgent, Rainbow
from bellmanrl.agents.tabular import (DoubleQLearning, ExpectedSARSA, MonteCarloControl, QLearning, SARSA,
                                      TabularAgent)

__all__ = ["A2C", "C51", "DQN", "PPO", "QRDQN", "Rainbow", "REINFORCE", "ActorCritic", "DeepAgent", "DoubleQLearning", "ExpectedSARSA",
           "MonteCarloControl", "QLearning", "SARSA", "TabularAgent"]
