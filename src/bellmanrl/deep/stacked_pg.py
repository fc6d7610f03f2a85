"""The loss gradient of K stacked actor-critics: policy head, entropy, value, then backprop.

PPO and A2C minimize ``policy_loss + vf_coef * mean((V - R)^2) - ent_coef * mean(entropy)`` and
differ only in the policy loss, a function of ``log pi(a|s)``. :func:`stacked_actor_critic_grads`
does everything around it for K seeds at once (every tensor with a leading seed axis) and takes
the algorithm's policy loss as ``surrogate(logp) -> (dL/dlogp, loss thunk)``. The chain rule is
the one of :func:`bellmanrl.deep.ppo.loss_and_grads` (checked against it per seed in
``tests/test_deep_pg_seeds.py``): the policy head and its entropy through
:func:`~bellmanrl.deep.policy_gradient_math.policy_head_grads` (the same function, a seed axis
in front), the value by ``dL/dV = 2 vf_coef (V - R) / B``, then plain backprop through each
stacked MLP.
"""

from __future__ import annotations

from typing import Callable

import torch

from bellmanrl.deep import policy_gradient_math as pgm
from bellmanrl.deep.stacked import stacked_backward, stacked_forward


@torch.no_grad()
def stacked_actor_critic_grads(discrete: bool, actor: tuple, critic: tuple, log_std, obs, actions, returns,
                               vf_coef: float, ent_coef: float, surrogate: Callable, onehot=None,
                               want_loss: bool = False):
    """Write the gradients of K seeds' actor-critic losses into their stacked gradient buffer.

    ``actor`` and ``critic`` are :func:`~bellmanrl.deep.stacked.stacked_mlp` layers, ``log_std``
    the stacked ``(values, grads)`` of the Gaussian log-sigmas (None for discrete actions),
    ``obs [K, B, obs_dim]``, ``actions [K, B]`` or ``[K, B, act_dim]``, ``returns [K, B]``.
    ``surrogate(logp)`` returns ``(dL/dlogp [K, B], thunk)`` where ``thunk()`` is the policy
    loss per seed ``[K]``. Seed ``k``'s gradients are those of its own loss only (each a mean
    over its own ``B`` samples). Returns ``log pi(a|s)`` ``[K, B]`` and, with ``want_loss``,
    each seed's loss, policy loss, value loss and entropy (each ``[K]``).
    """
    out, a_in = stacked_forward(actor, obs)
    v, c_in = stacked_forward(critic, obs)
    v = v.squeeze(-1)
    ls = None if log_std is None else log_std[0]
    logp, aux = pgm.policy_log_prob(out, actions, ls)
    g_logp, policy_loss = surrogate(logp)
    g_out, g_log_std, ent_each = pgm.policy_head_grads(aux, actions, g_logp, ent_coef, ls, onehot, want_loss)
    if g_log_std is not None:
        log_std[1].copy_(g_log_std)
    stacked_backward(actor, a_in, g_out)
    err = v - returns
    stacked_backward(critic, c_in, (err * (2.0 * vf_coef / obs.shape[1])).unsqueeze(2))
    if not want_loss:
        return logp
    pg_loss = policy_loss()
    v_loss = (err * err).mean(1)
    ent = ent_each.mean(1)
    return logp, pg_loss + vf_coef * v_loss - ent_coef * ent, pg_loss, v_loss, ent
