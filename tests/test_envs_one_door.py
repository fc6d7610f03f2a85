"""The one door to environments: user envs by ``module:Id`` and ``--gym-packages``, typed kwargs,
``model_of``, Gymnasium toy-text models solved exactly, and every command taking a user env."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest

from bellmanrl.envs import CliValue, make, make_mdp, model_of, resolve_id
from bellmanrl.envs.resolve import EnvNote, canonical_id
from bellmanrl.errors import ConfigError, UnknownEnvironmentError
from bellmanrl.mdp import TabularMDP

USER_MODULE = '''
"""A user's own environments, registered on import."""
import gymnasium as gym
import numpy as np
from gymnasium import spaces


class Corridor(gym.Env):
    """Cells 0..n-1, start 0, goal n-1 (+1, terminal); action 1 steps right, 0 left. No render_mode."""

    def __init__(self, n: int = 5, slip: float = 0.0, labels: list | None = None, flag: bool = False):
        self.n, self.slip = n, slip
        self.observation_space = spaces.Discrete(n)
        self.action_space = spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.s = 0
        return self.s, {}

    def step(self, a):
        if self.slip and self.np_random.random() < self.slip:
            a = 1 - a
        self.s = min(self.s + 1, self.n - 1) if a == 1 else max(self.s - 1, 0)
        done = self.s == self.n - 1
        return self.s, float(done), done, False, {}


class BoxCorridor(Corridor):
    """The corridor with a one-hot Box observation and a render_mode argument."""

    metadata = {"render_modes": ["rgb_array"]}

    def __init__(self, n: int = 5, render_mode=None):
        super().__init__(n)
        self.render_mode = render_mode
        self.observation_space = spaces.Box(0.0, 1.0, (n,), np.float32)

    def _o(self):
        o = np.zeros(self.n, np.float32)
        o[self.s] = 1
        return o

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self._o(), {}

    def step(self, a):
        _, r, te, tr, info = super().step(a)
        return self._o(), r, te, tr, info


gym.register("UserCorridor-v0", entry_point=Corridor, max_episode_steps=40)
gym.register("UserBoxCorridor-v0", entry_point=BoxCorridor, max_episode_steps=40)
'''


@pytest.fixture(scope="module")
def user_pkg(tmp_path_factory):
    """A module ``byo_envs`` on sys.path (and PYTHONPATH for subprocesses), as a user's package."""
    root = tmp_path_factory.mktemp("userpkg")
    (root / "byo_envs.py").write_text(USER_MODULE)
    sys.path.insert(0, str(root))
    yield root
    sys.path.remove(str(root))
    sys.modules.pop("byo_envs", None)


def _cli(args, root, cwd):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([sys.executable, "-m", "bellmanrl", *args], capture_output=True, text=True, cwd=cwd,
                          env=env, timeout=300)


# --------------------------------------------------------------------------- ids and kwargs


def test_module_prefix_and_gym_packages_import_the_user_module(user_pkg):
    env = make("byo_envs:UserCorridor-v0", n=4)
    assert env.unwrapped.n == 4 and env.spec.max_episode_steps == 40
    sys.modules.pop("byo_envs", None)
    gym.registry.pop("UserCorridor-v0", None)
    gym.registry.pop("UserBoxCorridor-v0", None)
    with pytest.raises(UnknownEnvironmentError, match="UserCorridor-v0"):
        resolve_id("UserCorridor-v0")
    assert resolve_id("UserCorridor-v0", gym_packages=["byo_envs"]) == "UserCorridor-v0"
    assert canonical_id("byo_envs:UserCorridor-v0") == "byo_envs:UserCorridor-v0"


def test_unknown_module_and_id_are_one_line_errors():
    with pytest.raises(UnknownEnvironmentError, match="cannot import gym package 'no_such_mod_xyz'"):
        make("no_such_mod_xyz:Thing-v0")
    with pytest.raises(UnknownEnvironmentError, match="did you mean 'CartPole-v1'"):
        make("CartPol-v1")


def test_removed_ids_resolve_to_their_successor_with_a_note():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert resolve_id("LunarLander-v2") == "LunarLander-v3"
    assert any(issubclass(w.category, EnvNote) and "LunarLander-v3" in str(w.message) for w in caught)


def test_cli_values_are_typed_from_the_signature(user_pkg):
    env = make("byo_envs:UserCorridor-v0", n=CliValue("3"), slip=CliValue("0.5"), labels=CliValue('["a","b"]'),
               flag=CliValue("true"))
    base = env.unwrapped
    assert (base.n, base.slip) == (3, 0.5) and isinstance(base.n, int)
    for bad, msg in [({"n": CliValue("abc")}, "n='abc' is not an integer"),
                     ({"flag": CliValue("maybe")}, "flag='maybe' is not a boolean"),
                     ({"slip": CliValue("inf")}, "not a finite number"),
                     ({"labels": CliValue("[1,")}, "is not JSON")]:
        with pytest.raises(ConfigError, match=msg):
            make("byo_envs:UserCorridor-v0", **bad)
    with pytest.raises(ConfigError, match="takes no argument 'size'"):
        make("byo_envs:UserCorridor-v0", size=3)


def test_bellmanrl_kwargs_typed_and_bad_types_refused():
    mdp = make_mdp("bellmanrl/FrozenLake-v0", is_slippery=CliValue("false"))
    assert mdp.P_dense().max() == 1.0  # deterministic
    with pytest.raises(ConfigError, match="is_slippery='maybe' is not a boolean"):
        make("bellmanrl/FrozenLake-v0", is_slippery=CliValue("maybe"))


def test_envs_without_render_mode_build_and_instances_pass_through(user_pkg):
    env = make("byo_envs:UserCorridor-v0", render_mode=None)
    assert env.unwrapped.n == 5
    with pytest.raises(ConfigError, match="cannot render"):
        make("byo_envs:UserCorridor-v0", render_mode="rgb_array")
    inst = gym.make("CartPole-v1")
    assert make(inst) is inst
    assert make(lambda: inst) is inst
    with pytest.raises(ConfigError, match="not an environment"):
        make(lambda: 3)


def test_import_bellmanrl_registers_every_environment_for_gymnasium():
    code = "import bellmanrl, gymnasium; e = gymnasium.make('bellmanrl/FrozenLake-v0'); print(e.unwrapped.mdp.n_states)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "16"
    import bellmanrl.envs as envs_pkg

    assert not any(m.startswith("bellmanrl.maintenance") for m in _imports_of(envs_pkg.__file__))


def _imports_of(path):
    import ast
    from pathlib import Path

    out = []
    for f in Path(path).parent.glob("*.py"):
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module:
                out.append(node.module)
            elif isinstance(node, ast.Import):
                out += [a.name for a in node.names]
    return out


# --------------------------------------------------------------------------- exact models


def test_model_of_reads_every_kind_of_model():
    assert model_of(gym.make("CartPole-v1")) is None
    fl = model_of(gym.make("FrozenLake-v1"))
    assert fl.mdp.n_states == 16 and fl.horizon == 100 and fl.samples_model
    own = model_of(make("bellmanrl/FrozenLake8x8-v0"))
    assert own.mdp.n_states == 64 and own.horizon == 200 and own.samples_model
    mt = model_of(make("bellmanrl/Maintenance-v0"))
    assert mt.horizon == 200 and not mt.samples_model and mt.mdp.n_states > 1000


def test_from_gymnasium_merges_duplicate_next_states_by_probability():
    # state 0, action 0: twice to state 1 with rewards 1 and 4 (p 0.25 and 0.5), to 2 with p 0.25
    P = {0: {0: [(0.25, 1, 1.0, False), (0.5, 1, 4.0, False), (0.25, 2, 0.0, True)]},
         1: {0: [(1.0, 2, 0.0, True)]},
         2: {0: [(1.0, 2, 0.0, True)]}}
    mdp = TabularMDP.from_gymnasium(P, 3, 1, 1.0, initial=[1, 0, 0])
    Pd = mdp.P_dense()
    assert Pd[0, 0, 1] == pytest.approx(0.75) and Pd[0, 0, 2] == pytest.approx(0.25)
    # expected reward of (0, 0): 0.25*1 + 0.5*4 = 2.25; the merged entry's reward is 2.25 / 0.75 = 3
    assert mdp.r_sa[0, 0] == pytest.approx(2.25)
    assert mdp.terminal.tolist() == [False, False, True]


def test_from_gymnasium_gives_a_state_both_ending_and_continuing_an_absorbing_copy():
    # state 1 is entered with done=True from 0 (action 1) and with done=False from 0 (action 0)
    P = {0: {0: [(1.0, 1, 0.0, False)], 1: [(1.0, 1, 5.0, True)]},
         1: {0: [(1.0, 0, 1.0, False)], 1: [(1.0, 1, 0.0, False)]}}
    mdp = TabularMDP.from_gymnasium(P, 2, 2, 0.9, initial=[1, 0])
    assert mdp.n_states == 3 and mdp.terminal.tolist() == [False, False, True]
    assert mdp.state_labels[-1] == "terminal"
    assert mdp.P_dense()[0, 1, 2] == 1.0 and mdp.r_sa[0, 1] == 5.0


def _hand_value_iteration(env_id: str, sweeps: int = 2000) -> float:
    """Value iteration written straight on Gymnasium's P table (done ends the episode)."""
    base = gym.make(env_id).unwrapped
    S, A = base.observation_space.n, base.action_space.n
    V = np.zeros(S)
    for _ in range(sweeps):
        new = np.array([max(sum(p * (r + (0.0 if d else V[s2])) for p, s2, r, d in base.P[s][a]) for a in range(A))
                        for s in range(S)])
        if np.max(np.abs(new - V)) < 1e-12:
            V = new
            break
        V = new
    return float(np.dot(base.initial_state_distrib, V))


@pytest.mark.parametrize("env_id", ["Taxi-v4", "CliffWalking-v1", "FrozenLake-v1"])
def test_toy_text_models_solve_to_an_independent_value_iteration(env_id):
    from bellmanrl.planning import value_iteration

    mdp = make_mdp(env_id)
    res = value_iteration(mdp, epsilon=1e-10)
    assert res.converged
    assert float(mdp.initial @ res.V) == pytest.approx(_hand_value_iteration(env_id), abs=1e-8)


def test_solve_taxi_and_cliffwalking_through_the_cli(tmp_path):
    for env_id, start in (("Taxi-v4", 7.93), ("CliffWalking-v1", -13.0)):
        p = subprocess.run([sys.executable, "-m", "bellmanrl", "solve", env_id, "--json"], capture_output=True,
                           text=True, timeout=120, cwd=tmp_path)
        assert p.returncode == 0, p.stderr
        out = json.loads(p.stdout)
        mdp = make_mdp(env_id)
        assert float(mdp.initial @ np.asarray(out["V"])) == pytest.approx(start, abs=1e-9)


def test_learn_on_taxi_is_measured_against_the_optimum():
    from bellmanrl.tabular import TabularConfig, learn

    res = learn("q-learning", "Taxi-v4", TabularConfig(episodes=3000, seed=0, alpha=0.5, epsilon=0.1), track_every=1000)
    assert res.path == "fast"
    assert res.optimal_start_value == pytest.approx(7.93, abs=1e-9)
    assert res.final_greedy_value is not None and res.final_greedy_value > 7.0
    assert res.value_error.shape == (1, 3)


# --------------------------------------------------------------------------- every command


def test_every_command_takes_a_user_env_by_module_id_and_gym_packages(user_pkg, tmp_path):
    runs = [
        ["train", "ppo", "--env", "byo_envs:UserBoxCorridor-v0", "--timesteps", "600", "--set", "n_envs=2",
         "--set", "n_steps=32", "--set", "batch_size=32", "--set", "n_epochs=2", "--env-kwarg", "n=4",
         "--run-dir", "r-ppo", "--no-tensorboard", "--checkpoint-every", "0"],
        ["train", "dqn", "--env", "UserCorridor-v0", "--gym-packages", "byo_envs", "--timesteps", "400",
         "--set", "learning_starts=100", "--run-dir", "r-dqn", "--no-tensorboard", "--checkpoint-every", "0"],
        ["learn", "q-learning", "byo_envs:UserCorridor-v0", "--episodes", "50", "--env-kwarg", "n=4", "--json"],
        ["learn", "sarsa", "UserCorridor-v0", "--gym-packages", "byo_envs", "--episodes", "50"],
        ["tune", "q-learning", "byo_envs:UserCorridor-v0", "--trials", "2", "--episodes", "30", "--seeds", "1",
         "--run-dir", "t1", "--quiet"],
        ["compare", "q-learning,sarsa", "UserCorridor-v0", "--gym-packages", "byo_envs", "--seeds", "2",
         "--episodes", "30", "--run-dir", "c1", "--quiet"],
    ]
    for args in runs:
        p = _cli(args, user_pkg, tmp_path)
        assert p.returncode == 0, (args, p.stderr[-2000:])
    assert json.loads(_cli(runs[2], user_pkg, tmp_path).stdout)["states"] == [0, 1, 2, 3]
    ev = _cli(["evaluate", "r-ppo", "--episodes", "2", "--json"], user_pkg, tmp_path)
    assert ev.returncode == 0, ev.stderr
    assert json.loads(ev.stdout)["env_id"] == "byo_envs:UserBoxCorridor-v0"
    ev = _cli(["evaluate", "r-dqn", "--episodes", "2", "--env-kwarg", "n=5", "--json"], user_pkg, tmp_path)
    assert ev.returncode == 0, ev.stderr
    ev = _cli(["evaluate", "r-dqn", "--episodes", "2", "--env-kwarg", "n=3"], user_pkg, tmp_path)
    assert ev.returncode == 2 and ev.stderr.strip().splitlines() == [
        "bellmanrl: error: this environment's observations have shape (3,), the agent was trained on (5,): "
        "evaluate it on the environment it was trained on"]
    bad = _cli(["train", "ppo", "--env", "byo_envs:UserCorridor-v0", "--env-kwarg", "n=abc"], user_pkg, tmp_path)
    assert bad.returncode == 2 and bad.stderr.strip().splitlines() == [
        "bellmanrl: error: UserCorridor-v0: n='abc' is not an integer"]


def test_deep_training_on_a_model_env_reports_the_exact_value(tmp_path):
    p = subprocess.run([sys.executable, "-m", "bellmanrl", "train", "dqn", "--env", "FrozenLake-v1", "--env-kwarg",
                        "is_slippery=false", "--timesteps", "3000", "--set", "learning_starts=200",
                        "--set", "exploration_fraction=0.5", "--set", "target_update_interval=200",
                        "--set", "learning_rate=0.001", "--run-dir", "r", "--no-tensorboard", "--json"],
                       capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    exact = json.loads(p.stdout)["exact"]
    assert exact["optimal"] == pytest.approx(1.0) and exact["gamma"] == 1.0
    assert 0.0 <= exact["value"] <= 1.0 and exact["regret"] == pytest.approx(1.0 - exact["value"])
    ev = subprocess.run([sys.executable, "-m", "bellmanrl", "evaluate", "r", "--episodes", "3", "--json"],
                        capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert json.loads(ev.stdout)["exact"]["value"] == pytest.approx(exact["value"])


def test_learn_saves_an_agent_that_evaluate_and_python_load(tmp_path):
    p = subprocess.run([sys.executable, "-m", "bellmanrl", "learn", "q-learning", "bellmanrl/FrozenLake-v0",
                        "--env-kwarg", "is_slippery=false", "--episodes", "400", "--epsilon", "0.3", "--save", "q"],
                       capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    ev = subprocess.run([sys.executable, "-m", "bellmanrl", "evaluate", "q", "--episodes", "3", "--json"],
                        capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert ev.returncode == 0, ev.stderr
    out = json.loads(ev.stdout)
    assert out["algo"] == "q-learning" and out["exact"]["optimal"] == pytest.approx(1.0)
    from bellmanrl import QLearning

    agent = QLearning.load(tmp_path / "q")
    assert agent.env_kwargs == {"is_slippery": False} and agent.episodes_done == 400
    action, _ = agent.predict(0)
    assert isinstance(action, (int, np.integer))


def test_frozenlake_random_map_arguments_are_checked():
    with pytest.raises(ConfigError, match="apply to map_name='random' only"):
        make_mdp("bellmanrl/FrozenLake-v0", size=CliValue("-3"))
    from bellmanrl.errors import BellmanRLError

    with pytest.raises(BellmanRLError, match="needs about .* of memory"):
        make_mdp("bellmanrl/FrozenLake-v0", map_name="random", size=100_000)
    assert make_mdp("bellmanrl/FrozenLake-v0", map_name="random", size=5).n_states == 25
