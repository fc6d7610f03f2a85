"""Pure functions of the policy-gradient family: returns, advantages and losses.

Every function here is a function of arrays only, with hand-checked tests in
``tests/test_deep_pg_math.py`` (in the spirit of rlax's ``_src/policy_gradients.py``).
Returns and advantages work on NumPy arrays whose first axis is time (shape ``(T,)`` for one
episode or ``(T, N)`` for ``N`` parallel environments); the losses work on torch tensors,
because they must carry gradients.

Time limits are handled the same way everywhere:

* ``terminated[t]`` -- the episode reached a terminal state after step ``t``: nothing
  follows, the discount for the rest is zero;
* ``truncated[t]`` -- a time limit cut the episode after step ``t``: the future exists but
  was not observed, so the return *bootstraps* from ``next_values[t]``, the value of the
  last real observation ``s_{t+1}`` (not the reset observation of the next episode);
* at the last row ``T - 1`` of a rollout that is neither, the return also bootstraps from
  ``next_values[T - 1]``: the rollout ended, the episode did not.

Neither a terminated nor a truncated step lets the return of the next episode leak into
this one.
"""

from __future__ import annotations

import numpy as np
import torch

from bellmanrl.deep import value_targets
from bellmanrl.errors import ConfigError, ShapeError

__all__ = [
    "reward_to_go",
    "trajectory_return",
    "discounted_returns",
    "n_step_returns",
    "gae",
    "normalize",
    "ppo_clip_loss",
    "clipped_value_loss",
    "categorical_entropy",
    "gaussian_entropy",
    "linear_schedule",
    "policy_log_prob",
    "policy_head_grads",
]


def _check_gamma(gamma: float, name: str = "gamma") -> None:
    if not 0.0 <= gamma <= 1.0:
        raise ConfigError(f"{name} must lie in [0, 1], got {gamma}")


def _as_float(x, name: str, shape: tuple[int, ...] | None = None) -> np.ndarray:
    arr = np.asarray(x, dtype=np.float64)
    if shape is not None and arr.shape != shape:
        raise ShapeError(f"{name} has shape {arr.shape}, expected {shape}")
    return arr


def reward_to_go(rewards, gamma: float) -> np.ndarray:
    """Discounted reward-to-go of one complete episode, ``G_t = sum_{k>=t} gamma^(k-t) r_k``.

    Sutton & Barto (2018), eq. (13.8): REINFORCE weights ``grad log pi(a_t|s_t)`` by the
    return *from* ``t``, since rewards before ``t`` do not depend on ``a_t``.

    Parameters
    ----------
    rewards : array (T,)
        Rewards ``r_0 .. r_{T-1}`` of one episode that ended in a terminal state.
    gamma : float
        Discount in [0, 1].
    """
    _check_gamma(gamma)
    r = _as_float(rewards, "rewards")
    if r.ndim != 1:
        raise ShapeError(f"rewards must be one episode of shape (T,), got {r.shape}")
    out = np.empty_like(r)
    acc = 0.0
    for t in range(r.shape[0] - 1, -1, -1):
        acc = r[t] + gamma * acc
        out[t] = acc
    return out


def trajectory_return(rewards, gamma: float) -> np.ndarray:
    """The whole-trajectory return ``G_0`` repeated at every step (vanilla REINFORCE, eq. 13.6).

    Williams (1992): every ``grad log pi(a_t|s_t)`` of the episode is weighted by the same
    total return; unbiased, but noisier than :func:`reward_to_go`.
    """
    r = _as_float(rewards, "rewards")
    g = reward_to_go(r, gamma)
    return np.full_like(r, g[0] if r.size else 0.0)


def discounted_returns(rewards, terminated, truncated, next_values, gamma: float) -> np.ndarray:
    """Monte-Carlo returns over a rollout, bootstrapping at time limits and at the rollout end.

    ``G_t = r_t + gamma (1 - term_t) [trunc_t V(s_{t+1}) + (1 - trunc_t) G_{t+1}]``, with
    ``G_T = V(s_T)`` (``next_values[T-1]``) where the rollout stops mid-episode.

    Parameters
    ----------
    rewards, terminated, truncated, next_values : arrays (T,) or (T, N)
        ``next_values[t]`` is ``V(s_{t+1})``, the value of the observation step ``t``
        returned (its final observation when the episode ended). Pass zeros for pure
        Monte-Carlo returns with no critic.
    gamma : float
        Discount in [0, 1].
    """
    _check_gamma(gamma)
    r = _as_float(rewards, "rewards")
    term = _as_float(terminated, "terminated", r.shape)
    trunc = _as_float(truncated, "truncated", r.shape)
    v_next = _as_float(next_values, "next_values", r.shape)
    out = np.empty_like(r)
    if r.shape[0] == 0:
        return out
    g = v_next[-1]
    for t in range(r.shape[0] - 1, -1, -1):
        g = np.where(trunc[t] > 0, v_next[t], g)  # time limit: restart from V(s_{t+1})
        g = r[t] + gamma * (1.0 - term[t]) * g
        out[t] = g
    return out


def n_step_returns(rewards, terminated, truncated, next_values, gamma: float, n: int) -> np.ndarray:
    """``n``-step returns ``G_t^(n) = sum_{k<n} gamma^k r_{t+k} + gamma^n V(s_{t+n})``.

    Sutton & Barto (2018), eq. (7.1). The sum stops early where the episode ends: at a
    termination nothing is added, at a truncation it bootstraps from ``V`` of the last real
    observation, and at the rollout end from ``next_values[T-1]``. The rollout's layout of
    :func:`bellmanrl.deep.value_targets.n_step_returns` (which leaves the bootstrap to replay);
    the scalar form is :func:`bellmanrl.tabular.updates.n_step_return`.

    Parameters
    ----------
    rewards, terminated, truncated, next_values : arrays (T,) or (T, N)
        As in :func:`discounted_returns`.
    gamma : float
        Discount in [0, 1].
    n : int
        Number of rewards before bootstrapping (``n >= 1``; ``n >= T`` gives
        :func:`discounted_returns`).
    """
    _check_gamma(gamma)
    if int(n) != n or n < 1:
        raise ConfigError(f"n must be a positive integer, got {n}")
    r = _as_float(rewards, "rewards")
    term = _as_float(terminated, "terminated", r.shape)
    trunc = _as_float(truncated, "truncated", r.shape)
    v_next = _as_float(next_values, "next_values", r.shape)
    T = r.shape[0]
    out = np.empty_like(r)
    for t in range(T):
        g = np.zeros(r.shape[1:])
        disc = np.ones(r.shape[1:])
        alive = np.ones(r.shape[1:])  # 1 while the episode of step t has not ended
        last = min(t + int(n), T) - 1
        for k in range(t, last + 1):
            g = g + alive * disc * r[k]
            disc = disc * gamma
            ended = np.maximum(term[k], trunc[k])
            # bootstrap where the episode was truncated at k, or at the window's last step
            boot = trunc[k] * (1.0 - term[k]) if k < last else (1.0 - term[k])
            g = g + alive * disc * boot * v_next[k]
            alive = alive * (1.0 - ended)
        out[t] = g
    return out


def gae(rewards, values, next_values, terminated, truncated, gamma: float, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """Generalized advantage estimation (Schulman et al. 2016, eq. 16) with time limits.

    ``delta_t = r_t + gamma (1 - term_t) V(s_{t+1}) - V(s_t)`` and
    ``A_t = delta_t + gamma lam (1 - term_t)(1 - trunc_t) A_{t+1}``, ``A_T = 0``.
    A truncated step keeps its bootstrap ``gamma V(s_{t+1})`` in ``delta_t`` but stops the
    recursion, so the next episode's advantages never flow back; a terminated step has no
    bootstrap at all.

    Parameters
    ----------
    rewards, values, next_values, terminated, truncated : arrays (T,) or (T, N)
        ``values[t] = V(s_t)``; ``next_values[t] = V(s_{t+1})`` of the observation step
        ``t`` returned (the final observation where the episode ended).
    gamma, lam : float
        Discount and GAE parameter, both in [0, 1]. ``lam = 1`` gives Monte-Carlo
        advantages (A2C's rollout returns), ``lam = 0`` one-step TD errors.

    Returns
    -------
    advantages, returns : arrays like ``rewards``
        ``returns = advantages + values`` is the critic's regression target.
    """
    _check_gamma(gamma)
    _check_gamma(lam, "lam")
    r = _as_float(rewards, "rewards")
    v = _as_float(values, "values", r.shape)
    v_next = _as_float(next_values, "next_values", r.shape)
    term = _as_float(terminated, "terminated", r.shape)
    trunc = _as_float(truncated, "truncated", r.shape)
    not_term = 1.0 - term
    delta = r + gamma * not_term * v_next - v
    carry = gamma * lam * not_term * (1.0 - trunc)
    adv = np.empty_like(r)
    a = np.zeros(r.shape[1:])
    for t in range(r.shape[0] - 1, -1, -1):
        a = delta[t] + carry[t] * a
        adv[t] = a
    return adv, adv + v


def normalize(x, eps: float = 1e-8):
    """``(x - mean) / (std + eps)``; the batch-normalized advantages/returns of PPO and REINFORCE.

    Works on NumPy arrays and torch tensors. One element (std 0) maps to 0, not to NaN.
    Uses the population standard deviation for arrays and tensors alike.
    """
    if isinstance(x, torch.Tensor):
        if x.numel() < 2:
            return x - x.mean()
        return (x - x.mean()) / (x.std(unbiased=False) + eps)
    x = np.asarray(x, dtype=np.float64)
    if x.size < 2:
        return x - x.mean() if x.size else x
    return (x - x.mean()) / (x.std() + eps)


def ppo_clip_loss(log_prob, old_log_prob, advantages, clip: float) -> torch.Tensor:
    """PPO's clipped surrogate as a loss to minimize (Schulman et al. 2017, eq. 7).

    ``L = -mean(min(rho A, clip(rho, 1 - eps, 1 + eps) A))`` with
    ``rho = exp(log_prob - old_log_prob)``. The ``min`` makes it a pessimistic bound: moving
    the ratio outside ``[1 - eps, 1 + eps]`` in the direction the advantage favours earns
    nothing, so one batch cannot push the policy far.
    """
    if clip <= 0:
        raise ConfigError(f"clip must be positive, got {clip}")
    ratio = torch.exp(log_prob - old_log_prob)
    unclipped = ratio * advantages
    clipped = torch.clamp(ratio, 1.0 - clip, 1.0 + clip) * advantages
    return -torch.min(unclipped, clipped).mean()


def clipped_value_loss(values, returns, old_values=None, clip: float | None = None) -> torch.Tensor:
    """Critic loss ``mean((V - R)^2)``, optionally PPO2-style clipped around ``old_values``.

    The plain mean squared error, without a factor 1/2, as Stable-Baselines3 uses it, so that a
    zoo ``vf_coef`` means the same here. With ``clip`` the loss is
    ``mean(max((V - R)^2, (V_old + clip(V - V_old, -c, c) - R)^2))`` (OpenAI baselines ppo2):
    the critic then also moves at most ``c`` per batch.
    """
    err = (values - returns) ** 2
    if clip is None or old_values is None:
        return err.mean()
    v_clip = old_values + torch.clamp(values - old_values, -clip, clip)
    return torch.max(err, (v_clip - returns) ** 2).mean()


def categorical_entropy(logits) -> torch.Tensor:
    """Entropy ``-sum_a pi(a) log pi(a)`` of softmax policies, one value per row of ``logits``."""
    log_p = torch.log_softmax(logits, dim=-1)
    return -(log_p.exp() * log_p).sum(-1)


def gaussian_entropy(log_std) -> torch.Tensor:
    """Entropy of a diagonal Gaussian, ``sum_i (0.5 log(2 pi e) + log sigma_i)`` over the last axis."""
    return (0.5 * (1.0 + np.log(2.0 * np.pi)) + log_std).sum(-1)


def linear_schedule(start: float, end: float, progress: float) -> float:
    """Linear annealing: ``start`` at ``progress = 0``, ``end`` at ``progress >= 1``.

    :func:`bellmanrl.deep.value_targets.linear_schedule` over the whole of training
    (``fraction = 1``): one schedule, written once. Used for PPO's and A2C's learning rate and
    PPO's clip range (zoo's ``lin_1e-3``: ``end = 0``).
    """
    return value_targets.linear_schedule(start, end, 1.0, max(float(progress), 0.0))


def explained_variance(values, returns) -> float:
    """``1 - Var[R - V] / Var[R]``: the share of the returns' variance the critic predicts.

    1 is a perfect critic, 0 one no better than a constant, negative one worse than a constant
    (Stable-Baselines3's ``train/explained_variance``). NaN when the returns do not vary.
    Accepts NumPy arrays or tensors; computed in float64 over every element.
    """
    v = np.asarray(values.detach() if isinstance(values, torch.Tensor) else values, dtype=np.float64).ravel()
    r = np.asarray(returns.detach() if isinstance(returns, torch.Tensor) else returns, dtype=np.float64).ravel()
    if v.shape != r.shape:
        raise ShapeError(f"values and returns must have the same number of elements, got {v.size} and {r.size}")
    var_r = float(np.var(r))
    if var_r == 0.0:
        return float("nan")
    return float(1.0 - np.var(r - v) / var_r)


def policy_log_prob(out: torch.Tensor, actions: torch.Tensor, log_std: torch.Tensor | None = None):
    """``log pi(a|s)`` of a softmax head (``log_std`` None) or a diagonal Gaussian one, and what
    :func:`policy_head_grads` needs of it.

    ``out`` is the actor's output ``[..., B, A]`` (logits or means), ``actions`` ``[..., B]``
    (indices) or ``[..., B, A]``, ``log_std`` ``[..., A]``; any leading axes (a seed axis) pass
    through. Returns ``(logp [..., B], aux)``: ``log_softmax(out)``, or ``(z, 1/sigma)`` with
    ``z = (a - mu) / sigma``.
    """
    from bellmanrl.deep.networks import LOG_SQRT_2PI

    if log_std is None:
        logp_all = torch.log_softmax(out, dim=-1)
        return logp_all.gather(-1, actions.unsqueeze(-1)).squeeze(-1), logp_all
    inv_std = torch.exp(-log_std).unsqueeze(-2)
    z = (actions - out) * inv_std
    return (-0.5 * z * z - log_std.unsqueeze(-2) - LOG_SQRT_2PI).sum(-1), (z, inv_std)


def policy_head_grads(aux, actions: torch.Tensor, g_logp: torch.Tensor, ent_coef: float,
                      log_std: torch.Tensor | None = None, onehot: torch.Tensor | None = None,
                      want_entropy: bool = False):
    """The written-out gradient through a policy head of ``L = f(log pi) - ent_coef * mean(H)``.

    Given ``g_logp = dL/dlog pi(a|s)`` ``[..., B]`` and ``aux`` from :func:`policy_log_prob`:

    * softmax: ``dlog pi(a)/dlogits = onehot(a) - pi``; entropy ``dH/dlogits = -pi (log pi + H)``;
    * Gaussian: ``dlog pi/dmu = z / sigma``, ``dlog pi/dlog sigma = z^2 - 1``, ``dH/dlog sigma = 1``.

    Returns ``(dL/dout [..., B, A], dL/dlog_std [..., A] or None, entropy [..., B] or None)``; the
    entropy is computed when the loss uses it or ``want_entropy``. The mean is over axis -1 of
    ``g_logp`` (``B`` samples).
    """
    from bellmanrl.deep.networks import LOG_SQRT_2PI

    B = g_logp.shape[-1]
    if log_std is None:
        logp_all = aux
        p = torch.exp(logp_all)
        if onehot is None:
            onehot = torch.zeros_like(p).scatter_(-1, actions.unsqueeze(-1), 1.0)
        g_out = (onehot - p).mul_(g_logp.unsqueeze(-1))
        ent_each = -(p * logp_all).sum(-1) if ent_coef or want_entropy else None
        if ent_coef:
            g_out.add_(p * (logp_all + ent_each.unsqueeze(-1)), alpha=ent_coef / B)
        return g_out, None, ent_each
    z, inv_std = aux
    gl = g_logp.unsqueeze(-1)
    g_log_std = (gl * (z * z - 1.0)).sum(-2) - ent_coef
    ent_each = (0.5 + LOG_SQRT_2PI + log_std).sum(-1, keepdim=True).expand(g_logp.shape) if want_entropy else None
    return gl * z * inv_std, g_log_std, ent_each
