"""The Python agents: learn -> save -> load -> predict -> evaluate -> learn again, for every class.

Budgets are tiny (a few hundred steps, a few hundred episodes): these tests check the plumbing
(state carried across calls, the run folder the CLI reads, observation preparation, errors),
plus two exact checks: a table given to ``learn(initial=)`` that is already optimal stays
optimal, and an agent continued in memory equals one saved, loaded and continued.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import bellmanrl
from bellmanrl.errors import ConfigError, SpaceError

SRC = Path(__file__).resolve().parents[1] / "src"

# Small, fast settings per deep algorithm (CartPole, a few hundred steps).
DEEP = {
    "DQN": dict(learning_starts=64, buffer_size=1000, batch_size=16, train_freq=4, gradient_steps=1,
                target_update_interval=100),
    "C51": dict(learning_starts=64, buffer_size=1000, batch_size=16, train_freq=4, gradient_steps=1,
                target_update_interval=100, n_atoms=11),
    "QRDQN": dict(learning_starts=64, buffer_size=1000, batch_size=16, train_freq=4, gradient_steps=1,
                  target_update_interval=100, n_quantiles=8),
    "Rainbow": dict(learning_starts=64, buffer_size=1000, batch_size=16, train_freq=4, gradient_steps=1,
                    target_update_interval=100, n_atoms=11),
    "PPO": dict(n_envs=2, n_steps=32, batch_size=64, n_epochs=2),
    "A2C": dict(n_envs=2, n_steps=8),
    "REINFORCE": dict(n_envs=2),
    "ActorCritic": dict(n_envs=2),
}
TABULAR = ["QLearning", "SARSA", "ExpectedSARSA", "DoubleQLearning", "MonteCarloControl"]


class Corridor(gym.Env):
    """Walk right along ``n`` cells (observation: position / n); reward 1 at the end. Its
    constructor takes no ``render_mode``, and it has no spec (it is not registered)."""

    def __init__(self, n: int = 5):
        self.n = n
        self.observation_space = gym.spaces.Box(0.0, 1.0, shape=(1,), dtype=np.float32)
        self.action_space = gym.spaces.Discrete(2)
        self.pos = 0
        self.t = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.pos, self.t = 0, 0
        return np.array([0.0], dtype=np.float32), {}

    def step(self, action):
        self.pos = max(0, self.pos + (1 if int(action) == 1 else -1))
        self.t += 1
        done = self.pos >= self.n
        return (np.array([self.pos / self.n], dtype=np.float32), float(done), done, self.t >= 4 * self.n and not done,
                {})


def _env():
    return {**os.environ, "PYTHONPATH": str(SRC) + os.pathsep + os.environ.get("PYTHONPATH", "")}


def test_import_bellmanrl_loads_no_torch_until_a_deep_agent_is_built():
    code = ("import sys, bellmanrl; assert 'torch' not in sys.modules; "
            "assert 'PPO' in dir(bellmanrl) and 'bellmanrl.agents' not in sys.modules; "
            "bellmanrl.QLearning, bellmanrl.PPO; assert 'torch' not in sys.modules; print('ok')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=_env(), timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr
    with pytest.raises(AttributeError, match="no attribute 'PPOO'"):
        bellmanrl.PPOO  # noqa: B018


@pytest.mark.parametrize("name", list(DEEP))
def test_deep_agent_round_trip(name, tmp_path):
    cls = getattr(bellmanrl, name)
    agent = cls("CartPole-v1", seed=3, **DEEP[name])
    assert agent.learn(200) is agent
    first = agent.num_timesteps
    assert first >= 200 and agent.episode_returns
    agent.learn(200)
    assert agent.num_timesteps >= first + 200  # steps add up, as SB3's reset_num_timesteps=False
    assert np.all(np.diff(agent.episode_steps) >= 0) and agent.episode_steps[-1] > first

    obs = np.array([0.01, -0.02, 0.03, 0.0], dtype=np.float32)
    action, hidden = agent.predict(obs)
    assert hidden is None and isinstance(action, int) and action in (0, 1)
    batch = np.stack([obs, -obs, 2 * obs])
    actions, _ = agent.predict(batch)
    assert actions.shape == (3,) and actions[0] == action

    path = agent.save(tmp_path / "run")
    assert {"config.toml", "episodes.csv", "checkpoint.pt"} <= {p.name for p in path.iterdir()}
    loaded = cls.load(path)
    assert type(loaded) is cls and loaded.num_timesteps == agent.num_timesteps
    assert np.array_equal(loaded.predict(batch)[0], actions)
    assert loaded.episode_returns == pytest.approx(agent.episode_returns)
    record = loaded.evaluate(episodes=3)
    assert record["algo"] == agent.module.NAME and record["episodes"] == 3 and record["step"] == agent.num_timesteps
    assert record["ci95"][0] <= record["mean"] <= record["ci95"][1] and len(record["returns"]) == 3
    assert "exact" not in record  # CartPole carries no exact model
    before = loaded.num_timesteps
    loaded.learn(100)
    assert loaded.num_timesteps >= before + 100


def test_continuing_in_memory_equals_saving_loading_and_continuing(tmp_path):
    """The state kept between ``learn`` calls is exactly what the run folder holds."""
    kw = DEEP["PPO"]
    a = bellmanrl.PPO("CartPole-v1", seed=1, **kw).learn(128)
    a.save(tmp_path / "a")
    b = bellmanrl.PPO.load(tmp_path / "a")
    a.learn(128)
    b.learn(128)
    for key, value in a.state["model"].items():
        assert np.array_equal(value.numpy(), b.state["model"][key].numpy()), key
    assert a.episode_returns == b.episode_returns and a.num_timesteps == b.num_timesteps


def test_same_seed_same_agent():
    kw = DEEP["A2C"]
    a = bellmanrl.A2C("CartPole-v1", seed=5, **kw).learn(160)
    b = bellmanrl.A2C("CartPole-v1", seed=5, **kw).learn(160)
    assert a.episode_returns == b.episode_returns


def test_run_dir_agent_writes_the_run_while_learning_and_continues_it(tmp_path):
    run_dir = tmp_path / "live"
    agent = bellmanrl.PPO("CartPole-v1", seed=0, run_dir=run_dir, **DEEP["PPO"])
    agent.learn(128)
    n = len(agent.episode_returns)
    agent.learn(128)
    from bellmanrl.deep.run import load_run, read_episodes

    _, config, state = load_run(run_dir)
    assert int(state["step"]) == agent.num_timesteps and config.total_timesteps == agent.num_timesteps
    logged = read_episodes(run_dir)
    assert len(logged["return"]) == len(agent.episode_returns) > n
    assert agent.save(run_dir) == run_dir


@pytest.mark.slow
def test_bellmanrl_evaluate_reads_a_saved_agent(tmp_path):
    """The saved folder is the CLI's run folder: ``bellmanrl evaluate`` prints the same record."""
    agent = bellmanrl.PPO("CartPole-v1", seed=0, **DEEP["PPO"]).learn(128)
    path = agent.save(tmp_path / "ppo-cartpole")
    out = subprocess.run([sys.executable, "-m", "bellmanrl", "evaluate", str(path), "--episodes", "3", "--json"],
                         capture_output=True, text=True, env=_env(), timeout=180)
    assert out.returncode == 0, out.stderr
    cli = json.loads(out.stdout)
    mine = agent.evaluate(episodes=3)
    assert cli["returns"] == mine["returns"] and cli["step"] == mine["step"] == agent.num_timesteps
    assert set(mine) <= set(cli) | {"lengths"}


@pytest.mark.slow
def test_an_agent_on_a_module_id_saves_a_run_the_cli_rebuilds(tmp_path, monkeypatch):
    """``module:Env-vN`` keeps its module in the run, so ``bellmanrl evaluate`` imports it again."""
    monkeypatch.chdir(SRC.parent)  # examples/ is importable from the repository root
    agent = bellmanrl.PPO("examples.my_envs:WindyCorridor-v0", seed=0, env_kwargs={"discrete": True},
                          n_envs=2, n_steps=16, batch_size=32, n_epochs=1).learn(64)
    assert agent.config.env_id == "examples.my_envs:WindyCorridor-v0"
    assert isinstance(agent.predict(0)[0], int)  # Discrete(6) observations, one-hot inside
    path = agent.save(tmp_path / "windy")
    out = subprocess.run([sys.executable, "-m", "bellmanrl", "evaluate", str(path), "--episodes", "2", "--json"],
                         capture_output=True, text=True, env=_env(), timeout=180, cwd=SRC.parent)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["returns"] == agent.evaluate(episodes=2)["returns"]


def test_save_refuses_a_folder_that_is_not_a_run(tmp_path):
    agent = bellmanrl.PPO("CartPole-v1", **DEEP["PPO"]).learn(64)
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(ConfigError, match="not a bellmanrl run"):
        agent.save(tmp_path)
    agent.save(tmp_path / "run")
    agent.save(tmp_path / "run")  # an existing run folder is replaced
    with pytest.raises(ConfigError, match="holds a ppo run"):
        bellmanrl.DQN.load(tmp_path / "run")
    from bellmanrl.agents import DeepAgent

    assert type(DeepAgent.load(tmp_path / "run")) is bellmanrl.PPO  # the folder says which algorithm


def test_unknown_hyperparameter_names_the_closest_field():
    with pytest.raises(ConfigError, match=r"'learning_rat' \(did you mean 'learning_rate'\?\) for ppo"):
        bellmanrl.PPO("CartPole-v1", learning_rat=3e-4)
    with pytest.raises(ConfigError, match=r"'n_env' \(did you mean 'n_envs'\?\)"):
        bellmanrl.DQN("CartPole-v1", n_env=2)
    with pytest.raises(ConfigError, match=r"'epsilonn' \(did you mean 'epsilon'\?\) for q-learning"):
        bellmanrl.QLearning("bellmanrl/FrozenLake-v0", epsilonn=0.1)
    with pytest.raises(ConfigError, match="has not learned yet"):
        bellmanrl.PPO("CartPole-v1").predict(np.zeros(4))
    with pytest.warns(DeprecationWarning, match="now called 'optimizer_eps'"):  # an old name still reads
        assert bellmanrl.PPO("CartPole-v1", adam_eps=1e-6).config.optimizer_eps == 1e-6


def test_user_env_instance_and_callable(tmp_path):
    agent = bellmanrl.PPO(Corridor(), seed=0, n_envs=1, n_steps=64, batch_size=64, n_epochs=2).learn(128)
    assert agent.config.env_id == "Corridor" and agent.num_timesteps == 128
    assert agent.predict(np.array([0.2], dtype=np.float32))[0] in (0, 1)
    assert agent.predict(np.array([[0.2], [0.4]], dtype=np.float32))[0].shape == (2,)
    assert agent.evaluate(episodes=2)["episodes"] == 2
    path = agent.save(tmp_path / "corridor")
    loaded = bellmanrl.PPO.load(path, env=Corridor)
    assert np.array_equal(loaded.predict(np.array([[0.2], [0.6]], dtype=np.float32))[0],
                          agent.predict(np.array([[0.2], [0.6]], dtype=np.float32))[0])

    built = []

    def make():
        built.append(Corridor(n=3))
        return built[-1]

    agent = bellmanrl.DQN(make, seed=0, n_envs=2, learning_starts=32, batch_size=16, gradient_steps=1).learn(96)
    assert agent.num_timesteps == 96 and len(built) >= 3  # the probe, then one per vector env

    with pytest.raises(ConfigError, match="pass a callable that makes one"):
        bellmanrl.PPO(Corridor(), n_envs=2)
    # an instance with a registered spec is copied by its spec for several envs
    agent = bellmanrl.PPO(gym.make("CartPole-v1"), **DEEP["PPO"]).learn(64)
    assert agent.config.env_id == "CartPole-v1"


def test_continuous_actions_predict_a_float_array():
    agent = bellmanrl.A2C("Pendulum-v1", seed=0, n_envs=2, n_steps=8).learn(64)
    action, _ = agent.predict(np.array([1.0, 0.0, 0.0], dtype=np.float32))
    assert isinstance(action, np.ndarray) and action.dtype == np.float32 and action.shape == (1,)
    assert -2.0 <= float(action[0]) <= 2.0
    actions, _ = agent.predict(np.zeros((4, 3), dtype=np.float32))
    assert actions.shape == (4, 1)
    with pytest.raises(SpaceError, match="fits neither"):
        agent.predict(np.zeros(5))


def test_discrete_observations_ppo_takes_an_int_and_reports_the_exact_value():
    agent = bellmanrl.PPO("FrozenLake-v1", seed=0, env_kwargs={"is_slippery": False},
                          n_envs=4, n_steps=32, batch_size=128, n_epochs=4).learn(4096)
    action, _ = agent.predict(0)
    assert isinstance(action, int) and 0 <= action < 4
    actions, _ = agent.predict(np.arange(16))
    assert actions.shape == (16,) and actions[0] == action
    record = agent.evaluate(episodes=2)
    exact = record["exact"]
    assert exact["policy"] == actions.tolist()  # the greedy action on every state's one-hot observation
    assert exact["optimal"] == pytest.approx(1.0)  # the goal is reachable surely; Gymnasium P tables are undiscounted
    # a greedy policy that reaches the goal earns it on every (deterministic) episode, and vice versa
    assert record["mean"] == pytest.approx(1.0 if exact["value"] > 0 else 0.0)


@pytest.mark.parametrize("name", TABULAR)
def test_tabular_agent_round_trip(name, tmp_path):
    cls = getattr(bellmanrl, name)
    agent = cls("bellmanrl/FrozenLake-v0", seed=2, env_kwargs={"is_slippery": False}, epsilon=0.2, alpha=0.5)
    assert agent.learn(300) is agent and agent.episodes_done == 300
    q_first = agent.Q.copy()
    agent.learn(300)
    assert agent.episodes_done == 600 and len(agent.returns) == 600 and not np.array_equal(agent.Q, q_first)
    action, hidden = agent.predict(0)
    assert hidden is None and isinstance(action, int)
    actions, _ = agent.predict(np.arange(16))
    assert actions.tolist() == agent.policy.tolist() and actions[0] == action
    record = agent.evaluate(episodes=3)
    assert record["episodes"] == 3 and record["exact"]["policy"] == agent.policy.tolist()
    assert record["exact"]["optimal"] == pytest.approx(1.0)  # deterministic 4x4 lake, gamma 1

    path = agent.save(tmp_path / "agent")
    loaded = cls.load(path)
    assert type(loaded) is cls and np.array_equal(loaded.Q, agent.Q) and loaded.episodes_done == 600
    assert loaded.config == agent.config and loaded.returns == agent.returns
    assert loaded.evaluate(episodes=3)["returns"] == record["returns"]
    loaded.learn(100)
    assert loaded.episodes_done == 700


@pytest.mark.parametrize("path", ["fast", "generic"])
def test_learning_from_an_optimal_table_keeps_it(path):
    """Q* of a deterministic lake is a fixed point of Q-learning: started there, greedy and with
    alpha 1, the table does not move, and every greedy episode reaches the goal. From zeros the
    table moves (the rewards are learned)."""
    from bellmanrl.envs import make_mdp
    from bellmanrl.tabular import TabularConfig, learn
    from bellmanrl.tabular.exact import optimal_values

    mdp = make_mdp("bellmanrl/FrozenLake-v0", is_slippery=False).with_gamma(0.9)  # gamma < 1: shortest paths win
    q_star = mdp.q_from_v(optimal_values(mdp))
    q_star[mdp.terminal] = 0.0
    env = "bellmanrl/FrozenLake-v0" if path == "fast" else (lambda: gym.wrappers.RecordEpisodeStatistics(
        bellmanrl.envs.make("bellmanrl/FrozenLake-v0", is_slippery=False)))
    cfg = TabularConfig(episodes=50, alpha=1.0, epsilon=0.0, gamma=0.9)
    kw = {"env_kwargs": {"is_slippery": False}} if path == "fast" else {}
    res = learn("q-learning", env, cfg, initial=q_star, path=path, **kw)
    assert res.path == path
    np.testing.assert_allclose(res.Q, q_star, atol=1e-12)
    assert res.final_returns[0] == 1.0
    fresh = learn("q-learning", env, cfg, path=path, **kw)
    assert not np.allclose(fresh.Q, q_star)
    with pytest.raises(ConfigError, match="starting table has shape"):
        learn("q-learning", "bellmanrl/FrozenLake-v0", cfg, initial=np.zeros((3, 4)))


def test_tabular_agent_on_an_unregistered_env_needs_env_to_load(tmp_path):
    from bellmanrl.envs import make

    lake = make("bellmanrl/FrozenLake-v0").unwrapped  # the bare instance: no spec, no time limit
    lake.spec = None
    agent = bellmanrl.QLearning(lake, seed=0).learn(50)
    path = agent.save(tmp_path / "q")
    with pytest.raises(ConfigError, match="pass env="):
        bellmanrl.QLearning.load(path)
    loaded = bellmanrl.QLearning.load(path, env=lake)
    assert np.array_equal(loaded.Q, agent.Q)
    with pytest.raises(Exception, match="holds a q-learning agent"):
        bellmanrl.SARSA.load(path)


def test_an_instance_keeps_its_keyword_arguments_in_the_saved_run(tmp_path):
    """A saved agent evaluates later on the environment it learned on, not on the default one."""
    lake = gym.make("FrozenLake-v1", is_slippery=False)
    agent = bellmanrl.PPO(lake, seed=0, n_envs=2, n_steps=16, batch_size=32, n_epochs=1).learn(32)
    assert agent.config.env_id == "FrozenLake-v1" and agent.config.env_kwargs["is_slippery"] is False
    loaded = bellmanrl.PPO.load(agent.save(tmp_path / "deep"))
    assert loaded.config.env_kwargs["is_slippery"] is False
    assert loaded.evaluate(episodes=2)["exact"] == agent.evaluate(episodes=2)["exact"]
    tab = bellmanrl.QLearning(gym.make("FrozenLake-v1", is_slippery=False), seed=0).learn(200)
    back = bellmanrl.QLearning.load(tab.save(tmp_path / "tab"))
    assert back.env == "FrozenLake-v1" and back.env_kwargs["is_slippery"] is False
    assert back.evaluate(episodes=2)["exact"]["optimal"] == pytest.approx(1.0)


def test_tabular_agent_on_a_model_of_your_own(tmp_path):
    """A hand-made chain s0 -> s1 -> goal: 'stay' (0) earns nothing, 'go' (1) moves on, and
    reaching the goal from s1 pays 1, so V*(s0) = gamma * 1 = 0.9 (one discount on the way)."""
    from bellmanrl.mdp.model import TabularMDP

    P = np.zeros((3, 2, 3))
    P[0, 0, 0] = P[1, 0, 1] = P[2, :, 2] = 1.0
    P[0, 1, 1] = P[1, 1, 2] = 1.0
    R = np.zeros((3, 2))
    R[1, 1] = 1.0
    mdp = TabularMDP(P, R, 0.9, terminal=[2], initial=[1.0, 0.0, 0.0], name="chain")
    agent = bellmanrl.QLearning(mdp, seed=0, alpha=0.5, epsilon=0.3).learn(200)
    assert agent.result.path == "fast"
    assert agent.predict(0)[0] == 1 and agent.predict(1)[0] == 1
    record = agent.evaluate(episodes=3)
    assert record["env_id"] == "chain" and record["returns"] == [1.0, 1.0, 1.0]
    assert record["exact"]["optimal"] == pytest.approx(0.9) and record["exact"]["value"] == pytest.approx(0.9)
    loaded = bellmanrl.QLearning.load(agent.save(tmp_path / "chain"), env=mdp)
    assert np.array_equal(loaded.Q, agent.Q)


def test_predict_prepares_images_and_dicts_as_training_did():
    from test_deep_observations import DictCorridor, HWCCorridor

    image_agent = bellmanrl.DQN(HWCCorridor, seed=0, n_envs=1, learning_starts=16, batch_size=8, gradient_steps=1,
                                buffer_size=200).learn(32)
    env = HWCCorridor()
    img, _ = env.reset(seed=0)
    action, _ = image_agent.predict(img)  # one (36, 36, 3) uint8 picture
    assert isinstance(action, int)
    actions, _ = image_agent.predict(np.stack([img, img]))
    assert actions.shape == (2,) and actions[0] == action

    dict_agent = bellmanrl.PPO(DictCorridor, seed=0, n_envs=1, n_steps=16, batch_size=16, n_epochs=1).learn(32)
    obs = {"cell": 2, "t": np.array([0.0], np.float32)}
    action, _ = dict_agent.predict(obs)
    assert isinstance(action, int)
    actions, _ = dict_agent.predict([obs, {"cell": 0, "t": np.array([0.0], np.float32)}])
    assert actions.shape == (2,) and actions[0] == action


def test_a_learn_that_diverges_leaves_the_agent_as_it_was():
    agent = bellmanrl.A2C("CartPole-v1", seed=0, n_envs=2, n_steps=8, learning_rate=1e30, max_grad_norm=1e30)
    total = agent.config.total_timesteps
    with pytest.raises(ConfigError, match=r"training stopped: loss became (nan|inf).*keeps its state from before"):
        agent.learn(400)
    assert agent.state is None and agent.num_timesteps == 0 and agent.config.total_timesteps == total
    with pytest.raises(ConfigError, match="has not learned yet"):
        agent.predict(np.zeros(4, dtype=np.float32))


def test_a_second_learn_builds_on_the_first_table():
    """Q-learning on Taxi, its greedy policy measured exactly against V*: 300 episodes reach
    under 70% of the optimum (58% here), 300 more from that table over 80% (86%), and 1500 + 1500
    within 1%. Were the second call to start from zeros, it would stay near the first's share."""
    kw = dict(seed=0, alpha=0.5, epsilon=0.1)
    agent = bellmanrl.QLearning("Taxi-v4", **kw).learn(300)
    assert agent.evaluate(episodes=2)["exact"]["share"] < 0.7
    assert agent.learn(300).evaluate(episodes=2)["exact"]["share"] > 0.8
    agent = bellmanrl.QLearning("Taxi-v4", **kw).learn(1500).learn(1500)
    assert agent.evaluate(episodes=2)["exact"]["share"] > 0.99
