"""The tabular model: :class:`TabularMDP`, Markov chains, policies and model files."""

from bellmanrl.mdp.layout import GridLayout
from bellmanrl.mdp.model import CSRArrays, SamplingArrays, TabularMDP, policy_matrix, validate_gamma
from bellmanrl.mdp import policy as _policy
from bellmanrl.mdp.policy import ARROWS, epsilon_greedy, format_policy, greedy, parse_policy, uniform_random

# The model's names, then the policy helpers' (kept in one list, policy.__all__).
__all__ = ["CSRArrays", "GridLayout", "SamplingArrays", "TabularMDP", "validate_gamma",
           *_policy.__all__]
