"""The tabular model: :class:`TabularMDP`, Markov chains, policies and model files."""

from bellmanrl.mdp.layout import GridLayout
from bellmanrl.mdp.model import CSRArrays, SamplingArrays, TabularMDP, policy_matrix, validate_gamma
from bellmanrl.mdp.policy import epsilon_greedy, format_policy, greedy, parse_policy, uniform_random

__all__ = [
    "CSRArrays",
    "GridLayout",
    "SamplingArrays",
    "TabularMDP",
    "epsilon_greedy",
    "format_policy",
    "greedy",
    "parse_policy",
    "policy_matrix",
    "uniform_random",
    "validate_gamma",
]
