"""PPO's written-out gradient equals autograd's through the same loss."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from bellmanrl.deep import policy_gradient_math as pgm
from bellmanrl.deep import ppo
from bellmanrl.deep.networks import ActorCritic


def _autograd_grads(model, obs, act, old, adv, ret, clip, vf_coef, ent_coef):
    logp, entropy = model.log_prob_entropy(obs, act)
    loss = (pgm.ppo_clip_loss(logp, old, adv, clip) + vf_coef * pgm.clipped_value_loss(model.value(obs), ret)
            - ent_coef * entropy.mean())
    model.zero_grad(set_to_none=True)
    loss.backward()
    return loss.item(), {n: p.grad.clone() for n, p in model.named_parameters()}


@pytest.mark.parametrize("discrete, act_name, ent_coef", [
    (True, "tanh", 0.0), (True, "tanh", 0.05), (True, "relu", 0.01), (False, "tanh", 0.0), (False, "tanh", 0.02),
])
def test_hand_gradients_equal_autograd(discrete, act_name, ent_coef):
    torch.manual_seed(0)
    B, obs_dim, act_dim = 64, 5, 3
    model = ActorCritic(obs_dim, discrete, act_dim, hidden=(16, 8), act=act_name)
    model.log_std.data.fill_(-0.3) if not discrete else None
    obs = torch.randn(B, obs_dim)
    with torch.no_grad():
        act, logp = model.sample(obs, torch.Generator().manual_seed(1))
    # old log-probs spread around the current ones, so that some ratios are clipped on both sides
    old = logp + 0.4 * torch.randn(B)
    adv = torch.randn(B)
    ret = torch.randn(B) * 3
    clip, vf = 0.2, 0.5
    ratio = torch.exp(logp - old)
    assert ((ratio > 1 + clip) & (adv > 0)).any() and ((ratio < 1 - clip) & (adv < 0)).any()

    loss_ref, ref = _autograd_grads(model, obs, act, old, adv, ret, clip, vf, ent_coef)
    model.zero_grad(set_to_none=True)
    layers = ppo.hand_gradient_layers(model, ppo.Config())
    assert layers is not None
    _, loss, *_ = ppo.loss_and_grads(model, layers, obs, act, old, adv, ret, clip, vf, ent_coef, want_loss=True)
    assert loss.item() == pytest.approx(loss_ref, rel=1e-5)
    for name, p in model.named_parameters():
        np.testing.assert_allclose(p.grad.numpy(), ref[name].numpy(), rtol=1e-4, atol=1e-6, err_msg=name)


def test_value_clipping_falls_back_to_autograd():
    model = ActorCritic(4, True, 2)
    assert ppo.hand_gradient_layers(model, ppo.Config(clip_range_vf=0.2)) is None


def test_both_gradient_paths_learn_the_same_run():
    # same seed, same config: hand-written and autograd gradients give (nearly) the same training
    kw = dict(env_id="CartPole-v1", total_timesteps=2_048, seed=0, n_epochs=4)
    hand = ppo.train(ppo.Config(hand_gradients=True, **kw))
    auto = ppo.train(ppo.Config(hand_gradients=False, **kw))
    n = min(len(hand.episode_returns), len(auto.episode_returns), 30)
    np.testing.assert_array_equal(hand.episode_returns[:n], auto.episode_returns[:n])
