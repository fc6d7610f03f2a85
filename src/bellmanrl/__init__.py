"""bellmanrl: from the Bellman equation to deep RL in one package.

Families follow the way a learner meets the field:

- :mod:`bellmanrl.mdp` -- the validated tabular model, Markov chains, policies, model files;
- :mod:`bellmanrl.planning` -- dynamic programming (evaluation, policy/value iteration);
- :mod:`bellmanrl.tabular` -- Monte Carlo and TD learning;
- :mod:`bellmanrl.deep` -- DQN, policy gradients, actor-critic, PPO;
- :mod:`bellmanrl.envs` -- Gymnasium environments that carry their exact model;
- :mod:`bellmanrl.maintenance` -- predictive maintenance with Weibull failures;
- :mod:`bellmanrl.experiments` -- tuning, comparisons, distributed runs.
"""

from bellmanrl.errors import BellmanRLError

__version__ = "0.1.0"

# Importing bellmanrl registers every bellmanrl environment with Gymnasium, so that
# ``gymnasium.make("bellmanrl/FrozenLake-v0")`` works after ``import bellmanrl``.
import bellmanrl.envs  # noqa: E402,F401
import bellmanrl.maintenance.registration  # noqa: E402,F401

__all__ = ["BellmanRLError", "__version__"]
