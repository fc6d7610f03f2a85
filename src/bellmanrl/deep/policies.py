"""Actor heads, the actor-critic module, and on-policy rollout collection.

Shared by REINFORCE, the one-step actor-critic, A2C and PPO:

* :class:`ActorCritic` -- a policy network (softmax over discrete actions, or a diagonal
  Gaussian with a state-independent learned ``log_std`` for ``Box`` actions) and, optionally,
  a separate value network, both :class:`bellmanrl.deep.networks.MLP`.
  Sampling and log-probabilities are written out by hand rather than through
  ``torch.distributions``: the formulas are two lines each and skip argument validation that
  costs more than the network on a CartPole-sized batch.
* :class:`Rollout` and :func:`collect_rollout` -- ``T`` steps of ``N`` vectorized environments
  into preallocated tensors, with ``terminated`` and ``truncated`` kept apart and the value of
  the real last observation of each truncated episode (``info["final_obs"]`` of gymnasium's
  SAME_STEP autoreset) stored for the bootstrap.
* :class:`EpisodeTracker` -- running returns and lengths per environment, logged to the run
  when an episode ends.

Randomness: action sampling draws from an explicit ``torch.Generator``; network
initialization from torch's global generator, seeded once by the algorithm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, NamedTuple, Sequence

import gymnasium as gym
import numpy as np
import torch
from numba import njit
from torch import nn

from bellmanrl.deep.networks import MLP
from bellmanrl.deep.run import capture_rng, restore_rng
from bellmanrl.errors import CheckpointError, ConfigError

_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


# --------------------------------------------------------------------------- environments


def make_envs(env_id: str, n_envs: int, seed: int, step: int = 0, *, env_kwargs: dict | None = None,
              gym_packages=(), env_fn: Callable | None = None):
    """``n_envs`` copies of ``env_id`` (:func:`bellmanrl.deep.envs.make_vec_env`, SAME_STEP
    autoreset), reset with the seed of global ``step`` (the run seed at step 0, a seed derived
    from ``(seed, step)`` on resume). ``env_fn`` replaces building by id. Returns ``(envs, first_obs)``."""
    from bellmanrl.deep import envs as _envs

    envs = _envs.make_vec_env(env_id, n_envs, env_kwargs=env_kwargs, env_fn=env_fn, gym_packages=tuple(gym_packages or ()))
    obs = _envs.reset(envs, _envs.episode_seed(seed, step))
    return envs, obs


class SpaceInfo(NamedTuple):
    """What the policy-gradient networks need to know of a vector env's single spaces."""

    obs_dim: int
    discrete: bool
    act_dim: int
    low: np.ndarray | None
    high: np.ndarray | None
    image: tuple[int, ...] | None = None
    """The observation's image shape (rank 3, channels first or last), else None."""


def space_info(envs) -> SpaceInfo:
    """:class:`SpaceInfo` of a vector env's single spaces (observations already prepared)."""
    obs_space = envs.single_observation_space
    act_space = envs.single_action_space
    if not isinstance(obs_space, gym.spaces.Box):
        raise ConfigError(f"policy-gradient algorithms need Box observations, got {obs_space}")
    obs_dim = int(np.prod(obs_space.shape))
    image = tuple(int(d) for d in obs_space.shape) if len(obs_space.shape) == 3 else None
    if isinstance(act_space, gym.spaces.Discrete):
        return SpaceInfo(obs_dim, True, int(act_space.n), None, None, image)
    if isinstance(act_space, gym.spaces.Box):
        return SpaceInfo(obs_dim, False, int(np.prod(act_space.shape)), act_space.low.astype(np.float32),
                         act_space.high.astype(np.float32), image)
    raise ConfigError(f"unsupported action space {act_space}: Discrete or Box only")


def spaces_of(config) -> SpaceInfo:
    """:func:`space_info` of one fresh environment of ``config`` (for ``make_policy``, without a vector env)."""
    from bellmanrl.deep import envs as _envs

    env = _envs.env_fn_for(config)()
    try:
        return space_info(_envs.SameStepVectorEnv([lambda: env]))
    finally:
        env.close()


# --------------------------------------------------------------------------- the module


class ActorCritic(nn.Module):
    """Policy ``pi(a|s)`` and, when ``critic`` is true, state value ``V(s)``; separate MLPs.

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
    """

    def __init__(self, obs_dim: int, discrete: bool, act_dim: int, hidden: Sequence[int] = (64, 64),
                 act: str = "tanh", critic: bool = True, ortho_init: bool = True, log_std_init: float = 0.0,
                 image: Sequence[int] | None = None):
        super().__init__()
        init = "orthogonal" if ortho_init else "default"
        self.discrete = bool(discrete)
        self.act_dim = int(act_dim)
        if image is not None:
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
        self._plain_actor = plain_mlp(self.actor)

    def _actor_out(self, obs: torch.Tensor) -> torch.Tensor:
        """The actor's output; without autograd through :func:`mlp_forward` (fewer Python calls)."""
        if self._plain_actor is not None and not torch.is_grad_enabled():
            return mlp_forward(self._plain_actor, obs)[0]
        return self.actor(obs)

    # -- values -------------------------------------------------------------------------
    def value(self, obs: torch.Tensor) -> torch.Tensor:
        """``V(s)`` of a batch, shape ``(B,)``."""
        return self.critic(obs).squeeze(-1)

    # -- the policy ----------------------------------------------------------------------
    def sample(self, obs: torch.Tensor, generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Draw ``a ~ pi(.|s)`` for a batch; return ``(actions, log_probs)``.

        Discrete: Gumbel-max, ``argmax(logits + Gumbel noise)``, one uniform draw per logit.
        Continuous: ``mu + sigma * eps``; the unclipped action is returned (the env clips).
        """
        out = self._actor_out(obs)
        if self.discrete:
            log_p = torch.log_softmax(out, dim=-1)
            u = torch.rand(out.shape, generator=generator).clamp_(min=1e-20)
            a = torch.argmax(log_p - torch.log(-torch.log(u)), dim=-1)
            return a, log_p.gather(-1, a.unsqueeze(-1)).squeeze(-1)
        eps = torch.randn(out.shape, generator=generator)
        a = out + torch.exp(self.log_std) * eps
        logp = (-0.5 * eps.pow(2) - self.log_std - _LOG_SQRT_2PI).sum(-1)
        return a, logp

    def log_prob_entropy(self, obs: torch.Tensor, actions: torch.Tensor,
                         entropy: bool = True) -> tuple[torch.Tensor, torch.Tensor | None]:
        """``log pi(a|s)`` and the policy's entropy at ``s``, both shape ``(B,)``, with gradients.

        ``entropy=False`` skips the entropy (returned as None) where the loss does not use it.
        """
        out = self.actor(obs)
        if self.discrete:
            log_p = torch.log_softmax(out, dim=-1)
            logp = log_p.gather(-1, actions.unsqueeze(-1)).squeeze(-1)
            return logp, (-(log_p.exp() * log_p).sum(-1) if entropy else None)
        z = (actions - out) * torch.exp(-self.log_std)
        logp = (-0.5 * z.pow(2) - self.log_std - _LOG_SQRT_2PI).sum(-1)
        if not entropy:
            return logp, None
        return logp, (0.5 + _LOG_SQRT_2PI + self.log_std).sum(-1).expand(logp.shape[0])

    def mode(self, obs: torch.Tensor) -> torch.Tensor:
        """The deterministic action: argmax of the logits, or the Gaussian mean."""
        out = self.actor(obs)
        return torch.argmax(out, dim=-1) if self.discrete else out


def _cnn_head(image: Sequence[int], out_dim: int, gain: float | None) -> nn.Sequential:
    from bellmanrl.deep.networks import SmallCNN, init_layer

    body = SmallCNN(tuple(int(d) for d in image))
    head = nn.Linear(body.out_features, out_dim)
    if gain is not None:
        init_layer(head, gain)
    return nn.Sequential(body, head)


def env_actions(actions: torch.Tensor, discrete: bool, low, high) -> np.ndarray:
    """Torch actions to what ``envs.step`` takes: ints, or floats clipped to the Box bounds."""
    a = actions.numpy()
    if discrete:
        return a
    return np.clip(a, low, high)


def make_actor_fn(model: ActorCritic, low=None, high=None, seed: int = 0):
    """``act(obs_batch, deterministic) -> actions`` (NumPy in and out) for evaluate/record."""
    gen = torch.Generator().manual_seed(int(seed))
    model.eval()

    def act(obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        with torch.no_grad():
            x = torch.as_tensor(np.asarray(obs, dtype=np.float32)).reshape(len(obs), -1)
            a = model.mode(x) if deterministic else model.sample(x, gen)[0]
        return env_actions(a, model.discrete, low, high)

    return act


# --------------------------------------------------------------------------- episodes


class EpisodeTracker:
    """Running return and length of each of ``n`` environments; reports finished episodes."""

    def __init__(self, n: int):
        self.ret = np.zeros(n)
        self.len = np.zeros(n, dtype=np.int64)

    def step(self, rewards: np.ndarray, done: np.ndarray, run, step: int) -> None:
        """Add one vector step; log every episode that ended (``done = term | trunc``)."""
        self.ret += rewards
        self.len += 1
        if done.any():
            for i in np.flatnonzero(done):
                run.log_episode(step, self.ret[i], self.len[i])
            self.ret[done] = 0.0
            self.len[done] = 0


# --------------------------------------------------------------------------- rollouts


@dataclass
class Rollout:
    """``T`` steps of ``N`` environments, preallocated; ``[t, i]`` is env ``i`` at step ``t``.

    ``values[t] = V(s_t)``; ``final_values[t]`` is ``V`` of the real last observation where
    step ``t`` was truncated (0 elsewhere); ``last_values = V(s_T)`` of the observation after
    the rollout. :meth:`next_values` assembles ``V(s_{t+1})`` for the return functions.
    """

    obs: torch.Tensor
    actions: torch.Tensor
    log_probs: torch.Tensor
    rewards: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    values: torch.Tensor
    final_values: np.ndarray
    last_values: np.ndarray | None = None

    @classmethod
    def empty(cls, T: int, N: int, obs_dim: int, discrete: bool, act_dim: int) -> "Rollout":
        act_shape = (T, N) if discrete else (T, N, act_dim)
        return cls(
            obs=torch.zeros((T, N, obs_dim)),
            actions=torch.zeros(act_shape, dtype=torch.long if discrete else torch.float32),
            log_probs=torch.zeros((T, N)),
            rewards=np.zeros((T, N)),
            terminated=np.zeros((T, N)),
            truncated=np.zeros((T, N)),
            values=torch.zeros((T, N)),
            final_values=np.zeros((T, N)),
        )

    def next_values(self) -> np.ndarray:
        """``V(s_{t+1})`` per step: the next stored value, ``last_values`` after the last step,
        and the final observation's value where an episode was truncated."""
        v = self.values.numpy()
        nxt = np.empty_like(v, dtype=np.float64)
        nxt[:-1] = v[1:]
        nxt[-1] = self.last_values
        return np.where(self.truncated > 0, self.final_values, nxt)


def _final_obs(info: dict, mask: np.ndarray, obs_shape) -> np.ndarray:
    """The real last observations of the environments in ``mask`` (SAME_STEP autoreset)."""
    final = info["final_obs"]
    return np.stack([np.asarray(final[i], dtype=np.float32).reshape(obs_shape) for i in np.flatnonzero(mask)])


@njit(cache=True, error_model="numpy")
def _gumbel_max(logits, u):  # pragma: no cover - compiled
    """Per row: ``a = argmax(log_softmax(logits) - log(-log(u)))`` and ``log pi(a)``, as :meth:`ActorCritic.sample`."""
    n, k = logits.shape
    actions = np.empty(n, dtype=np.int64)
    logp = np.empty(n, dtype=np.float32)
    for r in range(n):
        m = logits[r, 0]
        for j in range(1, k):
            m = max(m, logits[r, j])
        z = 0.0
        for j in range(k):
            z += math.exp(logits[r, j] - m)
        lse = m + math.log(z)
        best, arg = -math.inf, 0
        for j in range(k):
            v = (logits[r, j] - lse) - math.log(-math.log(max(u[r, j], 1e-20)))
            if v > best:
                best, arg = v, j
        actions[r] = arg
        logp[r] = logits[r, arg] - lse
    return actions, logp


def collect_rollout(envs, model: ActorCritic, buf: Rollout, obs: np.ndarray, generator: torch.Generator,
                    tracker: EpisodeTracker, run, step: int, low=None, high=None) -> tuple[np.ndarray, int]:
    """Fill ``buf`` with ``T`` steps of ``envs`` under ``model``; return ``(next_obs, step)``.

    ``step`` counts environment steps over all envs (``N`` per vector step). Finished
    episodes are logged to ``run`` through ``tracker``. Each observation is copied into the
    buffer before the next step, so ``envs`` may run with ``copy = False`` (it then returns
    its own observation array, overwritten by every step). Only the policy runs per step; the
    critic values ``V(s_t)``, ``V(s_T)`` and those of the final observations of truncated
    episodes are computed afterwards in one batched forward pass.
    """
    T, N = buf.rewards.shape
    discrete = model.discrete
    finals: list[tuple[int, np.ndarray, np.ndarray]] = []  # (t, env indices, final observations)
    # A plain MLP actor acts through compiled code on NumPy views of its weights (built here,
    # per rollout, so the views always point at the current parameter storage); the random
    # draws still come from ``generator`` in the same shapes, so the streams are unchanged.
    fwd = compiled_mlp(model._plain_actor) if model._plain_actor is not None else None
    b_obs, b_act, b_logp = buf.obs.numpy(), buf.actions.numpy(), buf.log_probs.numpy()
    if not discrete:
        log_std = model.log_std.detach().numpy()
        std, logp_const = np.exp(log_std), float(-(log_std + _LOG_SQRT_2PI).sum())
    with torch.no_grad():
        for t in range(T):
            obs_np = np.asarray(obs, dtype=np.float32).reshape(N, -1)
            if fwd is not None:
                out = fwd(obs_np)
                if discrete:
                    u = torch.rand(out.shape, generator=generator).numpy()
                    a_np, logp_np = _gumbel_max(out, u)
                else:
                    eps = torch.randn(out.shape, generator=generator).numpy()
                    a_np = out + std * eps
                    logp_np = -0.5 * (eps * eps).sum(-1) + logp_const
                b_obs[t] = obs_np
                b_act[t] = a_np
                b_logp[t] = logp_np
                env_a = a_np if discrete else np.clip(a_np, low, high)
            else:
                obs_t = torch.from_numpy(obs_np)
                a, logp = model.sample(obs_t, generator)
                buf.obs[t] = obs_t
                buf.actions[t] = a
                buf.log_probs[t] = logp
                env_a = env_actions(a, discrete, low, high)
            obs, r, term, trunc, info = envs.step(env_a)
            step += N
            buf.rewards[t] = r
            buf.terminated[t] = term
            buf.truncated[t] = trunc
            done = term | trunc
            if done.any():
                cut = trunc & ~term
                if cut.any():
                    finals.append((t, np.flatnonzero(cut), _final_obs(info, cut, (-1,))))
            tracker.step(r, done, run, step)
        last = torch.from_numpy(np.asarray(obs, dtype=np.float32).reshape(N, -1))
        parts = [buf.obs.reshape(T * N, -1), last] + [torch.from_numpy(f[2]) for f in finals]
        v = model.value(torch.cat(parts))
        buf.values.copy_(v[:T * N].reshape(T, N))
        buf.last_values = v[T * N:T * N + N].numpy()
        buf.final_values[:] = 0.0
        k = T * N + N
        for t, idx, fo in finals:
            buf.final_values[t, idx] = v[k:k + len(idx)].numpy()
            k += len(idx)
    return obs, step


def check_common(cfg) -> None:
    """Validate the fields every policy-gradient Config shares; raise ConfigError naming the field."""
    if cfg.total_timesteps < 1:
        raise ConfigError(f"total_timesteps must be >= 1, got {cfg.total_timesteps}")
    if cfg.n_envs < 1:
        raise ConfigError(f"n_envs must be >= 1, got {cfg.n_envs}")
    if not 0.0 <= cfg.gamma <= 1.0:
        raise ConfigError(f"gamma must lie in [0, 1], got {cfg.gamma}")
    if cfg.learning_rate <= 0:
        raise ConfigError(f"learning_rate must be positive, got {cfg.learning_rate}")
    if not cfg.hidden or any(int(h) < 1 for h in cfg.hidden):
        raise ConfigError(f"hidden must be a non-empty list of positive sizes, got {cfg.hidden}")
    if cfg.device not in ("cpu", "cuda"):
        raise ConfigError(f"device must be 'cpu' or 'cuda', got {cfg.device!r}")
    if cfg.device == "cuda":
        raise ConfigError("the policy-gradient algorithms run on the CPU only (their small MLPs and "
                          "per-step acting are faster there); use --device cpu")
    if cfg.torch_threads is not None and cfg.torch_threads < 1:
        raise ConfigError(f"torch_threads must be >= 1, got {cfg.torch_threads}")


# --------------------------------------------------------------------------- hand-written backprop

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


# ---------------------------------------------------------------------- checkpoints of the family
def training_state(model: "ActorCritic", opt: torch.optim.Optimizer, gen: torch.Generator, step: int,
                   info: SpaceInfo | None = None) -> dict:
    """What a policy-gradient checkpoint holds: network, optimizer, sampler and global RNG states,
    and the spaces (``info``) so that the policy can be rebuilt without making the environment."""
    out = {"model": model.state_dict(), "optimizer": opt.state_dict(), "step": step,
           "sampler_rng": gen.get_state(), "rng": capture_rng({})}
    if info is not None:
        out["spaces"] = {"obs_dim": int(info.obs_dim), "discrete": bool(info.discrete), "act_dim": int(info.act_dim),
                         "low": None if info.low is None else [float(x) for x in info.low],
                         "high": None if info.high is None else [float(x) for x in info.high],
                         "image": None if info.image is None else [int(d) for d in info.image]}
    return out


def info_from_checkpoint(checkpoint_state: dict, config) -> SpaceInfo:
    """The :class:`SpaceInfo` a checkpoint recorded (older checkpoints: made from the config's env)."""
    sp = checkpoint_state.get("spaces")
    if not isinstance(sp, dict):
        return spaces_of(config)
    try:
        arr = (lambda v: None if v is None else np.asarray(v, dtype=np.float32))
        return SpaceInfo(int(sp["obs_dim"]), bool(sp["discrete"]), int(sp["act_dim"]), arr(sp["low"]), arr(sp["high"]),
                         None if sp["image"] is None else tuple(int(d) for d in sp["image"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"checkpoint's spaces record is damaged: {exc}") from exc


def restore_training(resume_state: dict, model: "ActorCritic", opt: torch.optim.Optimizer, gen: torch.Generator) -> None:
    """Load a :func:`training_state` back, so a resumed run continues the same random streams."""
    model.load_state_dict(resume_state["model"])
    opt.load_state_dict(resume_state["optimizer"])
    gen.set_state(resume_state["sampler_rng"])
    restore_rng(resume_state["rng"], {})


def policy_from_checkpoint(build_model, checkpoint_state: dict, config) -> Callable:
    """``act(obs_batch, deterministic) -> actions`` from a checkpoint, for evaluate and record.

    ``build_model(config, info)`` is the algorithm's own network constructor.
    """
    info = info_from_checkpoint(checkpoint_state, config)
    model = build_model(config, info)
    model.load_state_dict(checkpoint_state["model"])
    return make_actor_fn(model, info[3], info[4], seed=config.seed)
