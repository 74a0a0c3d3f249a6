"""PPO loss pieces on hand-worked numbers."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from quadjax.ppo import normalize as obs_norm
from quadjax.ppo.config import PPOConfig
from quadjax.ppo.losses import Minibatch, clipped_policy_loss, ppo_loss, value_loss
from quadjax.ppo.networks import gaussian_entropy, gaussian_log_prob, make_networks

RATIOS = np.array([0.5, 1.0, 1.5], np.float32)
ADV = np.array([1.0, -1.0, 2.0], np.float32)


def test_clipped_policy_loss_hand_worked():
    old = np.zeros(3, np.float32)
    loss, kl, clip_frac = clipped_policy_loss(np.log(RATIOS), old, ADV, 0.2)
    # min(rA, clip(r)A): 0.5 (unclipped is smaller), -1, 2.4 (clipped at 1.2 * 2).
    np.testing.assert_allclose(loss, -(0.5 - 1.0 + 2.4) / 3, rtol=1e-6)
    np.testing.assert_allclose(clip_frac, 2 / 3, rtol=1e-6)
    want_kl = np.mean([-0.5 + math.log(2.0), 0.0, 0.5 - math.log(1.5)])
    np.testing.assert_allclose(kl, want_kl, rtol=1e-5)


def test_clipped_policy_loss_gradient_vanishes_only_where_clipped():
    grad = jax.grad(lambda lp: clipped_policy_loss(lp, jnp.zeros(3), ADV, 0.2)[0])(jnp.log(RATIOS))
    # d/dlogp of -rA/3 is -rA/3; the third sample is clipped, so no gradient.
    np.testing.assert_allclose(grad, [-0.5 / 3, 1.0 / 3, 0.0], rtol=1e-6, atol=1e-7)


def test_value_loss_hand_worked():
    np.testing.assert_allclose(value_loss(jnp.array([1.0, 2.0]), jnp.array([0.0, 4.0])), 1.25)


def test_gaussian_log_prob_and_entropy():
    lp = gaussian_log_prob(jnp.array([1.0]), jnp.array([0.0]), jnp.log(jnp.array([2.0])))
    np.testing.assert_allclose(lp, -0.125 - math.log(2.0) - 0.5 * math.log(2 * math.pi), rtol=1e-6)
    ent = gaussian_entropy(jnp.zeros(3))
    np.testing.assert_allclose(ent, 3 * 0.5 * math.log(2 * math.pi * math.e), rtol=1e-6)


def test_ppo_loss_combines_terms_and_starts_at_ratio_one():
    config = PPOConfig(value_coef=0.7, entropy_coef=0.01, normalize_advantages=False)
    nets = make_networks(5, 3, config)
    params = nets.init(jax.random.PRNGKey(0))
    obs = jax.random.normal(jax.random.PRNGKey(1), (8, 5))
    raw = jax.random.normal(jax.random.PRNGKey(2), (8, 3))
    norm = obs_norm.init(5)
    log_prob = gaussian_log_prob(raw, nets.mean(params, obs), params.log_std)
    adv = jnp.linspace(-1.0, 1.0, 8)
    target = jnp.linspace(0.0, 2.0, 8)
    total, m = ppo_loss(params, nets, norm, Minibatch(obs, raw, log_prob, adv, target), config)
    np.testing.assert_allclose(m.kl, 0.0, atol=1e-6)
    np.testing.assert_allclose(m.clip_frac, 0.0)
    np.testing.assert_allclose(m.policy_loss, -adv.mean(), atol=1e-6)
    want_v = 0.5 * jnp.mean((nets.value(params, obs) - target) ** 2)
    np.testing.assert_allclose(m.value_loss, want_v, rtol=1e-6)
    np.testing.assert_allclose(total, m.policy_loss + 0.7 * m.value_loss - 0.01 * m.entropy,
                               rtol=1e-6)  # fmt: skip


def test_bounded_sigma_starts_at_init_and_stays_in_bounds():
    config = PPOConfig(init_log_std=math.log(0.5), std_min=0.05, std_max=0.6)
    networks = make_networks(4, 3, config)
    params = networks.init(jax.random.PRNGKey(0))
    np.testing.assert_allclose(jnp.exp(networks.log_std(params)), 0.5, rtol=1e-5)
    for theta in (-100.0, 100.0):
        sigma = jnp.exp(networks.log_std(params.replace(log_std=jnp.full(3, theta))))
        assert 0.05 - 1e-6 <= float(sigma.min()) and float(sigma.max()) <= 0.6 + 1e-6
    # The entropy bonus alone cannot push sigma past std_max: its gradient vanishes there.
    ent = lambda th: gaussian_entropy(networks.log_std(params.replace(log_std=th)))
    assert float(jnp.abs(jax.grad(ent)(jnp.full(3, 30.0))).max()) < 1e-6
    assert float(jax.grad(ent)(jnp.zeros(3)).min()) > 0


def test_sigma_bound_falls_linearly_to_std_max_final():
    config = PPOConfig(init_log_std=math.log(0.3), std_min=0.05, std_max=0.4, std_max_final=0.1)
    networks = make_networks(4, 3, config)
    params = networks.init(jax.random.PRNGKey(0))
    share = (0.3 - 0.05) / (0.4 - 0.05)  # sigmoid(θ) at init
    for progress, bound in ((0.0, 0.4), (0.5, 0.25), (1.0, 0.1), (2.0, 0.1), (-1.0, 0.4)):
        sigma = jnp.exp(networks.log_std(params, progress))
        np.testing.assert_allclose(sigma, 0.05 + (bound - 0.05) * share, rtol=1e-5)
    # Without std_max_final the bound stays: progress changes nothing.
    fixed = make_networks(4, 3, dataclasses.replace(config, std_max_final=0.0))
    np.testing.assert_allclose(jnp.exp(fixed.log_std(params, 1.0)), 0.3, rtol=1e-5)
    # The same θ stays in [std_min, bound] at every progress.
    for theta in (-100.0, 100.0):
        sigma = jnp.exp(networks.log_std(params.replace(log_std=jnp.full(3, theta)), 0.75))
        assert 0.05 - 1e-6 <= float(sigma.min()) and float(sigma.max()) <= 0.175 + 1e-6


def test_unbounded_sigma_is_exp_log_std():
    networks = make_networks(4, 3, PPOConfig(init_log_std=0.3))
    params = networks.init(jax.random.PRNGKey(0))
    np.testing.assert_allclose(networks.log_std(params), 0.3)


def test_bounded_sigma_config_is_validated():
    import pytest

    for bad in ({"std_min": 0.1}, {"std_max": 0.6, "init_log_std": 0.0},
                {"std_max": 0.6, "std_min": 0.7, "init_log_std": -1.0},
                {"std_max_final": 0.1},  # needs a bounded sigma
                {"std_max": 0.6, "init_log_std": -1.0, "std_max_final": 0.7},  # above std_max
                {"std_max": 0.6, "std_min": 0.1, "init_log_std": -1.0, "std_max_final": 0.1},
                ):  # fmt: skip
        with pytest.raises(ValueError):
            PPOConfig(**bad).validate()
