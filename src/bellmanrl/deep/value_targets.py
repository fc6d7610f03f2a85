"""Value-learning targets and losses as small pure functions (the rlax ``value_learning`` idea).

They take arrays (NumPy or torch: only arithmetic, ``max``/``argmax`` and gathering are used)
and return arrays, so each can be checked against numbers computed by hand.

Terminal handling is carried by the discount: ``discount_t = gamma * (1 - terminated_t)``. A
*terminated* transition (the MDP reached a terminal state) has discount 0 and does not
bootstrap; a *truncated* one (a time limit cut the episode) keeps discount gamma and bootstraps
from the value of its real last observation. Truncation never zeroes the discount.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

# The one-step TD target and the n-step sum are the tabular learners' (only arithmetic: arrays and tensors pass).
from bellmanrl.tabular.updates import n_step_return as tabular_n_step_return
from bellmanrl.tabular.updates import td_target


def _take_along_last(values, index):
    """``values[..., index]`` for NumPy arrays and torch tensors alike."""
    if isinstance(values, np.ndarray):
        return np.take_along_axis(values, np.asarray(index)[..., None], axis=-1)[..., 0]
    return values.gather(-1, index.unsqueeze(-1)).squeeze(-1)


def _max_last(values):
    if isinstance(values, np.ndarray):
        return values.max(axis=-1)
    return values.max(dim=-1).values


def _argmax_last(values):
    if isinstance(values, np.ndarray):
        return values.argmax(axis=-1)
    return values.argmax(dim=-1)


def discount(terminated, gamma: float):
    """``gamma * (1 - terminated)``: zero after termination, gamma otherwise (truncation too)."""
    return gamma * (1.0 - terminated * 1.0)


def q_learning_target(r_t, discount_t, q_t):
    """Q-learning / DQN target ``r_t + discount_t * max_a q(s_{t+1}, a)`` (Mnih et al. 2015)."""
    return td_target(r_t, discount_t, _max_last(q_t))


def double_q_target(r_t, discount_t, q_t_value, q_t_selector):
    """Double-DQN target: the online net picks ``a* = argmax q_t_selector``, the target net values it.

    ``r_t + discount_t * q_t_value[a*]`` (van Hasselt et al. 2016, eq. 4).
    """
    return td_target(r_t, discount_t, _take_along_last(q_t_value, _argmax_last(q_t_selector)))


def n_step_return(rewards: Sequence[float], gamma: float, terminated: bool) -> tuple[float, float]:
    """``(G, discount)`` of a window of k <= n rewards ending at the bootstrap observation.

    ``G = sum_j gamma^j r_j`` and ``discount = gamma^k``, or 0 when the window ended because the
    episode terminated (no bootstrap). A window cut by truncation keeps ``gamma^k`` and
    bootstraps from the final observation. The n-step target is then ``G + discount * v``.
    ``G`` is :func:`bellmanrl.tabular.updates.n_step_return` of the window with no bootstrap
    (Sutton & Barto eq. 7.1), the one implementation of the sum.
    """
    window = [float(r) for r in rewards]
    return tabular_n_step_return(window, 0, len(window), gamma, 0.0), 0.0 if terminated else float(gamma) ** len(window)


def n_step_returns(rewards: np.ndarray, terminated: np.ndarray, truncated: np.ndarray, gamma: float,
                   n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """n-step returns of every start index of one environment's trajectory (replay's layout).

    The same return as :func:`n_step_return` (and as the policy gradients'
    :func:`bellmanrl.deep.policy_gradient_math.n_step_returns`, which adds the bootstrap value
    itself): here the bootstrap is left to the caller as ``(discount, boot index)``.

    Parameters
    ----------
    rewards, terminated, truncated
        Arrays of length T for consecutive steps of one environment (episodes may follow each
        other; a window never crosses an episode end).
    gamma, n
        Discount and the largest window length.

    Returns
    -------
    G, discount, boot
        For each start t: the discounted reward sum over the window, the bootstrap discount
        (``gamma^k`` or 0 on termination) and the index of the step whose *next* observation
        is bootstrapped from (``t + k - 1``). Windows still open at T are cut at T - 1 and
        bootstrap like a truncation.
    """
    T = len(rewards)
    G = np.zeros(T)
    disc = np.zeros(T)
    boot = np.zeros(T, dtype=np.int64)
    for t in range(T):
        g, scale = 0.0, 1.0
        k = 0
        ended_term = False
        while k < n and t + k < T:
            g += scale * float(rewards[t + k])
            scale *= gamma
            k += 1
            if terminated[t + k - 1]:
                ended_term = True
                break
            if truncated[t + k - 1]:
                break
        G[t] = g
        disc[t] = 0.0 if ended_term else gamma ** k
        boot[t] = t + k - 1
    return G, disc, boot


def huber(x, delta: float = 1.0):
    """Huber loss ``0.5 x^2`` for ``|x| <= delta``, ``delta (|x| - delta/2)`` beyond (elementwise)."""
    if isinstance(x, np.ndarray):
        ax = np.abs(x)
        return np.where(ax <= delta, 0.5 * x * x, delta * (ax - 0.5 * delta))
    ax = x.abs()
    return (ax <= delta) * (0.5 * x * x) + (ax > delta) * (delta * (ax - 0.5 * delta))


def linear_schedule(start: float, end: float, fraction: float, progress: float) -> float:
    """Value that moves linearly from ``start`` to ``end`` over the first ``fraction`` of training.

    ``progress`` is the fraction of training done, in [0, 1] (SB3's ``get_linear_fn``).
    """
    if fraction <= 0.0 or progress >= fraction:
        return end
    return start + (end - start) * progress / fraction


def exponential_schedule(start: float, decay: float, floor: float, episodes: int) -> float:
    """Epsilon multiplied by ``decay`` after every finished episode, never below ``floor``.

    ``max(floor, start * decay^episodes)``: the schedule of the lecture's DQN agent (for
    example ``decay = 0.995``), beside SB3's linear one (:func:`linear_schedule`).
    """
    return max(float(floor), float(start) * float(decay) ** int(episodes))


# --------------------------------------------------------------------------- distributional


def categorical_projection(probs_t, r_t, discount_t, support):
    """Project the distribution of ``r_t + discount_t * Z`` onto the fixed ``support`` (C51).

    Bellemare et al. (2017), Algorithm 1: each atom ``z_j`` with probability ``p_j`` moves to
    ``Tz_j = clip(r + discount z_j, v_min, v_max)`` and its mass is split between the two
    neighbouring atoms in proportion to closeness; a ``Tz_j`` on an atom keeps all its mass
    there. Terminal transitions (``discount = 0``) put all mass next to ``r``.

    Parameters
    ----------
    probs_t : torch.Tensor, shape (B, K)
        Probabilities of the next state's distribution (rows sum to 1).
    r_t, discount_t : torch.Tensor, shape (B,)
        Reward (or n-step return) and bootstrap discount ``gamma^k (1 - terminated)``.
    support : torch.Tensor, shape (K,)
        Equally spaced atoms from ``v_min`` to ``v_max``.

    Returns
    -------
    torch.Tensor, shape (B, K)
        The projected target distribution (rows sum to 1).
    """
    import torch

    k = support.shape[0]
    v_min, v_max = float(support[0]), float(support[-1])
    dz = (v_max - v_min) / (k - 1)
    tz = (r_t[:, None] + discount_t[:, None] * support[None, :]).clamp(v_min, v_max)
    b = (tz - v_min) / dz
    lower = b.floor().clamp(0, k - 1)
    upper = b.ceil().clamp(0, k - 1)
    w_upper = b - lower  # 0 when b sits on an atom: then lower == upper takes all the mass
    w_lower = 1.0 - w_upper
    out = torch.zeros_like(probs_t)
    out.scatter_add_(1, lower.long(), probs_t * w_lower)
    out.scatter_add_(1, upper.long(), probs_t * w_upper)
    return out


def categorical_cross_entropy(log_probs, target_probs):
    """``-sum_i m_i log p_i`` per row: C51's loss (and its replay priority), shape (B,)."""
    return -(target_probs * log_probs).sum(-1)


def quantile_midpoints(n: int):
    """``tau_hat_i = (2i + 1) / (2n)``, i = 0..n-1: the quantile levels QR-DQN regresses on."""
    import torch

    return (torch.arange(n, dtype=torch.float32) + 0.5) / n


def quantile_huber_loss(quantiles, targets, kappa: float = 1.0):
    """Quantile Huber loss of QR-DQN (Dabney et al. 2018, eq. 10), one value per row.

    With ``u_ij = T theta_j - theta_i``,
    ``rho_ij = |tau_hat_i - 1{u_ij < 0}| * L_kappa(u_ij) / kappa``,
    and the loss of a row is ``sum_i mean_j rho_ij`` (sb3-contrib's reduction).

    Parameters
    ----------
    quantiles : torch.Tensor, shape (B, N)
        Predicted quantiles ``theta_i`` of the taken action, at levels :func:`quantile_midpoints`.
    targets : torch.Tensor, shape (B, M)
        Target samples ``T theta_j = r + discount theta'_j`` (held fixed).
    kappa : float
        Huber threshold (1 in the paper).
    """
    n = quantiles.shape[-1]
    tau = quantile_midpoints(n).to(quantiles.device)
    u = targets[:, None, :] - quantiles[:, :, None]  # (B, N, M)
    weight = (tau[None, :, None] - (u.detach() < 0).float()).abs()
    return (weight * huber(u, kappa) / kappa).mean(-1).sum(-1)
