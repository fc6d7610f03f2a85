"""Off-policy Monte Carlo with importance sampling, prediction and control (Sutton & Barto 5.5-5.7).

Episodes come from a behaviour policy ``b``; returns are reweighted by the importance-sampling
ratio ``rho_{t:T-1} = prod_k pi(A_k|S_k) / b(A_k|S_k)`` to estimate the target policy ``pi``:

- *ordinary* IS averages ``rho G`` over all returns (unbiased; its variance can be infinite,
  Example 5.5 / Fig. 5.4): ``V <- V + (rho G - V) / n``;
- *weighted* IS averages ``G`` with weights ``rho`` (biased, finite variance):
  ``C <- C + rho``, ``V <- V + rho / C (G - V)``.

Prediction (``off-policy-mc-prediction``, first-visit): ``pi`` is the evaluated policy, ``b`` the
behaviour policy (uniform random by default); both must be arrays of probabilities. Control
(``off-policy-mc``, every-visit, the book's box of section 5.7): ``b`` is epsilon-greedy on the
current Q (constant ``config.epsilon > 0``, so it covers every action), ``pi`` is greedy; the
backward pass stops at the first action ``pi`` would not have taken (weighted), or gives every
earlier return weight 0 (ordinary). ``config.importance_sampling`` picks the estimator. Compiled
twins: ``off_policy_prediction_episode`` and ``off_policy_control_episode`` in
:mod:`bellmanrl.tabular.kernels`.
"""

from __future__ import annotations

from bellmanrl.tabular import kernels
from bellmanrl.tabular.exploration import epsilon_greedy_action, epsilon_greedy_probs
from bellmanrl.tabular.generic import GenericRun, play_episode
from bellmanrl.tabular.spec import AlgorithmSpec
from bellmanrl.tabular.updates import first_visit_flags, ordinary_is_update, row_argmax, row_max, weighted_is_update


def prediction_episode(run: GenericRun) -> tuple[float, int]:
    """One episode of off-policy first-visit MC prediction; returns (undiscounted return, steps)."""
    V, C, N = run.V, run.C, run.NV
    target, behaviour = run.target_probs(), run.behaviour_matrix()
    states, actions, rewards, terminated, last = play_episode(run, lambda s, _: run.draw(behaviour[s]))
    g = 0.0 if terminated else V[last]
    w = 1.0
    ordinary = run.config.importance_sampling == "ordinary"
    flags = first_visit_flags(states)
    for t in range(len(states) - 1, -1, -1):
        st, at = states[t], actions[t]
        g = rewards[t] + run.gamma * g
        w *= target[st][at] / behaviour[st][at]
        if flags[t]:
            if ordinary:
                N[st] += 1
                V[st] = ordinary_is_update(V[st], N[st], g, w)
            else:
                V[st], C[st] = weighted_is_update(V[st], C[st], g, w)
    return float(sum(rewards)), len(rewards)


def control_episode(run: GenericRun) -> tuple[float, int]:
    """One episode of off-policy every-visit MC control; returns (undiscounted return, steps)."""
    Q, C, N = run.Q, run.CQ, run.N
    eps = run.config.epsilon
    A = run.n_actions
    probs = [0.0] * A
    b_probs: list[float] = []

    def behave(s: int, _mask) -> int:
        a = epsilon_greedy_action(Q[s], eps, run.uniform(), run.uniform())
        epsilon_greedy_probs(Q[s], eps, probs)
        b_probs.append(probs[a])  # b(a|s) of the policy that acted
        return a

    states, actions, rewards, terminated, last = play_episode(run, behave)
    g = 0.0 if terminated else row_max(Q[last])
    w = 1.0
    ordinary = run.config.importance_sampling == "ordinary"
    for t in range(len(states) - 1, -1, -1):
        st, at = states[t], actions[t]
        g = rewards[t] + run.gamma * g
        if ordinary:
            N[st][at] += 1
            Q[st][at] = ordinary_is_update(Q[st][at], N[st][at], g, w)
        else:
            Q[st][at], C[st][at] = weighted_is_update(Q[st][at], C[st][at], g, w)
        if at != row_argmax(Q[st]):
            if not ordinary:
                break
            w = 0.0
        w /= b_probs[t]
    return float(sum(rewards)), len(rewards)


#: What ``learn`` offers of this file (gathered by :mod:`bellmanrl.tabular.registry`).
SPECS = (
    AlgorithmSpec("off-policy-mc-prediction", "prediction", prediction_episode, kernels.CODE_OFF_POLICY_MC_PREDICTION,
                  summary="off-policy MC prediction of v_pi from a behaviour policy (config.importance_sampling)",
                  needs=("episodic",)),
    AlgorithmSpec("off-policy-mc", "control", control_episode, kernels.CODE_OFF_POLICY_MC,
                  summary="off-policy MC control: epsilon-greedy behaviour, greedy target, importance sampling",
                  needs=("episodic",)),
)
