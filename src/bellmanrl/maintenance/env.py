"""``bellmanrl/Maintenance-v0``: one machine, Weibull-failing components, one planner.

See :class:`MaintenanceEnv` for the full description; the step rules are written once, in
:mod:`bellmanrl.maintenance.dynamics`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from bellmanrl.errors import ConfigError
from bellmanrl.maintenance.config import MaintenanceConfig, load_config
from bellmanrl.maintenance.dynamics import MachineEvents, MaintenanceSystem
from bellmanrl.maintenance.model import MaintenanceModel, build_model

__all__ = ["MaintenanceEnv", "OBS_MODES"]

#: Observation encodings: the model's state index, the raw tuple, or a float vector for deep agents.
OBS_MODES = ("discrete", "tuple", "vector")


class MaintenanceEnv(gymnasium.Env):
    """Predictive maintenance of one machine whose components fail at Weibull-distributed times.

    ## Description
    A machine has components (default two, Weibull shape 2 and scale 4 and 8 steps). Each
    fails at a hidden whole step ``f`` drawn from its discretized Weibull law at renewal. The
    planner sees ages, not ``f``, and decides each step whether to send a technician (default
    one, planned repair times 2 and 3 steps) to maintain a component before it fails, or to
    wait. A failed component stops the machine until a technician repairs it (a corrective
    repair, twice as long as a planned one by default).

    ## Action space
    ``Discrete(1 + T * C)``: 0 waits, ``1 + t * C + c`` sends technician ``t`` to component ``c``
    (default: 0 wait, 1 maintain c1, 2 maintain c2). ``info["action_mask"]`` marks valid ones.

    ## Observation space
    The observation ``(z, g_1..g_T, w_1..w_C, l_1..l_C, e, k)``: machine working (0), under
    maintenance (1) or broken down (2); technicians free/busy; components working (0) or
    failed (1); their ages in operating steps, capped where survival falls below ``1e-6``
    (15 and 30 by default); remaining service steps ``e``; ``k`` = 1 + the component being
    serviced (0 if none). Encoded by ``obs_mode``:

    - ``"discrete"`` (default): ``Discrete(S)``, the index of the observation in the exact model
      (:mod:`bellmanrl.maintenance.model`), for tabular learners;
    - ``"tuple"``: a ``Tuple`` of ``Discrete`` spaces, the raw tuple (hashable);
    - ``"vector"``: ``Box(float32)`` of the same numbers, for deep agents.

    ## Rewards (per step)
    1 if the machine operated and still works; ``1 - eta`` on each step of a maintenance, with
    ``eta = (f - l) / (f + l)`` if ``f > l`` else 1, from the component's age ``l`` when it began
    (a corrective repair earns 0); 0 while broken down; -2 for an invalid action (a machine
    already being serviced, a busy technician, a working component of a broken machine),
    which otherwise acts as "wait".

    ## Episode
    Starts with all components new. Never terminates; truncated after ``horizon`` steps
    (200: under the corrective policy c1 fails about 18 times and c2 about 9 times per episode).

    ## Objective
    ``E[sum_t gamma^t r_t]``, ``gamma = 0.95``, the quantity the exact model is solved for and
    the comparison scores (``gamma^200 < 4e-5``, so the truncated tail does not matter).

    ## Arguments
    ``config``: a preset name (``"single"``), a TOML path, a mapping or a
    :class:`MaintenanceConfig`; keyword overrides (``shapes=[2, 2]``, ``scales=[4, 8]``,
    ``repair_times=[[2, 3]]``, ``horizon``, ``gamma``, ...) are applied on top.
    ``dynamics="weibull"`` (default) simulates hidden failure steps and pays realized
    ``1 - eta``; ``dynamics="model"`` samples from the exact model instead (expected ``1 - eta``).
    Whenever the exact model is built (discrete observations, or model dynamics) it is
    ``env.unwrapped.mdp``, with ``env.unwrapped.samples_model`` saying whether the steps are
    drawn from it (then compiled tabular learners may sample it directly).

    ## Version history
    - v0: first version.
    """

    metadata = {"render_modes": ["ansi"], "render_fps": 4}

    def __init__(
        self,
        config: str | Path | dict | MaintenanceConfig | None = None,
        *,
        obs_mode: str = "discrete",
        dynamics: str = "weibull",
        render_mode: str | None = None,
        **overrides: Any,
    ) -> None:
        cfg = load_config(config, **overrides)
        if cfg.n_machines != 1:
            raise ConfigError(
                f"Maintenance-v0 has one machine, got n_machines={cfg.n_machines}; use bellmanrl/MultiMaintenance-v0"
            )
        if obs_mode not in OBS_MODES:
            raise ConfigError(f"obs_mode must be one of {', '.join(OBS_MODES)}, got {obs_mode!r}")
        if dynamics not in ("weibull", "model"):
            raise ConfigError(f"dynamics must be 'weibull' or 'model', got {dynamics!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(f"render_mode must be None or 'ansi', got {render_mode!r}")
        self.config = cfg
        self.obs_mode, self.dynamics, self.render_mode = obs_mode, dynamics, render_mode
        self.system = MaintenanceSystem(cfg)
        self.exact_model: MaintenanceModel | None = None
        if obs_mode == "discrete" or dynamics == "model":
            self.exact_model = build_model(cfg)
        # The exact model, read by bellmanrl.envs.model_of like every other env's: with the
        # Weibull simulator it describes the steps exactly but does not draw them.
        self.mdp = self.exact_model.mdp if self.exact_model is not None else None
        self.samples_model = dynamics == "model"
        self.action_space = spaces.Discrete(cfg.n_actions)
        high = self.system.observation_high()
        if obs_mode == "discrete":
            self.observation_space = spaces.Discrete(self.exact_model.mdp.n_states)
        elif obs_mode == "tuple":
            self.observation_space = spaces.Tuple(tuple(spaces.Discrete(int(h) + 1) for h in high))
        else:
            self.observation_space = spaces.Box(0.0, high.astype(np.float32), dtype=np.float32)
        self._t = 0
        self._s = 0  # model state (dynamics="model")
        self._last: MachineEvents | None = None

    @property
    def episode_horizon(self) -> int:
        """Steps after which the environment truncates itself (read by the tabular fast path)."""
        return int(self.config.horizon)

    # ------------------------------------------------------------------ Gymnasium API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._t = 0
        self._last = None
        self.system.reset(self.np_random)
        self._s = 0
        return self._obs(), {"action_mask": self._mask()}

    def step(self, action):
        a = int(action)
        if not 0 <= a < self.config.n_actions:  # (faster than action_space.contains)
            raise ConfigError(f"action {action!r} is outside Discrete({self.action_space.n})")
        if self.dynamics == "model":
            mask = self._mask()
            self._s, reward = self.exact_model.mdp.sample_step(self._s, a, self.np_random)
            ev = MachineEvents(reward=reward, invalid=not mask[a])
            info = {"action_mask": self._mask(), "invalid": ev.invalid}
        else:
            ev = self.system.step([a], self.np_random)[0]
            reward = ev.reward
            info = ev.info(self._mask())
        self._last = ev
        self._t += 1
        truncated = self._t >= self.config.horizon
        return self._obs(), float(reward), False, truncated, info

    def render(self):
        if self.render_mode != "ansi":
            return None
        return self.describe() + "\n"

    # ------------------------------------------------------------------ helpers
    def observation_tuple(self) -> tuple[int, ...]:
        """The current observation as the raw tuple ``(z, g.., w.., l.., e, k)``."""
        if self.dynamics == "model":
            return self.exact_model.states[self._s]
        return self.system.observation(0)

    def describe(self) -> str:
        """One line: time, machine state, components with ages, service in progress."""
        key = self.observation_tuple()
        T, C = self.config.n_technicians, self.config.n_components
        names = [c.name for c in self.config.components]
        w, l = key[1 + T : 1 + T + C], key[1 + T + C : 1 + T + 2 * C]
        comps = " ".join(f"{n}:{'FAILED' if f else 'ok'}@{a}" for n, f, a in zip(names, w, l))
        state = ("working", "maintenance", "breakdown")[key[0]]
        svc = f" servicing {names[key[-1] - 1]} ({key[-2]} steps left)" if key[-1] else ""
        return f"t={self._t:4d} {state:11s} {comps}{svc}"

    def _obs(self):
        if self.obs_mode == "discrete":
            if self.dynamics == "model":
                return self._s
            return self.exact_model.index[self.system.observation(0)]
        key = self.observation_tuple()
        if self.obs_mode == "tuple":
            return key
        return np.asarray(key, dtype=np.float32)

    def _mask(self) -> np.ndarray:
        if self.dynamics == "weibull":
            return self.system.action_mask(0)
        d = self.exact_model.decode(self._s)
        mask = np.zeros(self.config.n_actions, dtype=np.int8)
        mask[0] = 1
        if not d["k"]:
            for a in range(1, self.config.n_actions):
                _, c = self.config.decode_action(a)
                if not any(d["w"]) or d["w"][c]:
                    mask[a] = 1
        return mask
