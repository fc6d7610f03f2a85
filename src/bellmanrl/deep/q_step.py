"""The DQN gradient step written out for a plain MLP Q network (no autograd graph).

DQN's loss on a minibatch is ``L = mean_i l(Q(s_i, a_i) - y_i)`` with ``l`` the Huber loss
(delta 1) or the square, and ``y`` held fixed (it comes from the target network). Its gradient
with respect to the network output is zero except in the taken action's column:

    dL/dQ(s_i, a) = [a = a_i] * w_i * l'(td_i) / B,   l'(x) = clip(x, -1, 1)  (Huber) or 2x (square)

(``w_i`` are importance weights of prioritized replay, 1 otherwise). From there the chain
rule through ``Linear -> ReLU/tanh -> ... -> Linear`` is the textbook backprop of
backprop, with every weight gradient written straight into the flat gradient buffer of
:class:`~bellmanrl.deep.flat.FlatParams` (``out=`` for the large products, compiled kernels
for the output layer, the activations and the observation layer); clip plus Adam are one
compiled kernel as well. Against
``loss.backward()`` plus ``torch.optim.Adam`` this removes graph building, per-tensor
optimizer bookkeeping and most temporary tensors: about twice as fast a step for the
256-256 networks of rl-baselines3-zoo. ``tests/test_deep_fast_paths.py`` checks the gradients
and the updated weights against autograd and ``torch.optim.Adam``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from numba import njit
from torch import nn

from bellmanrl.deep.flat import FlatAdam, FlatParams
from bellmanrl.deep.mlp_backprop import mlp_forward as forward
from bellmanrl.deep.mlp_backprop import plain_mlp
from bellmanrl.errors import ConfigError


@dataclass(frozen=True)
class Loss:
    """A loss a Q learner may train on, and whether :class:`QStep` has its gradient written out."""

    name: str
    """The ``loss`` value in a Config."""
    written_out: bool
    """True when :class:`QStep`'s kernel computes exactly this loss's gradient."""
    what: str
    """One line for messages and docs."""


#: Every loss of the Q-learning family. The written-out step is chosen by the loss it implements
#: (the scalar TD loss on one action's Q value), so a new loss (distributional cross-entropy,
#: quantile Huber) can never silently receive the scalar Huber gradient: it is declared here
#: with ``written_out=False`` and :class:`QStep` refuses it.
LOSSES: dict[str, Loss] = {
    "huber": Loss("huber", True, "Huber (smooth L1, delta 1) on the scalar TD error"),
    "mse": Loss("mse", True, "squared scalar TD error"),
    "categorical": Loss("categorical", False, "cross-entropy to the projected categorical target (C51)"),
    "quantile_huber": Loss("quantile_huber", False, "quantile Huber loss between quantile sets (QR-DQN)"),
}


def has_written_out_gradient(loss: str) -> bool:
    """Whether :class:`QStep` implements the gradient of ``loss`` (a :data:`LOSSES` name)."""
    if loss not in LOSSES:
        raise ConfigError(f"unknown loss {loss!r}; known: {', '.join(LOSSES)}")
    return LOSSES[loss].written_out


def mlp_layers(q: nn.Module) -> tuple[list[nn.Linear], str] | None:
    """``(linears, activation)`` of a :class:`~bellmanrl.deep.networks.QNetwork` whose body is a
    plain relu/tanh MLP with the Q values as its last layer (no dueling head, no CNN, flat
    observations); None when the written-out step does not apply."""
    if not isinstance(getattr(q, "head", None), nn.Identity) or getattr(q, "flat", True):
        return None
    return plain_mlp(q.body)


@njit(cache=True, fastmath=True, error_model="numpy")
def _head_backward(h, w, b, actions, target, weights, huber, inv_n, relu,
                   td_out, dw, db, g, db_prev):  # pragma: no cover - compiled
    """The output layer, the loss and their gradient in one pass over the minibatch.

    ``h`` is the last hidden activation (B, H), ``w, b`` the output layer (A, H), (A,). Only
    the taken action's Q value is needed: ``td_i = b[a_i] + w[a_i] . h_i - y_i``, written to
    ``td_out``; ``d_i = w_i l'(td_i) / B``. Then ``dW[a_i] += d_i h_i``, ``db[a_i] += d_i``, and
    the gradient at the last hidden layer's pre-activation, ``g_i = d_i w[a_i] * act'(h_i)``,
    goes to ``g`` with its column sums (that layer's bias gradient) in ``db_prev``.
    """
    n, width = h.shape
    dw[:, :] = 0.0
    db[:] = 0.0
    db_prev[:] = 0.0
    for i in range(n):
        ai = actions[i]
        q = b[ai]
        for j in range(width):
            q += w[ai, j] * h[i, j]
        td = q - target[i]
        td_out[i] = td
        if huber:
            d = min(max(td, np.float32(-1.0)), np.float32(1.0)) * inv_n
        else:
            d = np.float32(2.0) * td * inv_n
        d *= weights[i]
        db[ai] += d
        for j in range(width):
            hij = h[i, j]
            dw[ai, j] += d * hij
            gj = d * w[ai, j]
            if relu:
                gj = gj if hij > 0.0 else np.float32(0.0)
            else:
                gj *= np.float32(1.0) - hij * hij
            g[i, j] = gj
            db_prev[j] += gj


@njit(cache=True, fastmath=True, error_model="numpy")
def _mask_backward(g, h, relu, db):  # pragma: no cover - compiled
    """``g <- g * act'(h)`` in place (the gradient at a hidden layer's pre-activation) and ``db = sum_i g_i``."""
    n, width = g.shape
    db[:] = 0.0
    for i in range(n):
        for j in range(width):
            hij = h[i, j]
            if relu:
                gij = g[i, j] if hij > 0.0 else np.float32(0.0)
            else:
                gij = g[i, j] * (np.float32(1.0) - hij * hij)
            g[i, j] = gij
            db[j] += gij


@njit(cache=True, fastmath=True, error_model="numpy")
def _outer_sum(g, x, dw):  # pragma: no cover - compiled
    """``dw = g^T x`` for a layer with few inputs (the observation layer): (H, B) by (B, in).

    Accumulated as ``(x^T g)`` rows, whose inner loop runs along the contiguous width.
    """
    n, width = g.shape
    k = x.shape[1]
    acc = np.zeros((k, width), dtype=np.float32)
    for i in range(n):
        for c in range(k):
            xic = x[i, c]
            for j in range(width):
                acc[c, j] += xic * g[i, j]
    for j in range(width):
        for c in range(k):
            dw[j, c] = acc[c, j]


class QStep:
    """Gradient steps of DQN's TD loss on ``q`` (a plain MLP QNetwork), each followed by clip and Adam.

    The hidden layers run in torch (their products with 256x256 matrices are the arithmetic
    that matters, and torch's BLAS runs them at the core's peak); the output layer, the loss and
    its gradient, each activation's derivative with its bias gradient, and the observation
    layer's weight gradient run in small compiled kernels over NumPy views of preallocated
    buffers, so a step is a handful of calls rather than some thirty tensor operations.
    ``tests/test_deep_fast_paths.py`` checks the gradient against autograd.

    Parameters
    ----------
    q, flat, opt
        The online network, its :class:`FlatParams` and :class:`FlatAdam`.
    loss
        A :data:`LOSSES` name whose gradient is written out here (``huber`` or ``mse``);
        any other loss raises :class:`~bellmanrl.errors.ConfigError`.
    max_grad_norm
        Global gradient-norm clip (<= 0: none).
    batch_size
        Rows of every minibatch (the buffers are preallocated for it).
    """

    def __init__(self, q: nn.Module, flat: FlatParams, opt: FlatAdam, loss: str, max_grad_norm: float,
                 batch_size: int):
        if not has_written_out_gradient(loss):
            raise ConfigError(f"the written-out Q step implements the scalar TD losses only, not {loss!r} "
                              f"({LOSSES[loss].what}); train it by autograd")
        huber = loss == "huber"
        layers = mlp_layers(q)
        if layers is None:
            raise ValueError("QStep needs a plain MLP Q network (no dueling head, no CNN)")
        self.layers, self.flat, self.opt = layers, flat, opt
        self.huber, self.max_grad_norm = huber, float(max_grad_norm)
        linears, kind = layers
        self.relu = kind == "relu"
        self.n = int(batch_size)
        self.inv_n = np.float32(1.0 / self.n)
        # per hidden layer j: activation buffer (B, out_j) and its gradient buffer
        self.acts = [torch.empty(self.n, lin.out_features) for lin in linears[:-1]]
        self.grads = [torch.empty(self.n, lin.out_features) for lin in linears[:-1]]
        self.acts_np = [t.numpy() for t in self.acts]
        self.grads_np = [t.numpy() for t in self.grads]
        self.w_np = [lin.weight.detach().numpy() for lin in linears]
        self.b_np = [lin.bias.detach().numpy() for lin in linears]
        self.dw_np = [lin.weight.grad.numpy() for lin in linears]
        self.db_np = [lin.bias.grad.numpy() for lin in linears]
        self.ones = np.ones(self.n, dtype=np.float32)

    def q_values(self, x: torch.Tensor) -> torch.Tensor:
        """Q values of a batch (no gradient kept)."""
        return forward(self.layers, x)[0]

    def __call__(self, obs: torch.Tensor, actions: np.ndarray, target: np.ndarray, td_out: np.ndarray,
                 weights: np.ndarray | None = None) -> None:
        """One step on a minibatch of ``batch_size`` rows; the TD errors ``Q(s,a) - y`` land in ``td_out``.

        ``obs`` is a (B, obs_dim) float32 tensor; ``actions`` (int64), ``target``, ``td_out`` and
        ``weights`` (importance weights, or None) are NumPy arrays of shape (B,). Call under
        ``torch.no_grad()``.
        """
        linears, _ = self.layers
        last = len(linears) - 1
        h = obs
        for j in range(last):  # hidden layers, into the preallocated activation buffers
            lin = linears[j]
            torch.addmm(lin.bias, h, lin.weight.t(), out=self.acts[j])
            h = self.acts[j].relu_() if self.relu else self.acts[j].tanh_()
        j = last - 1
        _head_backward(self.acts_np[j], self.w_np[last], self.b_np[last], actions, target,
                       self.ones if weights is None else weights, self.huber, self.inv_n, self.relu,
                       td_out, self.dw_np[last], self.db_np[last], self.grads_np[j], self.db_np[j])
        while True:  # self.grads[j] holds dL/du_j (pre-activation of layer j) and db_j is done
            lin = linears[j]
            if j == 0:
                x = obs.numpy()
                if lin.in_features <= 32:
                    _outer_sum(self.grads_np[0], x, self.dw_np[0])
                else:
                    torch.mm(self.grads[0].t(), obs, out=lin.weight.grad)
                break
            torch.mm(self.grads[j].t(), self.acts[j - 1], out=lin.weight.grad)
            torch.mm(self.grads[j], lin.weight, out=self.grads[j - 1])
            _mask_backward(self.grads_np[j - 1], self.acts_np[j - 1], self.relu, self.db_np[j - 1])
            j -= 1
        self.opt.step(self.max_grad_norm)


def td_loss(td: torch.Tensor, huber: bool, weights: torch.Tensor | None = None) -> torch.Tensor:
    """Mean loss over the last axis of TD errors ``td`` (Huber with delta 1, or squared)."""
    a = td.abs()
    per = torch.where(a < 1.0, 0.5 * td * td, a - 0.5) if huber else td * td
    if weights is not None:
        per = per * weights
    return per.mean(-1)


def q_values_in_chunks(layers: tuple[list[nn.Linear], str], x: torch.Tensor, chunk: int = 1024) -> torch.Tensor:
    """Q values of a large batch (a training phase's next observations), ``chunk`` rows at a time.

    Chunks keep each layer's activations in cache (a 1024 x 256 float32 block is 1 MiB) and
    the activations are computed in place: about 1.5x faster than one pass of the module on
    8192 rows.
    """
    n = x.shape[0]
    out = torch.empty(n, layers[0][-1].out_features, dtype=x.dtype, device=x.device)
    for i in range(0, n, chunk):
        out[i:i + chunk] = forward(layers, x[i:i + chunk])[0]
    return out
