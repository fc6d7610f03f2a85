"""``bellmanrl/MultiMaintenance-v0``: machines sharing technicians, one agent per machine.

:class:`MultiMaintenanceEnv` is a PettingZoo ``ParallelEnv``: every machine's agent sees its
local observation ``(z_1..z_M, g_1..g_T, w.., l.., e_m, k_m)`` (the states of all machines and
technicians, its own components, ages and service) and all agents act at once.
:class:`CentralizedMaintenanceEnv` wraps the same system as a single-agent Gymnasium
environment with a joint action, for single-agent methods. Both drive
:class:`~bellmanrl.maintenance.dynamics.MaintenanceSystem`, whose docstring has the rules;
the one that matters here: when two machines claim one technician in the same step, the
machine of lower index gets it and the others' actions are invalid (reward -2).
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from bellmanrl.errors import ConfigError
from bellmanrl.maintenance.config import MaintenanceConfig, load_config
from bellmanrl.maintenance.dynamics import MaintenanceSystem
from bellmanrl.validation import need

__all__ = ["CentralizedMaintenanceEnv", "MultiMaintenanceEnv"]


def _multi_config(config: str | Path | dict | MaintenanceConfig | None, overrides: dict[str, Any], obs_mode: str,
                  obs_modes: tuple[str, str]) -> MaintenanceConfig:
    """The config of a multi-machine environment (``None``: the ``"multi"`` preset); checks ``obs_mode``."""
    cfg = load_config(config if config is not None else "multi", **overrides)
    need(obs_mode in obs_modes, f"obs_mode must be {obs_modes[0]!r} or {obs_modes[1]!r}, got {obs_mode!r}")
    return cfg


class MultiMaintenanceEnv(ParallelEnv):
    """Several machines with Weibull-failing components sharing technicians; one agent per machine.

    ## Agents
    ``machine_0 .. machine_{M-1}`` (default two machines, two technicians with repair times
    ``[6, 3]`` and ``[3, 6]``, components as in ``Maintenance-v0``).

    ## Spaces
    Actions ``Discrete(1 + T * C)`` per agent (0 waits, ``1 + t * C + c`` sends technician ``t``
    to component ``c``). Observations, by ``obs_mode``: ``"multidiscrete"`` (default,
    ``MultiDiscrete``: integer entries, ``tuple(obs)`` is a hashable tabular state) or
    ``"vector"`` (``Box(float32)``, for deep agents).

    ## Rewards and episode
    Per machine as in ``Maintenance-v0``; a technician claimed by two machines in one step goes
    to the lower index, the other action is invalid. Episodes truncate after ``horizon`` steps
    (all agents at once) and never terminate. ``infos[agent]["action_mask"]`` marks the
    actions valid for that machine now (claims by other machines in the same step are not
    known in advance).
    """

    metadata = {"name": "bellmanrl_multi_maintenance_v0", "render_modes": ["ansi"], "is_parallelizable": True}

    def __init__(
        self,
        config: str | Path | dict | MaintenanceConfig | None = "multi",
        *,
        obs_mode: str = "multidiscrete",
        render_mode: str | None = None,
        **overrides: Any,
    ) -> None:
        cfg = _multi_config(config, overrides, obs_mode, ("multidiscrete", "vector"))
        need(render_mode is None or render_mode == "ansi", f"render_mode must be None or 'ansi', got {render_mode!r}")
        self.config, self.obs_mode, self.render_mode = cfg, obs_mode, render_mode
        self.system = MaintenanceSystem(cfg)
        self.possible_agents = [f"machine_{m}" for m in range(cfg.n_machines)]
        self.agents: list[str] = []
        high = self.system.observation_high()
        if obs_mode == "multidiscrete":
            self._obs_space = spaces.MultiDiscrete(high + 1)
        else:
            self._obs_space = spaces.Box(0.0, high.astype(np.float32), dtype=np.float32)
        self._act_space = spaces.Discrete(cfg.n_actions)
        self._rng = np.random.default_rng()
        self._t = 0

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent: str) -> gymnasium.Space:
        return self._obs_space

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent: str) -> gymnasium.Space:
        return self._act_space

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
            for space in (self._obs_space, self._act_space):
                space.seed(int(np.random.SeedSequence(seed).generate_state(1)[0]))
        self.agents = list(self.possible_agents)
        self._t = 0
        self.system.reset(self._rng)
        obs = {a: self._obs(m) for m, a in enumerate(self.agents)}
        infos = {a: {"action_mask": self.system.action_mask(m)} for m, a in enumerate(self.agents)}
        return obs, infos

    def step(self, actions: dict[str, int]):
        if not self.agents:
            raise ConfigError("step() called on a finished episode; call reset()")
        joint = []
        for agent in self.possible_agents:
            a = int(actions.get(agent, 0))
            if not 0 <= a < self._act_space.n:
                raise ConfigError(f"action {a} of {agent} is outside Discrete({self._act_space.n})")
            joint.append(a)
        events = self.system.step(joint, self._rng)
        self._t += 1
        done = self._t >= self.config.horizon
        agents = self.possible_agents
        obs = {a: self._obs(m) for m, a in enumerate(agents)}
        rewards = {a: float(events[m].reward) for m, a in enumerate(agents)}
        terminations = {a: False for a in agents}
        truncations = {a: done for a in agents}
        infos = {a: events[m].info(self.system.action_mask(m)) for m, a in enumerate(agents)}
        if done:
            self.agents = []
        return obs, rewards, terminations, truncations, infos

    def render(self):
        if self.render_mode != "ansi":
            return None
        s = self.system
        lines = [f"t={self._t}"]
        for m in range(s.M):
            comps = " ".join(
                f"{c.name}:{'FAILED' if s.failed[m][i] else 'ok'}@{s.age[m][i]}" for i, c in enumerate(self.config.components)
            )
            svc = f" tech {s.svc_tech[m]} on {self.config.components[s.svc_comp[m]].name} ({s.remaining[m]} left)" if s.svc_comp[m] >= 0 else ""
            lines.append(f"  machine {m}: {('working', 'maintenance', 'breakdown')[s.status(m)]} {comps}{svc}")
        return "\n".join(lines) + "\n"

    def close(self) -> None:
        pass

    def _obs(self, m: int):
        key = self.system.observation(m)
        return np.asarray(key, dtype=np.int64 if self.obs_mode == "multidiscrete" else np.float32)


class CentralizedMaintenanceEnv(gymnasium.Env):
    """All machines under one agent: a Gymnasium environment with a joint action.

    ## Spaces
    Action ``Discrete(A ** M)``: joint action ``a = a_0 + A * a_1 + A^2 * a_2 ...`` with each
    ``a_m`` a machine action. Observation, by ``obs_mode``: ``"tuple"`` (default; a hashable tuple
    ``(z_1..z_M, g_1..g_T, then per machine w.., l.., e, k)``, as a ``Tuple`` of ``Discrete``) or
    ``"vector"`` (``Box(float32)``). ``info["action_mask"]`` marks joint actions in which every
    machine's action is valid and no technician is claimed twice.

    ## Rewards
    The sum of the machines' rewards.
    """

    metadata = {"render_modes": ["ansi"], "render_fps": 4}

    def __init__(
        self,
        config: str | Path | dict | MaintenanceConfig | None = "multi",
        *,
        obs_mode: str = "tuple",
        render_mode: str | None = None,
        **overrides: Any,
    ) -> None:
        cfg = _multi_config(config, overrides, obs_mode, ("tuple", "vector"))
        self.config, self.obs_mode, self.render_mode = cfg, obs_mode, render_mode
        self.system = MaintenanceSystem(cfg)
        M, A = cfg.n_machines, cfg.n_actions
        self._A, self._M = A, M
        self.action_space = spaces.Discrete(A**M)
        high = self.system.observation_high()
        T = cfg.n_technicians
        local = high[M + T :]  # w.., l.., e, k of one machine
        self._high = np.concatenate([high[: M + T]] + [local] * M)
        if obs_mode == "tuple":
            self.observation_space = spaces.Tuple(tuple(spaces.Discrete(int(h) + 1) for h in self._high))
        else:
            self.observation_space = spaces.Box(0.0, self._high.astype(np.float32), dtype=np.float32)
        self._t = 0

    def joint_action(self, actions: list[int]) -> int:
        """Encode per-machine actions as one joint action."""
        return int(sum(a * self._A**m for m, a in enumerate(actions)))

    def split_action(self, a: int) -> list[int]:
        """Decode a joint action into per-machine actions."""
        out = []
        for _ in range(self._M):
            a, r = divmod(int(a), self._A)
            out.append(r)
        return out

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._t = 0
        self.system.reset(self.np_random)
        return self._obs(), {"action_mask": self._mask()}

    def step(self, action):
        a = int(action)
        if not self.action_space.contains(a):
            raise ConfigError(f"action {action!r} is outside Discrete({self.action_space.n})")
        events = self.system.step(self.split_action(a), self.np_random)
        self._t += 1
        info = {
            "action_mask": self._mask(),
            "machines": [ev.info(None) for ev in events],
            "invalid": any(ev.invalid for ev in events),
        }
        reward = float(sum(ev.reward for ev in events))
        return self._obs(), reward, False, self._t >= self.config.horizon, info

    def render(self):
        return None

    @staticmethod
    def observe(system: MaintenanceSystem) -> tuple[int, ...]:
        """The joint observation tuple of a system: ``(z.., g.., then per machine w.., l.., e, k)``."""
        M, T = system.M, system.T
        head = system.observation(0)[: M + T]
        return tuple(head) + tuple(x for m in range(M) for x in system.observation(m)[M + T :])

    def joint_mask(self, system: MaintenanceSystem | None = None) -> np.ndarray:
        """``int8`` mask of the valid joint actions of ``system`` (default: this env's)."""
        system = system or self.system
        joint = system.action_mask(self._M - 1)
        for m in range(self._M - 2, -1, -1):
            joint = np.multiply.outer(joint, system.action_mask(m))
        return (joint.ravel() & self._no_conflict).astype(np.int8)

    def _obs(self):
        key = self.observe(self.system)
        if self.obs_mode == "tuple":
            return key
        return np.asarray(key, dtype=np.float32)

    def _mask(self) -> np.ndarray:
        # joint index a = a_0 + A a_1 + ...: the outer product of the local masks, highest machine first
        return self.joint_mask(self.system)

    @functools.cached_property
    def _no_conflict(self) -> np.ndarray:
        """Joint actions in which no technician is claimed by two machines (fixed by the config)."""
        C = self.config.n_components
        ok = np.zeros(self.action_space.n, dtype=np.int8)
        for a in range(self.action_space.n):
            techs = [(x - 1) // C for x in self.split_action(a) if x]
            ok[a] = len(techs) == len(set(techs))
        return ok
