"""Multi-armed bandits: the k-armed testbed and every action-value method of Sutton & Barto chapter 2.

The testbed (section 2.3): each run draws ``k`` true action values ``q*(a)`` (Gaussian,
``N(mean, 1)``, or Bernoulli success probabilities ``U(0, 1)``); pulling arm ``a`` pays
``N(q*(a), 1)`` or ``Bernoulli(q*(a))``. A non-stationary testbed (Exercise 2.5) starts every
``q*(a)`` equal and lets each take an independent ``N(0, walk_std^2)`` step after every pull.

Agents (:class:`BanditAgent`, one frozen config each):

- ``epsilon-greedy`` / ``greedy``: sample-average (``alpha=None``, eq. 2.3) or constant-step
  (eq. 2.5) estimates, optimistic with ``q_init`` above the rewards (section 2.6);
- ``ucb``: ``argmax Q(a) + c sqrt(ln t / N(a))``, every untried arm first (eq. 2.10);
- ``gradient``: soft-max preferences moved by ``alpha (R - baseline)`` (eq. 2.12);
- ``thompson``: draw a value from each arm's posterior and pull the best: ``Beta(1 + wins,
  1 + losses)`` on a Bernoulli testbed, ``N(sum / (n + 1), 1 / (n + 1))`` (prior ``N(0, 1)``,
  known unit noise) on a Gaussian one.

The update rules are small pure functions below; :func:`run_bandit` runs ``runs`` independent
runs of one agent in one compiled Numba loop (2000 runs x 1000 steps in well under a second),
and :func:`compare_bandits` runs several agents on the *same* testbeds (common random numbers: run
``i`` of every agent sees the same ``q*`` and the same reward noise stream).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit
from numba.extending import register_jitable

from bellmanrl.deprecation import renamed
from bellmanrl.errors import ConfigError, UnknownAlgorithmError
from bellmanrl.tabular.exploration import greedy_action
from bellmanrl.tabular.kernels import _map_seeds, next_uniform
from bellmanrl.tabular.updates import move_toward

AGENTS = ("greedy", "epsilon-greedy", "optimistic", "ucb", "gradient", "thompson")
REWARDS = ("gaussian", "bernoulli")
KIND_EPSILON, KIND_UCB, KIND_GRADIENT, KIND_THOMPSON = range(4)
#: Runs per block of the compiled loop (blocks run on all cores; their sums add in a fixed order).
RUN_BLOCK = 100


# ---------------------------------------------------------------------- configs
@dataclass(frozen=True)
class BanditTestbed:
    """The k-armed testbed of Sutton & Barto section 2.3."""

    #: Number of arms k.
    arms: int = 10
    #: "gaussian" (rewards N(q*, 1)) or "bernoulli" (rewards 0/1 with success probability q*).
    rewards: str = "gaussian"
    #: Mean of the true values q* ~ N(mean, 1) of a Gaussian testbed (Fig. 2.5 uses 4).
    mean: float = 0.0
    #: Exercise 2.5: every q* starts at ``mean`` and random-walks after each pull.
    nonstationary: bool = False
    #: Standard deviation of each q*'s random-walk step when non-stationary.
    walk_std: float = 0.01

    def __post_init__(self) -> None:
        if isinstance(self.arms, bool) or not isinstance(self.arms, (int, np.integer)) or self.arms < 2:
            raise ConfigError(f"arms must be an integer of at least 2, got {self.arms!r}")
        if self.rewards not in REWARDS:
            raise ConfigError(f"rewards must be one of {', '.join(REWARDS)}, got {self.rewards!r}")
        if not math.isfinite(float(self.mean)):
            raise ConfigError(f"mean must be finite, got {self.mean}")
        if not (float(self.walk_std) >= 0.0 and math.isfinite(float(self.walk_std))):
            raise ConfigError(f"walk_std must be a non-negative number, got {self.walk_std}")
        if self.nonstationary and self.rewards == "bernoulli":
            raise ConfigError("a non-stationary testbed is Gaussian (success probabilities do not random-walk)")


@dataclass(frozen=True)
class BanditAgent:
    """One bandit algorithm with its parameters (``label`` names it in tables and plots)."""

    #: One of :data:`AGENTS`.
    algo: str = "epsilon-greedy"
    #: Exploration probability of epsilon-greedy, in [0, 1].
    epsilon: float = 0.1
    #: Constant step size in (0, 1] (gradient: the preference step); None averages samples.
    alpha: float | None = None
    #: Initial estimates Q_1(a) (optimistic when above the rewards).
    q_init: float = 0.0
    #: UCB's exploration weight c >= 0.
    c: float = 2.0
    #: Gradient bandit: compare rewards with their running average (True) or with 0.
    baseline: bool = True
    #: A name for output; default built from the parameters.
    label: str = ""

    def __post_init__(self) -> None:
        if self.algo not in AGENTS:
            raise UnknownAlgorithmError(f"unknown bandit algorithm {self.algo!r} (known: {', '.join(AGENTS)})")
        if not (0.0 <= float(self.epsilon) <= 1.0):
            raise ConfigError(f"epsilon must lie in [0, 1], got {self.epsilon}")
        if self.alpha is not None and not (0.0 < float(self.alpha) <= 1.0):
            raise ConfigError(f"alpha must lie in (0, 1], got {self.alpha}")
        if self.algo == "gradient" and self.alpha is None:
            raise ConfigError("the gradient bandit needs a step size alpha")
        if not math.isfinite(float(self.q_init)):
            raise ConfigError(f"q_init must be finite, got {self.q_init}")
        if not (float(self.c) >= 0.0):
            raise ConfigError(f"c must be non-negative, got {self.c}")
        if not self.label:
            object.__setattr__(self, "label", self._default_label())

    def _default_label(self) -> str:
        a = self.algo
        if a in ("greedy", "epsilon-greedy", "optimistic"):
            parts = [f"epsilon={self.epsilon:g}"]
            if self.q_init:
                parts.append(f"Q1={self.q_init:g}")
            if self.alpha is not None:
                parts.append(f"alpha={self.alpha:g}")
            return f"{a} ({', '.join(parts)})"
        if a == "ucb":
            return f"ucb (c={self.c:g})"
        if a == "gradient":
            return f"gradient (alpha={self.alpha:g}, {'with' if self.baseline else 'no'} baseline)"
        return "thompson"

    @property
    def kind(self) -> int:
        """Kernel code of the algorithm."""
        return {"ucb": KIND_UCB, "gradient": KIND_GRADIENT, "thompson": KIND_THOMPSON}.get(self.algo, KIND_EPSILON)

    def params(self) -> np.ndarray:
        """``[epsilon, alpha (0: sample average), q_init, c, baseline]`` for the kernel."""
        return np.array([self.epsilon, 0.0 if self.alpha is None else self.alpha, self.q_init, self.c,
                         1.0 if self.baseline else 0.0])


#: Defaults of each named agent (``greedy`` is epsilon-greedy with epsilon 0; ``optimistic`` is
#: Fig. 2.3's Q1 = 5, epsilon 0, alpha 0.1).
AGENT_DEFAULTS: dict[str, dict[str, Any]] = {
    "greedy": {"epsilon": 0.0},
    "epsilon-greedy": {"epsilon": 0.1},
    "optimistic": {"epsilon": 0.0, "q_init": 5.0, "alpha": 0.1},
    "ucb": {"c": 2.0},
    "gradient": {"alpha": 0.1, "baseline": True},
    "thompson": {},
}


def make_agent(algo: str, **params: Any) -> BanditAgent:
    """A :class:`BanditAgent` by name with that name's defaults, overridden by ``params``."""
    key = str(algo).strip().lower().replace("_", "-")
    if key not in AGENT_DEFAULTS:
        raise UnknownAlgorithmError(f"unknown bandit algorithm {algo!r} (known: {', '.join(AGENTS)})")
    known = {"epsilon", "alpha", "q_init", "c", "baseline", "label"}
    bad = sorted(set(params) - known)
    if bad:
        raise ConfigError(f"unknown bandit parameter(s) {', '.join(bad)}; known: {', '.join(sorted(known))}")
    return BanditAgent(algo=key, **{**AGENT_DEFAULTS[key], **params})


def parse_agent(text: str) -> BanditAgent:
    """``NAME[:KEY=VALUE...]``, e.g. ``epsilon-greedy:epsilon=0.01`` or ``gradient:alpha=0.4:baseline=false``."""
    name, *pairs = str(text).split(":")
    params: dict[str, Any] = {}
    for pair in pairs:
        if "=" not in pair:
            raise ConfigError(f"bandit {text!r}: expected KEY=VALUE after ':', got {pair!r}")
        key, value = (x.strip() for x in pair.split("=", 1))
        key = key.replace("-", "_")
        if key == "baseline":
            if value.lower() not in ("true", "false", "1", "0"):
                raise ConfigError(f"bandit {text!r}: baseline must be true or false, got {value!r}")
            params[key] = value.lower() in ("true", "1")
        elif key == "label":
            params[key] = value
        elif key == "alpha" and value.lower() in ("none", "average", "1/n"):
            params[key] = None
        else:
            try:
                params[key] = float(value)
            except ValueError:
                raise ConfigError(f"bandit {text!r}: {key} must be a number, got {value!r}") from None
    return make_agent(name, **params)


# ---------------------------------------------------------------------- pure update rules
@register_jitable
def sample_average_update(q: float, r: float, n: int) -> float:
    """``Q_{n+1} = Q_n + (R_n - Q_n) / n`` (Sutton & Barto eq. 2.3); ``n`` counts this reward."""
    return q + (r - q) / n


@register_jitable
def ucb_score(q: float, n: int, t: int, c: float) -> float:
    """``Q(a) + c sqrt(ln t / N(a))`` (eq. 2.10); an untried arm scores +inf (it is a maximizer)."""
    if n == 0:
        return np.inf
    return q + c * math.sqrt(math.log(t) / n)


@register_jitable
def softmax_probs(h, out) -> None:
    """``pi(a) = exp(H(a)) / sum_b exp(H(b))`` (eq. 2.11), shifted by max H for stability."""
    m = h[0]
    for a in range(1, len(h)):
        if h[a] > m:
            m = h[a]
    total = 0.0
    for a in range(len(h)):
        out[a] = math.exp(h[a] - m)
        total += out[a]
    for a in range(len(h)):
        out[a] /= total


@register_jitable
def gradient_bandit_update(h, probs, a: int, r: float, baseline: float, alpha: float) -> None:
    """Preferences after reward ``r`` for arm ``a`` (eq. 2.12), in place.

    ``H(a) += alpha (r - baseline)(1 - pi(a))`` and ``H(b) -= alpha (r - baseline) pi(b)`` for b != a.
    """
    step = alpha * (r - baseline)
    for b in range(len(h)):
        if b == a:
            h[b] += step * (1.0 - probs[b])
        else:
            h[b] -= step * probs[b]


@register_jitable
def gaussian_posterior(total: float, n: int) -> tuple[float, float]:
    """Posterior mean and standard deviation of an arm's value after ``n`` unit-noise rewards summing
    to ``total``, prior ``N(0, 1)``: ``N(total / (n + 1), 1 / (n + 1))``."""
    return total / (n + 1.0), 1.0 / math.sqrt(n + 1.0)


# ---------------------------------------------------------------------- random variates (compiled)
@register_jitable
def _normal(rng) -> float:
    """A standard normal by Box-Muller from two uniforms of the xoroshiro generator."""
    u1 = next_uniform(rng)
    u2 = next_uniform(rng)
    return math.sqrt(-2.0 * math.log(1.0 - u1)) * math.cos(2.0 * math.pi * u2)


@register_jitable
def _gamma(shape: float, rng) -> float:
    """A Gamma(shape, 1) variate, shape >= 1 (Marsaglia & Tsang 2000)."""
    d = shape - 1.0 / 3.0
    c = 1.0 / math.sqrt(9.0 * d)
    while True:
        x = _normal(rng)
        v = 1.0 + c * x
        if v <= 0.0:
            continue
        v = v * v * v
        u = next_uniform(rng)
        if math.log(1.0 - u) < 0.5 * x * x + d - d * v + d * math.log(v):
            return d * v


@register_jitable
def _beta(a: float, b: float, rng) -> float:
    """A Beta(a, b) variate as X / (X + Y), X ~ Gamma(a), Y ~ Gamma(b)."""
    x = _gamma(a, rng)
    y = _gamma(b, rng)
    return x / (x + y)


# ---------------------------------------------------------------------- the compiled loop
@njit(cache=True, nogil=True)
def _bandit_runs(kind, params, k, steps, bernoulli, mean, nonstationary, walk_std, env_rng, agent_rng,
                 reward_sum, optimal_count):
    """Every run of one agent; adds each step's reward and "optimal arm pulled" into the sums."""
    epsilon, alpha, q_init, c, use_baseline = params[0], params[1], params[2], params[3], params[4]
    runs = env_rng.shape[0]
    q_star = np.empty(k)
    Q = np.empty(k)
    N = np.zeros(k, dtype=np.int64)
    S = np.zeros(k)
    probs = np.empty(k)
    scores = np.empty(k)
    for i in range(runs):
        er = env_rng[i]
        ar = agent_rng[i]
        for a in range(k):
            if bernoulli:
                q_star[a] = next_uniform(er)
            elif nonstationary:
                q_star[a] = mean
            else:
                q_star[a] = mean + _normal(er)
            Q[a] = q_init if kind != KIND_GRADIENT else 0.0
            N[a] = 0
            S[a] = 0.0
        avg = 0.0
        for t in range(steps):
            if kind == KIND_EPSILON:
                a = greedy_action(Q, next_uniform(ar))
                if next_uniform(ar) < epsilon:
                    a = min(int(next_uniform(ar) * k), k - 1)
            elif kind == KIND_UCB:
                for b in range(k):
                    scores[b] = ucb_score(Q[b], N[b], t + 1, c)
                a = greedy_action(scores, next_uniform(ar))
            elif kind == KIND_GRADIENT:
                softmax_probs(Q, probs)
                u = next_uniform(ar)
                a = k - 1
                acc = 0.0
                for b in range(k):
                    acc += probs[b]
                    if u < acc:
                        a = b
                        break
            else:
                for b in range(k):
                    if bernoulli:
                        scores[b] = _beta(1.0 + S[b], 1.0 + N[b] - S[b], ar)
                    else:
                        m, sd = gaussian_posterior(S[b], N[b])
                        scores[b] = m + sd * _normal(ar)
                a = greedy_action(scores, next_uniform(ar))
            # the reward, and whether a was optimal (ties: any best arm is optimal)
            if t == 0 or nonstationary:
                best = q_star[0]
                for b in range(1, k):
                    if q_star[b] > best:
                        best = q_star[b]
            if q_star[a] == best:
                optimal_count[t] += 1
            if bernoulli:
                r = 1.0 if next_uniform(er) < q_star[a] else 0.0
            else:
                r = q_star[a] + _normal(er)
            reward_sum[t] += r
            N[a] += 1
            S[a] += r
            if kind == KIND_GRADIENT:
                gradient_bandit_update(Q, probs, a, r, avg if use_baseline == 1.0 else 0.0, alpha)
                avg = sample_average_update(avg, r, t + 1)
            elif alpha > 0.0:
                Q[a] = move_toward(Q[a], r, alpha)
            else:
                Q[a] = sample_average_update(Q[a], r, N[a])
            if nonstationary:
                for b in range(k):
                    q_star[b] += walk_std * _normal(er)


def _streams(seed: int, runs: int, stream: int) -> np.ndarray:
    """``(runs, 2)`` xoroshiro states from ``SeedSequence((seed, run, stream))``."""
    out = np.empty((runs, 2), dtype=np.uint64)
    for i in range(runs):
        st = np.random.SeedSequence((int(seed), i, stream)).generate_state(2, np.uint64)
        if st[0] == 0 and st[1] == 0:
            st[1] = np.uint64(1)
        out[i] = st
    return out


@dataclass
class BanditResult:
    """Average reward and fraction of optimal pulls per step, over runs, for one agent."""

    agent: BanditAgent
    testbed: BanditTestbed
    runs: int
    steps: int
    seed: int
    #: Mean reward at each step, ``(steps,)``.
    average_reward: np.ndarray
    #: Fraction of runs that pulled an optimal arm at each step, ``(steps,)``.
    optimal_fraction: np.ndarray
    wall_seconds: float = 0.0
    extra: dict = field(default_factory=dict)

    def summary(self, last: int | None = None) -> str:
        """One line: reward and % optimal averaged over the last 10% of steps (or ``last`` steps)."""
        n = last or max(1, self.steps // 10)
        return (f"{self.agent.label:<40} reward {self.average_reward[-n:].mean():7.3f}   "
                f"optimal {100 * self.optimal_fraction[-n:].mean():5.1f}%  (last {n} steps)")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {"label": self.agent.label, "algo": self.agent.algo, "agent": self.agent.__dict__,
                "runs": self.runs, "steps": self.steps, "seed": self.seed,
                "average_reward": self.average_reward, "optimal_fraction": self.optimal_fraction,
                "wall_seconds": self.wall_seconds}


def run_bandit(agent: BanditAgent | str, testbed: BanditTestbed | None = None, runs: int = 2000, steps: int = 1000,
               seed: int = 0, threads: int | None = None) -> BanditResult:
    """``runs`` independent runs of ``agent`` on fresh testbeds, ``steps`` pulls each (compiled).

    Run ``i`` draws its testbed and reward noise from ``SeedSequence((seed, i, 0))`` and the agent's
    choices from ``SeedSequence((seed, i, 1))``, so two agents with one seed meet the same problems.
    Blocks of runs go to ``threads`` threads (default: every core this process may use); the result
    does not depend on their number.
    """
    import time

    if isinstance(agent, str):
        agent = parse_agent(agent)
    testbed = testbed or BanditTestbed()
    for name, v in (("runs", runs), ("steps", steps)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise ConfigError(f"{name} must be a positive integer, got {v!r}")
    # Runs go in fixed blocks, each summed on its own and on any free core; the blocks' sums are then
    # added in block order, so the curves do not depend on the number of threads.
    n_blocks = -(-runs // RUN_BLOCK)
    reward_sum = np.zeros((n_blocks, steps))
    optimal = np.zeros((n_blocks, steps), dtype=np.int64)
    env_rng, agent_rng = _streams(seed, runs, 0), _streams(seed, runs, 1)
    params = agent.params()

    def block(b: int) -> None:
        lo, hi = b * RUN_BLOCK, min(runs, (b + 1) * RUN_BLOCK)
        _bandit_runs(agent.kind, params, int(testbed.arms), int(steps), testbed.rewards == "bernoulli",
                     float(testbed.mean), bool(testbed.nonstationary), float(testbed.walk_std),
                     env_rng[lo:hi], agent_rng[lo:hi], reward_sum[b], optimal[b])

    t0 = time.perf_counter()
    _map_seeds(block, n_blocks, threads)
    wall = time.perf_counter() - t0
    return BanditResult(agent, testbed, int(runs), int(steps), int(seed), reward_sum.sum(axis=0) / runs,
                        optimal.sum(axis=0) / runs, wall)


def compare_bandits(agents: list[BanditAgent | str], testbed: BanditTestbed | None = None, runs: int = 2000,
                    steps: int = 1000, seed: int = 0, threads: int | None = None) -> list[BanditResult]:
    """:func:`run_bandit` for each agent on the same testbeds (Fig. 2.2: ``["greedy", "epsilon-greedy:epsilon=0.01",
    "epsilon-greedy:epsilon=0.1"]``)."""
    if not agents:
        raise ConfigError("name at least one bandit algorithm")
    return [run_bandit(a, testbed, runs, steps, seed, threads) for a in agents]


#: The former name of :func:`compare_bandits` (``compare`` alone means
#: :func:`bellmanrl.experiments.compare.compare`, algorithms over seeds); kept for one release.
compare = renamed(compare_bandits, "bellmanrl.tabular.bandits.compare")


__all__ = ["AGENTS", "BanditAgent", "BanditResult", "BanditTestbed", "compare", "compare_bandits", "gaussian_posterior", "gradient_bandit_update",
           "make_agent", "parse_agent", "run_bandit", "sample_average_update", "softmax_probs", "ucb_score"]
