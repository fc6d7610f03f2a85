"""The same study and seed sweep as Ray tasks, on a local Ray instance started by this test."""

import os
import sys

import pytest

from bellmanrl.experiments.backends import Backend
from bellmanrl.experiments.compare import Entry, compare
from bellmanrl.experiments.objectives import ObjectiveSpec
from bellmanrl.experiments.spaces import space_from_dict
from bellmanrl.stats import t_interval
from bellmanrl.experiments.tune import tune


@pytest.fixture(scope="module")
def local_ray():
    import ray.cloudpickle  # installed by `make test` (the [all] extra includes [distributed])

    # The objectives below live in this test module, which Ray's workers cannot import:
    # send them by value instead of by reference.
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    try:
        yield ray
    finally:
        ray.shutdown()
        ray.cloudpickle.unregister_pickle_by_value(sys.modules[__name__])
    assert not ray.is_initialized()


def sometimes_crashes(params, seed, spec):
    if params["x"] > 0.7:
        raise ValueError(f"x = {params['x']:.3f} crashes this trial")
    return -((params["x"] - 0.2) ** 2) + 0.01 * seed


def test_tiny_study_on_ray(local_ray, tmp_path):
    spec = ObjectiveSpec(sometimes_crashes, "FrozenLake-v1", seeds=2)
    space = space_from_dict({"x": {"low": 0.0, "high": 1.0}}, "test space")
    out = tune(spec, space, 8, run_dir=tmp_path, backend=Backend("ray", jobs=2), seed=1)
    assert local_ray.is_initialized()  # a running instance is reused, not shut down
    assert len(out.trials) == 8 and out.new_trials == 8
    for t in out.trials:
        if t["params"]["x"] > 0.7:
            assert t["state"] == "FAIL" and "ValueError: x = " in t["error"]
        else:
            x = t["params"]["x"]
            assert t["state"] == "COMPLETE"
            assert t["value"] == pytest.approx(-((x - 0.2) ** 2) + 0.005)  # mean of seeds 0 and 1
            assert t["seed_values"] == pytest.approx([-((x - 0.2) ** 2), -((x - 0.2) ** 2) + 0.01])
            assert t["intermediate"] == {1: pytest.approx(-((x - 0.2) ** 2))}
    assert any(t["state"] == "FAIL" for t in out.trials) and out.best_value is not None
    driver = f":{os.getpid()}"
    assert all(not t["worker"].endswith(driver) for t in out.trials if t["state"] == "COMPLETE")  # ran in Ray workers


def test_seed_sweep_on_ray_with_q_learning(local_ray, tmp_path):
    spec = ObjectiveSpec("q-learning", "FrozenLake-v1", seeds=4, episodes=300)
    entries = [Entry("q-learning", "q-learning", {"alpha": 0.2, "epsilon": 0.2})]
    # In this process first: it compiles the learner's kernels (or loads them from Numba's
    # cache), so the Ray workers then load the cache instead of compiling twice more.
    local = compare(entries, spec, backend=Backend("local", 1), run_dir=tmp_path / "local")
    out = compare(entries, spec, backend=Backend("ray", jobs=2), run_dir=tmp_path)
    (row,) = out.rows
    assert row["seeds"] == 4 and row["seed_ids"] == [0, 1, 2, 3]
    assert row["values"] == local.rows[0]["values"]  # same seeds, same numbers, wherever they ran
    iv = t_interval(row["values"])
    assert row["ci95"] == pytest.approx([iv.low, iv.high])
    assert all(0.0 <= v <= 14 / 17 + 1e-9 for v in row["values"])
