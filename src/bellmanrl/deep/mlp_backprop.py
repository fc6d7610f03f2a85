"""Plain MLPs without autograd: written-out forward and backward passes, and a compiled forward.

DQN's and PPO's fast gradient steps (:mod:`bellmanrl.deep.q_step`, :func:`bellmanrl.deep.ppo.loss_and_grads`)
run the forward pass of a plain MLP (Linear, one tanh or ReLU activation throughout, Linear)
through :func:`mlp_forward` and write the weight gradients with :func:`mlp_backward`; acting
in rollouts and in DQN's loop uses :func:`compiled_mlp`, a Numba forward pass over NumPy views
of the weights. Each is checked against autograd / torch in the tests.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import torch
from numba import njit
from torch import nn

_threshold_backward = torch.ops.aten.threshold_backward


def plain_mlp(seq: nn.Module) -> tuple[list[nn.Linear], str] | None:
    """``(linears, activation)`` if ``seq`` is Linear, act, Linear, ..., Linear with one tanh/relu
    activation throughout; None otherwise (then callers fall back to autograd)."""
    mods = list(seq)
    linears = mods[0::2]
    acts = mods[1::2]
    if not linears or len(linears) != len(acts) + 1 or not all(type(m) is nn.Linear for m in linears):
        return None
    kinds = {type(a) for a in acts}
    if kinds <= {nn.Tanh}:
        return linears, "tanh"
    if kinds == {nn.ReLU}:
        return linears, "relu"
    return None


def mlp_forward(layers: tuple[list[nn.Linear], str], x: torch.Tensor) -> tuple[torch.Tensor, list[torch.Tensor]]:
    """Output of a :func:`plain_mlp` and the input of each of its Linear layers (for :func:`mlp_backward`)."""
    linears, kind = layers
    inputs = [x]
    h = x
    for k, lin in enumerate(linears):
        h = torch.addmm(lin.bias, h, lin.weight.t())
        if k < len(linears) - 1:
            if kind == "relu":
                h = torch.relu_(h)
            elif h.shape[0] >= 128:
                # tanh(u) = 2 sigmoid(2u) - 1, in place: equal to torch.tanh within 2e-7 and over
                # twice as fast as torch's CPU tanh kernel on (256, 64) batches (slower on tiny ones)
                h = h.mul_(2.0).sigmoid_().mul_(2.0).sub_(1.0)
            else:
                h = torch.tanh_(h)
            inputs.append(h)
    return h, inputs


def _set_grad(param: torch.Tensor, value: torch.Tensor) -> None:
    """Write ``value`` into ``param.grad`` in place when it exists (a flat-buffer view), else assign it."""
    if param.grad is None:
        param.grad = value
    else:
        param.grad.copy_(value)


def mlp_backward(layers: tuple[list[nn.Linear], str], inputs: list[torch.Tensor], g: torch.Tensor) -> None:
    """Set ``.grad`` of every weight and bias from ``g = dL/d(output)`` (plain backprop).

    Layer ``y = x W^T + b``: ``dW = g^T x``, ``db = sum_batch g``, ``dx = g W``; through
    ``h = tanh(u)``: ``du = dh (1 - h^2)``; through ``relu``: ``du = dh [h > 0]`` (one fused
    kernel). Existing ``.grad`` tensors (views of a :class:`~bellmanrl.deep.flat.FlatParams`
    buffer) are written in place (``out=``), so no gradient is allocated or copied. A layer
    with few inputs (the observation layer) gets ``dW`` as ``(x^T g)^T``: the same numbers,
    in a matrix shape the BLAS runs about three times faster.
    """
    linears, kind = layers
    for k in range(len(linears) - 1, -1, -1):
        lin, x = linears[k], inputs[k]
        if lin.in_features <= 32:
            _set_grad(lin.weight, x.t().mm(g).t())
        elif lin.weight.grad is not None:
            torch.mm(g.t(), x, out=lin.weight.grad)
        else:
            lin.weight.grad = g.t().mm(x)
        if lin.bias.grad is not None:
            torch.sum(g, 0, out=lin.bias.grad)
        else:
            lin.bias.grad = g.sum(0)
        if k:
            g = g.mm(lin.weight)
            g = _threshold_backward(g, x, 0.0) if kind == "relu" else torch.addcmul(g, g, x * x, value=-1.0)


@njit(cache=True, fastmath=True, error_model="numpy")
def _mlp_rows(x, weights, biases, relu):  # pragma: no cover - compiled
    """``x -> Linear -> act -> ... -> Linear`` row by row, for the few rows of one acting step."""
    last = len(weights) - 1
    out = np.empty((x.shape[0], weights[last].shape[0]), dtype=np.float32)
    for r in range(x.shape[0]):
        h = x[r].astype(np.float32)
        for k in range(len(weights)):
            w, b = weights[k], biases[k]
            y = b.copy()
            for j in range(w.shape[0]):
                s = np.float32(0.0)
                for i in range(w.shape[1]):
                    s += w[j, i] * h[i]
                y[j] += s
            if k < last:
                if relu:
                    y = np.maximum(y, np.float32(0.0))
                else:
                    y = np.tanh(y)
            h = y
        out[r] = h
    return out


def compiled_mlp(layers: tuple[list[nn.Linear], str]) -> Callable[[np.ndarray], np.ndarray]:
    """``obs batch -> outputs`` of a :func:`plain_mlp` in compiled code, NumPy in and out (CPU).

    For acting, which needs one small forward pass per environment step: a compiled loop over
    NumPy views of the parameters costs a few microseconds against tens for a torch call, and
    since the arrays share memory with the weights it sees every optimizer step without copying.
    It also stays off the BLAS thread pools, whose spinning threads would contend with torch's.
    """
    linears, kind = layers
    weights = tuple(lin.weight.detach().numpy() for lin in linears)
    biases = tuple(lin.bias.detach().numpy() for lin in linears)
    relu = kind == "relu"

    def forward_rows(obs: np.ndarray) -> np.ndarray:
        return _mlp_rows(np.ascontiguousarray(obs, dtype=np.float32).reshape(len(obs), -1), weights, biases, relu)

    return forward_rows
