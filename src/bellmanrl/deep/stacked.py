"""K networks of one architecture side by side: stacked parameters, batched products, per-seed optimizers.

Why: on the CPU a gradient step of a 64x64 MLP is mostly per-call overhead (tens of operator
calls of a few microseconds each), so K seeds that each make their own calls pay it K times.
With the K parameter sets stacked on a leading axis, one ``torch.bmm`` does the K matrix
products of a layer, and one compiled call does the K clipped Adam (or
RMSprop) steps: the overhead is paid once and only the arithmetic grows with K.

Nothing is shared between the K networks but the calls: row ``k`` of every stacked tensor is
network ``k``'s, a batched product never mixes rows, and :class:`StackedAdam` /
:class:`StackedRMSprop` clip and step each row with its own gradient norm, learning rate and
step count. Each network stays an
ordinary ``nn.Module`` whose parameters are views into row ``k`` of one ``[K, P]`` buffer laid
out exactly as :class:`~bellmanrl.deep.flat.FlatParams` lays out one network, so its
``state_dict`` and the checkpoint of its optimizer (:meth:`StackedAdam.row`) are those of a
single-seed run.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from numba import njit
from torch import nn

from bellmanrl.deep.flat import _clip_adam_rows_kernel, adam_state, load_adam_state
from bellmanrl.errors import CheckpointError, ConfigError

_threshold_backward = torch.ops.aten.threshold_backward
_tanh_backward = torch.ops.aten.tanh_backward.grad_input  # g (1 - h^2) in one pass, written into g


class StackedParams:
    """Re-home the parameters of ``modules`` (K of one architecture) into ``data[K, P]`` and ``grad[K, P]``.

    After construction the parameters of ``modules[k]`` are views into row ``k``, in
    ``parameters()`` order (the :class:`~bellmanrl.deep.flat.FlatParams` layout of one module);
    :meth:`stacked` gives the ``[K, *shape]`` view of one parameter across the K modules.
    """

    def __init__(self, modules: list[nn.Module]):
        if not modules:
            raise ConfigError("StackedParams needs at least one module")
        per = [list(m.parameters()) for m in modules]
        shapes = [tuple(p.shape) for p in per[0]]
        if any([tuple(p.shape) for p in ps] != shapes for ps in per):
            raise ConfigError("stacked modules must have the same parameter shapes")
        self.K = len(modules)
        self.P = sum(math.prod(s) for s in shapes)
        self.data = torch.empty(self.K, self.P)
        self.grad = torch.zeros(self.K, self.P)
        self._index: dict[int, tuple[int, tuple[int, ...]]] = {}
        for k, params in enumerate(per):
            off = 0
            for p, shape in zip(params, shapes):
                n = math.prod(shape)
                self.data[k, off:off + n].copy_(p.detach().reshape(-1))
                p.data = self.data[k, off:off + n].view(shape)
                p.grad = self.grad[k, off:off + n].view(shape)
                if k == 0:
                    self._index[id(p)] = (off, shape)
                off += n

    def stacked(self, param: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(values, grads)``, each ``[K, *shape]``, of the parameter ``param`` of ``modules[0]``."""
        off, shape = self._index[id(param)]
        n = math.prod(shape)
        return (self.data[:, off:off + n].view(self.K, *shape), self.grad[:, off:off + n].view(self.K, *shape))


def stacked_mlp(params: StackedParams, layers: tuple[list[nn.Linear], str]) -> tuple[list, str]:
    """The K-stacked form of a :func:`~bellmanrl.deep.mlp_backprop.plain_mlp` of ``modules[0]``:
    ``([(W, dW, b, db), ...], activation)`` with ``W`` of shape ``[K, out, in]`` and ``b`` ``[K, out]``."""
    linears, kind = layers
    out = []
    for lin in linears:
        w, gw = params.stacked(lin.weight)
        b, gb = params.stacked(lin.bias)
        out.append((w, gw, b, gb))
    return out, kind


def stacked_forward(layers: tuple[list, str], x: torch.Tensor) -> tuple[torch.Tensor, list[torch.Tensor]]:
    """Outputs ``[K, B, out]`` of K stacked MLPs on their own inputs ``x[K, B, in]``, and each layer's input.

    ``h_k <- h_k W_k^T + b_k`` for all k in one ``bmm`` and an in-place bias add (a few percent
    faster than ``baddbmm``, whose broadcast copy of the bias into its output costs a pass of
    its own); tanh is torch's own kernel (the ``2 sigmoid(2u) - 1`` form the single-network
    path uses is slower on stacks).
    """
    lins, kind = layers
    inputs = [x]
    h = x
    last = len(lins) - 1
    for j, (w, _, b, _) in enumerate(lins):
        h = torch.bmm(h, w.transpose(1, 2)).add_(b.unsqueeze(1))
        if j < last:
            h = torch.relu_(h) if kind == "relu" else torch.tanh_(h)
            inputs.append(h)
    return h, inputs


@njit(cache=True, fastmath=True, error_model="numpy")
def _linear_rows(x, wt, b, out):  # pragma: no cover - compiled
    """``out[k, r] = x[k, r] @ wt[k] + b[k]`` row by row (``wt`` is ``W^T``: the inner loop is a
    contiguous axpy, which vectorizes)."""
    for k in range(x.shape[0]):
        for r in range(x.shape[1]):
            for j in range(wt.shape[2]):
                out[k, r, j] = b[k, j]
            for i in range(x.shape[2]):
                xi = x[k, r, i]
                for j in range(wt.shape[2]):
                    out[k, r, j] += xi * wt[k, i, j]


def stacked_acting_forward(layers: tuple[list, str]):
    """``obs [K, N, in] (float32 NumPy) -> outputs [K, N, out]`` of K stacked MLPs, for acting.

    A rollout step needs the outputs of a few rows a seed; there ``torch.bmm`` costs tens of
    microseconds a layer in per-matrix calls, while one compiled pass over the K x N rows costs
    a few (the activation stays torch's own kernel, one call for all rows). The weights are read
    (transposed) when this is called, so call it once per rollout, after the last update; the
    returned arrays are reused by the next call.
    """
    lins, kind = layers
    wts = [w.detach().transpose(1, 2).contiguous().numpy() for (w, _, _, _) in lins]
    bs = [b.detach().numpy().copy() for (_, _, b, _) in lins]
    act = torch.relu_ if kind == "relu" else torch.tanh_
    bufs: dict[tuple, list[np.ndarray]] = {}

    def forward(x: np.ndarray) -> np.ndarray:
        out = bufs.get(x.shape)
        if out is None:
            out = bufs[x.shape] = [np.empty(x.shape[:2] + (wt.shape[2],), dtype=np.float32) for wt in wts]
        h = x
        for j, (wt, b) in enumerate(zip(wts, bs)):
            _linear_rows(h, wt, b, out[j])
            if j < len(wts) - 1:
                act(torch.from_numpy(out[j]))
            h = out[j]
        return h

    return forward


def stacked_backward(layers: tuple[list, str], inputs: list[torch.Tensor], g: torch.Tensor) -> None:
    """Write the weight and bias gradients of K stacked MLPs from ``g = dL/d(output)``, ``[K, B, out]``.

    Plain backprop per network, as :func:`~bellmanrl.deep.mlp_backprop.mlp_backward`:
    ``dW = g^T x``, ``db = sum_batch g``, ``dx = g W``, through tanh ``du = dh (1 - h^2)``,
    through relu ``du = dh [h > 0]`` (each one fused kernel).
    """
    lins, kind = layers
    for j in range(len(lins) - 1, -1, -1):
        w, gw, _, gb = lins[j]
        x = inputs[j]
        if w.shape[2] <= 32:  # few inputs: (x^T g)^T, the shape the BLAS runs faster
            gw.copy_(torch.bmm(x.transpose(1, 2), g).transpose(1, 2))
        else:
            gw.copy_(torch.bmm(g.transpose(1, 2), x))
        torch.sum(g, 1, out=gb) if gb.is_contiguous() else gb.copy_(g.sum(1))
        if j:
            g = torch.bmm(g, w)
            g = _threshold_backward(g, x, 0.0) if kind == "relu" else _tanh_backward(g, x, grad_input=g)


class StackedAdam:
    """K independent Adams (each :class:`~bellmanrl.deep.flat.FlatAdam`'s update) over a :class:`StackedParams`.

    Row ``k`` has its own moments, step count ``t[k]`` and learning rate ``lr[k]``; :meth:`step`
    clips each row's gradient to its own norm and steps the rows marked active, in one compiled
    call. :meth:`row` is seed ``k``'s optimizer as a checkpoint sees it (FlatAdam's format).
    """

    def __init__(self, params: StackedParams, lr: float, betas: tuple[float, float] = (0.9, 0.999), eps: float = 1e-8):
        self.params = params
        self.betas, self.eps = (float(betas[0]), float(betas[1])), float(eps)
        self.lr = np.full(params.K, float(lr))
        self.t = np.zeros(params.K, dtype=np.float64)
        self.exp_avg = torch.zeros_like(params.data)
        self.exp_avg_sq = torch.zeros_like(params.data)
        self._arrays = (params.data.numpy(), params.grad.numpy(), self.exp_avg.numpy(), self.exp_avg_sq.numpy())

    def step(self, max_grad_norm: float, active: np.ndarray) -> None:
        """One clipped Adam step on each row where ``active`` (a bool array of K)."""
        self.t += active
        _clip_adam_rows_kernel(*self._arrays, float(max_grad_norm), self.lr, self.betas[0], self.betas[1],
                               self.eps, self.t, active)

    def row(self, k: int) -> "_AdamRow":
        """Row ``k`` with ``state_dict`` / ``load_state_dict`` in :class:`~bellmanrl.deep.flat.FlatAdam`'s format."""
        return _AdamRow(self, k)


class _AdamRow:
    """One seed's view of a :class:`StackedAdam`, for checkpoints."""

    def __init__(self, opt: StackedAdam, k: int):
        self.opt, self.k = opt, k

    def state_dict(self) -> dict:
        o, k = self.opt, self.k
        return adam_state(int(o.t[k]), o.exp_avg[k], o.exp_avg_sq[k], o.lr[k], o.betas, o.eps)

    def load_state_dict(self, state: dict) -> None:
        o, k = self.opt, self.k
        o.t[k] = load_adam_state(state, o.exp_avg[k], o.exp_avg_sq[k])


@njit(cache=True, fastmath=True, error_model="numpy")
def _clip_rmsprop_rows_kernel(p, g, v, max_norm, lr, alpha, eps, active):  # pragma: no cover - compiled
    """Per active row ``k``: clip ``g[k]`` to norm ``max_norm`` (``clip_grad_norm_``'s coefficient),
    then ``v <- alpha v + (1 - alpha) g^2``, ``p <- p - lr[k] g / (sqrt(v) + eps)`` (torch's RMSprop)."""
    fa, fc, fe = np.float32(alpha), np.float32(1.0 - alpha), np.float32(eps)
    for k in range(p.shape[0]):
        if not active[k]:
            continue
        s = np.float32(0.0)
        for i in range(g.shape[1]):
            s += g[k, i] * g[k, i]
        cf = np.float32(min(max_norm / (math.sqrt(s) + 1e-6), 1.0))
        flr = np.float32(lr[k])
        for i in range(p.shape[1]):
            gi = g[k, i] * cf
            vi = fa * v[k, i] + fc * gi * gi
            v[k, i] = vi
            p[k, i] -= flr * gi / (np.sqrt(vi) + fe)


class StackedRMSprop:
    """K independent RMSprops (``torch.optim.RMSprop`` without momentum, not centered) over a :class:`StackedParams`.

    Like :class:`StackedAdam`: row ``k`` has its own square averages and learning rate; :meth:`step`
    clips each active row to its own gradient norm and steps it, in one compiled call. Seed
    ``k``'s checkpoint is that of a ``torch.optim.RMSprop`` over its module (:meth:`row`), so a
    single-seed run reads it.
    """

    def __init__(self, params: StackedParams, lr: float, alpha: float = 0.99, eps: float = 1e-8):
        self.params = params
        self.alpha, self.eps = float(alpha), float(eps)
        self.lr = np.full(params.K, float(lr))
        self.t = np.zeros(params.K, dtype=np.int64)
        self.square_avg = torch.zeros_like(params.data)
        self._arrays = (params.data.numpy(), params.grad.numpy(), self.square_avg.numpy())

    def step(self, max_grad_norm: float, active: np.ndarray) -> None:
        """One clipped RMSprop step on each row where ``active``."""
        self.t += active
        _clip_rmsprop_rows_kernel(*self._arrays, float(max_grad_norm), self.lr, self.alpha, self.eps, active)

    def row(self, k: int, torch_opt: torch.optim.RMSprop) -> "_RMSpropRow":
        """Row ``k`` as ``torch_opt`` (an RMSprop over module ``k``'s parameters, used for its state format)."""
        return _RMSpropRow(self, k, torch_opt)


class _RMSpropRow:
    """One seed's view of a :class:`StackedRMSprop`, reading and writing ``torch.optim.RMSprop`` states."""

    def __init__(self, opt: StackedRMSprop, k: int, torch_opt: torch.optim.Optimizer):
        self.opt, self.k, self.torch_opt = opt, k, torch_opt
        self.params = torch_opt.param_groups[0]["params"]

    def _views(self):
        off = 0
        for p in self.params:
            n = p.numel()
            yield p, self.opt.square_avg[self.k, off:off + n].view_as(p)
            off += n

    def state_dict(self) -> dict:
        o, k = self.opt, self.k
        for g in self.torch_opt.param_groups:
            g["lr"] = float(o.lr[k])
        for p, sq in self._views():
            self.torch_opt.state[p] = {"step": torch.tensor(float(o.t[k])), "square_avg": sq.clone()}
        return self.torch_opt.state_dict()

    def load_state_dict(self, state: dict) -> None:
        try:
            self.torch_opt.load_state_dict(state)
            steps = set()
            for p, sq in self._views():
                st = self.torch_opt.state[p]
                sq.copy_(st["square_avg"])
                steps.add(int(st["step"]))
        except (KeyError, ValueError, RuntimeError, TypeError) as exc:
            raise CheckpointError(f"optimizer state in the checkpoint does not fit this network: {exc}") from exc
        self.opt.t[self.k] = max(steps) if steps else 0
