"""Hand-computed checks of the policy-gradient math (returns, GAE, PPO loss, entropies)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from bellmanrl.deep import policy_gradient_math as pgm
from bellmanrl.errors import ConfigError, ShapeError

# One rollout used by several tests, gamma = 0.5:
#   step 0: r=1, episode goes on, V(s0)=5, V(s1)=6
#   step 1: r=2, TERMINATED       (V of the terminal obs, 20, must be ignored)
#   step 2: r=3, TRUNCATED        (final obs has V=30, the reset obs has V=8: bootstrap 30)
#   step 3: r=4, rollout ends mid-episode, V(s4)=40
R = [1.0, 2.0, 3.0, 4.0]
V = [5.0, 6.0, 7.0, 8.0]
V_NEXT = [6.0, 20.0, 30.0, 40.0]
TERM = [0, 1, 0, 0]
TRUNC = [0, 0, 1, 0]


def test_reward_to_go_by_hand():
    # G2 = 3, G1 = 2 + 0.5*3 = 3.5, G0 = 1 + 0.5*3.5 = 2.75
    np.testing.assert_allclose(pgm.reward_to_go([1.0, 2.0, 3.0], 0.5), [2.75, 3.5, 3.0])
    np.testing.assert_allclose(pgm.reward_to_go([1.0, 1.0, 1.0], 1.0), [3.0, 2.0, 1.0])


def test_trajectory_return_repeats_g0():
    np.testing.assert_allclose(pgm.trajectory_return([1.0, 2.0, 3.0], 0.5), [2.75, 2.75, 2.75])


def test_discounted_returns_terminal_vs_truncated():
    # G3 = 4 + .5*40 = 24; G2 = 3 + .5*30 = 18 (truncated: bootstrap from the final obs, not G3);
    # G1 = 2 (terminated: nothing after); G0 = 1 + .5*2 = 2
    g = pgm.discounted_returns(R, TERM, TRUNC, V_NEXT, 0.5)
    np.testing.assert_allclose(g, [2.0, 2.0, 18.0, 24.0])


def test_discounted_returns_batched_columns_are_independent():
    r = np.array([R, [0.0, 0.0, 0.0, 1.0]]).T
    term = np.array([TERM, [0, 0, 0, 1]]).T
    trunc = np.array([TRUNC, [0, 0, 0, 0]]).T
    vn = np.array([V_NEXT, [9.0, 9.0, 9.0, 9.0]]).T
    g = pgm.discounted_returns(r, term, trunc, vn, 0.5)
    np.testing.assert_allclose(g[:, 0], [2.0, 2.0, 18.0, 24.0])
    np.testing.assert_allclose(g[:, 1], [0.125, 0.25, 0.5, 1.0])


def test_gae_by_hand():
    # deltas: -1, -4, 3+15-7 = 11, 4+20-8 = 16; carry gamma*lam = .25 except after a done
    adv, ret = pgm.gae(R, V, V_NEXT, TERM, TRUNC, gamma=0.5, lam=0.5)
    np.testing.assert_allclose(adv, [-2.0, -4.0, 11.0, 16.0])
    np.testing.assert_allclose(ret, [3.0, 2.0, 18.0, 24.0])


def test_gae_lambda_one_equals_monte_carlo_and_lambda_zero_equals_td():
    _, ret1 = pgm.gae(R, V, V_NEXT, TERM, TRUNC, gamma=0.5, lam=1.0)
    np.testing.assert_allclose(ret1, pgm.discounted_returns(R, TERM, TRUNC, V_NEXT, 0.5))
    adv0, _ = pgm.gae(R, V, V_NEXT, TERM, TRUNC, gamma=0.5, lam=0.0)
    np.testing.assert_allclose(adv0, [-1.0, -4.0, 11.0, 16.0])


def test_gae_truncation_differs_from_termination():
    trunc_adv, _ = pgm.gae([1.0], [0.0], [10.0], [0], [1], gamma=0.9, lam=0.95)
    term_adv, _ = pgm.gae([1.0], [0.0], [10.0], [1], [0], gamma=0.9, lam=0.95)
    assert trunc_adv[0] == pytest.approx(10.0)  # 1 + 0.9 * 10
    assert term_adv[0] == pytest.approx(1.0)


def test_n_step_returns_by_hand():
    z = [0, 0, 0]
    # n=1: r + .5 V'  -> 1+1, 1+2, 1+4
    np.testing.assert_allclose(pgm.n_step_returns([1, 1, 1], z, z, [2, 4, 8], 0.5, 1), [2.0, 3.0, 5.0])
    # n=2: 1 + .5 + .25*4 = 2.5; 1 + .5 + .25*8 = 3.5; last step only has one reward: 1 + .5*8 = 5
    np.testing.assert_allclose(pgm.n_step_returns([1, 1, 1], z, z, [2, 4, 8], 0.5, 2), [2.5, 3.5, 5.0])
    # the rollout with a termination and a truncation: windows stop at the episode ends
    np.testing.assert_allclose(pgm.n_step_returns(R, TERM, TRUNC, V_NEXT, 0.5, 2), [2.0, 2.0, 18.0, 24.0])
    np.testing.assert_allclose(
        pgm.n_step_returns(R, TERM, TRUNC, V_NEXT, 0.5, 10), pgm.discounted_returns(R, TERM, TRUNC, V_NEXT, 0.5)
    )


def test_ppo_clip_loss_by_hand_and_its_gradient():
    logp = torch.tensor([math.log(1.5), math.log(1.5), math.log(0.5), math.log(0.5)], requires_grad=True)
    old = torch.zeros(4)
    adv = torch.tensor([2.0, -2.0, 2.0, -2.0])
    loss = pgm.ppo_clip_loss(logp, old, adv, clip=0.2)
    # min(rho A, clip(rho) A): min(3, 2.4)=2.4, min(-3,-2.4)=-3, min(1,1.6)=1, min(-1,-1.6)=-1.6
    assert loss.item() == pytest.approx(-(2.4 - 3.0 + 1.0 - 1.6) / 4)
    loss.backward()
    # clipped entries carry no gradient; d(-rho A)/dlogp / 4 for the others
    np.testing.assert_allclose(logp.grad.numpy(), [0.0, 0.75, -0.25, 0.0], atol=1e-6)


def test_ppo_clip_loss_at_ratio_one_is_minus_mean_advantage():
    adv = torch.tensor([1.0, -3.0, 0.5])
    lp = torch.tensor([-0.3, -1.2, -2.0])
    assert pgm.ppo_clip_loss(lp, lp, adv, 0.1).item() == pytest.approx(-adv.mean().item())
    with pytest.raises(ConfigError):
        pgm.ppo_clip_loss(lp, lp, adv, 0.0)


def test_clipped_value_loss():
    v = torch.tensor([2.0, 0.0])
    ret = torch.tensor([0.0, 0.0])
    assert pgm.clipped_value_loss(v, ret).item() == pytest.approx((4 + 0) / 2)
    # old 0, clip .5: clipped prediction 0.5 -> max(4, .25) = 4, so unchanged here
    assert pgm.clipped_value_loss(v, ret, torch.zeros(2), 0.5).item() == pytest.approx(2.0)
    # returns far away: clipped prediction 0.5 is farther from 3 than 2 is -> max uses it
    assert pgm.clipped_value_loss(torch.tensor([2.0]), torch.tensor([3.0]), torch.zeros(1), 0.5).item() == pytest.approx(
        2.5**2
    )


def test_entropies():
    assert pgm.categorical_entropy(torch.zeros(2, 4))[0].item() == pytest.approx(math.log(4))
    assert pgm.categorical_entropy(torch.tensor([[0.0, -1e9]])).item() == pytest.approx(0.0, abs=1e-6)
    assert pgm.gaussian_entropy(torch.zeros(1)).item() == pytest.approx(0.5 * math.log(2 * math.pi * math.e))
    d = torch.distributions.Normal(torch.zeros(3), torch.exp(torch.tensor([0.1, -0.2, 0.3])))
    assert pgm.gaussian_entropy(torch.tensor([0.1, -0.2, 0.3])).item() == pytest.approx(d.entropy().sum().item(), rel=1e-6)


def test_normalize():
    x = pgm.normalize(np.array([1.0, 2.0, 3.0]))
    np.testing.assert_allclose(x, np.array([-1.0, 0.0, 1.0]) / np.sqrt(2 / 3), rtol=1e-6)
    t = pgm.normalize(torch.tensor([1.0, 2.0, 3.0]))
    np.testing.assert_allclose(t.numpy(), x, rtol=1e-5)
    assert pgm.normalize(np.array([5.0]))[0] == 0.0


def test_linear_schedule():
    assert pgm.linear_schedule(1e-3, 0.0, 0.0) == pytest.approx(1e-3)
    assert pgm.linear_schedule(1e-3, 0.0, 0.25) == pytest.approx(7.5e-4)
    assert pgm.linear_schedule(0.2, 0.0, 2.0) == 0.0


def test_bad_inputs_raise_named_errors():
    with pytest.raises(ConfigError):
        pgm.reward_to_go([1.0], 1.5)
    with pytest.raises(ShapeError):
        pgm.gae([1.0, 2.0], [0.0], [0.0, 0.0], [0, 0], [0, 0], 0.9, 0.9)
    with pytest.raises(ConfigError):
        pgm.n_step_returns([1.0], [0], [0], [0.0], 0.9, 0)


def test_policy_head_grads_softmax_by_hand():
    # pi = (1/4, 3/4), action 1, dL/dlog pi = -2, one sample, entropy bonus 0.1
    out = torch.tensor([[0.0, np.log(3.0)]])
    logp, aux = pgm.policy_log_prob(out, torch.tensor([1]))
    assert logp.item() == pytest.approx(np.log(0.75))
    g_out, g_ls, ent = pgm.policy_head_grads(aux, torch.tensor([1]), torch.tensor([-2.0]), 0.1)
    h = -(0.25 * np.log(0.25) + 0.75 * np.log(0.75))
    d_ent = 0.25 * (np.log(0.25) + h)  # -dH/dlogit_0; -dH/dlogit_1 is its negative
    np.testing.assert_allclose(g_out.numpy(), [[0.5 + 0.1 * d_ent, -0.5 - 0.1 * d_ent]], rtol=1e-6)
    assert g_ls is None and ent.item() == pytest.approx(h)


def test_policy_head_grads_gaussian_by_hand_and_with_a_seed_axis():
    # mu = 0, sigma = 2, a = 1: z = 1/2, dlog pi/dmu = z/sigma = 1/4, dlog pi/dlog sigma = z^2 - 1
    log_std = torch.tensor([np.log(2.0)], dtype=torch.float32)
    logp, aux = pgm.policy_log_prob(torch.zeros(1, 1), torch.ones(1, 1), log_std)
    assert logp.item() == pytest.approx(-0.125 - np.log(2.0) - 0.5 * np.log(2 * np.pi), rel=1e-6)
    g_out, g_ls, ent = pgm.policy_head_grads(aux, torch.ones(1, 1), torch.tensor([1.0]), 0.1, log_std,
                                             want_entropy=True)
    assert g_out.item() == pytest.approx(0.25) and g_ls.item() == pytest.approx(-0.75 - 0.1)
    assert ent.item() == pytest.approx(0.5 * (1 + np.log(2 * np.pi)) + np.log(2.0), rel=1e-6)
    # a leading seed axis: each seed's numbers are its own
    logp2, _ = pgm.policy_log_prob(torch.zeros(2, 1, 1), torch.ones(2, 1, 1), torch.stack([log_std, log_std * 0]))
    assert logp2[0].item() == pytest.approx(logp.item())
    assert logp2[1].item() == pytest.approx(-0.5 - 0.5 * np.log(2 * np.pi))
