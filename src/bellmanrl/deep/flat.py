"""One flat buffer for all of a network's parameters, one for their gradients, and Adam on them.

Why: a small network (CartPole's 4-256-256-2 Q net has six tensors) spends more time in the
per-tensor bookkeeping of an optimizer step, a gradient-norm clip and a target-network copy
than in their arithmetic. With every parameter a view into one contiguous tensor, each of
those is one operation on one tensor:

* clip plus Adam: one compiled kernel on the flat arrays (:class:`FlatAdam`, the same
  arithmetic as ``clip_grad_norm_`` followed by ``torch.optim.Adam``);
* target update: ``target.data.copy_(online.data)`` or one ``lerp_`` (Polyak averaging).

The module keeps working as usual: its parameters are the views, so ``forward``, autograd
(which accumulates into the existing ``.grad`` views in place), ``state_dict`` and
``load_state_dict`` (which copies into the views) are unchanged.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from numba import njit
from torch import nn

from bellmanrl.errors import CheckpointError


class FlatParams:
    """Re-home every parameter of ``module`` into one flat ``data`` tensor and its gradient into ``grad``.

    After construction ``p.data`` and ``p.grad`` of each parameter are views into ``data`` and
    ``grad``, in ``module.parameters()`` order. ``grad`` starts at zero; ``grad=False`` (a
    target network, never differentiated) leaves it None.
    """

    def __init__(self, module: nn.Module, grad: bool = True):
        self.params = list(module.parameters())
        n = sum(p.numel() for p in self.params)
        like = self.params[0]
        self.data = torch.empty(n, dtype=like.dtype, device=like.device)
        self.grad = torch.zeros(n, dtype=like.dtype, device=like.device) if grad else None
        off = 0
        for p in self.params:
            k = p.numel()
            self.data[off:off + k].copy_(p.detach().reshape(-1))
            p.data = self.data[off:off + k].view_as(p)
            if grad:
                p.grad = self.grad[off:off + k].view_as(p)
            off += k

    def mark_changed(self) -> None:
        """Advance each parameter's version counter after ``data`` was written in place.

        A parameter re-homed by ``p.data = view`` keeps its own counter, so writes to ``data``
        (a compiled kernel through NumPy, a target copy) are invisible to it: this tells torch,
        as an in-place op on the parameter would, for autograd's saved-tensor check and for
        caches keyed on versions (:class:`~bellmanrl.deep.networks.NoisyLinear`'s weights).
        """
        torch.autograd.graph.increment_version(self.params)

    def numpy_views(self) -> list[np.ndarray]:
        """NumPy arrays sharing memory with each parameter (CPU only): they see every update."""
        return [p.detach().numpy() for p in self.params]


def online_and_target(net: nn.Module, build_target, separate: bool) -> tuple[FlatParams, nn.Module, FlatParams]:
    """``(flat, target, flat_target)`` of a value learner: ``net``'s flat parameters and a frozen
    copy made by ``build_target()`` loaded with ``net``'s weights -- or, when not ``separate``
    (``target_update_interval = 0``), ``net`` itself, the online network as its own target."""
    flat = FlatParams(net)
    if not separate:
        return flat, net, flat
    target = build_target()
    target.load_state_dict(net.state_dict())
    target.requires_grad_(False)
    return flat, target, FlatParams(target, grad=False)


def update_target(target: FlatParams, online: FlatParams, tau: float) -> None:
    """Copy ``online`` into ``target`` (``tau >= 1``) or move it by Polyak averaging,
    ``theta' <- tau theta + (1 - tau) theta'``: one operation on one flat tensor."""
    if tau >= 1.0:
        target.data.copy_(online.data)
    else:
        target.data.lerp_(online.data, tau)
    target.mark_changed()


def clip_grad_norm_flat(grad: torch.Tensor, max_norm: float) -> torch.Tensor:
    """Scale ``grad`` in place so that its L2 norm is at most ``max_norm``; return the norm before.

    The coefficient is ``torch.nn.utils.clip_grad_norm_``'s: ``max_norm / (norm + 1e-6)``
    clamped at 1.
    """
    norm = torch.linalg.vector_norm(grad)
    grad.mul_((max_norm / (norm + 1e-6)).clamp_(max=1.0))
    return norm


@njit(cache=True, fastmath=True, error_model="numpy")
def _clip_adam_kernel(p, g, m, v, max_norm, lr, b1, b2, eps, t):  # pragma: no cover - compiled
    """Clip (as :func:`clip_grad_norm_flat`) then one Adam step, in two passes over flat arrays.

    ``error_model="numpy"`` drops the division-by-zero checks, which is what lets LLVM
    vectorize the update loop (about 7x faster than with them; eps > 0 keeps the divisor
    positive anyway).
    """
    coef = 1.0
    if max_norm > 0.0:
        s = np.float32(0.0)
        for i in range(g.size):
            s += g[i] * g[i]
        coef = min(max_norm / (math.sqrt(s) + 1e-6), 1.0)
    cf = np.float32(coef)
    fb1, fb2 = np.float32(b1), np.float32(b2)
    c1, c2 = np.float32(1.0 - b1), np.float32(1.0 - b2)
    step_size = np.float32(lr / (1.0 - b1 ** t))
    inv_bc2 = np.float32(1.0 / math.sqrt(1.0 - b2 ** t))
    fe = np.float32(eps)
    for i in range(p.size):
        gi = g[i] * cf
        mi = fb1 * m[i] + c1 * gi
        vi = fb2 * v[i] + c2 * gi * gi
        m[i] = mi
        v[i] = vi
        p[i] -= step_size * mi / (np.sqrt(vi) * inv_bc2 + fe)


@njit(cache=True, fastmath=True, error_model="numpy")
def _clip_adam_rows_kernel(p, g, m, v, max_norm, lr, b1, b2, eps, t, active):  # pragma: no cover - compiled
    """:func:`_clip_adam_kernel` on every row ``k`` of ``[K, P]`` arrays where ``active[k]``:
    K independent clipped Adam steps (one per seed, its own norm, rate and step count) in one call."""
    for k in range(p.shape[0]):
        if active[k]:
            _clip_adam_kernel(p[k], g[k], m[k], v[k], max_norm, lr[k], b1, b2, eps, t[k])


def adam_state(t: int, exp_avg: torch.Tensor, exp_avg_sq: torch.Tensor, lr: float, betas, eps: float) -> dict:
    """:class:`FlatAdam`'s checkpoint format: moments (copied) and step count as plain tensors and numbers."""
    return {"kind": "flat-adam", "step": int(t), "exp_avg": exp_avg.clone(), "exp_avg_sq": exp_avg_sq.clone(),
            "lr": float(lr), "betas": [float(b) for b in betas], "eps": float(eps)}


def load_adam_state(state: dict, exp_avg: torch.Tensor, exp_avg_sq: torch.Tensor) -> int:
    """Copy the moments of an :func:`adam_state` into ``exp_avg`` / ``exp_avg_sq``; return its step count.

    A state for other parameters, or a malformed one, raises :class:`CheckpointError`.
    """
    try:
        if state.get("kind") != "flat-adam" or state["exp_avg"].shape != exp_avg.shape:
            raise CheckpointError("optimizer state in the checkpoint does not fit this network")
        exp_avg.copy_(state["exp_avg"])
        exp_avg_sq.copy_(state["exp_avg_sq"])
        return int(state["step"])
    except (KeyError, AttributeError, TypeError) as exc:
        raise CheckpointError(f"optimizer state in the checkpoint is malformed: {exc}") from exc


class FlatAdam:
    """Adam (Kingma & Ba 2015) over a :class:`FlatParams`: ``torch.optim.Adam``'s update.

    ``m <- b1 m + (1-b1) g``, ``v <- b2 v + (1-b2) g^2``,
    ``theta <- theta - lr/(1-b1^t) * m / (sqrt(v)/sqrt(1-b2^t) + eps)``.
    :meth:`step` optionally clips the gradient norm first. On CPU both run in one compiled
    pass pair over the flat arrays (a Numba kernel, about 3x faster than torch's fused Adam
    kernel on 67k parameters, the same numbers to float32 rounding); elsewhere torch's
    in-place operations do it.
    """

    def __init__(self, flat: FlatParams, lr: float, betas: tuple[float, float] = (0.9, 0.999), eps: float = 1e-8):
        self.flat = flat
        self.lr, self.betas, self.eps = float(lr), (float(betas[0]), float(betas[1])), float(eps)
        self.exp_avg = torch.zeros_like(flat.data)
        self.exp_avg_sq = torch.zeros_like(flat.data)
        self.t = 0
        cpu = flat.data.device.type == "cpu" and flat.data.dtype == torch.float32
        self._arrays = (flat.data.numpy(), flat.grad.numpy(), self.exp_avg.numpy(), self.exp_avg_sq.numpy()) if cpu else None

    def step(self, max_grad_norm: float = 0.0) -> None:
        """Clip ``flat.grad`` to ``max_grad_norm`` (<= 0: no clipping), then one Adam step."""
        b1, b2 = self.betas
        self.t += 1
        if self._arrays is not None:
            _clip_adam_kernel(*self._arrays, float(max_grad_norm), self.lr, b1, b2, self.eps, float(self.t))
            self.flat.mark_changed()  # written through NumPy, unseen by torch
            return
        g = self.flat.grad
        if max_grad_norm > 0:
            clip_grad_norm_flat(g, max_grad_norm)
        self.exp_avg.lerp_(g, 1.0 - b1)
        self.exp_avg_sq.mul_(b2).addcmul_(g, g, value=1.0 - b2)
        denom = (self.exp_avg_sq.sqrt() / math.sqrt(1.0 - b2 ** self.t)).add_(self.eps)
        self.flat.data.addcdiv_(self.exp_avg, denom, value=-self.lr / (1.0 - b1 ** self.t))
        self.flat.mark_changed()

    def state_dict(self) -> dict:
        """Moments and step count as plain tensors (weights-only loadable)."""
        return adam_state(self.t, self.exp_avg, self.exp_avg_sq, self.lr, self.betas, self.eps)

    def load_state_dict(self, state: dict) -> None:
        """Restore what :meth:`state_dict` saved; a state for other parameters raises CheckpointError."""
        self.t = load_adam_state(state, self.exp_avg, self.exp_avg_sq)
