"""The maintenance simulator: machines, Weibull-failing components and shared technicians.

One :class:`MaintenanceSystem` holds the true state of every machine (component ages,
their hidden failure steps, who is being serviced by whom) and advances it one step for a
joint action, one action per machine. The single-machine Gymnasium environment, the
PettingZoo environment and the centralized wrapper all drive this one class, so the rules
below are written once.

Rules of one step
-----------------
1. **Actions** are resolved in machine order 0, 1, ... against the state at the start of the
   step. Action 0 is "no action"; ``1 + t * C + c`` sends technician ``t`` to component ``c``.
   An action is *invalid* when the machine is already being serviced, the technician is busy,
   the technician was already claimed this step by a machine of lower index (lowest index
   wins), or the machine is broken down and ``c`` is not a failed component (a broken machine
   can only have a failed component repaired). An invalid action earns ``invalid_reward``
   (-2) for the step and otherwise acts as "no action".
2. **Service.** A valid dispatch starts servicing at once: a *planned maintenance* of a working
   component takes ``repair_times[t][c]`` steps, a *corrective repair* of a failed one
   ``corrective[t][c]`` steps (twice as long by default). Each service step earns ``1 - eta``,
   fixed when the service began from the component's failure step ``f`` and age ``l``:
   ``eta = (f - l) / (f + l)`` if ``f > l`` else 1 (so a corrective repair earns 0). At the end of
   its last step the component is renewed (age 0, a fresh failure step) and the technician
   is free for the next step.
3. **Operation.** A machine that is not serviced and has no failed component operates: every
   component ages by one step, and a component whose age reaches its failure step fails.
   The step earns 1 if the machine is still working after it, 0 if it broke down.
4. A broken-down machine that is not being repaired earns 0. Ages advance only on steps the
   machine operates (a stopped machine does not wear).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from bellmanrl.maintenance.config import MaintenanceConfig
from bellmanrl.maintenance.weibull import age_cap, one_minus_eta, sample_failure_step

__all__ = ["WORKING", "MAINTENANCE", "BREAKDOWN", "MachineEvents", "MaintenanceSystem", "age_caps"]

#: Machine states ``z`` in observations.
WORKING, MAINTENANCE, BREAKDOWN = 0, 1, 2


def age_caps(config: MaintenanceConfig) -> tuple[int, ...]:
    """Per component, the age at which observations (and the model) stop counting."""
    return tuple(age_cap(c.shape, c.scale, config.survival_eps) for c in config.components)


@dataclass
class MachineEvents:
    """What happened to one machine in one step (for info dicts and the comparison's statistics)."""

    reward: float = 0.0
    #: The machine operated this step and works after it (counts toward availability).
    working: bool = False
    #: Components that failed this step.
    failures: int = 0
    #: A planned maintenance started this step.
    planned: bool = False
    #: A corrective repair started this step.
    corrective: bool = False
    #: ``1 - eta`` of the maintenance started this step (``None`` if none started).
    one_minus_eta: float | None = None
    #: The action was invalid (and acted as "no action").
    invalid: bool = False
    #: Why it was invalid.
    reason: str = ""

    def info(self, mask: np.ndarray | None) -> dict:
        """The step's ``info`` dict of the environments: the action mask and these events
        (``reason`` only for an invalid action)."""
        out = {
            "action_mask": mask,
            "working": self.working,
            "failures": self.failures,
            "planned": self.planned,
            "corrective": self.corrective,
            "one_minus_eta": self.one_minus_eta,
            "invalid": self.invalid,
        }
        if self.invalid:
            out["reason"] = self.reason
        return out


@dataclass
class MaintenanceSystem:
    """The true state of all machines and technicians, advanced by :meth:`step`.

    Attributes are plain Python lists (machines are few, and per-element NumPy access is
    slower than list access at this size). ``fail[m][c]`` is the hidden failure step of
    component ``c`` of machine ``m``, counted from its last renewal; tests may set it.
    """

    config: MaintenanceConfig
    age: list[list[int]] = field(default_factory=list)
    fail: list[list[int]] = field(default_factory=list)
    failed: list[list[bool]] = field(default_factory=list)
    svc_comp: list[int] = field(default_factory=list)
    svc_tech: list[int] = field(default_factory=list)
    remaining: list[int] = field(default_factory=list)
    svc_value: list[float] = field(default_factory=list)
    tech_machine: list[int] = field(default_factory=list)

    def __post_init__(self) -> None:
        cfg = self.config
        self._shapes = [c.shape for c in cfg.components]
        self._scales = [c.scale for c in cfg.components]
        self._planned = [list(r) for r in cfg.repair_times]
        self._corrective = [list(r) for r in cfg.corrective]
        self.caps = age_caps(cfg)
        self.C, self.T, self.M = cfg.n_components, cfg.n_technicians, cfg.n_machines

    # ------------------------------------------------------------------ state
    def reset(self, rng: np.random.Generator) -> None:
        """All components new (age 0, fresh failure steps), all machines working, technicians free."""
        M, C = self.M, self.C
        self.age = [[0] * C for _ in range(M)]
        self.fail = [[sample_failure_step(rng, self._shapes[c], self._scales[c]) for c in range(C)] for _ in range(M)]
        self.failed = [[False] * C for _ in range(M)]
        self.svc_comp = [-1] * M
        self.svc_tech = [-1] * M
        self.remaining = [0] * M
        self.svc_value = [0.0] * M
        self.tech_machine = [-1] * self.T

    def status(self, m: int) -> int:
        """``z_m``: MAINTENANCE while serviced (planned or corrective), BREAKDOWN if a component failed, else WORKING."""
        if self.svc_comp[m] >= 0:
            return MAINTENANCE
        return BREAKDOWN if any(self.failed[m]) else WORKING

    def observation(self, m: int) -> tuple[int, ...]:
        """The local observation of machine ``m`` as a tuple of ints.

        ``(z_1..z_M, g_1..g_T, w_1..w_C, l_1..l_C, e_m, k_m)``: machine states, technicians
        busy (1) or free (0), m's components failed (1) or working (0), their ages (capped at
        :attr:`caps`), the remaining service steps of m, and ``k_m`` = 1 + the component
        being serviced (0 if none). ``k_m`` is needed because with two components nothing
        else says which one is renewed when ``e_m`` reaches 0.
        """
        caps, svc, failed = self.caps, self.svc_comp, self.failed
        out = [MAINTENANCE if svc[j] >= 0 else (BREAKDOWN if True in failed[j] else WORKING) for j in range(self.M)]
        out += [1 if x >= 0 else 0 for x in self.tech_machine]
        out += [1 if f else 0 for f in failed[m]]
        age = self.age[m]
        out += [a if a < cap else cap for a, cap in zip(age, caps)]
        out.append(self.remaining[m])
        out.append(svc[m] + 1)
        return tuple(out)

    def action_mask(self, m: int) -> np.ndarray:
        """``int8`` mask of the actions of machine ``m`` that are valid now (ignoring claims by other machines)."""
        mask = np.zeros(1 + self.T * self.C, dtype=np.int8)
        mask[0] = 1
        if self.svc_comp[m] >= 0:
            return mask
        broken = any(self.failed[m])
        for t in range(self.T):
            if self.tech_machine[t] >= 0:
                continue
            for c in range(self.C):
                if not broken or self.failed[m][c]:
                    mask[1 + t * self.C + c] = 1
        return mask

    # ------------------------------------------------------------------ dynamics
    def step(self, actions: list[int], rng: np.random.Generator) -> list[MachineEvents]:
        """Advance every machine one step under ``actions`` (one int per machine); return their events."""
        C = self.C
        events = [MachineEvents() for _ in range(self.M)]
        claimed: set[int] = set()
        for m, a in enumerate(actions):  # 1. resolve dispatches, lowest machine index first
            if a == 0:
                continue
            t, c = divmod(int(a) - 1, C)
            ev = events[m]
            if self.svc_comp[m] >= 0:
                ev.invalid, ev.reason = True, "machine already under maintenance"
            elif t in claimed:
                ev.invalid, ev.reason = True, f"technician {t} claimed by a machine of lower index"
            elif self.tech_machine[t] >= 0:
                ev.invalid, ev.reason = True, f"technician {t} is busy"
            elif any(self.failed[m]) and not self.failed[m][c]:
                ev.invalid, ev.reason = True, f"machine broken down; component {c} is working"
            else:
                claimed.add(t)
                self._start_service(m, t, c, ev)
        for m in range(self.M):  # 2. service, operate or stand still
            ev = events[m]
            k = self.svc_comp[m]
            if k >= 0:
                ev.reward = self.svc_value[m]
                self.remaining[m] -= 1
                if self.remaining[m] == 0:
                    self._renew(m, k, rng)
            elif not any(self.failed[m]):
                age, fail, failed = self.age[m], self.fail[m], self.failed[m]
                for c in range(C):
                    age[c] += 1
                    if age[c] >= fail[c]:
                        failed[c] = True
                        ev.failures += 1
                ev.working = ev.failures == 0
                ev.reward = 1.0 if ev.working else 0.0
            else:
                ev.reward = 0.0
            if ev.invalid:
                ev.reward = self.config.invalid_reward
        return events

    def _start_service(self, m: int, t: int, c: int, ev: MachineEvents) -> None:
        corrective = self.failed[m][c]
        self.svc_comp[m], self.svc_tech[m] = c, t
        self.remaining[m] = (self._corrective if corrective else self._planned)[t][c]
        self.svc_value[m] = one_minus_eta(self.fail[m][c], self.age[m][c])
        self.tech_machine[t] = m
        ev.corrective, ev.planned = corrective, not corrective
        ev.one_minus_eta = self.svc_value[m]

    def _renew(self, m: int, c: int, rng: np.random.Generator) -> None:
        self.age[m][c] = 0
        self.failed[m][c] = False
        self.fail[m][c] = sample_failure_step(rng, self._shapes[c], self._scales[c])
        self.tech_machine[self.svc_tech[m]] = -1
        self.svc_comp[m], self.svc_tech[m] = -1, -1
        self.svc_value[m] = 0.0

    # ------------------------------------------------------------------ spaces
    def observation_high(self) -> np.ndarray:
        """Largest value of each observation entry (the lows are 0)."""
        longest = max(max(max(r) for r in self._planned), max(max(r) for r in self._corrective))
        return np.array(
            [2] * self.M + [1] * self.T + [1] * self.C + list(self.caps) + [longest - 1, self.C], dtype=np.int64
        )

    def observation_names(self) -> list[str]:
        """Names of the observation entries, in order."""
        names = [f"z{j + 1}" for j in range(self.M)] + [f"g{t + 1}" for t in range(self.T)]
        comps = [c.name for c in self.config.components]
        return names + [f"w_{n}" for n in comps] + [f"l_{n}" for n in comps] + ["e", "k"]
