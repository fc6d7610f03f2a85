"""K plain MLPs of one shape in one stacked parameter tensor: batched forward, backward and Adam.

Why: training K seeds together costs K times the arithmetic of one seed but, done with
batched matrix products (``torch.baddbmm`` / ``torch.bmm`` over a leading seed axis), only
one seed's count of calls. Every seed keeps its own parameters, gradients and Adam moments --
row ``k`` of :attr:`StackedMLP.data` is exactly the flat parameter vector of seed ``k``'s
network in ``module.parameters()`` order (:class:`bellmanrl.deep.flat.FlatParams`'s layout), so
a seed's row is a single run's network and optimizer state, read and written without
conversion. Only the arithmetic is shared.

Layer ``y = x W^T + b`` for all seeds at once: ``Y[k] = X[k] W[k]^T + b[k]`` with ``X`` of shape
``(K, rows, in)``; backprop per seed as in :func:`bellmanrl.deep.mlp_backprop.mlp_backward`
(``dW[k] = G[k]^T X[k]``, ``db[k] = sum_rows G[k]``, ``dX[k] = G[k] W[k]``). The gradient-norm
clip and Adam of each row are :func:`bellmanrl.deep.flat._clip_adam_kernel`, run row by row in one
compiled call (:class:`StackedAdam`), so each seed is clipped by its own gradient norm.
"""

from __future__ import annotations

import numpy as np
import torch
from numba import njit
from torch import nn

from bellmanrl.deep.flat import _clip_adam_kernel
from bellmanrl.deep.mlp_backprop import plain_mlp
from bellmanrl.errors import CheckpointError, ConfigError

_threshold_backward = torch.ops.aten.threshold_backward


class StackedMLP:
    """The parameters of K plain MLPs (:func:`~bellmanrl.deep.mlp_backprop.plain_mlp`) as one ``(K, P)`` tensor.

    Parameters
    ----------
    nets
        K modules of one architecture (Linear, one relu/tanh activation throughout, Linear);
        their current weights are copied in, row ``k`` from ``nets[k]``.
    grad
        Allocate the ``(K, P)`` gradient buffer (False for target networks).
    """

    def __init__(self, nets: list[nn.Module], grad: bool = True):
        layers = [plain_mlp(n) for n in nets]
        if not nets or any(lay is None for lay in layers):
            raise ConfigError("StackedMLP needs plain MLPs (Linear, relu/tanh, ..., Linear)")
        self.kind = layers[0][1]
        shapes = [(lin.out_features, lin.in_features) for lin in layers[0][0]]
        if any([(lin.out_features, lin.in_features) for lin in lay[0]] != shapes or lay[1] != self.kind
               for lay in layers):
            raise ConfigError("StackedMLP needs K networks of one architecture")
        self.k, self.shapes = len(nets), shapes
        self.n_params = sum(o * i + o for o, i in shapes)
        self.data = torch.empty(self.k, self.n_params)
        for k, net in enumerate(nets):
            self.data[k] = torch.cat([p.detach().reshape(-1) for p in net.parameters()])
        self.grad = torch.zeros_like(self.data) if grad else None
        self.weights, self.biases = self._views(self.data)
        self.dweights, self.dbiases = self._views(self.grad) if grad else ([], [])

    def _views(self, flat: torch.Tensor) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        """Per layer, ``(K, out, in)`` weight and ``(K, out)`` bias views into ``flat``."""
        ws, bs, off = [], [], 0
        for o, i in self.shapes:
            ws.append(flat[:, off:off + o * i].view(self.k, o, i))
            off += o * i
            bs.append(flat[:, off:off + o])
            off += o
        return ws, bs

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, list[torch.Tensor]]:
        """Outputs ``(K, rows, out)`` of every seed's network on its own rows ``x`` ``(K, rows, in)``,
        and the input of each layer (for :meth:`backward`)."""
        inputs = [x]
        h = x
        last = len(self.shapes) - 1
        for j, (w, b) in enumerate(zip(self.weights, self.biases)):
            h = torch.baddbmm(b.unsqueeze(1), h, w.transpose(1, 2))
            if j < last:
                h = torch.relu_(h) if self.kind == "relu" else torch.tanh_(h)
                inputs.append(h)
        return h, inputs

    def backward(self, inputs: list[torch.Tensor], g: torch.Tensor) -> None:
        """Write every seed's weight and bias gradients into :attr:`grad` from ``g = dL/d(output)``, ``(K, rows, out)``."""
        for j in range(len(self.shapes) - 1, -1, -1):
            x = inputs[j]
            self.dweights[j].copy_(torch.bmm(g.transpose(1, 2), x))
            self.dbiases[j].copy_(g.sum(1))
            if j:
                g = torch.bmm(g, self.weights[j])
                g = _threshold_backward(g, x, 0.0) if self.kind == "relu" else torch.addcmul(g, g, x * x, value=-1.0)

    def row_state_dict(self, k: int, module: nn.Module) -> dict:
        """Seed ``k``'s parameters as ``module``'s ``state_dict`` (``module`` has the stacked architecture)."""
        out, off = {}, 0
        for name, p in module.named_parameters():
            n = p.numel()
            out[name] = self.data[k, off:off + n].reshape(p.shape).clone()
            off += n
        for name, buf in module.named_buffers():
            out[name] = buf.clone()
        return out

    def load_row(self, k: int, state: dict, module: nn.Module) -> None:
        """Load a ``state_dict`` of ``module``'s architecture into row ``k``."""
        module.load_state_dict(state)
        self.data[k] = torch.cat([p.detach().reshape(-1) for p in module.parameters()])


@njit(cache=True, fastmath=True, error_model="numpy")
def _clip_adam_rows(p, g, m, v, active, max_norm, lr, b1, b2, eps, t):  # pragma: no cover - compiled
    """:func:`~bellmanrl.deep.flat._clip_adam_kernel` on every active row (its own clip, its own step count ``t[k]``)."""
    for k in range(p.shape[0]):
        if active[k]:
            t[k] += 1.0
            _clip_adam_kernel(p[k], g[k], m[k], v[k], max_norm, lr, b1, b2, eps, t[k])


class StackedAdam:
    """Adam with gradient-norm clipping for each row of a :class:`StackedMLP`: K independent optimizers.

    Row ``k`` holds exactly the moments and step count a :class:`~bellmanrl.deep.flat.FlatAdam` of
    seed ``k`` would hold, and :meth:`row_state_dict` / :meth:`load_row` read and write that
    optimizer's checkpoint format, so a seed trained here resumes alone and vice versa.
    """

    def __init__(self, net: StackedMLP, lr: float, betas: tuple[float, float] = (0.9, 0.999), eps: float = 1e-8):
        self.net = net
        self.lr, self.betas, self.eps = float(lr), (float(betas[0]), float(betas[1])), float(eps)
        self.exp_avg = torch.zeros_like(net.data)
        self.exp_avg_sq = torch.zeros_like(net.data)
        self.t = np.zeros(net.k, dtype=np.float64)
        self.active = np.ones(net.k, dtype=np.bool_)
        self._arrays = (net.data.numpy(), net.grad.numpy(), self.exp_avg.numpy(), self.exp_avg_sq.numpy())

    def step(self, max_grad_norm: float = 0.0) -> None:
        """Clip each active row's gradient to ``max_grad_norm`` (<= 0: no clip), then its Adam step."""
        b1, b2 = self.betas
        _clip_adam_rows(*self._arrays, self.active, float(max_grad_norm), self.lr, b1, b2, self.eps, self.t)

    def row_state_dict(self, k: int) -> dict:
        """Seed ``k``'s optimizer in :meth:`bellmanrl.deep.flat.FlatAdam.state_dict`'s format."""
        return {"kind": "flat-adam", "step": int(self.t[k]), "exp_avg": self.exp_avg[k].clone(),
                "exp_avg_sq": self.exp_avg_sq[k].clone(), "lr": self.lr, "betas": list(self.betas), "eps": self.eps}

    def load_row(self, k: int, state: dict) -> None:
        """Restore seed ``k`` from a :class:`~bellmanrl.deep.flat.FlatAdam` state; a misfit raises CheckpointError."""
        try:
            if state.get("kind") != "flat-adam" or tuple(state["exp_avg"].shape) != (self.net.n_params,):
                raise CheckpointError("optimizer state in the checkpoint does not fit this network")
            self.exp_avg[k] = state["exp_avg"]
            self.exp_avg_sq[k] = state["exp_avg_sq"]
            self.t[k] = float(state["step"])
        except (KeyError, AttributeError, TypeError) as exc:
            raise CheckpointError(f"optimizer state in the checkpoint is malformed: {exc}") from exc
