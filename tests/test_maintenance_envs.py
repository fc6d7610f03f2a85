"""API checks of the maintenance environments (Gymnasium, PettingZoo) and the command line."""

import json
import subprocess
import sys

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test, parallel_seed_test

from bellmanrl.envs.registry import PARALLEL_ENVS, make_parallel
from bellmanrl.maintenance.multi import CentralizedMaintenanceEnv


@pytest.mark.parametrize("obs_mode", ["discrete", "tuple", "vector"])
@pytest.mark.parametrize("dynamics", ["weibull", "model"])
def test_single_machine_env_passes_check_env(obs_mode, dynamics):
    env = gymnasium.make("bellmanrl/Maintenance-v0", obs_mode=obs_mode, dynamics=dynamics)
    check_env(env.unwrapped, skip_render_check=True)
    assert env.action_space.n == 3


def test_same_seed_same_trajectory():
    def run(seed):
        env = gymnasium.make("bellmanrl/Maintenance-v0", obs_mode="tuple")
        obs, _ = env.reset(seed=seed)
        out = [obs]
        rng = np.random.default_rng(0)
        for _ in range(200):
            mask = env.unwrapped.system.action_mask(0)
            obs, r, term, trunc, _ = env.step(int(rng.choice(np.flatnonzero(mask))))
            out.append((obs, r))
        assert trunc and not term  # the 200-step horizon truncates
        return out

    assert run(5) == run(5)
    assert run(5) != run(6)


def test_discrete_observation_is_the_model_state():
    env = gymnasium.make("bellmanrl/Maintenance-v0")
    s, _ = env.reset(seed=1)
    model = env.unwrapped.exact_model
    # The Weibull simulator exposes its exact model like every env, but does not draw its steps from it.
    assert s == 0 and env.unwrapped.mdp is model.mdp and env.unwrapped.samples_model is False
    for _ in range(30):
        s, *_ = env.step(0)
        assert model.states[s] == env.unwrapped.system.observation(0)


@pytest.mark.parametrize("obs_mode", ["multidiscrete", "vector"])
def test_multi_machine_parallel_api(obs_mode):
    assert "bellmanrl/MultiMaintenance-v0" in PARALLEL_ENVS
    env = make_parallel("bellmanrl/MultiMaintenance-v0", obs_mode=obs_mode)
    assert env.possible_agents == ["machine_0", "machine_1"]
    parallel_api_test(env, num_cycles=250)


def test_multi_machine_seeding_is_deterministic():
    parallel_seed_test(lambda: make_parallel("bellmanrl/MultiMaintenance-v0"), num_cycles=100)


def test_centralized_wrapper():
    env = CentralizedMaintenanceEnv()
    check_env(env, skip_render_check=True)
    assert env.action_space.n == 25
    env.reset(seed=0)
    assert env.split_action(env.joint_action([3, 2])) == [3, 2]
    mask = env._mask()
    # both machines on technician 0 (actions 1 and 2) is masked out, each alone is allowed
    assert mask[env.joint_action([1, 2])] == 0 and mask[env.joint_action([1, 4])] == 1
    _, r, _, _, info = env.step(env.joint_action([1, 1]))
    assert info["invalid"] and info["machines"][1]["reason"].endswith("lower index")


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "bellmanrl.cli.main", *args], capture_output=True, text=True, timeout=120)


def test_cli_compare_json_rows():
    # --no-learners: a subprocess would compile the tabular kernels again; the learner rows are
    # checked in-process (tests/test_maintenance_tour.py).
    p = _cli("maintenance", "compare", "--episodes", "4", "--seeds", "1", "--no-learners", "--json")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    names = [r["policy"] for r in out["rows"]]
    assert names == ["corrective", "preventive", "preventive-best", "random", "optimal"]
    for r in out["rows"]:
        assert {"policy", "mean_reward", "ci95", "availability", "breakdowns", "maintenances", "mean_one_minus_eta"} <= set(r)
        assert 0.0 <= r["availability"] <= 1.0
    opt = next(r for r in out["rows"] if r["policy"] == "optimal")
    assert opt["fraction_of_optimum"] == pytest.approx(1.0)


def test_cli_compare_multi(tmp_path):
    p = _cli("maintenance", "compare", "--multi", "--episodes", "3", "--seeds", "1", "--train-episodes", "5",
             "--plot", str(tmp_path / "m.png"))
    assert p.returncode == 0, p.stderr
    assert "MultiMaintenance-v0" in p.stdout and (tmp_path / "m.png").stat().st_size > 0
    for name in ("corrective", "preventive-best", "random", "iql", "central-q-learning"):
        assert name in p.stdout


def test_cli_errors_are_one_line(tmp_path, capsys):
    from bellmanrl.cli.main import main

    assert main(["maintenance", "compare", "--set", "scales=[0,8]"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "scale must be positive" in err
    toml = tmp_path / "bad.toml"
    toml.write_text("repair_times = [[2, 3], [1]]\n")
    assert main(["maintenance", "compare", "--config", str(toml)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and "repair_times row 1" in err


def test_tabular_fast_path_stops_episodes_at_the_env_horizon():
    """The env truncates itself (no TimeLimit): the compiled learner must stop there too."""
    from bellmanrl.envs import make
    from bellmanrl.tabular import TabularConfig, learn

    env = make("bellmanrl/Maintenance-v0", dynamics="model", horizon=30)
    res = learn("q-learning", env, TabularConfig(episodes=4), seeds=1, path="fast", exact=False)
    assert res.path == "fast"
    assert res.env_steps == 4 * 30
