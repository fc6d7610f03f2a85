"""Dynamic programming on a known model: evaluation, improvement, policy and value iteration,
finite horizon, the average-reward criterion, linear programming, and model estimation.

Every solver takes a :class:`~bellmanrl.mdp.TabularMDP` and returns a :class:`SolverResult`
(values, Q, greedy policy, residual per iteration, ``converged``, ``stop_reason``, wall time).
The sweeps run as compiled CSR kernels (:mod:`bellmanrl.planning.kernels`), so the same code
solves a 16-state FrozenLake and a million-state random model.

Ties between actions go to the lowest action index (:func:`bellmanrl.mdp.greedy`).
"""

from bellmanrl.planning.average_reward import (
    AverageRewardConfig,
    average_policy_iteration,
    relative_value_iteration,
)
from bellmanrl.planning.backups import bellman_residual, expectation_backup, optimality_backup, q_backup
from bellmanrl.planning.evaluation import evaluate_exact, evaluate_policy, never_terminating, policy_value
from bellmanrl.planning.finite_horizon import FiniteHorizonConfig, finite_horizon
from bellmanrl.planning.improvement import PolicyImprovement, extract_policy, improve_policy, q_from_v
from bellmanrl.planning.linear_programming import LinearProgrammingConfig, linear_programming
from bellmanrl.planning.modified_policy_iteration import ModifiedPolicyIterationConfig, modified_policy_iteration
from bellmanrl.planning.policy_iteration import PolicyIterationConfig, policy_iteration, proper_start_policy
from bellmanrl.planning.result import SolverResult, greedy_loss_bound, value_error_bound, vi_threshold
from bellmanrl.planning.value_iteration import ValueIterationConfig, value_iteration

#: The solvers by their command-line names.
SOLVERS = {
    "value-iteration": value_iteration,
    "policy-iteration": policy_iteration,
    "modified-policy-iteration": modified_policy_iteration,
    "finite-horizon": finite_horizon,
    "relative-value-iteration": relative_value_iteration,
    "average-policy-iteration": average_policy_iteration,
    "linear-programming": linear_programming,
}

__all__ = [
    "SOLVERS",
    "AverageRewardConfig",
    "FiniteHorizonConfig",
    "LinearProgrammingConfig",
    "average_policy_iteration",
    "finite_horizon",
    "linear_programming",
    "relative_value_iteration",
    "ModifiedPolicyIterationConfig",
    "PolicyImprovement",
    "PolicyIterationConfig",
    "SolverResult",
    "ValueIterationConfig",
    "bellman_residual",
    "evaluate_exact",
    "evaluate_policy",
    "expectation_backup",
    "extract_policy",
    "greedy_loss_bound",
    "improve_policy",
    "modified_policy_iteration",
    "never_terminating",
    "optimality_backup",
    "policy_iteration",
    "policy_value",
    "proper_start_policy",
    "q_backup",
    "q_from_v",
    "value_error_bound",
    "value_iteration",
    "vi_threshold",
]
