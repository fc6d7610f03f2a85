"""A policy-gradient network's checkpoint: what it holds, restoring it, and acting from it.

REINFORCE, the one-step actor-critic, A2C and PPO save the same things (network, optimizer,
sampler and global random states, and the spaces the network was built for, so that the
policy is rebuilt without making the environment) and act the same way in ``evaluate`` and
``record`` (:func:`make_actor_fn`).
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import torch

from bellmanrl.deep.envs import SpaceInfo, spaces_of
from bellmanrl.deep.networks import ActorCritic, env_actions
from bellmanrl.deep.run import capture_rng, restore_rng
from bellmanrl.errors import CheckpointError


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


def start_sampler(seed: int, resume_state: dict | None, model: "ActorCritic", opt: torch.optim.Optimizer
                  ) -> torch.Generator:
    """The generator the policy samples from, seeded by ``seed`` for a new run; when resuming,
    it, ``model``, ``opt`` and the global random states are restored (:func:`restore_training`)."""
    gen = torch.Generator().manual_seed(int(seed))
    if resume_state:
        restore_training(resume_state, model, opt, gen)
    return gen


def policy_from_checkpoint(build_model, checkpoint_state: dict, config) -> Callable:
    """``act(obs_batch, deterministic) -> actions`` from a checkpoint, for evaluate and record.

    ``build_model(config, info)`` is the algorithm's own network constructor.
    """
    info = info_from_checkpoint(checkpoint_state, config)
    model = build_model(config, info)
    model.load_state_dict(checkpoint_state["model"])
    return make_actor_fn(model, info[3], info[4], seed=config.seed)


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
