"""Model-free tabular learning: Monte Carlo, TD(0), SARSA, Q-learning and relatives.

One entry point, :func:`learn`, runs any algorithm of :data:`ALGORITHM_SPECS` on a registered
environment id, a Gymnasium environment, a factory, or a :class:`~bellmanrl.mdp.TabularMDP`,
on the compiled fast path (when an exact model exists) or the generic Python loop.

- ``updates``: the update rules as pure functions (``td0_update``, ``sarsa_update``, ...);
- ``exploration`` and ``schedules``: epsilon-greedy, Boltzmann, UCB; decays and learning rates;
- one file per algorithm (``q_learning.py``, ``sarsa.py``, ``mc_exploring_starts.py``,
  ``off_policy_mc.py``, ``td_prediction.py``, ...), each the readable generic loop and its
  ``SPECS`` (name, kind, needs), with its compiled twin in ``kernels.py``; ``dyna.py`` and
  ``prioritized_sweeping.py`` plan with a learned model; ``registry`` gathers the ``SPECS``;
- ``api`` (``learn``), ``fast_path`` and ``generic`` (the two execution paths), ``result``;
- ``bandits``: the k-armed testbed and the bandit algorithms of chapter 2, compiled;
- ``offline``: prediction from recorded episodes (incremental or true batch updating);
  ``exact``: V* and v_pi to compare against.
"""

from bellmanrl.deprecation import renamed_attributes
from bellmanrl.tabular.api import ALGORITHM_SPECS, LearnResult, algorithm_spec, learn
from bellmanrl.tabular.config import TabularConfig
from bellmanrl.tabular.exploration import UCB, Boltzmann, EpsilonGreedy
from bellmanrl.tabular.offline import load_episodes, predict_offline
from bellmanrl.tabular.schedules import Constant, ExponentialDecay, InverseCount, LinearDecay, PolynomialCount
from bellmanrl.tabular.updates import (
    discounted_returns,
    lambda_returns,
    ordinary_is_update,
    weighted_is_update,
    double_q_update,
    n_step_return,
    expected_sarsa_update,
    first_visit_flags,
    mc_update,
    q_learning_update,
    sarsa_update,
    td0_update,
    td_target,
)

__all__ = [
    "ALGORITHM_SPECS",
    "UCB",
    "Boltzmann",
    "Constant",
    "EpsilonGreedy",
    "ExponentialDecay",
    "InverseCount",
    "LearnResult",
    "LinearDecay",
    "PolynomialCount",
    "TabularConfig",
    "load_episodes",
    "n_step_return",
    "lambda_returns",
    "ordinary_is_update",
    "weighted_is_update",
    "predict_offline",
    "discounted_returns",
    "double_q_update",
    "expected_sarsa_update",
    "first_visit_flags",
    "algorithm_spec",
    "learn",
    "mc_update",
    "q_learning_update",
    "sarsa_update",
    "td0_update",
    "td_target",
]

#: The former names (``ALGORITHMS``, ``get_algorithm``), for one release.
__getattr__ = renamed_attributes({"ALGORITHMS": "ALGORITHM_SPECS", "get_algorithm": "algorithm_spec"}, globals(), __name__)
