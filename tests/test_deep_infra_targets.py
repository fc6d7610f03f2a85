"""Pure parts of the deep-RL plumbing against numbers computed by hand.

TD targets (terminal vs truncated), double-Q, n-step returns, Huber, schedules, replay
buffers (uniform wrap-around, prioritized proportions, n-step windows), config parsing.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from bellmanrl.deep import value_targets as vt
from bellmanrl.deep.registry import config_from_dict, get_algorithm, preset_values, resolve_config
from bellmanrl.deep.replay import NStepWindows, PrioritizedReplayBuffer, ReplayBuffer, anonymous_zeros
from bellmanrl.errors import ConfigError, UnknownAlgorithmError


def test_td_target_terminated_does_not_bootstrap_truncated_does():
    r = np.array([1.0, 1.0, 1.0])
    terminated = np.array([0.0, 1.0, 0.0])  # the third is a truncation: terminated stays 0
    v_next = np.array([10.0, 10.0, 10.0])
    d = vt.discount(terminated, 0.9)
    np.testing.assert_allclose(d, [0.9, 0.0, 0.9])
    np.testing.assert_allclose(vt.td_target(r, d, v_next), [10.0, 1.0, 10.0])


def test_q_learning_and_double_q_targets_by_hand():
    r = np.array([0.5, -1.0])
    d = np.array([0.5, 0.0])
    q_target_net = np.array([[1.0, 4.0, 2.0], [9.0, 9.0, 9.0]])
    q_online = np.array([[3.0, 0.0, 5.0], [0.0, 1.0, 0.0]])
    # max over the target net: 4 -> 0.5 + 0.5*4 = 2.5 ; terminal row -> -1
    np.testing.assert_allclose(vt.q_learning_target(r, d, q_target_net), [2.5, -1.0])
    # online picks action 2, target values it 2.0 -> 0.5 + 0.5*2 = 1.5
    np.testing.assert_allclose(vt.double_q_target(r, d, q_target_net, q_online), [1.5, -1.0])
    # the torch path gives the same numbers
    t = vt.double_q_target(torch.tensor(r), torch.tensor(d), torch.tensor(q_target_net), torch.tensor(q_online))
    np.testing.assert_allclose(t.numpy(), [1.5, -1.0])


def test_n_step_return_by_hand():
    g, d = vt.n_step_return([1.0, 2.0, 3.0], 0.5, terminated=False)
    assert g == pytest.approx(1 + 0.5 * 2 + 0.25 * 3) and d == pytest.approx(0.125)
    g, d = vt.n_step_return([1.0, 2.0], 0.5, terminated=True)
    assert g == pytest.approx(2.0) and d == 0.0


def test_n_step_returns_stop_at_episode_ends():
    rewards = np.array([1.0, 1.0, 1.0, 1.0, 1.0])
    terminated = np.array([False, True, False, False, False])
    truncated = np.array([False, False, False, True, False])
    G, disc, boot = vt.n_step_returns(rewards, terminated, truncated, gamma=0.5, n=3)
    np.testing.assert_allclose(G, [1.5, 1.0, 1.5, 1.0, 1.0])
    np.testing.assert_allclose(disc, [0.0, 0.0, 0.25, 0.5, 0.5])  # termination -> 0, truncation -> gamma^k
    np.testing.assert_array_equal(boot, [1, 1, 3, 3, 4])


def test_huber_matches_hand_values_and_torch_smooth_l1():
    x = np.array([-3.0, -1.0, -0.5, 0.0, 0.5, 2.0])
    np.testing.assert_allclose(vt.huber(x), [2.5, 0.5, 0.125, 0.0, 0.125, 1.5])
    xt = torch.tensor(x)
    np.testing.assert_allclose(vt.huber(xt).numpy(), torch.nn.functional.smooth_l1_loss(xt, torch.zeros(6), reduction="none").numpy())


def test_linear_schedule():
    assert vt.linear_schedule(1.0, 0.1, 0.5, 0.0) == 1.0
    assert vt.linear_schedule(1.0, 0.1, 0.5, 0.25) == pytest.approx(0.55)
    assert vt.linear_schedule(1.0, 0.1, 0.5, 0.9) == pytest.approx(0.1)
    assert vt.linear_schedule(1.0, 0.1, 0.0, 0.0) == pytest.approx(0.1)


def test_replay_wraps_around_and_keeps_the_newest():
    buf = ReplayBuffer(4, (1,), np.random.default_rng(0))
    for k in range(3):  # batches of 2: 0,1 | 2,3 | 4,5 -> slots hold 4,5,2,3
        v = np.array([[2 * k], [2 * k + 1]], dtype=np.float32)
        buf.add(v, np.array([0, 0]), v[:, 0], np.ones(2), v + 100)
    assert len(buf) == 4
    np.testing.assert_array_equal(buf.obs[:, 0], [4, 5, 2, 3])
    np.testing.assert_array_equal(buf.next_obs[:, 0], [104, 105, 102, 103])
    idx = buf.sample_indices(8, n_batches=3)
    assert idx.shape == (3, 8) and idx.min() >= 0 and idx.max() < 4


def test_anonymous_zeros_is_a_private_writable_zeroed_array():
    a, mapping = anonymous_zeros((3, 5, 7), np.uint8)
    assert a.shape == (3, 5, 7) and a.dtype == np.uint8 and a.flags.writeable and not a.any()
    assert len(mapping) == a.nbytes
    b, _ = anonymous_zeros((3, 5, 7), np.uint8)
    a[1, 2] = 9  # each call its own memory
    assert int(a.sum()) == 9 * 7 and not b.any()
    empty, none = anonymous_zeros((0, 4), np.int64)
    assert empty.shape == (0, 4) and none is None


def test_sum_tree_updates_keep_every_node_the_sum_of_its_children():
    """Batches of priority updates (repeated slots included: the last one wins) leave each inner
    node exactly the sum of its two children, as a level-by-level recomputation does."""
    rng = np.random.default_rng(3)
    buf = PrioritizedReplayBuffer(37, (1,), np.random.default_rng(0))
    leaves = np.zeros(buf.leaf0)
    for _ in range(50):
        slots = rng.integers(0, 37, size=int(rng.integers(1, 12)))
        pr = rng.random(len(slots))
        buf._set(slots, pr)
        for s_, p_ in zip(slots, pr):
            leaves[s_] = p_
    ref = np.zeros(2 * buf.leaf0)
    ref[buf.leaf0:] = leaves
    for node in range(buf.leaf0 - 1, 0, -1):
        ref[node] = ref[2 * node] + ref[2 * node + 1]
    np.testing.assert_array_equal(buf.tree, ref)


def test_prioritized_replay_samples_in_proportion_to_priority():
    buf = PrioritizedReplayBuffer(5, (1,), np.random.default_rng(1), alpha=1.0, eps=0.0)
    obs = np.arange(4, dtype=np.float32)[:, None]
    buf.add(obs, np.zeros(4, dtype=np.int64), np.zeros(4), np.ones(4), obs)
    buf.update_priorities(np.arange(4), np.array([1.0, 2.0, 3.0, 4.0]))
    assert buf.tree[1] == pytest.approx(10.0)
    counts = np.zeros(4)
    for _ in range(500):
        idx, w = buf.sample(20, beta=1.0)
        np.add.at(counts, idx, 1)
    np.testing.assert_allclose(counts / counts.sum(), [0.1, 0.2, 0.3, 0.4], atol=0.01)
    # importance weights (N P)^-1 normalised by the max: item 0 has the largest
    idx, w = buf.sample(4, beta=1.0)
    expect = (1.0 / (4 * np.array([0.1, 0.2, 0.3, 0.4])[idx]))
    np.testing.assert_allclose(w, expect / expect.max(), rtol=1e-6)


def test_n_step_windows_flush_on_termination_and_truncation():
    gamma = 0.5
    win = NStepWindows(n_envs=1, n=2, gamma=gamma)
    o = lambda v: np.array([[float(v)]])  # noqa: E731
    f = np.array([False])
    assert win.push(o(0), np.array([0]), np.array([1.0]), f, f, o(1)) is None
    out = win.push(o(1), np.array([0]), np.array([2.0]), f, f, o(2))
    np.testing.assert_allclose(out[2], [1 + 0.5 * 2]) and np.testing.assert_allclose(out[3], [0.25])
    assert out[0][0, 0] == 0 and out[4][0, 0] == 2
    # step 2 -> 3 truncates: both pending windows (from 1 and 2) close, bootstrapping from 3
    out = win.push(o(2), np.array([0]), np.array([4.0]), f, np.array([True]), o(3))
    np.testing.assert_allclose(out[2], [2 + 0.5 * 4, 4.0])
    np.testing.assert_allclose(out[3], [0.25, 0.5])
    np.testing.assert_allclose(out[4][:, 0], [3, 3])
    # a terminated one-step episode: discount 0
    out = win.push(o(5), np.array([1]), np.array([7.0]), np.array([True]), f, o(6))
    np.testing.assert_allclose(out[2], [7.0]) and np.testing.assert_allclose(out[3], [0.0])


def test_registry_and_config_parsing():
    with pytest.raises(UnknownAlgorithmError, match="unknown algorithm 'sarsa-deep'"):
        get_algorithm("sarsa-deep")
    dqn = get_algorithm("dqn")
    cfg = config_from_dict(dqn.Config, {"hidden": [32, 16], "learning_rate": 1, "total_timesteps": 1e4, "double": True})
    assert cfg.hidden == (32, 16) and cfg.learning_rate == 1.0 and cfg.total_timesteps == 10_000 and cfg.double
    with pytest.raises(ConfigError, match=r"unknown hyperparameter 'learning_rat' \(did you mean 'learning_rate'\?\) for dqn"):
        config_from_dict(dqn.Config, {"learning_rat": 1e-3})
    with pytest.raises(ConfigError, match="must be true or false"):
        config_from_dict(dqn.Config, {"double": 1})
    with pytest.raises(ConfigError, match="gamma must lie in"):
        dqn.Config(gamma=1.5)
    zoo = preset_values("dqn", "CartPole-v1", "zoo")
    assert zoo["learning_rate"] == 2.3e-3 and zoo["train_freq"] == 256 and zoo["gradient_steps"] == 128
    _, c = resolve_config("dqn", "LunarLander-v3", preset="zoo", overrides={"seed": 4})
    assert (c.learning_rate, c.batch_size, c.buffer_size, c.target_update_interval, c.gradient_steps, c.seed) == \
        (6.3e-4, 128, 50_000, 250, -1, 4)
    with pytest.raises(ConfigError, match="no zoo preset of dqn for 'Pendulum-v1'"):
        resolve_config("dqn", "Pendulum-v1", preset="zoo")


def test_networks_shapes_and_the_dueling_identity():
    from bellmanrl.deep.networks import MLP, DuelingHead, QNetwork

    torch.manual_seed(0)
    mlp = MLP(4, 3, (8, 8), act="tanh", init="orthogonal", out_gain=0.01)
    assert [m.out_features for m in mlp if isinstance(m, torch.nn.Linear)] == [8, 8, 3]
    assert mlp[-1].weight.abs().max() < 0.05  # the small output gain took effect
    head = DuelingHead(5, 4)
    feats = torch.randn(6, 5)
    q = head(feats)
    # Q = V + A - mean(A): the mean over actions of Q is V
    torch.testing.assert_close(q.mean(-1), head.value(feats).squeeze(-1))
    assert QNetwork((4,), 2, (16,), dueling=True)(torch.zeros(3, 4)).shape == (3, 2)
    img = QNetwork((4, 84, 84), 6)(torch.zeros(2, 4, 84, 84, dtype=torch.uint8))
    assert img.shape == (2, 6)
    with pytest.raises(ConfigError, match="unknown activation"):
        MLP(4, 2, (8,), act="sigmoidish")


def test_frame_store_asks_for_its_pages_ahead_of_the_first_pass(monkeypatch):
    """Pushes one at a time and in batches across several populate chunks (shrunk to one page
    here): every frame reads back, the pages asked for always cover the frames written, and
    after the first pass the whole ring is covered (a wrap asks for nothing more)."""
    from bellmanrl.deep import replay

    monkeypatch.setattr(replay, "_POPULATE_CHUNK", 4096)
    store = replay.FrameStore(700, (6, 6), 1, 4)
    frames = np.random.default_rng(0).integers(0, 255, (900, 6, 6), dtype=np.uint8)
    ptrs = [store._push_one(frames[i]) for i in range(300)]
    assert store._ready >= 300 * 36 and store._ready % 4096 == 0
    ptrs += list(store._push(frames[300:900]))  # past the end of the ring: wraps
    assert ptrs == list(range(900)) and store._ready == store.frames.nbytes
    np.testing.assert_array_equal(store.gather(np.arange(200, 900)), frames[200:900])
