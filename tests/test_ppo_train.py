"""The jitted PPO iteration on the toy point-mass env (same contract as the Spot env)."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from quadjax.ppo import normalize as obs_norm
from quadjax.ppo.config import PPOConfig
from quadjax.ppo.networks import make_networks, make_policy
from quadjax.ppo.toy_env import PointMass, PointMassConfig
from quadjax.ppo.train import EpisodeStats, make_train, update_episode_stats

SMALL = PPOConfig(num_envs=16, unroll_length=64, minibatch_size=256, num_epochs=4,
                  learning_rate=1e-3, total_steps=60_000, iterations_per_call=5)  # fmt: skip

REQUIRED = ("reward_mean", "episode_return", "cog_dev_in", "forward_velocity", "torque_term",
            "policy_loss", "value_loss", "entropy", "kl", "clip_frac", "explained_var",
            "grad_norm", "learning_rate")  # fmt: skip


def test_ppo_learns_point_mass_within_budget():
    trainer = make_train(PointMass(), SMALL)
    state = trainer.init(jax.random.PRNGKey(0))
    returns = []
    for _ in range(SMALL.num_calls):
        state, metrics = trainer.iteration(state)
        returns.extend(np.asarray(metrics["episode_return"]).tolist())
        if returns[-1] >= 30.0:
            break
    # A random policy scores ~6, the optimum ~41; 30 needs goal-directed motion.
    assert returns[0] < 15.0
    assert max(returns) >= 30.0, returns
    assert int(state.env_steps) <= SMALL.total_steps + SMALL.steps_per_call


TINY = PPOConfig(num_envs=4, unroll_length=8, minibatch_size=16, num_epochs=2,
                 iterations_per_call=2)  # fmt: skip


@pytest.fixture(scope="module")
def single():
    return make_train(PointMass(), TINY)


def test_iteration_metrics_and_counters(single):
    state, metrics = single.iteration(single.init(jax.random.PRNGKey(0)))
    for name in REQUIRED:
        assert metrics[name].shape == (2,), name
        assert np.all(np.isfinite(metrics[name])), name
    assert np.all(metrics["finite"] == 1.0)
    assert int(state.iteration) == 2 and int(state.env_steps) == 2 * 32
    np.testing.assert_allclose(metrics["learning_rate"], 3e-4)
    # The first minibatch of the first epoch starts on-policy: the ratio is exactly 1 there.
    assert float(metrics["kl"][0]) < 0.05


def test_num_seeds_vmaps_independent_agents(single):
    multi = make_train(PointMass(), TINY, num_seeds=3)
    key = jax.random.PRNGKey(7)
    state, metrics = multi.iteration(multi.init(key))
    assert metrics["reward_mean"].shape == (2, 3)
    assert state.env_steps.shape == (3,)
    assert len(set(np.asarray(metrics["reward_mean"][0]).round(6).tolist())) == 3
    # Seed 1 of the vmapped program is the unbatched agent started from fold_in(key, 1).
    _, one = single.iteration(single.init(jax.random.fold_in(key, 1)))
    np.testing.assert_allclose(metrics["policy_loss"][:, 1], one["policy_loss"], rtol=1e-4,
                               atol=1e-6)  # fmt: skip


def test_sigma_bound_falls_over_the_run():
    bounds = {"std_min": 0.05, "std_max": 0.4, "std_max_final": 0.1}
    config = dataclasses.replace(TINY, init_log_std=math.log(0.3), total_steps=4 * 32,
                                 learning_rate=1e-6, **bounds)  # fmt: skip
    trainer = make_train(PointMass(), config)  # 4 iterations, progress 0, 1/3, 2/3, 1
    state, first = trainer.iteration(trainer.init(jax.random.PRNGKey(0)))
    _, last = trainer.iteration(state)
    share = (0.3 - 0.05) / 0.35  # sigmoid(θ), unchanged at this learning rate
    want = [0.05 + (bound - 0.05) * share for bound in (0.4, 0.3, 0.2, 0.1)]
    got = np.concatenate([first["action_std"], last["action_std"]])
    np.testing.assert_allclose(got, want, rtol=1e-3)


def test_linear_learning_rate_falls_to_zero_over_the_run():
    """``lr_schedule="linear"``: the rate logged per iteration is the one its first update uses,
    falling from ``learning_rate`` to 0 over the run's updates, and the steps taken shrink with
    it (Adam's steps scale with the rate: the last iteration's parameter change is a fraction of
    the constant schedule's)."""
    config = dataclasses.replace(TINY, total_steps=4 * 32)  # 4 iterations × 2 epochs × 2 batches
    assert config.num_updates == 16

    def changes(schedule: str) -> tuple[np.ndarray, list[float]]:
        trainer = make_train(PointMass(), dataclasses.replace(config, lr_schedule=schedule))
        state = trainer.init(jax.random.PRNGKey(0))
        rates, steps = [], []
        for _ in range(2):  # two calls of two iterations
            before = jax.tree.map(np.array, state.params)  # the iteration donates its state
            state, metrics = trainer.iteration(state)
            rates.extend(np.asarray(metrics["learning_rate"]).tolist())
            moved = jax.tree.map(lambda a, b: jnp.abs(a - b).mean(), state.params, before)
            steps.append(float(np.mean(jax.tree.leaves(moved))))
        return np.asarray(rates), steps

    rates, linear = changes("linear")
    np.testing.assert_allclose(rates, [3e-4 * (1 - i * 4 / 16) for i in range(4)], rtol=1e-5)
    _, constant = changes("constant")
    # The second call's updates run at 8/16 … 1/16 of the rate (mean 0.28), the first's at 0.78.
    assert linear[1] < 0.5 * constant[1] and linear[0] > 0.5 * constant[0]


def test_nan_reward_is_flagged_non_finite():
    config = dataclasses.replace(TINY, iterations_per_call=3)
    trainer = make_train(PointMass(PointMassConfig(nan_after_steps=12)), config)
    _, metrics = trainer.iteration(trainer.init(jax.random.PRNGKey(0)))
    np.testing.assert_array_equal(metrics["finite"], [1.0, 0.0, 0.0])


def test_update_episode_stats_hand_worked():
    stats = EpisodeStats(jnp.array([1.0, 0.0]), jnp.array([1.0, 0.0]), jnp.zeros(()),
                         jnp.zeros(()))  # fmt: skip
    rewards = jnp.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]])
    dones = jnp.array([[0.0, 1.0], [1.0, 0.0], [0.0, 0.0]])
    new, ended = update_episode_stats(stats, rewards, dones)
    # env 0 ends at t=1 with 1+1+3 = 5 over 3 steps; env 1 ends at t=0 with 2 over 1 step.
    assert float(ended) == 2.0
    np.testing.assert_allclose(new.last_return, 3.5)
    np.testing.assert_allclose(new.last_length, 2.0)
    np.testing.assert_allclose(new.running_return, [5.0, 10.0])
    np.testing.assert_allclose(new.running_length, [1.0, 2.0])
    again, ended = update_episode_stats(new, rewards, jnp.zeros_like(dones))
    assert float(ended) == 0.0 and float(again.last_return) == 3.5


@pytest.mark.parametrize("deterministic", [True, False])
def test_policy_actions_are_clipped_and_log_probs_consistent(deterministic):
    nets = make_networks(4, 2, PPOConfig(init_log_std=1.0))
    params = nets.init(jax.random.PRNGKey(0))
    policy = make_policy(nets, params, obs_norm.init(4), deterministic=deterministic)
    obs = 100.0 * jax.random.normal(jax.random.PRNGKey(1), (256, 4))
    action, extras = policy(obs, None if deterministic else jax.random.PRNGKey(2))
    assert action.shape == (256, 2)
    assert float(jnp.max(jnp.abs(action))) <= 1.0
    np.testing.assert_allclose(action, jnp.clip(extras.raw_action, -1.0, 1.0))
    if deterministic:
        np.testing.assert_allclose(extras.raw_action, nets.mean(params, obs_norm.normalize(
            obs_norm.init(4), obs)))  # fmt: skip
    else:
        assert float(jnp.max(jnp.abs(extras.raw_action))) > 1.0  # std e^1: samples leave [-1, 1]


def test_invalid_sizes_are_rejected():
    with pytest.raises(ValueError, match="does not divide"):
        make_train(PointMass(), PPOConfig(num_envs=5, unroll_length=7, minibatch_size=4))
