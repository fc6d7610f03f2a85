"""Deep reinforcement learning: DQN family, REINFORCE, actor-critic, A2C and PPO.

Algorithms are found by name through :mod:`bellmanrl.deep.registry` (which also documents the
protocol each algorithm module follows); runs are written by :mod:`bellmanrl.deep.run`.
Importing this package does not import torch; the algorithm modules do.
"""

from bellmanrl.deep.registry import ALGORITHMS, algorithm_names, get_algorithm, resolve_config

__all__ = ["ALGORITHMS", "algorithm_names", "get_algorithm", "resolve_config"]
