"""The fast paths against their references: the written-out DQN step, flat parameters and flat Adam
against autograd and torch.optim.Adam; compiled acting against the modules; the lean vector env
against gymnasium's SyncVectorEnv."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from bellmanrl.deep import dqn, q_step
from bellmanrl.deep.flat import FlatAdam, FlatParams
from bellmanrl.deep.networks import QNetwork
from bellmanrl.deep.mlp_backprop import compiled_mlp
from bellmanrl.errors import CheckpointError


def _net(obs_dim=4, n_actions=3, hidden=(32, 16), act="relu", seed=0):
    torch.manual_seed(seed)
    return QNetwork((obs_dim,), n_actions, hidden, act, False)


def _batch(B=64, obs_dim=4, n_actions=3, seed=1):
    g = torch.Generator().manual_seed(seed)
    o = torch.randn(B, obs_dim, generator=g)
    a = torch.randint(0, n_actions, (B,), generator=g)
    y = torch.randn(B, generator=g) * 3.0  # some |td| > 1, so both Huber branches are hit
    return o, a, y


class _NoStep:
    """An optimizer stand-in that leaves the gradient in place for inspection."""

    def step(self, max_grad_norm=0.0):
        pass


def test_flat_params_are_views_and_survive_load_state_dict():
    q = _net()
    before = {k: v.clone() for k, v in q.state_dict().items()}
    flat = FlatParams(q)
    for k, v in q.state_dict().items():
        torch.testing.assert_close(v, before[k], rtol=0, atol=0)
    flat.data.add_(1.0)
    assert torch.equal(q.body[0].bias, before["body.0.bias"] + 1.0)
    q.load_state_dict(before)  # copies into the views: the flat buffer sees it
    torch.testing.assert_close(flat.data[: q.body[0].weight.numel()], before["body.0.weight"].reshape(-1))


def test_autograd_accumulates_into_the_flat_gradient_buffer():
    q = _net()
    flat = FlatParams(q)
    o, a, y = _batch()
    loss = F.smooth_l1_loss(q(o).gather(1, a[:, None]).squeeze(1), y)
    flat.grad.zero_()
    loss.backward()
    ref = torch.autograd.grad(F.smooth_l1_loss(q(o).gather(1, a[:, None]).squeeze(1), y), list(q.parameters()))
    torch.testing.assert_close(flat.grad, torch.cat([r.reshape(-1) for r in ref]))


@pytest.mark.parametrize("act", ["relu", "tanh"])
@pytest.mark.parametrize("huber", [True, False])
@pytest.mark.parametrize("weighted", [False, True])
def test_written_out_gradient_equals_autograd(act, huber, weighted):
    q = _net(act=act, hidden=(32, 48, 16))
    flat = FlatParams(q)
    o, a, y = _batch()
    w = torch.rand(64, generator=torch.Generator().manual_seed(5)) if weighted else None
    qsa = q(o).gather(1, a[:, None]).squeeze(1)
    per = F.smooth_l1_loss(qsa, y, reduction="none") if huber else (qsa - y) ** 2
    loss = per.mean() if w is None else (w * per).mean()
    ref = torch.autograd.grad(loss, list(q.parameters()))
    step = q_step.QStep(q, flat, _NoStep(), "huber" if huber else "mse", 0.0, 64)
    td = torch.empty(64)
    with torch.no_grad():
        step(o, a.numpy(), y.numpy(), td.numpy(), None if w is None else w.numpy())
    torch.testing.assert_close(td, (qsa - y).detach())
    torch.testing.assert_close(flat.grad, torch.cat([r.reshape(-1) for r in ref]), rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(q_step.td_loss(td, huber, w), loss.detach())


@pytest.mark.parametrize("max_norm", [0.0, 0.05, 100.0])
def test_flat_adam_with_clip_matches_clip_grad_norm_and_torch_adam(max_norm):
    q_ref, q = _net(), _net()
    opt_ref = torch.optim.Adam(q_ref.parameters(), lr=3e-3, eps=1e-7)
    flat = FlatParams(q)
    opt = FlatAdam(flat, lr=3e-3, eps=1e-7)
    for k in range(5):
        o, a, y = _batch(seed=10 + k)
        for net in (q_ref, q):
            loss = F.smooth_l1_loss(net(o).gather(1, a[:, None]).squeeze(1), y)
            if net is q_ref:
                opt_ref.zero_grad()
                loss.backward()
                if max_norm > 0:
                    torch.nn.utils.clip_grad_norm_(q_ref.parameters(), max_norm)
                opt_ref.step()
            else:
                flat.grad.zero_()
                loss.backward()
                opt.step(max_norm)
    for p_ref, p in zip(q_ref.parameters(), q.parameters()):
        torch.testing.assert_close(p, p_ref, rtol=1e-5, atol=1e-6)
    st = opt.state_dict()
    assert st["step"] == 5
    torch.testing.assert_close(st["exp_avg_sq"], torch.cat([opt_ref.state[p]["exp_avg_sq"].reshape(-1)
                                                            for p in q_ref.parameters()]), rtol=1e-4, atol=1e-10)


def test_flat_adam_state_round_trip_and_foreign_state():
    q = _net()
    opt = FlatAdam(FlatParams(q), lr=1e-3)
    opt.flat.grad.fill_(0.5)
    opt.step()
    other = FlatAdam(FlatParams(_net()), lr=1e-3)
    other.load_state_dict(opt.state_dict())
    assert other.t == 1 and torch.equal(other.exp_avg, opt.exp_avg)
    with pytest.raises(CheckpointError, match="does not fit"):
        FlatAdam(FlatParams(_net(hidden=(8,))), lr=1e-3).load_state_dict(opt.state_dict())
    with pytest.raises(CheckpointError):
        other.load_state_dict({"state": {}, "param_groups": []})  # a torch.optim state: foreign


def test_set_torch_threads_flushes_denormals_for_torch_and_compiled_kernels():
    from bellmanrl.deep.run import set_torch_threads

    # a float32 denormal (about 1e-39) built from its bits: converting 1e-39 from a double would
    # itself be flushed to zero if an earlier test left flush-to-zero on
    tiny = np.full(4, 0x000AE398, dtype=np.uint32).view(np.float32)
    try:
        torch.set_flush_denormal(False)
        assert float((torch.from_numpy(tiny) * 1.0)[0]) > 0.0
        set_torch_threads(1)
        assert float((torch.from_numpy(tiny) * 1.0)[0]) == 0.0
        # the compiled Adam runs in the same thread's float mode: a second moment that would sit
        # in the denormal range after one step is zero instead
        flat = FlatParams(_net())
        opt = FlatAdam(flat, 1e-3)
        flat.grad.zero_()
        flat.grad[0] = 1e-19  # g^2 (1 - beta2) = 1e-41: denormal
        opt.step(0.0)
        assert float(opt.exp_avg_sq[0]) == 0.0 and float(opt.exp_avg[0]) > 0.0
    finally:
        torch.set_flush_denormal(True)


def test_numpy_acting_and_chunked_target_values_equal_the_module():
    q = _net(hidden=(64, 64))
    FlatParams(q)
    layers = q_step.mlp_layers(q)
    x = torch.randn(2500, 4)
    with torch.no_grad():
        ref = q(x)
        torch.testing.assert_close(q_step.q_values_in_chunks(layers, x, chunk=1000), ref)
        np.testing.assert_allclose(compiled_mlp(layers)(x[:7].numpy()), ref[:7].numpy(), rtol=1e-5, atol=1e-6)
        q.body[0].bias.add_(1.0)  # the NumPy arrays are views: they see updates at once
        np.testing.assert_allclose(compiled_mlp(layers)(x[:3].numpy()), q(x[:3]).numpy(), rtol=1e-5, atol=1e-6)


def test_mlp_layers_only_for_plain_heads():
    assert q_step.mlp_layers(QNetwork((4,), 2, (16,), "relu", dueling=True)) is None
    assert q_step.mlp_layers(QNetwork((4,), 2, (16,), "gelu")) is None
    assert q_step.mlp_layers(QNetwork((4,), 2, (16,), "relu")) is not None


@pytest.mark.parametrize("double", [False, True])
def test_training_with_written_out_step_follows_autograd_training(double):
    """Same seed, one phase of 16 gradient steps: both paths end at the same weights (float32 tolerance)."""
    base = dict(env_id="CartPole-v1", total_timesteps=300, learning_starts=200, train_freq=100, gradient_steps=16,
                batch_size=32, hidden=(32, 32), learning_rate=1e-3, target_update_interval=50, double=double, seed=3)
    fast = dqn.train(dqn.Config(**base))
    slow = dqn.train(dqn.Config(**base, hand_gradients=False))
    assert fast.state["n_updates"] == slow.state["n_updates"] == 16
    for k, v in fast.state["model"].items():
        torch.testing.assert_close(v, slow.state["model"][k], rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize("discrete", [True, False])
def test_compiled_rollout_sampling_draws_what_model_sample_draws(discrete):
    """collect_rollout's compiled acting uses the same generator draws as ActorCritic.sample."""
    from bellmanrl.deep.networks import LOG_SQRT_2PI as _LOG_SQRT_2PI, ActorCritic
    from bellmanrl.deep.rollout import _gumbel_max

    torch.manual_seed(0)
    model = ActorCritic(4, discrete, 3, (16, 16), "tanh", critic=False, log_std_init=-0.3)
    obs = torch.randn(64, 4)
    with torch.no_grad():
        a_ref, logp_ref = model.sample(obs, torch.Generator().manual_seed(9))
        out = compiled_mlp(model._plain_actor)(obs.numpy())
        gen = torch.Generator().manual_seed(9)
        if discrete:
            a, logp = _gumbel_max(out, torch.rand(out.shape, generator=gen).numpy())
            np.testing.assert_array_equal(a, a_ref.numpy())
        else:
            eps = torch.randn(out.shape, generator=gen).numpy()
            log_std = model.log_std.numpy()
            a = out + np.exp(log_std) * eps
            logp = -0.5 * (eps * eps).sum(-1) - float((log_std + _LOG_SQRT_2PI).sum())
            np.testing.assert_allclose(a, a_ref.numpy(), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(logp, logp_ref.numpy(), rtol=1e-5, atol=1e-5)


def test_same_step_vector_env_matches_gymnasium_sync_vector_env():
    import gymnasium as gym
    from gymnasium.vector import AutoresetMode, SyncVectorEnv

    from bellmanrl.deep.envs import make_vec_env

    ours = make_vec_env("CartPole-v1", 3)
    ref = SyncVectorEnv([lambda: gym.make("CartPole-v1")] * 3, autoreset_mode=AutoresetMode.SAME_STEP)
    assert ours.single_observation_space == ref.single_observation_space and ours.action_space == ref.action_space
    o1, _ = ours.reset(seed=5)
    o2, _ = ref.reset(seed=5)
    np.testing.assert_array_equal(o1, o2)
    rng = np.random.default_rng(0)
    finished = 0
    for _ in range(400):
        a = rng.integers(0, 2, size=3)
        s1, s2 = ours.step(a), ref.step(a)
        for x, y in zip(s1[:4], s2[:4]):
            np.testing.assert_array_equal(x, y)
            assert x.dtype == y.dtype
        done = s1[2] | s1[3]
        for i in np.flatnonzero(done):
            np.testing.assert_array_equal(s1[4]["final_obs"][i], s2[4]["final_obs"][i])
            finished += 1
        assert bool(s1[4]) == bool(done.any())
    assert finished > 10
    ours.close()
    ref.close()
