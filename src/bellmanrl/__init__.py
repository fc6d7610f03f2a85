"""bellmanrl: from the Bellman equation to deep RL in one package.

Families follow the way a learner meets the field:

- :mod:`bellmanrl.mdp` -- the validated tabular model, Markov chains, policies, model files;
- :mod:`bellmanrl.planning` -- dynamic programming (evaluation, policy/value iteration);
- :mod:`bellmanrl.tabular` -- Monte Carlo and TD learning;
- :mod:`bellmanrl.deep` -- DQN, policy gradients, actor-critic, PPO;
- :mod:`bellmanrl.envs` -- Gymnasium environments that carry their exact model;
- :mod:`bellmanrl.maintenance` -- predictive maintenance with Weibull failures;
- :mod:`bellmanrl.experiments` -- tuning, comparisons, distributed runs;
- :mod:`bellmanrl.agents` -- ``bellmanrl.PPO``, ``bellmanrl.QLearning`` ...: agents driven from Python.
"""

from bellmanrl.errors import BellmanRLError
from bellmanrl.numba_cache import ensure_writable_cache

ensure_writable_cache()  # before anything imports Numba

__version__ = "0.1.0"

# Importing bellmanrl registers every bellmanrl environment with Gymnasium, so that
# ``gymnasium.make("bellmanrl/FrozenLake-v0")`` works after ``import bellmanrl``. These
# modules are imported for what they register, not for a name they define.
import importlib  # noqa: E402

for _registering in ("bellmanrl.envs", "bellmanrl.maintenance.registration"):
    importlib.import_module(_registering)
del _registering

#: The agents at the top level (``bellmanrl.PPO``), imported on first use so that
#: ``import bellmanrl`` stays light (no torch until a deep agent is asked for).
AGENTS = ("DQN", "C51", "QRDQN", "Rainbow", "PPO", "A2C", "REINFORCE", "ActorCritic",
          "QLearning", "SARSA", "ExpectedSARSA", "DoubleQLearning", "MonteCarloControl")

__all__ = ["BellmanRLError", "__version__", *AGENTS]


def __getattr__(name: str):
    if name in AGENTS:
        import bellmanrl.agents

        return getattr(bellmanrl.agents, name)
    raise AttributeError(f"module 'bellmanrl' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(AGENTS))
