"""Networks shared by the deep algorithms: an MLP, a small CNN for images, a dueling Q head,
and the policy-gradient family's :class:`ActorCritic` (policy and value networks, on pixels
optionally one shared CNN).

Kept deliberately plain (``nn.Sequential`` of ``nn.Linear`` and an activation) so that a reader
sees the architecture at a glance and the forward pass costs as few Python calls as possible.
Initialization is explicit: PyTorch's default, or orthogonal with a gain (the PPO
implementation-details choice: gain sqrt(2) in hidden layers, a small gain on the policy head).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

import torch
from torch import nn

from bellmanrl.deep.mlp_backprop import mlp_forward, plain_mlp
from bellmanrl.errors import ConfigError

ACTIVATIONS = {"relu": nn.ReLU, "tanh": nn.Tanh, "elu": nn.ELU, "gelu": nn.GELU, "silu": nn.SiLU}


def activation(name: str) -> type[nn.Module]:
    """The activation class called ``name`` (relu, tanh, elu, gelu, silu)."""
    try:
        return ACTIVATIONS[name.lower()]
    except KeyError:
        raise ConfigError(f"unknown activation {name!r}; choose from {', '.join(ACTIVATIONS)}") from None


def init_layer(layer: nn.Module, gain: float = math.sqrt(2.0), bias: float = 0.0) -> nn.Module:
    """Orthogonal weights with ``gain`` and constant bias (Engstrom et al. 2020, PPO details)."""
    nn.init.orthogonal_(layer.weight, gain)
    nn.init.constant_(layer.bias, bias)
    return layer


class MLP(nn.Sequential):
    """A multilayer perceptron ``in_dim -> hidden... -> out_dim``.

    Parameters
    ----------
    in_dim, out_dim
        Input features and outputs (``out_dim=0`` ends after the last hidden layer, for a
        body to which heads attach; ``out_features`` is then the last hidden size).
    hidden
        Hidden layer sizes, e.g. ``(256, 256)``.
    act
        Activation name.
    init
        ``"default"`` (PyTorch's) or ``"orthogonal"``.
    out_gain
        Orthogonal gain of the output layer (only with ``init="orthogonal"``).
    """

    def __init__(self, in_dim: int, out_dim: int, hidden: Sequence[int] = (64, 64), act: str = "relu",
                 init: str = "default", out_gain: float = 1.0):
        if in_dim < 1 or out_dim < 0 or any(h < 1 for h in hidden):
            raise ConfigError(f"bad MLP sizes: in {in_dim}, hidden {tuple(hidden)}, out {out_dim}")
        if init not in ("default", "orthogonal"):
            raise ConfigError(f"init must be 'default' or 'orthogonal', got {init!r}")
        act_cls = activation(act)
        layers: list[nn.Module] = []
        last = in_dim
        for h in hidden:
            lin = nn.Linear(last, h)
            if init == "orthogonal":
                init_layer(lin, math.sqrt(2.0))
            layers += [lin, act_cls()]
            last = h
        if out_dim > 0:
            lin = nn.Linear(last, out_dim)
            if init == "orthogonal":
                init_layer(lin, out_gain)
            layers.append(lin)
            last = out_dim
        super().__init__(*layers)
        self.in_features = in_dim
        self.out_features = last


def image_layout(shape: Sequence[int]) -> tuple[tuple[int, int, int], bool]:
    """``((C, H, W), channels_last)`` of a rank-3 image shape.

    The channel axis is the smallest one (SB3's rule): ``(84, 84, 4)`` is channels last,
    ``(4, 84, 84)`` channels first.
    """
    shape = tuple(int(d) for d in shape)
    if len(shape) != 3:
        raise ConfigError(f"an image observation has rank 3, (H, W, C) or (C, H, W); got shape {shape}")
    if shape[2] < shape[0]:
        return (shape[2], shape[0], shape[1]), True
    return shape, False


class SmallCNN(nn.Module):
    """The Nature-DQN convolutional body (Mnih et al. 2015) for image observations.

    ``obs_shape`` is ``(C, H, W)`` or ``(H, W, C)`` (:func:`image_layout` tells which); the
    input may also arrive flattened to ``(B, C*H*W)`` in that layout. Input is uint8 or float
    in [0, 255]; it is transposed to channels first and scaled to [0, 1] inside, so replay
    buffers keep uint8 frames as the environment gives them. ``out_features`` is the size of
    the flat feature vector after a final linear layer.
    """

    def __init__(self, obs_shape: Sequence[int], features: int = 512):
        super().__init__()
        self.in_shape = tuple(int(d) for d in obs_shape)
        (c, h, w), self.channels_last = image_layout(self.in_shape)
        if h < 36 or w < 36:
            raise ConfigError(f"image observations need at least 36x36 pixels for the Nature CNN, got {self.in_shape}")
        self.conv = nn.Sequential(
            nn.Conv2d(c, 32, 8, stride=4), nn.ReLU(),
            nn.Conv2d(32, 64, 4, stride=2), nn.ReLU(),
            nn.Conv2d(64, 64, 3, stride=1), nn.ReLU(),
            nn.Flatten(),
        )
        with torch.no_grad():
            n = self.conv(torch.zeros(1, c, h, w)).shape[1]
        self.fc = nn.Sequential(nn.Linear(n, features), nn.ReLU())
        self.out_features = features

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.dim() == 2:
            x = x.reshape(x.shape[0], *self.in_shape)
        if self.channels_last:
            x = x.permute(0, 3, 1, 2)  # a channels-last view: already laid out as oneDNN likes
        if x.device.type == "cpu":
            # oneDNN's convolutions run about 20% faster, forward and backward, on channels-last
            # input (measured: Nature CNN, batch 32 of 4x84x84, one thread), to float rounding;
            # laid out before the conversion (uint8 moves a quarter of the bytes), which keeps it
            x = x.contiguous(memory_format=torch.channels_last)
        return self.fc(self.conv(x.float() / 255.0))  # out of place: a float input is the caller's tensor


class DuelingHead(nn.Module):
    """Q(s, a) = V(s) + A(s, a) - mean_a A(s, a)  (Wang et al. 2016, eq. 9)."""

    def __init__(self, in_features: int, n_actions: int, hidden: int = 0):
        super().__init__()
        if hidden > 0:
            self.value = nn.Sequential(nn.Linear(in_features, hidden), nn.ReLU(), nn.Linear(hidden, 1))
            self.advantage = nn.Sequential(nn.Linear(in_features, hidden), nn.ReLU(), nn.Linear(hidden, n_actions))
        else:
            self.value = nn.Linear(in_features, 1)
            self.advantage = nn.Linear(in_features, n_actions)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        adv = self.advantage(features)
        return self.value(features) + adv - adv.mean(dim=-1, keepdim=True)


class QNetwork(nn.Module):
    """A Q network: an MLP (flat observations) or SmallCNN (images) body, plain or dueling head."""

    def __init__(self, obs_shape: Sequence[int], n_actions: int, hidden: Sequence[int] = (64, 64),
                 act: str = "relu", dueling: bool = False):
        super().__init__()
        obs_shape = tuple(int(d) for d in obs_shape)
        if len(obs_shape) == 3:
            self.body: nn.Module = SmallCNN(obs_shape)
            feat = self.body.out_features
        else:
            in_dim = int(math.prod(obs_shape))
            if dueling:
                self.body = MLP(in_dim, 0, hidden, act)
                feat = self.body.out_features
            else:
                self.body = MLP(in_dim, n_actions, hidden, act)
                feat = n_actions
        self.flat = len(obs_shape) != 3 and len(obs_shape) != 1
        if dueling:
            self.head: nn.Module = DuelingHead(feat, n_actions)
        elif len(obs_shape) == 3:
            self.head = nn.Linear(feat, n_actions)
        else:
            self.head = nn.Identity()

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        if self.flat:
            obs = obs.flatten(1)
        return self.head(self.body(obs))


class NoisyLinear(nn.Module):
    """A linear layer with factorised Gaussian parameter noise (Fortunato et al. 2018, eq. 10-11).

    ``y = (mu_W + sigma_W * eps_W) x + mu_b + sigma_b * eps_b`` with ``eps_W = f(eps_out) f(eps_in)^T``,
    ``eps_b = f(eps_out)``, ``f(x) = sgn(x) sqrt|x|`` and ``eps_in, eps_out`` standard normal: p + q
    draws per layer instead of p q. ``mu`` starts uniform in ``+-1/sqrt(p)``, ``sigma`` at
    ``sigma0 / sqrt(p)``. The noise is redrawn by :meth:`reset_noise` from ``generator`` (an
    explicit, seeded CPU ``torch.Generator``); in eval mode (``module.eval()``) the layer is the
    deterministic mean layer ``mu_W x + mu_b``, which is what evaluation acts with.

    The noisy weight ``mu_W + sigma_W * eps_W`` is built once per noise draw and parameter
    update and reused by the forwards that record no gradient (acting between updates, the
    targets of an update): on a 256 x 256 layer building it costs as much as the product.
    A forward that records a gradient builds it in the graph and leaves its values for the
    others; the cache is keyed on the version counters of the parameters and the noise, which
    every in-place change (an optimizer step, a target copy, ``load_state_dict``) advances.
    """

    def __init__(self, in_features: int, out_features: int, sigma0: float = 0.5,
                 generator: torch.Generator | None = None):
        super().__init__()
        if in_features < 1 or out_features < 1 or sigma0 < 0:
            raise ConfigError(f"bad NoisyLinear: in {in_features}, out {out_features}, sigma0 {sigma0}")
        self.in_features, self.out_features = int(in_features), int(out_features)
        self.generator = generator
        bound = 1.0 / math.sqrt(in_features)
        self.weight_mu = nn.Parameter(torch.empty(out_features, in_features).uniform_(-bound, bound))
        self.weight_sigma = nn.Parameter(torch.full((out_features, in_features), sigma0 * bound))
        self.bias_mu = nn.Parameter(torch.empty(out_features).uniform_(-bound, bound))
        self.bias_sigma = nn.Parameter(torch.full((out_features,), sigma0 * bound))
        self.register_buffer("eps_in", torch.zeros(in_features), persistent=False)
        self.register_buffer("eps_out", torch.zeros(out_features), persistent=False)
        self._noisy: tuple | None = None  # (versions, weight, bias) of the last built noisy layer
        self.reset_noise()

    @staticmethod
    def _f(x: torch.Tensor) -> torch.Tensor:
        return x.sign() * x.abs().sqrt()

    def reset_noise(self) -> None:
        """Draw new factorised noise (``f`` of p + q standard normals)."""
        # drawn on the CPU generator and copied to the layer's device, so one seed gives one noise anywhere
        self.eps_in.copy_(self._f(torch.randn(self.in_features, generator=self.generator)))
        self.eps_out.copy_(self._f(torch.randn(self.out_features, generator=self.generator)))

    def noise(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The current ``(eps_W, eps_b)``."""
        return torch.outer(self.eps_out, self.eps_in), self.eps_out

    def _versions(self) -> tuple:
        return tuple((id(t), t._version) for t in (self.weight_mu, self.weight_sigma, self.bias_mu,
                                                   self.bias_sigma, self.eps_in, self.eps_out))

    def _apply(self, fn, *args, **kwargs):  # .to(device), .double(), ...: new tensors, forget the cache
        self._noisy = None
        return super()._apply(fn, *args, **kwargs)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.training:
            return nn.functional.linear(x, self.weight_mu, self.bias_mu)
        versions = self._versions()
        if not torch.is_grad_enabled() and self._noisy is not None and self._noisy[0] == versions:
            return nn.functional.linear(x, self._noisy[1], self._noisy[2])
        eps_w, eps_b = self.noise()
        weight, bias = self.weight_mu + self.weight_sigma * eps_w, self.bias_mu + self.bias_sigma * eps_b
        self._noisy = (versions, weight.detach(), bias.detach())
        return nn.functional.linear(x, weight, bias)


def reset_noise(module: nn.Module) -> None:
    """Redraw the noise of every :class:`NoisyLinear` inside ``module``."""
    for m in module.modules():
        if isinstance(m, NoisyLinear):
            m.reset_noise()


class DistributionalQNetwork(nn.Module):
    """Per action, ``n_outputs`` numbers: C51's atom logits or QR-DQN's quantiles, shape (B, A, K).

    The body is :class:`SmallCNN` for images, else an MLP; the head is linear or dueling
    (``V(s) + A(s, a) - mean_a A(s, a)`` per atom, Wang et al. 2016 as Rainbow uses it). With
    ``noisy`` every fully connected layer is a :class:`NoisyLinear` drawing from ``generator``
    (Rainbow: the CNN's convolutions stay deterministic).
    """

    def __init__(self, obs_shape: Sequence[int], n_actions: int, n_outputs: int, hidden: Sequence[int] = (64, 64),
                 act: str = "relu", dueling: bool = False, noisy: bool = False, noisy_std: float = 0.5,
                 generator: torch.Generator | None = None):
        super().__init__()
        obs_shape = tuple(int(d) for d in obs_shape)
        self.n_actions, self.n_outputs = int(n_actions), int(n_outputs)

        def linear(i: int, o: int) -> nn.Module:
            return NoisyLinear(i, o, noisy_std, generator) if noisy else nn.Linear(i, o)

        act_cls = activation(act)
        if len(obs_shape) == 3:
            self.body: nn.Module = SmallCNN(obs_shape)
            feat = self.body.out_features
        else:
            layers: list[nn.Module] = [nn.Flatten()]
            feat = int(math.prod(obs_shape))
            for h in hidden:
                layers += [linear(feat, h), act_cls()]
                feat = h
            self.body = nn.Sequential(*layers)
        self.dueling = bool(dueling)
        self.advantage = linear(feat, self.n_actions * self.n_outputs)
        self.value = linear(feat, self.n_outputs) if dueling else None

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        h = self.body(obs)
        adv = self.advantage(h).view(-1, self.n_actions, self.n_outputs)
        if self.value is None:
            return adv
        return self.value(h).unsqueeze(1) + adv - adv.mean(dim=1, keepdim=True)


#: log(sqrt(2 pi)), the constant of a Gaussian log-density.
LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


class ActorCritic(nn.Module):
    """Policy ``pi(a|s)`` and, when ``critic`` is true, state value ``V(s)``.

    Vector observations: two separate MLPs. Image observations: the Nature CNN
    (:class:`SmallCNN`) with a linear policy head and a linear value head, either one CNN
    shared by both heads (``share_features_extractor``, Stable-Baselines3's ``CnnPolicy``
    default, which rl-baselines3-zoo's Atari presets train) or one CNN per head.

    Parameters
    ----------
    obs_dim
        Size of the flat observation.
    discrete
        Softmax policy over ``act_dim`` actions when true, diagonal Gaussian of dimension
        ``act_dim`` when false.
    act_dim
        Number of actions (discrete) or action dimension (continuous).
    hidden, act
        Hidden sizes and activation of both networks (zoo's default: ``(64, 64)``, tanh).
    critic
        Build the value network (REINFORCE without a learned baseline does not need one).
    ortho_init
        Orthogonal initialization (gain sqrt 2 hidden, 0.01 policy head, 1 value head), as in
        SB3/baselines; else PyTorch's default.
    log_std_init
        Initial ``log sigma`` of the Gaussian policy.
    image
        The image shape of the observations (then ``obs_dim`` is its flat size), or None.
    share_features_extractor
        With ``image``: one CNN ``trunk`` feeds both heads, so the value loss trains the
        features the policy reads (SB3's ``share_features_extractor=True``); the heads are
        then ``actor`` and ``critic``, linear layers on the trunk's 512 features. False: the
        actor and the critic each own a CNN. Ignored for vector observations.
    """

    def __init__(self, obs_dim: int, discrete: bool, act_dim: int, hidden: Sequence[int] = (64, 64),
                 act: str = "tanh", critic: bool = True, ortho_init: bool = True, log_std_init: float = 0.0,
                 image: Sequence[int] | None = None, share_features_extractor: bool = False):
        super().__init__()
        init = "orthogonal" if ortho_init else "default"
        self.discrete = bool(discrete)
        self.act_dim = int(act_dim)
        self.trunk: SmallCNN | None = None
        if image is not None and share_features_extractor:
            if not critic:
                raise ConfigError("a shared features extractor needs a critic to share it with")
            self.trunk = SmallCNN(tuple(int(d) for d in image))
            if ortho_init:  # SB3 initializes its features extractor orthogonally, gain sqrt 2
                for m in self.trunk.modules():
                    if isinstance(m, (nn.Conv2d, nn.Linear)):
                        init_layer(m, math.sqrt(2.0))
            self.actor = _linear_head(self.trunk.out_features, act_dim, 0.01 if ortho_init else None)
            self.critic = _linear_head(self.trunk.out_features, 1, 1.0 if ortho_init else None)
        elif image is not None:
            # Images: the Nature CNN body (channels first or last, scaled inside) and a linear
            # head, one body for the actor and one for the critic, as SB3's CnnPolicy with
            # share_features_extractor=False; observations arrive flat and are reshaped inside.
            self.actor = _cnn_head(image, act_dim, 0.01 if ortho_init else None)
            self.critic = _cnn_head(image, 1, 1.0 if ortho_init else None) if critic else None
        else:
            self.actor = MLP(obs_dim, act_dim, tuple(hidden), act, init=init, out_gain=0.01)
            self.critic = MLP(obs_dim, 1, tuple(hidden), act, init=init, out_gain=1.0) if critic else None
        if not self.discrete:
            self.log_std = nn.Parameter(torch.full((act_dim,), float(log_std_init)))
        self._plain_actor = plain_mlp(self.actor) if self.trunk is None else None

    def _features(self, obs: torch.Tensor) -> torch.Tensor:
        """What the heads read: the shared trunk's features, or the observation itself."""
        return obs if self.trunk is None else self.trunk(obs)

    def _actor_out(self, obs: torch.Tensor) -> torch.Tensor:
        """The actor's output; without autograd through :func:`mlp_forward` (fewer Python calls)."""
        if self._plain_actor is not None and not torch.is_grad_enabled():
            return mlp_forward(self._plain_actor, obs)[0]
        return self.actor(self._features(obs))

    # -- values -------------------------------------------------------------------------
    def value(self, obs: torch.Tensor) -> torch.Tensor:
        """``V(s)`` of a batch, shape ``(B,)``."""
        return self.critic(self._features(obs)).squeeze(-1)

    # -- the policy ----------------------------------------------------------------------
    def sample(self, obs: torch.Tensor, generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Draw ``a ~ pi(.|s)`` for a batch; return ``(actions, log_probs)``.

        Discrete: Gumbel-max, ``argmax(logits + Gumbel noise)``, one uniform draw per logit.
        Continuous: ``mu + sigma * eps``; the unclipped action is returned (the env clips).
        """
        return self._draw(self._actor_out(obs), generator)

    def sample_value(self, obs: torch.Tensor, generator: torch.Generator | None = None):
        """``(actions, log_probs, V(s))``: :meth:`sample` (the same draws) and :meth:`value`,
        the shared trunk run once for both (a rollout's acting step, as SB3's ``forward``)."""
        h = self._features(obs)
        a, logp = self._draw(self.actor(h), generator)
        return a, logp, self.critic(h).squeeze(-1)

    def _draw(self, out: torch.Tensor, generator: torch.Generator | None):
        if self.discrete:
            log_p = torch.log_softmax(out, dim=-1)
            u = torch.rand(out.shape, generator=generator).clamp_(min=1e-20)
            a = torch.argmax(log_p - torch.log(-torch.log(u)), dim=-1)
            return a, log_p.gather(-1, a.unsqueeze(-1)).squeeze(-1)
        eps = torch.randn(out.shape, generator=generator)
        a = out + torch.exp(self.log_std) * eps
        logp = (-0.5 * eps.pow(2) - self.log_std - LOG_SQRT_2PI).sum(-1)
        return a, logp

    def log_prob_entropy(self, obs: torch.Tensor, actions: torch.Tensor,
                         entropy: bool = True) -> tuple[torch.Tensor, torch.Tensor | None]:
        """``log pi(a|s)`` and the policy's entropy at ``s``, both shape ``(B,)``, with gradients.

        ``entropy=False`` skips the entropy (returned as None) where the loss does not use it.
        """
        return self._log_prob_entropy(self.actor(self._features(obs)), actions, entropy)

    def evaluate_actions(self, obs: torch.Tensor, actions: torch.Tensor,
                         entropy: bool = True) -> tuple[torch.Tensor, torch.Tensor | None, torch.Tensor]:
        """``(log pi(a|s), entropy, V(s))`` with gradients, for an actor-critic loss.

        The shared trunk runs once and both heads read its features, so the value loss's
        gradient reaches the trunk with the policy's (SB3's ``evaluate_actions``); separate
        networks give exactly :meth:`log_prob_entropy` and :meth:`value`.
        """
        h = self._features(obs)
        logp, ent = self._log_prob_entropy(self.actor(h), actions, entropy)
        return logp, ent, self.critic(h).squeeze(-1)

    def _log_prob_entropy(self, out: torch.Tensor, actions: torch.Tensor, entropy: bool):
        if self.discrete:
            log_p = torch.log_softmax(out, dim=-1)
            logp = log_p.gather(-1, actions.unsqueeze(-1)).squeeze(-1)
            return logp, (-(log_p.exp() * log_p).sum(-1) if entropy else None)
        z = (actions - out) * torch.exp(-self.log_std)
        logp = (-0.5 * z.pow(2) - self.log_std - LOG_SQRT_2PI).sum(-1)
        if not entropy:
            return logp, None
        return logp, (0.5 + LOG_SQRT_2PI + self.log_std).sum(-1).expand(logp.shape[0])

    def mode(self, obs: torch.Tensor) -> torch.Tensor:
        """The deterministic action: argmax of the logits, or the Gaussian mean."""
        out = self.actor(self._features(obs))
        return torch.argmax(out, dim=-1) if self.discrete else out


def _linear_head(in_features: int, out_dim: int, gain: float | None) -> nn.Linear:
    head = nn.Linear(in_features, out_dim)
    if gain is not None:
        init_layer(head, gain)
    return head


def _cnn_head(image: Sequence[int], out_dim: int, gain: float | None) -> nn.Sequential:
    body = SmallCNN(tuple(int(d) for d in image))
    return nn.Sequential(body, _linear_head(body.out_features, out_dim, gain))


def env_actions(actions: torch.Tensor, discrete: bool, low, high) -> np.ndarray:
    """Torch actions to what ``envs.step`` takes: ints, or floats clipped to the Box bounds."""
    a = actions.numpy()
    if discrete:
        return a
    return np.clip(a, low, high)
