"""K policy-gradient seeds trained together (``train_seeds``): each seed is its own run.

What is claimed and checked here:

* the stacked arithmetic is each seed's own: per-seed gradients equal the single-network
  written-out gradient, per-seed Adam rows equal :class:`FlatAdam`, the batched CartPole step
  equals Gymnasium's bit for bit;
* K = 1 draws the same random streams as ``train`` and differs from it only by float32 rounding
  (stacked products, torch's tanh): the two runs are *statistically* equivalent, not identical.
  The test checks that the first episodes coincide exactly (the streams are the same) and that
  the learned weights stay close; the slow test checks that K batched seeds and K single runs
  give returns from the same distribution (Mann-Whitney, on other seeds for each group);
* seeds are independent: changing seed 1 leaves seed 0's run unchanged, bit for bit;
* a seed whose loss goes NaN stops alone, keeping its last good checkpoint;
* each seed's checkpoint loads with the single-seed ``make_policy`` and resumes.
"""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
import torch

from bellmanrl.deep import a2c, ppo
from bellmanrl.deep.envs import make_envs
from bellmanrl.deep.flat import FlatAdam, FlatParams
from bellmanrl.deep.mlp_backprop import plain_mlp
from bellmanrl.deep.networks import ActorCritic
from bellmanrl.deep.run import Run, load_checkpoint, read_episodes
from bellmanrl.deep.seed_envs import SeedEnvs
from bellmanrl.deep.stacked import StackedAdam, StackedParams, StackedRMSprop, stacked_mlp
from bellmanrl.errors import ConfigError

PPO_SMALL = dict(env_id="CartPole-v1", n_envs=4, n_steps=64, batch_size=128, n_epochs=4)
A2C_SMALL = dict(env_id="CartPole-v1", n_envs=4, n_steps=8)
SMALL = {ppo: PPO_SMALL, a2c: A2C_SMALL}
MODULES = pytest.mark.parametrize("module", [ppo, a2c], ids=lambda m: m.NAME)


def _configs(module, seeds, **kw):
    return [module.Config(seed=s, **kw) for s in seeds]


def _mem_runs(module, configs):
    return [Run(None, algo=module.NAME, config=c) for c in configs]


def _twins(n: int, seed: int, *args, **kwargs):
    """``n`` networks and ``n`` independent copies of them (references for the stacked ones)."""
    torch.manual_seed(seed)
    models = [ActorCritic(*args, **kwargs) for _ in range(n)]
    refs = [ActorCritic(*args, **kwargs) for _ in range(n)]
    for m, r in zip(models, refs):
        r.load_state_dict(m.state_dict())
    return models, refs


@pytest.mark.parametrize("discrete, act_name, ent_coef", [(True, "tanh", 0.0), (True, "relu", 0.01),
                                                          (False, "tanh", 0.02)])
def test_stacked_ppo_gradients_are_each_seeds_own(discrete, act_name, ent_coef):
    K, B, obs_dim, act_dim = 3, 48, 5, 3
    models, refs = _twins(K, 0, obs_dim, discrete, act_dim, hidden=(16, 8), act=act_name)
    params = StackedParams(models)
    obs = torch.randn(K, B, obs_dim)
    with torch.no_grad():
        acts, logps = zip(*(m.sample(obs[k], torch.Generator().manual_seed(k)) for k, m in enumerate(models)))
    act, old = torch.stack(acts), torch.stack(logps) + 0.4 * torch.randn(K, B)
    adv, ret = torch.randn(K, B), 3 * torch.randn(K, B)
    clip = np.array([0.1, 0.2, 0.3])
    actor = stacked_mlp(params, plain_mlp(models[0].actor))
    critic = stacked_mlp(params, plain_mlp(models[0].critic))
    log_std = None if discrete else params.stacked(models[0].log_std)
    _, loss, *_ = ppo.stacked_loss_and_grads(discrete, actor, critic, log_std, obs, act, old, adv, ret, clip,
                                             0.5, ent_coef, want_loss=True)
    for k, ref in enumerate(refs):
        FlatParams(ref)
        layers = ppo.hand_gradient_layers(ref, ppo.Config())
        _, loss_k, *_ = ppo.loss_and_grads(ref, layers, obs[k], act[k], old[k], adv[k], ret[k], float(clip[k]),
                                           0.5, ent_coef, want_loss=True)
        assert float(loss[k]) == pytest.approx(float(loss_k), rel=1e-5)
        for (name, p), q in zip(models[k].named_parameters(), ref.parameters()):
            np.testing.assert_allclose(p.grad.numpy(), q.grad.numpy(), rtol=1e-4, atol=1e-6, err_msg=f"{k} {name}")


@pytest.mark.parametrize("discrete, ent_coef", [(True, 0.01), (False, 0.02)])
def test_stacked_a2c_gradients_are_autograds_per_seed(discrete, ent_coef):
    from bellmanrl.deep import policy_gradient_math as pgm
    from bellmanrl.deep.stacked_pg import stacked_actor_critic_grads

    K, B = 2, 40
    models, refs = _twins(K, 4, 3, discrete, 2, hidden=(16, 16))
    params = StackedParams(models)
    obs, adv, ret = torch.randn(K, B, 3), torch.randn(K, B), torch.randn(K, B)
    act = torch.randint(0, 2, (K, B)) if discrete else torch.randn(K, B, 2)
    log_std = None if discrete else params.stacked(models[0].log_std)

    def surrogate(logp):
        return adv * (-1.0 / B), lambda: -(adv * logp).mean(1)

    _, loss, *_ = stacked_actor_critic_grads(discrete, stacked_mlp(params, plain_mlp(models[0].actor)),
                                             stacked_mlp(params, plain_mlp(models[0].critic)), log_std, obs, act,
                                             ret, 0.5, ent_coef, surrogate, want_loss=True)
    for k, ref in enumerate(refs):  # A2C's own autograd loss (a2c.train)
        logp, entropy = ref.log_prob_entropy(obs[k], act[k])
        ref_loss = -(adv[k] * logp).mean() + 0.5 * pgm.clipped_value_loss(ref.value(obs[k]), ret[k]) \
            - ent_coef * entropy.mean()
        ref_loss.backward()
        assert float(loss[k]) == pytest.approx(float(ref_loss.detach()), rel=1e-5)
        for (name, p), q in zip(models[k].named_parameters(), ref.parameters()):
            np.testing.assert_allclose(p.grad.numpy(), q.grad.numpy(), rtol=1e-4, atol=1e-6, err_msg=f"{k} {name}")


@pytest.mark.parametrize("act_name", ["tanh", "relu"])
def test_compiled_acting_forward_is_each_seeds_network(act_name):
    from bellmanrl.deep.stacked import stacked_acting_forward

    torch.manual_seed(5)
    models = [ActorCritic(4, True, 3, hidden=(16, 8), act=act_name) for _ in range(3)]
    params = StackedParams(models)
    fwd = stacked_acting_forward(stacked_mlp(params, plain_mlp(models[0].actor)))
    x = np.random.default_rng(0).normal(size=(3, 5, 4)).astype(np.float32)
    out = fwd(x).copy()
    for k, m in enumerate(models):
        with torch.no_grad():
            np.testing.assert_allclose(out[k], m.actor(torch.from_numpy(x[k])).numpy(), rtol=1e-5, atol=1e-6)
    params.data.add_(0.1)  # the weights are read when the forward is made (once per rollout)
    np.testing.assert_array_equal(fwd(x), out)


def test_stacked_adam_rows_are_flat_adams_and_inactive_rows_stay():
    models, refs = _twins(3, 1, 4, True, 2, hidden=(8,))
    params = StackedParams(models)
    opt = StackedAdam(params, 1e-2, eps=1e-5)
    opt.lr[:] = [1e-2, 3e-3, 1e-2]
    flats = [FlatParams(r) for r in refs]
    ref_opts = [FlatAdam(f, lr, eps=1e-5) for f, lr in zip(flats, [1e-2, 3e-3, 1e-2])]
    active = np.array([True, True, False])
    for i in range(5):
        g = torch.randn(3, params.P) * (10.0 if i == 2 else 0.1)  # one step clipped, the others not
        params.grad.copy_(g)
        before = params.data[2].clone()
        opt.step(0.5, active)
        for k in (0, 1):
            flats[k].grad.copy_(g[k])
            ref_opts[k].step(0.5)
            np.testing.assert_array_equal(params.data[k].numpy(), flats[k].data.numpy())
        np.testing.assert_array_equal(params.data[2].numpy(), before.numpy())
    assert opt.row(0).state_dict()["step"] == 5 and opt.row(2).state_dict()["step"] == 0
    for key in ("exp_avg", "exp_avg_sq"):
        np.testing.assert_array_equal(opt.row(1).state_dict()[key].numpy(), ref_opts[1].state_dict()[key].numpy())


def test_stacked_rmsprop_rows_are_torch_rmsprops_and_checkpoint_as_them():
    models, refs = _twins(2, 2, 4, True, 2, hidden=(8,))
    params = StackedParams(models)
    opt = StackedRMSprop(params, 7e-3, alpha=0.99, eps=1e-5)
    ref_opts = [torch.optim.RMSprop(r.parameters(), lr=7e-3, alpha=0.99, eps=1e-5, foreach=True) for r in refs]
    for i in range(4):
        g = torch.randn(2, params.P) * (10.0 if i == 1 else 0.1)
        params.grad.copy_(g)
        opt.step(0.5, np.array([True, True]))
        for k, (r, o) in enumerate(zip(refs, ref_opts)):
            off = 0
            for p in r.parameters():
                p.grad = g[k, off:off + p.numel()].view_as(p).clone()
                off += p.numel()
            torch.nn.utils.clip_grad_norm_(list(r.parameters()), 0.5, foreach=True)
            o.step()
            flat = torch.cat([p.detach().reshape(-1) for p in r.parameters()])
            np.testing.assert_allclose(params.data[k].numpy(), flat.numpy(), rtol=1e-5, atol=1e-7)
    row = opt.row(1, torch.optim.RMSprop(models[1].parameters(), lr=7e-3, alpha=0.99, eps=1e-5, foreach=True))
    state = row.state_dict()
    ref_state = ref_opts[1].state_dict()
    assert state["param_groups"][0].keys() == ref_state["param_groups"][0].keys()
    for j, st in ref_state["state"].items():
        assert float(state["state"][j]["step"]) == float(st["step"]) == 4
        np.testing.assert_allclose(state["state"][j]["square_avg"].numpy(), st["square_avg"].numpy(), rtol=1e-5)
    fresh = StackedRMSprop(params, 7e-3, alpha=0.99, eps=1e-5)
    fresh.row(1, torch.optim.RMSprop(models[1].parameters(), lr=7e-3)).load_state_dict(state)
    np.testing.assert_array_equal(fresh.square_avg[1].numpy(), opt.square_avg[1].numpy())
    assert fresh.t[1] == 4 and fresh.t[0] == 0


def test_batched_cartpole_step_is_gymnasiums():
    # two seeds of three envs each, a short time limit so that truncations happen too
    kw = dict(env_kwargs={"max_episode_steps": 12})
    mine = [make_envs("CartPole-v1", 3, s, **kw)[0] for s in (0, 10)]
    theirs = [make_envs("CartPole-v1", 3, s, **kw)[0] for s in (0, 10)]
    batched = SeedEnvs(mine)
    assert batched.batched and not SeedEnvs([make_envs("bellmanrl-test/PGNaNAfter2-v0", 2, 0)[0]]).batched
    K, N = 2, 3
    obs = np.zeros((K, N, 4), np.float32)
    rew, term, trunc = np.zeros((K, N)), np.zeros((K, N)), np.zeros((K, N))
    rng = np.random.default_rng(0)
    n_term = n_trunc = 0
    for t in range(300):
        a = rng.integers(0, 2, size=(K, N))
        live = [0, 1] if t % 7 else [1]  # a seed left out is not stepped
        finals = batched.step(a, live, obs, rew, term, trunc)
        got_finals = {(k, int(i)): fo[j] for k, idx, fo in finals for j, i in enumerate(idx)}
        for k in live:
            o, r, te, tr, info = theirs[k].step(a[k])
            np.testing.assert_array_equal(obs[k], o)
            np.testing.assert_array_equal(rew[k], r)
            np.testing.assert_array_equal(term[k], te)
            np.testing.assert_array_equal(trunc[k], tr)
            for i in np.flatnonzero(tr & ~te):
                np.testing.assert_array_equal(got_finals.pop((k, int(i))), info["final_obs"][i])
            n_term += int(te.sum())
            n_trunc += int((tr & ~te).sum())
        assert not got_finals
    assert n_term >= 10 and n_trunc >= 10


@MODULES
def test_one_seed_draws_trains_streams_and_differs_by_rounding_only(module):
    cfg = module.Config(total_timesteps=3_072, seed=3, **SMALL[module])
    single = module.train(cfg)
    (batched,) = module.train_seeds([cfg], _mem_runs(module, [cfg]))
    n = 40
    assert len(batched.episode_returns) > n
    np.testing.assert_array_equal(batched.episode_returns[:n], single.episode_returns[:n])
    for name, w in single.state["model"].items():
        np.testing.assert_allclose(batched.state["model"][name].numpy(), w.numpy(), atol=2e-3, err_msg=name)


@MODULES
def test_seeds_are_independent(module):
    kw = dict(total_timesteps=2_048, **SMALL[module])
    a = module.train_seeds(_configs(module, (0, 1), **kw), _mem_runs(module, _configs(module, (0, 1), **kw)))
    b = module.train_seeds(_configs(module, (0, 7), **kw), _mem_runs(module, _configs(module, (0, 7), **kw)))
    np.testing.assert_array_equal(a[0].episode_returns, b[0].episode_returns)
    for name, w in a[0].state["model"].items():
        np.testing.assert_array_equal(b[0].state["model"][name].numpy(), w.numpy())
    assert not np.array_equal(a[1].episode_returns, b[1].episode_returns)


def test_configs_must_differ_by_seed_only():
    cfgs = [ppo.Config(seed=0), ppo.Config(seed=1, learning_rate=1e-2)]
    with pytest.raises(ConfigError, match="identical except for seed"):
        ppo.train_seeds(cfgs, _mem_runs(ppo, cfgs))
    with pytest.raises(ConfigError, match="distinct"):
        ppo.train_seeds([ppo.Config(seed=2)] * 2, _mem_runs(ppo, [ppo.Config(seed=2)] * 2))


class PoisonedCartPole(gym.Wrapper):
    """CartPole whose rewards turn NaN after 700 steps, in the envs of seeds >= 100 only (by reset seed)."""

    def __init__(self):
        super().__init__(gym.make("CartPole-v1"))
        self.poisoned, self.count = False, 0

    def reset(self, *, seed=None, options=None):
        if seed is not None:
            self.poisoned = seed >= 100
        return self.env.reset(seed=seed, options=options)

    def step(self, action):
        self.count += 1
        o, r, te, tr, info = self.env.step(action)
        return o, (float("nan") if self.poisoned and self.count > 700 else r), te, tr, info


@MODULES
def test_a_nan_seed_stops_alone_and_keeps_its_last_good_checkpoint(tmp_path, module):
    cfgs = _configs(module, (0, 100), total_timesteps=4_096, **SMALL[module])
    messages = []
    runs = [Run(tmp_path / f"seed-{c.seed}", algo=module.NAME, config=c, checkpoint_every=512, tensorboard=False,
                echo=messages.append) for c in cfgs]
    good, bad = module.train_seeds(cfgs, runs, env_fn=PoisonedCartPole)
    assert good.stop_reason == "done" and good.steps >= 4_096
    assert "loss became nan" in bad.stop_reason and bad.steps < 4 * 700 + 512
    assert len(messages) == 1
    state = load_checkpoint(tmp_path / "seed-100")
    assert state["step"] <= 4 * 700 and all(torch.isfinite(v).all() for v in state["model"].values())
    assert load_checkpoint(tmp_path / "seed-0")["step"] == good.steps


@MODULES
def test_each_seed_checkpoint_loads_alone_and_every_seed_resumes(tmp_path, module):
    kw = dict(SMALL[module], **({"lr_schedule": "constant", "clip_schedule": "constant"} if module is ppo else {}))
    full = _configs(module, (0, 1), total_timesteps=2_048, **kw)
    half = [dataclasses.replace(c, total_timesteps=1_024) for c in full]
    uninterrupted = module.train_seeds(full, _mem_runs(module, full))
    runs = [Run(tmp_path / f"seed-{c.seed}", algo=module.NAME, config=c, checkpoint_every=0, tensorboard=False)
            for c in half]
    first = module.train_seeds(half, runs)
    obs = np.random.default_rng(0).normal(size=(16, 4)).astype(np.float32)
    resumed_runs, states = [], []
    for k, c in enumerate(half):
        state = load_checkpoint(tmp_path / f"seed-{c.seed}")
        act = module.make_policy(state, c)  # the single-seed loader
        assert set(np.unique(act(obs, True))) <= {0, 1}
        np.testing.assert_array_equal(act(obs, True), module.make_policy(first[k].state, c)(obs, True))
        run, st, mod, cfg = Run.resume(tmp_path / f"seed-{c.seed}", tensorboard=False)
        assert mod is module and cfg == c
        resumed_runs.append(run)
        states.append(st)
    resumed = module.train_seeds(full, resumed_runs, resume_states=states)
    for k, c in enumerate(full):
        logged = read_episodes(tmp_path / f"seed-{c.seed}")
        n_first = len(first[k].episode_returns)
        np.testing.assert_array_equal(logged["return"][:n_first], uninterrupted[k].episode_returns[:n_first])
        assert len(logged["return"]) == len(resumed[k].episode_returns) > n_first
        assert resumed[k].steps >= 2_048
    # a seed's checkpoint is a single run's: the single-seed trainer resumes it too
    single = module.train(full[0], resume_state=states[0])
    assert single.steps >= 2_048


class _Other(gym.Env):
    observation_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    action_space = gym.spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(2, np.float32), {}

    def step(self, action):
        return np.zeros(2, np.float32), 1.0, True, False, {}


gym.register("bellmanrl-test/PGNaNAfter2-v0", entry_point=_Other)


@pytest.mark.slow
def test_batched_and_single_seeds_return_the_same_distribution():
    from scipy.stats import mannwhitneyu

    kw = dict(total_timesteps=12_000, **PPO_SMALL)
    batched = ppo.train_seeds(_configs(ppo, range(8), **kw), _mem_runs(ppo, _configs(ppo, range(8), **kw)))
    single = [ppo.train(c) for c in _configs(ppo, range(20, 28), **kw)]
    a = [r.mean_return(20) for r in batched]
    b = [r.mean_return(20) for r in single]
    assert mannwhitneyu(a, b).pvalue > 0.01, (a, b)


def test_continuous_actions_batch_too():
    kw = dict(env_id="Pendulum-v1", total_timesteps=1_024, n_envs=2, n_steps=128, batch_size=64, n_epochs=2)
    cfgs = _configs(ppo, (0, 1), **kw)
    results = ppo.train_seeds(cfgs, _mem_runs(ppo, cfgs))
    assert all(r.steps >= 1_024 and len(r.episode_returns) >= 4 for r in results)
    act = ppo.make_policy(results[1].state, cfgs[1])
    a = act(np.zeros((3, 3), np.float32), True)
    assert a.shape == (3, 1) and np.all(np.abs(a) <= 2.0)


def test_configurations_the_stack_does_not_cover_run_seed_after_seed():
    # per-seed KL early stopping is not batched: the seeds are plain single runs, one after the other
    cfgs = _configs(ppo, (0, 1), total_timesteps=1_024, target_kl=0.01, **PPO_SMALL)
    results = ppo.train_seeds(cfgs, _mem_runs(ppo, cfgs))
    for c, r in zip(cfgs, results):
        np.testing.assert_array_equal(r.episode_returns, ppo.train(c).episode_returns)


def test_seeds_at_different_steps_each_run_to_their_end(tmp_path):
    kw = dict(PPO_SMALL, lr_schedule="constant", clip_schedule="constant")
    half = ppo.Config(seed=0, total_timesteps=1_024, **kw)
    ppo.train(half, Run(tmp_path / "seed-0", algo="ppo", config=half, checkpoint_every=0, tensorboard=False))
    run0, state0, _, _ = Run.resume(tmp_path / "seed-0", tensorboard=False)
    full = _configs(ppo, (0, 1), total_timesteps=2_048, **kw)
    resumed, fresh = ppo.train_seeds(full, [run0, Run(None, algo="ppo", config=full[1])],
                                     resume_states=[state0, None])
    assert resumed.steps == fresh.steps == 2_048  # 8 rollouts for the fresh seed, 4 more for the resumed one
    assert load_checkpoint(tmp_path / "seed-0")["step"] == 2_048
    assert read_episodes(tmp_path / "seed-0")["step"][-1] <= 2_048
