"""The reward rules of the maintenance environments, one case at a time, and config errors.

Failure steps are hidden draws; the tests set them (``system.fail``) so each case is exact.
"""

import gymnasium
import pytest

from bellmanrl.errors import ConfigError
from bellmanrl.maintenance.config import load_config
from bellmanrl.maintenance.env import MaintenanceEnv
from bellmanrl.maintenance.multi import MultiMaintenanceEnv

WAIT, C1, C2 = 0, 1, 2  # one technician: action 1 + t * 2 + c


def single(**kw):
    env = MaintenanceEnv(obs_mode="tuple", **kw)
    env.reset(seed=0)
    env.unwrapped.system.fail[0] = [100, 100]  # nothing fails unless a test says so
    return env


def test_working_step_pays_one_and_ages_advance():
    env = single()
    obs, r, term, trunc, info = env.step(WAIT)
    assert r == 1.0 and not term and not trunc
    assert obs == (0, 0, 0, 0, 1, 1, 0, 0)  # z, g, w1, w2, l1, l2, e, k
    assert info["working"] and info["action_mask"].tolist() == [1, 1, 1]


def test_planned_maintenance_pays_one_minus_eta_each_step_then_renews():
    env = single()
    sys = env.unwrapped.system
    sys.fail[0][1] = 7
    for _ in range(3):
        env.step(WAIT)  # ages (3, 3)
    rewards, obs_seq = [], []
    for a in (C2, WAIT, WAIT):  # repair time of c2 is 3 steps
        obs, r, _, _, info = env.step(a)
        rewards.append(r)
        obs_seq.append(obs)
        if a == C2:
            assert info["planned"] and info["one_minus_eta"] == pytest.approx(0.6)
    assert rewards == pytest.approx([0.6, 0.6, 0.6])  # eta = (7 - 3) / (7 + 3)
    assert obs_seq[0] == (1, 1, 0, 0, 3, 3, 2, 2)  # under maintenance, technician busy, 2 steps left, k = c2
    assert obs_seq[1] == (1, 1, 0, 0, 3, 3, 1, 2)  # ages frozen while the machine stands still
    assert obs_seq[2] == (0, 0, 0, 0, 3, 0, 0, 0)  # c2 renewed at age 0, technician free
    assert sys.fail[0][1] >= 1  # a fresh failure step was drawn


def test_maintenance_just_before_failure_earns_more_than_early():
    late, early = single(), single()
    late.unwrapped.system.fail[0][0] = 4
    early.unwrapped.system.fail[0][0] = 12
    for env in (late, early):
        for _ in range(3):
            env.step(WAIT)  # c1 at age 3
    r_late = late.step(C1)[1]
    r_early = early.step(C1)[1]
    assert r_late == pytest.approx(6 / 7)  # f = 4 > l = 3: eta = 1/7
    assert r_early == pytest.approx(6 / 15)  # f = 12: eta = 9/15
    assert r_late > r_early


def test_breakdown_pays_zero_and_corrective_repair_pays_zero_for_twice_the_time():
    env = single()
    sys = env.unwrapped.system
    sys.fail[0][0] = 2  # f <= l once c1 reaches age 2
    assert env.step(WAIT)[1] == 1.0
    obs, r, _, _, info = env.step(WAIT)
    assert r == 0.0 and info["failures"] == 1 and obs[0] == 2 and obs[2] == 1  # broken down, c1 failed
    assert info["action_mask"].tolist() == [1, 1, 0]  # only the failed component can be serviced
    assert env.step(WAIT)[1] == 0.0  # waiting while broken earns 0 and changes nothing
    rewards = []
    obs, r, _, _, info = env.step(C1)
    assert info["corrective"] and info["one_minus_eta"] == 0.0  # eta = 1 for a failed part
    rewards.append(r)
    for _ in range(3):
        sys_obs, r, *_ = env.step(WAIT)
        rewards.append(r)
    assert rewards == [0.0, 0.0, 0.0, 0.0]  # corrective repair: 2 x 2 = 4 steps
    assert sys_obs[:4] == (0, 0, 0, 0) and sys_obs[4] == 0  # working again, c1 renewed
    sys.fail[0][0] = 100
    assert env.step(WAIT)[1] == 1.0


def test_invalid_while_under_maintenance_costs_two_and_acts_as_wait():
    env, ref = single(), single()
    for e in (env, ref):
        e.step(WAIT)
        e.step(C1)  # c1 maintained for 2 steps
    obs, r, _, _, info = env.step(C2)
    obs_ref, r_ref, *_ = ref.step(WAIT)
    assert r == -2.0 and info["invalid"] and "under maintenance" in info["reason"]
    assert obs == obs_ref and r_ref == pytest.approx(2 / 101)  # c1 maintained at age 1 with f = 100


def test_invalid_working_component_of_a_broken_machine():
    env = single()
    env.unwrapped.system.fail[0][0] = 1
    env.step(WAIT)  # c1 fails at once
    obs, r, _, _, info = env.step(C2)
    assert r == -2.0 and info["invalid"] and obs[0] == 2 and obs[-1] == 0  # still broken, nobody sent


def multi():
    env = MultiMaintenanceEnv()
    env.reset(seed=0)
    for m in range(2):
        env.system.fail[m] = [100, 100]
    return env


def act(env, a0, a1):
    return env.step({"machine_0": a0, "machine_1": a1})


# Multi preset: technician 0 needs [6, 3], technician 1 [3, 6]; action 1 + t * 2 + c.
T0_C1, T0_C2, T1_C1, T1_C2 = 1, 2, 3, 4


def test_busy_technician_is_invalid():
    env = multi()
    act(env, WAIT, WAIT)
    _, rewards, _, _, infos = act(env, T0_C2, WAIT)  # machine 0 takes technician 0 for 3 steps
    assert infos["machine_0"]["planned"]
    obs, rewards, _, _, infos = act(env, WAIT, T0_C1)
    assert rewards["machine_1"] == -2.0 and "busy" in infos["machine_1"]["reason"]
    assert obs["machine_1"][1 + 2 + 2 + 2] == 3  # ... it acted as wait: machine 1 operated, ages 3
    assert infos["machine_1"]["action_mask"].tolist() == [1, 0, 0, 1, 1]  # technician 0 masked out


def test_technician_claimed_twice_goes_to_the_lowest_machine_index():
    env = multi()
    env.system.fail[0][1] = 5
    act(env, WAIT, WAIT)
    act(env, WAIT, WAIT)  # ages 2
    obs, rewards, _, _, infos = act(env, T1_C2, T1_C2)
    assert rewards["machine_0"] == pytest.approx(2 * 2 / (5 + 2))  # machine 0 got technician 1
    assert rewards["machine_1"] == -2.0 and "lower index" in infos["machine_1"]["reason"]
    assert obs["machine_0"][:4].tolist() == [1, 0, 0, 1]  # z = (maintenance, working), g = (free, busy)
    assert obs["machine_1"][-1] == 0 and obs["machine_1"][6] == 3  # machine 1 kept operating


@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"shapes": [-1.0, 2.0]}, "shape must be positive"),
        ({"scales": [0, 8]}, "scale must be positive"),
        ({"repair_times": [[2, 3, 4]]}, "expected 2"),
        ({"repair_times": [[2, 0]]}, "whole number of steps"),
        ({"corrective_times": [[4, 6], [1, 1]]}, "one row per technician"),
        ({"gamma": 1.5}, "gamma"),
        ({"horizon": 0}, "horizon"),
        ({"bogus": 1}, "unknown key"),
    ],
)
def test_bad_parameters_raise_config_error(kwargs, words):
    with pytest.raises(ConfigError, match=words):
        load_config(**kwargs)
    with pytest.raises(ConfigError, match=words):
        gymnasium.make("bellmanrl/Maintenance-v0", **kwargs)


def test_toml_file_and_defaults(tmp_path):
    cfg = load_config()
    assert [(c.shape, c.scale) for c in cfg.components] == [(2.0, 4.0), (2.0, 8.0)]
    assert cfg.repair_times == ((2, 3),) and cfg.corrective == ((4, 6),)
    multi_cfg = load_config("multi")
    assert multi_cfg.n_machines == 2 and multi_cfg.repair_times == ((6, 3), (3, 6))
    path = tmp_path / "m.toml"
    path.write_text("horizon = 50\nrepair_times = [[1, 2]]\n[[components]]\nshape = 1.5\nscale = 5\n"
                    "[[components]]\nshape = 3\nscale = 9\n")
    cfg = load_config(path)
    assert cfg.horizon == 50 and cfg.components[1].scale == 9.0 and cfg.corrective == ((2, 4),)
    one = load_config(shapes=[1.5], scales=[5], repair_times=[[2]])  # a new number of components
    assert one.n_components == 1 and one.components[0].name == "c1" and one.n_actions == 2
    with pytest.raises(ConfigError, match="need both shapes and scales"):
        load_config(shapes=[2, 2, 2])
    bad = tmp_path / "bad.toml"
    bad.write_text("repair_times = [[1, 2, 3]]\n")
    with pytest.raises(ConfigError, match="expected 2"):
        load_config(bad)
