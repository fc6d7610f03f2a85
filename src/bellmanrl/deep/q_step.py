"""The DQN gradient step written out for a plain MLP Q network (no autograd graph).

DQN's loss on a minibatch is ``L = mean_i l(Q(s_i, a_i) - y_i)`` with ``l`` the Huber loss
(delta 1) or the square, and ``y`` held fixed (it comes from the target network). Its gradient
with respect to the network output is zero except in the taken action's column:

    dL/dQ(s_i, a) = [a = a_i] * w_i * l'(td_i) / B,   l'(x) = clip(x, -1, 1)  (Huber) or 2x (square)

(``w_i`` are importance weights of prioritized replay, 1 otherwise). From there the chain
rule through ``Linear -> ReLU/tanh -> ... -> Linear`` is the textbook backprop of
:func:`bellmanrl.deep.policies.mlp_backward`, which writes the weight gradients straight
into the flat gradient buffer of :class:`~bellmanrl.deep.flat.FlatParams` (``out=``); clip plus
Adam are one compiled kernel. Against
``loss.backward()`` plus ``torch.optim.Adam`` this removes graph building, per-tensor
optimizer bookkeeping and most temporary tensors: about twice as fast a step for the
256-256 networks of rl-baselines3-zoo. ``tests/test_deep_q_step.py`` checks the gradients
and the updated weights against autograd and ``torch.optim.Adam``.
"""

from __future__ import annotations

import torch
from torch import nn

from bellmanrl.deep.flat import FlatAdam, FlatParams
from bellmanrl.deep.policies import mlp_backward as backward
from bellmanrl.deep.policies import mlp_forward as forward
from bellmanrl.deep.policies import plain_mlp


def mlp_layers(q: nn.Module) -> tuple[list[nn.Linear], str] | None:
    """``(linears, activation)`` of a :class:`~bellmanrl.deep.networks.QNetwork` whose body is a
    plain relu/tanh MLP with the Q values as its last layer (no dueling head, no CNN, flat
    observations); None when the written-out step does not apply."""
    if not isinstance(getattr(q, "head", None), nn.Identity) or getattr(q, "flat", True):
        return None
    return plain_mlp(q.body)


class QStep:
    """Gradient steps of DQN's TD loss on ``q`` (a plain MLP QNetwork), each followed by clip and Adam.

    Parameters
    ----------
    q, flat, opt
        The online network, its :class:`FlatParams` and :class:`FlatAdam`.
    huber
        Huber (smooth L1, delta 1) loss if true, else the squared error.
    max_grad_norm
        Global gradient-norm clip (<= 0: none).
    """

    def __init__(self, q: nn.Module, flat: FlatParams, opt: FlatAdam, huber: bool, max_grad_norm: float):
        layers = mlp_layers(q)
        if layers is None:
            raise ValueError("QStep needs a plain MLP Q network (no dueling head, no CNN)")
        self.layers, self.flat, self.opt = layers, flat, opt
        self.huber, self.max_grad_norm = huber, float(max_grad_norm)

    def q_values(self, x: torch.Tensor) -> torch.Tensor:
        """Q values of a batch (no gradient kept)."""
        return forward(self.layers, x)[0]

    def __call__(self, obs: torch.Tensor, actions: torch.Tensor, onehot: torch.Tensor, target: torch.Tensor,
                 td_out: torch.Tensor, weights: torch.Tensor | None = None) -> None:
        """One step on a minibatch; the TD errors ``Q(s,a) - y`` land in ``td_out`` (shape ``(B,)``).

        ``actions`` are the taken actions as a ``(B, 1)`` int64 column and ``onehot`` the same
        one-hot, shape ``(B, n_actions)``, float. Call under ``torch.no_grad()``.
        """
        out, inputs = forward(self.layers, obs)
        torch.sub(out.gather(1, actions).squeeze_(1), target, out=td_out)
        n = td_out.shape[0]
        d = td_out.clamp(-1.0, 1.0).mul_(1.0 / n) if self.huber else td_out.mul(2.0 / n)
        if weights is not None:
            d.mul_(weights)
        backward(self.layers, inputs, onehot * d.unsqueeze(1))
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
