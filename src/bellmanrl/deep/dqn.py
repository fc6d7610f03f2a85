"""Deep Q-Network (Mnih et al. 2015) with Double DQN, Dueling heads, n-step returns and PER.

Reads top to bottom: the config, the network, the acting rule, the update, the loop.

* Replay: uniform (or prioritized, Schaul et al. 2016) over ``(s, a, G, discount, s')`` with
  ``discount = gamma^k (1 - terminated)`` -- a truncated episode bootstraps from its real last
  observation, a terminated one does not (:mod:`bellmanrl.deep.value_targets`).
* Target network: copied every ``target_update_interval`` environment steps (``tau = 1``) or
  moved by Polyak averaging ``theta' <- tau theta + (1 - tau) theta'``. With
  ``target_update_interval = 0`` there is none: the online network is its own target, which
  moves with every update (the lecture's argument for a target network, shown in
  ``examples/target_network.py``).
* Schedule: epsilon falls linearly from ``exploration_initial_eps`` to ``exploration_final_eps``
  over the first ``exploration_fraction`` of ``total_timesteps`` (``exploration_schedule =
  "linear"``), or is multiplied by ``epsilon_decay`` after every episode down to
  ``exploration_final_eps`` (``"exponential"``); actions are uniform random until
  ``learning_starts``.
* Update: every ``train_freq`` vector steps, ``gradient_steps`` Adam steps on Huber (or squared)
  TD errors, gradient norm clipped to ``max_grad_norm``. The counts follow Stable-Baselines3's
  DQN so that rl-baselines3-zoo hyperparameters mean the same thing here.

Speed: for the scalar TD losses (Huber, squared; :data:`bellmanrl.deep.q_step.LOSSES` says
which losses have one) on plain MLP Q networks on CPU the gradient step is written out
(:mod:`bellmanrl.deep.q_step`, checked against autograd): no graph, weight gradients written
straight into one flat buffer (:mod:`bellmanrl.deep.flat`), clip plus Adam in one compiled pass.
The minibatches of a training phase are drawn and gathered at once, and (without Double DQN)
their targets come from one chunked forward pass of the target net, which does not move within
a phase. Acting is a compiled forward pass over NumPy views of the weights. Torch runs on one
thread by default: on a machine with few cores a second torch thread spins while Python works
and slows the whole loop down. Denormals are flushed to zero
(:func:`~bellmanrl.deep.run.set_torch_threads`), which keeps Adam on dead units at full speed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, ClassVar

import numpy as np
import torch
import torch.nn.functional as F

from bellmanrl.deep import q_step
from bellmanrl.deep.flat import FlatAdam, online_and_target, update_target
from bellmanrl.deep.networks import QNetwork
from bellmanrl.deep.mlp_backprop import compiled_mlp
from bellmanrl.deep.q_config import QConfig, epsilon
from bellmanrl.deep.q_loop import ReplayLoop, uniform_actions
from bellmanrl.deep.q_step import td_loss
from bellmanrl.deep.run import Run, TrainResult, set_torch_threads
from bellmanrl.deep.value_targets import double_q_target, linear_schedule, q_learning_target
from bellmanrl.errors import CheckpointError

NAME = "dqn"


@dataclass(frozen=True)
class Config(QConfig):
    """Hyperparameters of DQN; names and meanings follow Stable-Baselines3's ``DQN``
    (the shared ones are declared in :class:`~bellmanrl.deep.q_config.QConfig`)."""

    ALGO: ClassVar[str] = NAME

    loss: str = "huber"
    """TD loss: ``huber`` (smooth L1, delta 1) or ``mse``."""
    hand_gradients: bool = True
    """Plain MLP Q networks on CPU: the written-out gradient step of :mod:`bellmanrl.deep.q_step`
    (same numbers as autograd, about twice as fast); false forces autograd."""

    #: Old names of renamed fields, still read from config files and saved runs for one release.
    RENAMED_FIELDS: ClassVar[dict[str, str]] = {"adam_eps": "optimizer_eps"}

    def __post_init__(self):
        super().__post_init__()
        self.need(self.loss in ("huber", "mse"), f"loss must be 'huber' or 'mse', got {self.loss!r}")


# --------------------------------------------------------------------------- acting


def q_values_fn(q: QNetwork, device: torch.device) -> Callable[[np.ndarray], np.ndarray]:
    """``obs batch -> Q values`` (NumPy in and out) without autograd; wraps the array without copying."""
    def q_values(obs: np.ndarray) -> np.ndarray:
        with torch.inference_mode():
            return q(torch.from_numpy(obs).to(device)).cpu().numpy()

    return q_values


def epsilon_greedy_actions(q_values_fn, obs: np.ndarray, eps: float, n_actions: int, rng: np.random.Generator) -> np.ndarray:
    """Per environment: a uniform random action with probability ``eps``, else argmax Q (lowest index on ties)."""
    n = obs.shape[0]
    explore = rng.random(n) < eps
    if explore.all():
        return uniform_actions(rng, n_actions, n)
    actions = q_values_fn(obs).argmax(axis=-1)
    if explore.any():
        actions = np.where(explore, uniform_actions(rng, n_actions, n), actions)
    return actions


def q_policy(q_values, obs_shape, n_actions: int, config) -> Callable[[np.ndarray, bool], np.ndarray]:
    """``act(obs_batch, deterministic)`` of a trained Q learner: argmax of ``q_values``, or
    epsilon-greedy with the final epsilon (a stream of its own, seeded by ``config.seed``)."""
    rng = np.random.default_rng(np.random.SeedSequence([config.seed, 7919]))
    dtype = np.uint8 if len(obs_shape) == 3 else np.float32

    def act(obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        obs = np.asarray(obs, dtype=dtype)
        if deterministic:
            return q_values(obs).argmax(axis=-1)
        return epsilon_greedy_actions(q_values, obs, config.exploration_final_eps, n_actions, rng)

    return act


# --------------------------------------------------------------------------- building blocks


def build_q(config: Config, obs_shape, n_actions: int) -> QNetwork:
    """The Q network of ``config`` (its initialization draws from torch's seeded RNG)."""
    return QNetwork(obs_shape, n_actions, config.hidden, config.activation, config.dueling)


# --------------------------------------------------------------------------- training


def train(config: Config, run: Run | None = None, *, resume_state: dict | None = None, progress: bool = False,
          env_fn: Callable | None = None) -> TrainResult:
    """Train DQN as ``config`` says; log into ``run``; return the whole run's episodes.

    ``env_fn`` (a zero-argument env factory) replaces ``gym.make(config.env_id)``; tests use it
    for environments built to check one property. Environments, replay, counters and the acting
    phase are :class:`~bellmanrl.deep.q_loop.ReplayLoop`'s, shared with the distributional learners.
    """
    c = config
    loop = ReplayLoop(c, run, NAME, env_fn)
    run, device, buffer = loop.run, loop.device, loop.buffer
    obs_shape, n_actions = loop.obs_shape, loop.n_actions
    q = build_q(c, obs_shape, n_actions).to(device)
    has_target = c.target_update_interval > 0  # else the online network is its own target
    flat, q_target, flat_target = online_and_target(q, lambda: build_q(c, obs_shape, n_actions).to(device), has_target)
    opt = FlatAdam(flat, c.learning_rate, eps=c.optimizer_eps)

    loop.begin(resume_state, q, q_target if has_target else None, opt)

    # The written-out gradient step: chosen by the loss (one whose gradient q_step implements),
    # then only where its kernel applies (a plain MLP on CPU); otherwise autograd on the same flat buffers.
    written_out = c.hand_gradients and q_step.has_written_out_gradient(c.loss) and device.type == "cpu"
    layers = q_step.mlp_layers(q) if written_out else None
    fast = q_step.QStep(q, flat, opt, c.loss, c.max_grad_norm, c.batch_size) if layers is not None else None
    act_np = compiled_mlp(layers) if layers is not None else q_values_fn(q, device)
    target_layers = q_step.mlp_layers(q_target) if layers is not None else None

    def target_q(o2: torch.Tensor) -> torch.Tensor:
        return q_target(o2) if target_layers is None else q_step.q_values_in_chunks(target_layers, o2)

    gradient_steps = c.gradient_steps if c.gradient_steps > 0 else c.train_freq * c.n_envs
    huber = c.loss == "huber"
    total = c.total_timesteps
    phases: list[tuple] = []  # (td errors, targets, weights) of each phase since the last log row
    last_obs = None  # observations of the last minibatch: the states of the q_max statistic

    def act(obs: np.ndarray, step: int, episodes: int) -> np.ndarray:
        return epsilon_greedy_actions(act_np, obs, epsilon(c, step, episodes), n_actions, loop.rng_explore)

    synced_at = None  # n_updates at the last copy into the target (None: the target may differ)

    def sync_target() -> None:
        # A copy (tau = 1) with no gradient step since the last one would write the same weights:
        # skipped, as in the zoo's 100k random steps (a 6.7 MB copy every 1000 steps).
        nonlocal synced_at
        if c.tau >= 1.0 and synced_at == loop.n_updates:
            return
        update_target(flat_target, flat, c.tau)
        synced_at = loop.n_updates

    def autograd_step(o, a, target, td_out, weights=None) -> None:
        """One step by autograd (dueling heads, CNNs, ``hand_gradients = false``)."""
        with torch.enable_grad():
            q_sa = q(o).gather(1, a.unsqueeze(1)).squeeze(1)
            td = q_sa - target
            per = F.smooth_l1_loss(q_sa, target, reduction="none") if huber else td * td
            loss = per.mean() if weights is None else (weights * per).mean()
            flat.grad.zero_()
            loss.backward()
        td_out.copy_(td)
        opt.step(c.max_grad_norm)

    def online_q(o):
        return fast.q_values(o) if fast is not None else q(o)

    def train_phase() -> float:
        """``gradient_steps`` Adam steps; keeps the TD errors for the next log row; returns their sum."""
        nonlocal last_obs
        G, B = gradient_steps, c.batch_size
        tds = torch.empty(G, B, device=device)
        targets = torch.empty(G, B, device=device)
        weights = torch.ones(G, B, device=device) if c.prioritized else None
        if fast is not None:  # the written-out step reads and writes NumPy views of these
            tds_np, targets_np = tds.numpy(), targets.numpy()
            weights_np = weights.numpy() if weights is not None else None
        if c.prioritized:
            beta = linear_schedule(c.per_beta0, 1.0, 1.0, loop.step / total)
        else:
            # One draw and one gather for the whole phase; a target net does not move within a
            # phase (it is updated on environment steps), so one forward pass gives all its values.
            idx = buffer.sample_indices(B, G)
            arrays = buffer.take(idx)
            o_all, a_all, r_all, d_all, o2_all = (torch.from_numpy(x).to(device) for x in arrays)
            if has_target:
                q_next_all = target_q(o2_all.reshape(G * B, *obs_shape)).reshape(G, B, n_actions)
                if not c.double:
                    targets.copy_(q_learning_target(r_all, d_all, q_next_all))
        for g in range(G):
            if c.prioritized:
                idx_g, w = buffer.sample(B, beta)
                o_np, a_np, r_np, d_np, o2_np = buffer.take(idx_g)
                o, a, r, d, o2 = (torch.from_numpy(x).to(device) for x in (o_np, a_np, r_np, d_np, o2_np))
                weights[g] = torch.from_numpy(w)
                q_next = target_q(o2)
                targets[g] = (double_q_target(r, d, q_next, online_q(o2)) if c.double
                              else q_learning_target(r, d, q_next))
            else:
                o, a = o_all[g], a_all[g]
                a_np = arrays[1][g]
                if not has_target:  # the online net is the target: its values move every step
                    targets[g] = q_learning_target(r_all[g], d_all[g], online_q(o2_all[g]))
                elif c.double:
                    targets[g] = double_q_target(r_all[g], d_all[g], q_next_all[g], online_q(o2_all[g]))
            if fast is not None:
                fast(o, a_np, targets_np[g], tds_np[g], weights_np[g] if c.prioritized else None)
            else:
                autograd_step(o, a, targets[g], tds[g], weights[g] if c.prioritized else None)
            if c.prioritized:
                buffer.update_priorities(idx_g, tds[g].cpu().numpy())
        loop.n_updates += G
        last_obs = o
        phases.append((tds, targets, weights))
        return float(tds.sum())  # finite exactly when every loss of the phase is

    run.start(total, progress=progress, start_step=loop.step)
    with loop:  # closes the environments, also on an exception
        while loop.step < total and not run.should_stop:
            loop.collect(act, sync_target if has_target else None)
            if loop.ready_to_train():
                with torch.no_grad():
                    td_sum = train_phase()
                if not run.check_finite(loop.step, td_sum):
                    break
            if loop.log_due():
                # Stable-Baselines3's names: epsilon is rollout/exploration_rate in TensorBoard
                row = {"exploration_rate": epsilon(c, loop.step, loop.episodes), "n_updates": loop.n_updates,
                       "learning_rate": c.learning_rate}
                if phases:  # losses computed here, once a row, not after every phase
                    tds_all = torch.cat([t for t, _, _ in phases])
                    q_all = tds_all + torch.cat([y for _, y, _ in phases])
                    w_all = torch.cat([w for _, _, w in phases]) if c.prioritized else None
                    row.update(loss=float(td_loss(tds_all, huber, w_all).mean()), q_mean=float(q_all.mean()))
                    with torch.no_grad():  # mean over the last minibatch of max_a Q(s, a): diverges without a target net
                        row["q_max"] = float(online_q(last_obs).max(dim=-1).values.mean())
                loop.log(row)
                phases.clear()
            run.maybe_checkpoint(loop.step, loop.state)
    return run.finish(loop.step, loop.state)


def train_seeds(configs: list[Config], runs: list[Run], *, resume_states: list[dict | None] | None = None,
                progress: bool = False, env_fn: Callable | None = None) -> list[TrainResult]:
    """Train one DQN per config (one a seed) together, with K stacked Q networks and batched arithmetic.

    Written over a seed axis in :mod:`bellmanrl.deep.dqn_seeds` (what is batched, what falls back to
    :func:`train` seed after seed); each seed logs into its own ``runs[i]`` as a single run would.
    """
    from bellmanrl.deep.dqn_seeds import train_seeds as batched

    return batched(configs, runs, resume_states=resume_states, progress=progress, env_fn=env_fn)


# --------------------------------------------------------------------------- acting from a checkpoint


def make_policy(checkpoint_state: dict, config: Config) -> Callable[[np.ndarray, bool], np.ndarray]:
    """``act(obs_batch, deterministic)``: greedy Q actions, or epsilon-greedy with the final epsilon."""
    set_torch_threads(config.torch_threads)
    try:
        obs_shape = tuple(int(d) for d in checkpoint_state["obs_shape"])
        n_actions = int(checkpoint_state["n_actions"])
        q = build_q(config, obs_shape, n_actions)
        q.load_state_dict(checkpoint_state["model"])
    except (KeyError, RuntimeError, TypeError) as exc:
        raise CheckpointError(f"checkpoint does not hold a DQN network that fits its config: {exc}") from exc
    q.eval()
    return q_policy(q_values_fn(q, torch.device("cpu")), obs_shape, n_actions, config)
