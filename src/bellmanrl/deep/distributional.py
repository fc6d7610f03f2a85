"""What C51, QR-DQN and Rainbow share: their config fields and their replay-and-update loop.

The three learn a return *distribution* per action instead of one Q value: a network gives K
numbers per action (atom logits for C51, quantiles for QR-DQN), the greedy action maximises
the distribution's mean, and the loss compares the predicted distribution of the taken action
with a target distribution built from the next state. What differs between them is a
:class:`Head`: how K numbers become a mean, how the target is built, which loss compares them.
Each algorithm file (:mod:`~bellmanrl.deep.c51`, :mod:`~bellmanrl.deep.qrdqn`,
:mod:`~bellmanrl.deep.rainbow`) declares its Config and its Head; :func:`learner` binds the
head to :func:`train` and :func:`make_policy`.

The loop is DQN's (:mod:`bellmanrl.deep.dqn`), with the same field names and meanings
(Stable-Baselines3's): uniform or prioritized replay over ``(s, a, G, discount, s')``
(:func:`~bellmanrl.deep.replay.make_replay`), n-step windows, a target network copied every
``target_update_interval`` steps (0: none), epsilon-greedy with a linear or exponential
schedule (:func:`bellmanrl.deep.q_config.epsilon`) or, with ``noisy``, noisy networks and no
epsilon. Gradients come from autograd: the written-out step of :mod:`~bellmanrl.deep.q_step`
implements the scalar TD losses only, and each Head names its loss in
:data:`~bellmanrl.deep.q_step.LOSSES`, which says so.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, ClassVar

import numpy as np
import torch

from bellmanrl.deep import q_step
from bellmanrl.deep.dqn import epsilon_greedy_actions, q_policy
from bellmanrl.deep.flat import FlatAdam, online_and_target, update_target
from bellmanrl.deep.networks import DistributionalQNetwork, reset_noise
from bellmanrl.deep.q_config import QConfig, epsilon
from bellmanrl.deep.q_loop import ReplayLoop
from bellmanrl.deep.run import Run, TrainResult, set_torch_threads
from bellmanrl.deep.value_targets import linear_schedule
from bellmanrl.errors import CheckpointError, ConfigError


@dataclass(frozen=True)
class DistributionalConfig(QConfig):
    """DQN's fields (:class:`~bellmanrl.deep.q_config.QConfig`) plus noisy networks."""

    ALGO: ClassVar[str] = "distributional"

    noisy: bool = False
    """Factorised Gaussian NoisyLinear layers explore instead of epsilon-greedy (epsilon is 0)."""
    noisy_std: float = 0.5
    """sigma0 of the NoisyLinear layers (initial sigma = sigma0 / sqrt(fan_in))."""

    def __post_init__(self):
        super().__post_init__()
        self.need(self.noisy_std >= 0, f"noisy_std must be >= 0, got {self.noisy_std}")


@dataclass(frozen=True)
class Head:
    """What makes one distributional learner: its outputs per action, their mean, its target and loss.

    All functions take and return torch tensors; ``K`` is ``n_outputs``.
    """

    loss: str
    """A :data:`bellmanrl.deep.q_step.LOSSES` name (declares that no written-out gradient is used)."""
    n_outputs: int
    """K, the numbers per action (atoms or quantiles)."""
    expected_q: Callable[[torch.Tensor], torch.Tensor]
    """Network outputs (B, A, K) -> the mean of each action's distribution (B, A)."""
    target: Callable[[torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor]
    """``(outputs of the bootstrap action (B, K), r (B,), discount (B,)) ->`` target (B, K)."""
    loss_fn: Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
    """``(outputs of the taken action (B, K), target (B, K)) ->`` loss per transition (B,)."""

    def __post_init__(self):
        if q_step.has_written_out_gradient(self.loss):
            raise ConfigError(f"a distributional head's loss is trained by autograd; {self.loss!r} is a scalar TD loss")


def build_network(config: DistributionalConfig, head: Head, obs_shape, n_actions: int,
                  generator: torch.Generator | None = None) -> DistributionalQNetwork:
    """The network of ``config``: K outputs per action, dueling and noisy as asked."""
    c = config
    return DistributionalQNetwork(obs_shape, n_actions, head.n_outputs, c.hidden, c.activation, c.dueling,
                                  c.noisy, c.noisy_std, generator)


def _noise_generator(seed: int) -> torch.Generator:
    state = np.random.SeedSequence([seed, 104729]).generate_state(1)[0]
    return torch.Generator().manual_seed(int(state))


def train(config: DistributionalConfig, head: Head, name: str, run: Run | None = None, *,
          resume_state: dict | None = None, progress: bool = False, env_fn: Callable | None = None) -> TrainResult:
    """Train the distributional learner ``head`` as ``config`` says; log into ``run``.

    ``name`` is the algorithm's registered name (for the run folder); ``env_fn`` (a
    zero-argument env factory) replaces making ``config.env_id``, for test environments.
    """
    c = config
    loop = ReplayLoop(c, run, name, env_fn)
    run, device, buffer = loop.run, loop.device, loop.buffer
    obs_shape, n_actions = loop.obs_shape, loop.n_actions
    noise_gen = _noise_generator(c.seed)
    net = build_network(c, head, obs_shape, n_actions, noise_gen).to(device)
    has_target = c.target_update_interval > 0  # else the online network is its own target
    flat, target_net, flat_target = online_and_target(
        net, lambda: build_network(c, head, obs_shape, n_actions, noise_gen).to(device), has_target)
    opt = FlatAdam(flat, c.learning_rate, eps=c.optimizer_eps)

    loop.begin(resume_state, net, target_net if has_target else None, opt, generators={"noise_rng": noise_gen})

    def q_values(obs_np: np.ndarray) -> np.ndarray:
        with torch.inference_mode():
            return head.expected_q(net(torch.from_numpy(obs_np).to(device))).cpu().numpy()

    rows = torch.arange(c.batch_size, device=device)

    def gradient_step(o, a, r, d, o2, w) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """One Adam step on the head's loss; returns (loss per transition, mean Q of a, max_a Q)."""
        if c.noisy:  # fresh noise for every update (Fortunato et al. 2018, Algorithm 1)
            reset_noise(net)
            if has_target:
                reset_noise(target_net)
        out = net(o)  # first: its noisy weights, built in the graph, serve net(o2) below
        with torch.no_grad():
            next_out = target_net(o2)
            select = net(o2) if (c.double and has_target) else next_out
            a_star = head.expected_q(select).argmax(dim=-1)
            y = head.target(next_out[rows, a_star], r, d)
        per = head.loss_fn(out[rows, a], y)
        loss = per.mean() if w is None else (w * per).mean()
        flat.grad.zero_()
        loss.backward()
        opt.step(c.max_grad_norm)
        with torch.no_grad():
            q = head.expected_q(out.detach())
            return per.detach(), q[rows, a].mean(), q.max(dim=-1).values.mean()

    gradient_steps = c.gradient_steps if c.gradient_steps > 0 else c.train_freq * c.n_envs
    total = c.total_timesteps
    logged: list[tuple] = []  # (loss, mean Q of the taken actions, mean max Q) per update since the last log row

    def train_phase() -> float:
        beta = linear_schedule(c.per_beta0, 1.0, 1.0, loop.step / total)
        idx_all = None if c.prioritized else buffer.sample_indices(c.batch_size, gradient_steps)
        loss_sum = 0.0
        for g in range(gradient_steps):
            if c.prioritized:
                idx, w_np = buffer.sample(c.batch_size, beta)
                w = torch.from_numpy(w_np).to(device)
            else:
                idx, w = idx_all[g], None
            o, a, r, d, o2 = (torch.from_numpy(x).to(device) for x in buffer.take(idx))
            per, q_a, q_max = gradient_step(o, a, r, d, o2, w)
            if c.prioritized:
                buffer.update_priorities(idx, per.cpu().numpy())
            loss = per.mean() if w is None else (w * per).mean()
            logged.append((loss, q_a, q_max))
            loss_sum += float(loss)
        loop.n_updates += gradient_steps
        return loss_sum

    def explore_rate(step: int, episodes: int) -> float:
        return 0.0 if c.noisy else epsilon(c, step, episodes)

    def act(obs: np.ndarray, step: int, episodes: int) -> np.ndarray:
        return epsilon_greedy_actions(q_values, obs, explore_rate(step, episodes), n_actions, loop.rng_explore)

    def sync_target() -> None:
        update_target(flat_target, flat, c.tau)

    run.start(total, progress=progress, start_step=loop.step)
    with loop:  # closes the environments, also on an exception
        while loop.step < total and not run.should_stop:
            loop.collect(act, sync_target if has_target else None)
            if loop.ready_to_train():
                if not run.check_finite(loop.step, train_phase()):
                    break
            if loop.log_due():
                # Stable-Baselines3's names (rollout/exploration_rate, train/n_updates in TensorBoard)
                row = {"exploration_rate": explore_rate(loop.step, loop.episodes), "n_updates": loop.n_updates,
                       "learning_rate": c.learning_rate}
                if logged:
                    stacked = torch.stack([torch.stack(t) for t in logged])
                    row.update(loss=float(stacked[:, 0].mean()), q_mean=float(stacked[:, 1].mean()),
                               q_max=float(stacked[-1, 2]))
                loop.log(row)
                logged.clear()
            run.maybe_checkpoint(loop.step, loop.state)
    return run.finish(loop.step, loop.state)


def make_policy(checkpoint_state: dict, config: DistributionalConfig, head: Head
                ) -> Callable[[np.ndarray, bool], np.ndarray]:
    """``act(obs_batch, deterministic)``: greedy by the distribution's mean (noisy layers at their
    mean weights), or epsilon-greedy with the final epsilon."""
    set_torch_threads(config.torch_threads)
    try:
        obs_shape = tuple(int(d) for d in checkpoint_state["obs_shape"])
        n_actions = int(checkpoint_state["n_actions"])
        net = build_network(config, head, obs_shape, n_actions)
        net.load_state_dict(checkpoint_state["model"])
    except (KeyError, RuntimeError, TypeError) as exc:
        raise CheckpointError(f"checkpoint does not hold a {config.ALGO} network that fits its config: {exc}") from exc
    net.eval()  # NoisyLinear acts with its mean weights: evaluation is deterministic

    def q_values(obs: np.ndarray) -> np.ndarray:
        with torch.inference_mode():
            return head.expected_q(net(torch.from_numpy(obs))).numpy()

    return q_policy(q_values, obs_shape, n_actions, config)


def learner(name: str, head_of: Callable[[DistributionalConfig], Head]) -> tuple[Callable, Callable]:
    """The registry's ``train`` and ``make_policy`` of the distributional learner ``name``: the loop
    above with the head ``head_of(config)`` (what each algorithm file declares)."""

    def train_learner(config: DistributionalConfig, run: Run | None = None, *, resume_state: dict | None = None,
                      progress: bool = False, env_fn: Callable | None = None) -> TrainResult:
        return train(config, head_of(config), name, run, resume_state=resume_state, progress=progress, env_fn=env_fn)

    def policy_of_learner(checkpoint_state: dict, config: DistributionalConfig) -> Callable[[np.ndarray, bool], np.ndarray]:
        return make_policy(checkpoint_state, config, head_of(config))

    train_learner.__doc__ = f"Train {name} as ``config`` says (see :func:`bellmanrl.deep.distributional.train`)."
    policy_of_learner.__doc__ = "``act(obs_batch, deterministic)``: greedy by the expected return."
    return train_learner, policy_of_learner
