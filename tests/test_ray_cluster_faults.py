"""A two-node Ray cluster on this machine loses a node mid-run: `compare` and `tune` still finish.

The head node and a second node are separate Ray processes (GCS, raylets, workers) started by
``ray.cluster_utils.Cluster``, as ``ray start --head`` and ``ray start --address=...`` would
start them. The work is handed to the cluster by address (``Backend("ray", ray_address=...)``),
the path a user takes with ``--ray-address HOST:PORT``. As soon as a work item has started on
the second node, every process of that node is SIGKILLed; Ray resubmits the lost tasks to the
surviving node (``max_retries`` counts system failures only: an objective that raises is not
retried), and the results must equal a run with no fault: every seed and trial accounted for,
each with the value it has without the fault.
"""

import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from bellmanrl.experiments.backends import Backend
from bellmanrl.experiments.compare import Entry, compare
from bellmanrl.experiments.objectives import ObjectiveSpec
from bellmanrl.experiments.spaces import space_from_dict
from bellmanrl.experiments.tune import tune

ray = pytest.importorskip("ray", reason="Ray is not installed (the [distributed] extra)")
pytestmark = pytest.mark.slow

SECONDS_PER_ITEM = 1.0  # an item's length on the surviving node


def seeded_score(params, seed, spec):
    """A deterministic objective that says where it ran: a marker file per start, then a pause.

    Its value depends on the parameters and the seed only, so a resubmitted item scores what
    the lost one would have.
    """
    import os

    import ray as _ray

    node = _ray.get_runtime_context().get_node_id()
    Path(params["markers"], f"{params.get('x', 0.0):.6f}-{seed}-{node}-{os.getpid()}").touch()
    # On the node about to be killed an item runs until the kill (so it always lands mid-item).
    time.sleep(60 if node == params["doomed_node"] else SECONDS_PER_ITEM)
    noise = np.random.default_rng(seed).normal(scale=0.01)
    return float(-((params.get("x", 0.5) - 0.3) ** 2) + noise)


def always_raises(params, seed, spec):
    """An objective that fails: its exception is a result, never retried (one marker a call)."""
    import os

    Path(params["markers"] + "-raised", f"{seed}-{os.getpid()}-{time.monotonic_ns()}").touch()
    raise RuntimeError(f"seed {seed} raises")


def _value_without_ray(params, seed):
    noise = np.random.default_rng(seed).normal(scale=0.01)
    return float(-((params.get("x", 0.5) - 0.3) ** 2) + noise)


@pytest.fixture()
def two_nodes():
    from ray.cluster_utils import Cluster

    import ray.cloudpickle

    # The objective lives in this test module, which Ray's workers cannot import: send it by value.
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    # Quick node-death detection: the GCS declares a node dead after ~1 s of missed health checks.
    fast = {"health_check_initial_delay_ms": 0, "health_check_period_ms": 300, "health_check_timeout_ms": 300,
            "health_check_failure_threshold": 3}
    cluster = Cluster(initialize_head=True, enable_token_auth=False,
                      head_node_args={"num_cpus": 1, "include_dashboard": False, "_system_config": fast})
    second = cluster.add_node(num_cpus=1)
    cluster.wait_for_nodes()
    try:
        yield cluster, second
    finally:
        if ray.is_initialized():
            ray.shutdown()
        cluster.shutdown()
        ray.cloudpickle.unregister_pickle_by_value(sys.modules[__name__])


def _kill_when_started_on(cluster, node, markers: Path, killed: dict) -> threading.Thread:
    """A thread that SIGKILLs every process of ``node`` once an item has started there."""

    def watch():
        deadline = time.monotonic() + 45
        while time.monotonic() < deadline:
            started = [p.name for p in markers.iterdir() if p.name.split("-")[2] == node.node_id]
            if started:
                killed["items"] = started
                cluster.remove_node(node, allow_graceful=False)
                killed["at"] = time.monotonic()
                return
            time.sleep(0.05)

    t = threading.Thread(target=watch, daemon=True)
    t.start()
    return t


def test_compare_and_tune_finish_with_the_fault_free_results_when_a_node_dies(two_nodes, tmp_path):
    cluster, second = two_nodes
    backend = Backend("ray", jobs=2, ray_address=cluster.address)

    # compare: 2 entries x 2 seeds, and one whose seeds raise; the second node is killed while
    # one of its seeds runs.
    markers = tmp_path / "compare-markers"
    markers.mkdir()
    (tmp_path / "compare-markers-raised").mkdir()
    spec = ObjectiveSpec(seeded_score, "FrozenLake-v1", seeds=2,
                         fixed={"markers": str(markers), "doomed_node": second.node_id})
    entries = [Entry("near", seeded_score, {"x": 0.25}), Entry("far", seeded_score, {"x": 0.9}),
               Entry("raises", always_raises, {})]
    killed: dict = {}
    watcher = _kill_when_started_on(cluster, second, markers, killed)
    out = compare(entries, spec, backend=backend, run_dir=tmp_path / "compare")
    watcher.join(timeout=5)
    assert "at" in killed, "no item ever started on the second node: the fault was not injected"
    assert not second.any_processes_alive() and second not in cluster.worker_nodes  # the second node is gone
    lost = {(n.split("-")[0], int(n.split("-")[1])) for n in killed["items"]}
    runs = [(n.split("-")[0], int(n.split("-")[1])) for n in (p.name for p in markers.iterdir())]
    assert all(runs.count(item) >= 2 for item in lost), "a lost item was not run again"
    by_label = {r["algo"]: r for r in out.rows}  # "algo" holds the label
    for label, x in (("near", 0.25), ("far", 0.9)):
        row = by_label[label]
        assert row["seeds"] == 2 and row["seed_ids"] == [0, 1]  # every seed accounted for
        assert row["values"] == [_value_without_ray({"x": x}, s) for s in range(2)]  # = the fault-free values
    assert by_label["raises"]["seeds"] == 0 and by_label["raises"]["failed"] == 2
    assert "RuntimeError: seed 0 raises" in by_label["raises"]["errors"][0]
    assert sorted(p.name.split("-")[0] for p in (tmp_path / "compare-markers-raised").iterdir()) == ["0", "1"]  # once each
    lines = (tmp_path / "compare" / "seeds.partial.jsonl").read_text().splitlines()
    assert len(lines) == 4  # each seed written once: no duplicate from the resubmission

    # tune: the same fault again, on a fresh second node, during a 4-trial study.
    third = cluster.add_node(num_cpus=1)
    cluster.wait_for_nodes()
    markers = tmp_path / "tune-markers"
    markers.mkdir()
    spec = ObjectiveSpec(seeded_score, "FrozenLake-v1", seeds=1,
                         fixed={"markers": str(markers), "doomed_node": third.node_id})
    space = space_from_dict({"x": {"low": 0.0, "high": 1.0}}, "test space")
    killed = {}
    watcher = _kill_when_started_on(cluster, third, markers, killed)
    study = tune(spec, space, 4, run_dir=tmp_path / "tune", backend=backend, seed=7)
    watcher.join(timeout=5)
    assert "at" in killed, "no trial ever started on the second node: the fault was not injected"
    assert study.new_trials == 4 and len(study.trials) == 4
    assert [t["state"] for t in study.trials] == ["COMPLETE"] * 4  # no trial lost to the dead node
    # The fault-free study: the same seeded sampler proposes the same points (all four are
    # start-up trials, drawn independently of the results), and each scores its fault-free value.
    clean = tune(ObjectiveSpec(_fault_free, "FrozenLake-v1", seeds=1), space, 4, run_dir=tmp_path / "clean", seed=7)
    assert [t["params"]["x"] for t in study.trials] == [t["params"]["x"] for t in clean.trials]
    assert [t["value"] for t in study.trials] == [t["value"] for t in clean.trials]
    assert study.best_value == clean.best_value


def _fault_free(params, seed, spec):
    return _value_without_ray(params, seed)
