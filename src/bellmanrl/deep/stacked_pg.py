"""The loss gradient of K stacked actor-critics: policy head, entropy, value, then backprop.

PPO and A2C minimize ``policy_loss + vf_coef * mean((V - R)^2) - ent_coef * mean(entropy)`` and
differ only in the policy loss, a function of ``log pi(a|s)``. :func:`stacked_actor_critic_grads`
does everything around it for K seeds at once (every tensor with a leading seed axis) and takes
the algorithm's policy loss as ``surrogate(logp) -> (dL/dlogp, loss thunk)``. The chain rule is
the one of :func:`bellmanrl.deep.ppo.loss_and_grads` (checked against it per seed in
``tests/test_deep_pg_seeds.py``):

* softmax: ``dlog pi(a)/dlogits = onehot(a) - pi``; entropy ``dH/dlogits = -pi (log pi + H)``;
* Gaussian: ``dlog pi/dmu = z / sigma``, ``dlog pi/dlog sigma = z^2 - 1`` with ``z = (a - mu)/sigma``,
  entropy ``dH/dlog sigma = 1``;
* value: ``dL/dV = 2 vf_coef (V - R) / B``; then plain backprop through each stacked MLP.
"""

from __future__ import annotations

from typing import Callable

import torch

from bellmanrl.deep.networks import LOG_SQRT_2PI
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
    B = obs.shape[1]
    out, a_in = stacked_forward(actor, obs)
    v, c_in = stacked_forward(critic, obs)
    v = v.squeeze(-1)
    if discrete:
        logp_all = torch.log_softmax(out, dim=-1)
        logp = logp_all.gather(2, actions.unsqueeze(2)).squeeze(2)
    else:
        ls, g_ls = log_std
        inv_std = torch.exp(-ls).unsqueeze(1)
        z = (actions - out) * inv_std
        logp = (-0.5 * z * z - ls.unsqueeze(1) - LOG_SQRT_2PI).sum(-1)
    g_logp, policy_loss = surrogate(logp)
    if discrete:
        p = torch.exp(logp_all)
        if onehot is None:
            onehot = torch.zeros_like(p).scatter_(2, actions.unsqueeze(2), 1.0)
        g_out = (onehot - p).mul_(g_logp.unsqueeze(2))
        if ent_coef or want_loss:
            ent_each = -(p * logp_all).sum(-1)
        if ent_coef:
            g_out.add_(p * (logp_all + ent_each.unsqueeze(2)), alpha=ent_coef / B)
    else:
        gl = g_logp.unsqueeze(2)
        g_out = gl * z * inv_std
        g_ls.copy_((gl * (z * z - 1.0)).sum(1) - ent_coef)
        if want_loss:
            ent_each = (0.5 + LOG_SQRT_2PI + ls).sum(-1, keepdim=True).expand(-1, B)
    stacked_backward(actor, a_in, g_out)
    err = v - returns
    stacked_backward(critic, c_in, (err * (2.0 * vf_coef / B)).unsqueeze(2))
    if not want_loss:
        return logp
    pg_loss = policy_loss()
    v_loss = (err * err).mean(1)
    ent = ent_each.mean(1)
    return logp, pg_loss + vf_coef * v_loss - ent_coef * ent, pg_loss, v_loss, ent
