"""PPO and A2C on pixels: one Nature CNN shared by the policy and value heads (SB3's CnnPolicy).

The combined loss of the shared model against its gradient computed by autograd from the
formula; the value loss reaching the trunk; one Adam step over every parameter with one clip;
acting with the value computed from the same features; ``share_features_extractor = false``
and vector observations left exactly as they were; runs saved before the field existed.
"""

from __future__ import annotations

import copy
import dataclasses
import math

import pytest
import torch
from test_deep_observations import HWCCorridor

from bellmanrl.deep import a2c, ppo
from bellmanrl.deep.envs import EpisodeStats, make_envs, space_info
from bellmanrl.deep.flat import FlatAdam, FlatParams
from bellmanrl.deep.networks import ActorCritic, SmallCNN
from bellmanrl.deep.pg_checkpoint import info_from_checkpoint
from bellmanrl.deep.rollout import Rollout, collect_rollout
from bellmanrl.deep.run import CHECKPOINT_NAME, Run, load_checkpoint, load_run, save_checkpoint
from bellmanrl.errors import ConfigError

IMAGE = (2, 36, 36)  # the smallest picture the Nature CNN takes, two stacked frames
N_ACTIONS = 3


def shared_model(seed: int = 0, share: bool = True) -> ActorCritic:
    torch.manual_seed(seed)
    return ActorCritic(math.prod(IMAGE), True, N_ACTIONS, image=IMAGE, share_features_extractor=share)


def batch(seed: int = 1, B: int = 12):
    """Observations (flat, pixel values in [0, 255]), actions, old log-probs and values, advantages, returns."""
    g = torch.Generator().manual_seed(seed)
    obs = torch.randint(0, 256, (B, math.prod(IMAGE)), generator=g).float()
    actions = torch.randint(0, N_ACTIONS, (B,), generator=g)
    old_logp = torch.log(torch.rand(B, generator=g) * 0.5 + 0.2)
    old_v = torch.randn(B, generator=g)
    adv = torch.randn(B, generator=g)
    ret = torch.randn(B, generator=g) * 2.0
    return obs, actions, old_logp, old_v, adv, ret


def grads_of(loss: torch.Tensor, model: torch.nn.Module) -> list[torch.Tensor]:
    return list(torch.autograd.grad(loss, list(model.parameters()), retain_graph=True, allow_unused=True))


def trunk_grads(model: ActorCritic, loss: torch.Tensor) -> torch.Tensor:
    g = torch.autograd.grad(loss, list(model.trunk.parameters()), retain_graph=True)
    return torch.cat([x.reshape(-1) for x in g])


# --------------------------------------------------------------------------- the network


def test_one_cnn_feeds_a_linear_policy_head_and_a_linear_value_head():
    model = shared_model()
    assert isinstance(model.trunk, SmallCNN) and model.trunk.out_features == 512
    assert isinstance(model.actor, torch.nn.Linear) and model.actor.weight.shape == (N_ACTIONS, 512)
    assert isinstance(model.critic, torch.nn.Linear) and model.critic.weight.shape == (1, 512)
    n_trunk = sum(p.numel() for p in model.trunk.parameters())
    assert sum(p.numel() for p in model.parameters()) == n_trunk + 513 * N_ACTIONS + 513
    separate = shared_model(share=False)  # a CNN per head: about twice the parameters
    assert sum(p.numel() for p in separate.parameters()) == 2 * n_trunk + 513 * N_ACTIONS + 513
    assert {k.split(".")[0] for k in model.state_dict()} == {"trunk", "actor", "critic"}
    # SB3's initialization: orthogonal, gain sqrt 2 in the trunk (rows of a conv's weight
    # orthogonal with norm sqrt 2), 0.01 on the policy head, 1 on the value head, biases 0
    w = model.trunk.conv[0].weight.reshape(32, -1)
    torch.testing.assert_close(w @ w.T, 2.0 * torch.eye(32), atol=1e-5, rtol=0)
    torch.testing.assert_close(model.actor.weight @ model.actor.weight.T, 1e-4 * torch.eye(N_ACTIONS), atol=1e-8, rtol=0)
    assert float(model.critic.weight.detach().norm()) == pytest.approx(1.0, abs=1e-6)
    assert all(float(m.bias.abs().max()) == 0.0 for m in model.modules() if isinstance(m, torch.nn.Conv2d))


def test_acting_draws_as_sample_does_and_returns_the_value_of_the_same_features():
    model = shared_model()
    obs = batch()[0]
    with torch.no_grad():
        a1, logp1 = model.sample(obs, torch.Generator().manual_seed(5))
        a2, logp2, v = model.sample_value(obs, torch.Generator().manual_seed(5))
        v_ref = model.value(obs)
    torch.testing.assert_close(a1, a2, rtol=0, atol=0)
    torch.testing.assert_close(logp1, logp2, rtol=0, atol=0)
    torch.testing.assert_close(v, v_ref)


def test_a_rollout_stores_the_values_of_the_features_it_acted_from():
    envs, obs = make_envs("hwc-corridor", 2, seed=0, env_fn=HWCCorridor)
    envs.copy = False
    info = space_info(envs)
    torch.manual_seed(0)
    model = ppo.build_model(ppo.Config(), info)
    assert model.trunk is not None
    T, N = 16, 2
    buf = Rollout.empty(T, N, info.obs_dim, True, info.act_dim)
    nxt, step = collect_rollout(envs, model, buf, obs, torch.Generator().manual_seed(0), EpisodeStats(N),
                                Run(None, algo="ppo", config=ppo.Config()), 0)
    envs.close()
    assert step == T * N
    with torch.no_grad():  # the batched pass the separate networks make, to float rounding
        torch.testing.assert_close(buf.values, model.value(buf.obs.reshape(T * N, -1)).reshape(T, N))
        last = torch.from_numpy(nxt.reshape(N, -1).astype("float32"))
        torch.testing.assert_close(torch.from_numpy(buf.last_values), model.value(last))


# --------------------------------------------------------------------------- the combined loss


@pytest.mark.parametrize("vf_coef, ent_coef", [(0.5, 0.01), (2.0, 0.0)])
def test_ppo_loss_of_the_shared_model_is_clip_plus_vf_coef_value_minus_ent_coef_entropy(vf_coef, ent_coef):
    model = shared_model()
    obs, act, old_logp, old_v, adv, ret = batch()
    clip = 0.1
    cfg = ppo.Config(vf_coef=vf_coef, ent_coef=ent_coef)
    logp, loss, pg, vl, ent = ppo.autograd_loss(model, obs, act, old_logp, old_v, adv, ret, clip, cfg)

    # the formula, written from scratch on the network's parts
    h = model.trunk(obs)
    dist = torch.distributions.Categorical(logits=model.actor(h))
    ratio = torch.exp(dist.log_prob(act) - old_logp)
    pg_ref = -torch.min(ratio * adv, torch.clamp(ratio, 1 - clip, 1 + clip) * adv).mean()
    v_ref = ((model.critic(h).squeeze(-1) - ret) ** 2).mean()
    ent_ref = dist.entropy().mean()
    loss_ref = pg_ref + vf_coef * v_ref - ent_coef * ent_ref
    for got, want in ((logp, dist.log_prob(act)), (loss, loss_ref), (pg, pg_ref), (vl, v_ref), (ent, ent_ref)):
        torch.testing.assert_close(got, want)
    for g, g_ref in zip(grads_of(loss, model), grads_of(loss_ref, model)):
        torch.testing.assert_close(g, g_ref, rtol=1e-4, atol=1e-7)

    # the value loss trains the trunk: its gradient there is what separates the full loss from the policy part
    g_value = trunk_grads(model, v_ref)
    assert float(g_value.abs().max()) > 1e-4
    torch.testing.assert_close(trunk_grads(model, loss) - trunk_grads(model, pg_ref - ent_coef * ent_ref),
                               vf_coef * g_value, rtol=1e-3, atol=1e-6)


def test_a2c_loss_of_the_shared_model_is_policy_plus_vf_coef_value_minus_ent_coef_entropy():
    model = shared_model()
    obs, act, _, _, adv, ret = batch(seed=2)
    loss, pg, vl, ent = a2c.a2c_loss(model, obs, act, adv, ret, 0.25, 0.01)
    h = model.trunk(obs)
    dist = torch.distributions.Categorical(logits=model.actor(h))
    pg_ref = -(adv * dist.log_prob(act)).mean()
    v_ref = ((model.critic(h).squeeze(-1) - ret) ** 2).mean()
    loss_ref = pg_ref + 0.25 * v_ref - 0.01 * dist.entropy().mean()
    torch.testing.assert_close(loss, loss_ref)
    for g, g_ref in zip(grads_of(loss, model), grads_of(loss_ref, model)):
        torch.testing.assert_close(g, g_ref, rtol=1e-4, atol=1e-7)
    assert float(trunk_grads(model, vl).abs().max()) > 1e-4


def test_one_update_is_one_adam_step_over_every_parameter_with_one_gradient_norm_clip():
    model = shared_model()
    ref = copy.deepcopy(model)
    obs, act, old_logp, old_v, adv, ret = batch()
    cfg = ppo.Config(ent_coef=0.01)
    flat = FlatParams(model)  # as ppo.train: the trunk's parameters are in the one buffer once
    assert flat.data.numel() == sum(p.numel() for p in model.parameters())
    opt = FlatAdam(flat, 2.5e-4, eps=1e-5)
    ref_opt = torch.optim.Adam(ref.parameters(), lr=2.5e-4, eps=1e-5)
    for _ in range(2):
        flat.grad.zero_()
        ppo.autograd_loss(model, obs, act, old_logp, old_v, adv, ret, 0.1, cfg)[1].backward()
        opt.step(0.5)
        ref_opt.zero_grad()
        ppo.autograd_loss(ref, obs, act, old_logp, old_v, adv, ret, 0.1, cfg)[1].backward()
        norm = torch.nn.utils.clip_grad_norm_(list(ref.parameters()), 0.5)
        assert float(norm) > 0.5  # the clip acts: one norm over trunk and heads together
        ref_opt.step()
    for (name, p), q in zip(model.named_parameters(), ref.parameters()):
        torch.testing.assert_close(p, q, rtol=1e-5, atol=1e-7, msg=name)


# --------------------------------------------------------------------------- separate networks unchanged


def test_separate_networks_give_exactly_the_two_calls_they_replace():
    model = shared_model(share=False)
    assert model.trunk is None and isinstance(model.actor[0], SmallCNN)
    obs, act, old_logp, old_v, adv, ret = batch()
    logp, ent_each, values = model.evaluate_actions(obs, act)
    logp_ref, ent_ref = model.log_prob_entropy(obs, act)
    torch.testing.assert_close(logp, logp_ref, rtol=0, atol=0)
    torch.testing.assert_close(ent_each, ent_ref, rtol=0, atol=0)
    torch.testing.assert_close(values, model.value(obs), rtol=0, atol=0)
    # PPO's autograd loss, against the lines it replaced in the loop, to the bit
    cfg = ppo.Config(ent_coef=0.01, clip_range_vf=0.2)
    loss = ppo.autograd_loss(model, obs, act, old_logp, old_v, adv, ret, 0.1, cfg)[1]
    from bellmanrl.deep import policy_gradient_math as pgm

    lp, en = model.log_prob_entropy(obs, act)
    old = pgm.ppo_clip_loss(lp, old_logp, adv, 0.1) + cfg.vf_coef * pgm.clipped_value_loss(model.value(obs), ret, old_v, 0.2)
    old = old - cfg.ent_coef * en.mean()
    assert float(loss) == float(old)
    for g, g_ref in zip(grads_of(loss, model), grads_of(old, model)):
        torch.testing.assert_close(g, g_ref, rtol=0, atol=0)


@pytest.mark.parametrize("module", [ppo, a2c])
def test_vector_observations_ignore_the_field_to_the_bit(module):
    runs = [module.train(module.Config(env_id="CartPole-v1", total_timesteps=512, seed=3, share_features_extractor=s))
            for s in (True, False)]
    a, b = (r.state["model"] for r in runs)
    assert a.keys() == b.keys() and not any(k.startswith("trunk") for k in a)
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=0, msg=k)
    assert runs[0].episode_returns.tolist() == runs[1].episode_returns.tolist()


def test_share_features_extractor_is_validated():
    for module in (ppo, a2c):
        assert module.Config().share_features_extractor is True  # SB3's CnnPolicy default
        with pytest.raises(ConfigError, match=r"share_features_extractor must be true or false, got 'no'"):
            module.Config(share_features_extractor="no")


# --------------------------------------------------------------------------- runs, old and new


def test_a_pixel_run_trains_the_shared_model_and_old_runs_load_with_one_cnn_per_head(tmp_path):
    cfg = a2c.Config(env_id="hwc-corridor", total_timesteps=80, seed=0, n_envs=2, ent_coef=0.01)
    res = a2c.train(cfg, Run(tmp_path / "new", algo="a2c", config=cfg), env_fn=HWCCorridor)
    torch.manual_seed(cfg.seed)
    start = a2c.build_model(cfg, info_from_checkpoint(res.state, cfg))  # the network train started from
    moved = {k: float((res.state["model"][k] - v).abs().max()) for k, v in start.state_dict().items()}
    assert moved["trunk.conv.0.weight"] > 0 and moved["critic.weight"] > 0 and moved["actor.weight"] > 0
    _, loaded, _ = load_run(tmp_path / "new")
    assert loaded.share_features_extractor is True

    # a run saved before the field existed: its config lacks it and its network has a CNN per head
    old_cfg = dataclasses.replace(cfg, share_features_extractor=False)
    a2c.train(old_cfg, Run(tmp_path / "old", algo="a2c", config=old_cfg), env_fn=HWCCorridor)
    path = tmp_path / "old" / CHECKPOINT_NAME
    state = load_checkpoint(path)
    del state["config"]["share_features_extractor"]
    save_checkpoint(path, state)
    _, loaded, state = load_run(tmp_path / "old")
    assert loaded.share_features_extractor is False
    act = a2c.make_policy(state, loaded)
    assert act(torch.zeros(1, 36 * 36 * 3).numpy()).shape == (1,)


def test_a_shared_cnn_ppo_run_repeats_to_the_bit_with_one_seed():
    cfg = ppo.Config(env_id="hwc-corridor", total_timesteps=128, seed=4, n_envs=2, n_steps=32, batch_size=32,
                     n_epochs=2, ent_coef=0.01)
    a, b = (ppo.train(cfg, env_fn=HWCCorridor).state["model"] for _ in range(2))
    assert "trunk.conv.0.weight" in a
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=0, msg=k)
