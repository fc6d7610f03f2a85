"""The environments of K seeds stepped together: one call for the K x n_envs environments.

Each seed keeps its own :class:`~bellmanrl.deep.envs.SameStepVectorEnv` (its own environment
objects, seeds and reset streams). :class:`SeedEnvs` steps the vector envs of the active seeds
in one call. In general that is a loop over them. Where every environment is Gymnasium's
``CartPoleEnv`` behind the standard wrappers (``TimeLimit``, ``OrderEnforcing``,
``PassiveEnvChecker``), the step is instead :func:`cartpole_step`, the same float64 arithmetic
on all K x n_envs states at once: on CartPole the Python step of 80 environments costs more
than a gradient step of 10 networks. Resets still go through each environment's own
``reset``, so every episode starts from the state its environment's generator draws, and
``tests/test_deep_pg_seeds.py`` checks that the batched step returns what Gymnasium's returns,
bit for bit.
"""

from __future__ import annotations

import numpy as np


def cartpole_step(state: np.ndarray, action: np.ndarray, env) -> tuple[np.ndarray, np.ndarray]:
    """Gymnasium's ``CartPoleEnv.step`` on a batch: new ``state [M, 4]`` (float64) and ``terminated [M]``.

    Written operation for operation as ``gymnasium/envs/classic_control/cartpole.py``
    (v1, Barto, Sutton & Anderson 1983 with Florian's 2007 correction), elementwise over the
    rows, so the float64 results are those of the scalar step. ``env`` is one unwrapped
    ``CartPoleEnv`` whose constants the batch shares.
    """
    x, x_dot, theta, theta_dot = state[:, 0], state[:, 1], state[:, 2], state[:, 3]
    force = np.where(action == 1, env.force_mag, -env.force_mag)
    costheta = np.cos(theta)
    sintheta = np.sin(theta)
    temp = (force + env.polemass_length * np.square(theta_dot) * sintheta) / env.total_mass
    thetaacc = (env.gravity * sintheta - costheta * temp) / (
        env.length * (4.0 / 3.0 - env.masspole * np.square(costheta) / env.total_mass))
    xacc = temp - env.polemass_length * thetaacc * costheta / env.total_mass
    if env.kinematics_integrator == "euler":
        x = x + env.tau * x_dot
        x_dot = x_dot + env.tau * xacc
        theta = theta + env.tau * theta_dot
        theta_dot = theta_dot + env.tau * thetaacc
    else:  # semi-implicit euler
        x_dot = x_dot + env.tau * xacc
        x = x + env.tau * x_dot
        theta_dot = theta_dot + env.tau * thetaacc
        theta = theta + env.tau * theta_dot
    new = np.stack((x, x_dot, theta, theta_dot), axis=1)
    terminated = ((x < -env.x_threshold) | (x > env.x_threshold)
                  | (theta < -env.theta_threshold_radians) | (theta > env.theta_threshold_radians))
    return new, terminated


_CARTPOLE_CONSTANTS = ("gravity", "masscart", "masspole", "total_mass", "length", "polemass_length", "force_mag",
                       "tau", "kinematics_integrator", "theta_threshold_radians", "x_threshold",
                       "_sutton_barto_reward", "render_mode")


def _plain_cartpole(env):
    """``(CartPoleEnv, TimeLimit or None)`` when ``env`` is Gymnasium's CartPole behind only the
    standard wrappers of ``gymnasium.make``; None otherwise."""
    from gymnasium.envs.classic_control.cartpole import CartPoleEnv
    from gymnasium.wrappers import OrderEnforcing, PassiveEnvChecker, TimeLimit

    limit = None
    while not isinstance(env, CartPoleEnv):
        if type(env) is TimeLimit:
            limit = env
        elif type(env) not in (OrderEnforcing, PassiveEnvChecker):
            return None
        env = getattr(env, "env", None)
        if env is None:
            return None
    return (env, limit) if type(env) is CartPoleEnv else None


class SeedEnvs:
    """The vector envs of K seeds (``vec_envs[k]``, each ``N`` environments), stepped together.

    :meth:`step` takes ``actions [K, N]`` (or ``[K, N, act_dim]``) and the seeds to step, and
    writes each stepped seed's observations, rewards, terminated and truncated flags into the
    given ``[K, N]`` arrays; it returns, per seed, the indices and real last observations of the
    episodes that ended (SAME_STEP autoreset, as :class:`~bellmanrl.deep.envs.SameStepVectorEnv`).
    """

    def __init__(self, vec_envs: list):
        self.vec_envs = vec_envs
        self.K, self.N = len(vec_envs), vec_envs[0].num_envs
        pairs = [_plain_cartpole(e) for v in vec_envs for e in v.envs]
        self._cartpole = None
        if pairs and all(p is not None for p in pairs):
            first = pairs[0][0]
            same = all(all(getattr(p[0], c) == getattr(first, c) for c in _CARTPOLE_CONSTANTS) for p in pairs)
            limits = {None if p[1] is None else p[1]._max_episode_steps for p in pairs}
            if same and first.render_mode is None and not first._sutton_barto_reward and len(limits) == 1:
                self._cartpole = [p[0] for p in pairs]
                self._limit = limits.pop()
                self._wrapped = [e for v in vec_envs for e in v.envs]
                self._state = np.stack([np.asarray(c.state, dtype=np.float64) for c in self._cartpole])
                self._elapsed = np.zeros(len(pairs), dtype=np.int64)
                self._all_rows = np.arange(len(pairs))

    @property
    def batched(self) -> bool:
        """Whether the step is the batched CartPole step (else a loop over the vector envs)."""
        return self._cartpole is not None

    def step(self, actions: np.ndarray, live: list[int], obs: np.ndarray, rewards: np.ndarray,
             terminated: np.ndarray, truncated: np.ndarray) -> list[tuple[int, np.ndarray, np.ndarray]]:
        """Step the seeds in ``live``; fill their rows of ``obs [K, N, obs_dim]`` and of the ``[K, N]``
        arrays; return ``(seed, env indices, final observations)`` of the truncated episodes."""
        if self._cartpole is not None:
            return self._step_cartpole(actions, live, obs, rewards, terminated, truncated)
        from bellmanrl.deep.envs import final_obs

        cut_finals = []
        for k in live:
            o, r, term, trunc, info = self.vec_envs[k].step(actions[k])
            obs[k] = np.asarray(o, dtype=np.float32).reshape(self.N, -1)
            rewards[k], terminated[k], truncated[k] = r, term, trunc
            cut = trunc & ~term
            if cut.any():
                cut_finals.append((k, np.flatnonzero(cut), final_obs(info, cut, (-1,))))
        return cut_finals

    def _step_cartpole(self, actions, live, obs, rewards, terminated, truncated):
        K, N = self.K, self.N
        if len(live) == K:
            rows = self._all_rows
        else:
            rows = np.concatenate([np.arange(k * N, (k + 1) * N) for k in live])
        new, term = cartpole_step(self._state[rows], np.asarray(actions).reshape(K * N)[rows], self._cartpole[0])
        elapsed = self._elapsed[rows] + 1
        trunc = elapsed >= self._limit if self._limit is not None else np.zeros_like(term)
        done = term | trunc
        final = new[done].astype(np.float32)  # the real last observations (SAME_STEP autoreset)
        for j in np.flatnonzero(done):  # the env's own reset: its own generator draws the next start
            self._wrapped[rows[j]].reset()
            new[j] = self._cartpole[rows[j]].state
            elapsed[j] = 0
        self._state[rows] = new
        self._elapsed[rows] = elapsed
        flat = (obs.reshape(K * N, -1), rewards.reshape(K * N), terminated.reshape(K * N), truncated.reshape(K * N))
        flat[0][rows] = new
        flat[1][rows] = 1.0
        flat[2][rows] = term
        flat[3][rows] = trunc
        cut = (trunc & ~term)[done]
        return [(int(rows[j] // N), np.array([rows[j] % N]), final[i:i + 1])
                for i, j in enumerate(np.flatnonzero(done)) if cut[i]]

    def close(self, k: int) -> None:
        """Close seed ``k``'s environments."""
        self.vec_envs[k].close()
