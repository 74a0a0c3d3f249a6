"""The MJX env's options beyond the paper: observation extras, action latency, training pushes,
shaping rewards, the margins (motor strength, payload, torque headroom) and velocity commands
(resampled every other step here), on one compiled step of an env that has them all on."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from quadjax.env import EnvConfig, SpotEnv, physics
from quadjax.env import obs as obs_lib
from quadjax.env.brax_env import BraxSpotEnv
from quadjax.env.config import CommandConfig, RandomizeConfig, RewardConfig

EXTRAS = ("projected_gravity", "last_action", "foot_contacts", "earlier_actions")
LAST, EARLIER = slice(51, 63), slice(67, 91)


@pytest.fixture(scope="module")
def env():
    reward = RewardConfig(heading_weight=1.0, action_rate_weight=0.1, termination_penalty=2.0,
                          torque_headroom_weight=0.5)  # fmt: skip
    margins = RandomizeConfig(motor_strength_range=(0.5, 0.6), payload_mass_range=(10.0, 12.0),
                              payload_com_offset=0.02)  # fmt: skip
    commands = CommandConfig(enabled=True, resample_s=0.04, zero_share=0.0, pose_weight=1.0,
                             still_weight=0.05)  # fmt: skip
    config = EnvConfig(obs_extras=EXTRAS, action_latency_max=1, push_velocity=0.5,
                       push_interval_s=0.02, reward=reward, randomize=margins,
                       command=commands)  # fmt: skip
    return SpotEnv(config)


@pytest.fixture(scope="module")
def step(env):
    compiled = jax.jit(env.step)
    # One signature for every test: a weak-typed action (jnp.full(12, 0.5)) next to a float32 one
    # (jnp.ones(12)) would compile the step twice.
    return lambda state, action: compiled(state, jnp.asarray(action, jnp.float32))


@pytest.fixture(scope="module")
def start(env):
    return jax.jit(env.reset)(jax.random.PRNGKey(3))


def test_observation_has_the_extras_in_order(env, start):
    size = 48 + 3 + 12 + 4 + 24 + 3
    assert env.observation_size == size == obs_lib.observation_size(EXTRAS) + 3
    assert start.obs.shape == (env.observation_size,)
    gravity, feet = start.obs[48:51], start.obs[63:67]
    np.testing.assert_allclose(gravity, [0.0, 0.0, -1.0], atol=0.05)  # standing level
    np.testing.assert_array_equal(start.obs[LAST], 0.0)  # no action yet
    np.testing.assert_array_equal(start.obs[EARLIER], 0.0)
    np.testing.assert_array_equal(feet, 1.0)  # all four feet on the ground at home
    assert set(start.metrics) == set(env.metric_names)
    assert {"reward/heading", "reward/action_rate", "reward/termination"} <= set(env.metric_names)


def test_one_step_of_latency_applies_the_previous_action(env, step, start):
    a1, a2 = jnp.full(12, 0.5), jnp.full(12, -0.5)
    state = start.replace(latency=jnp.ones((), jnp.int32))
    s1 = step(state, a1)
    # Step 1 applies the action before a1 (none: zeros -> home targets), step 2 applies a1.
    np.testing.assert_allclose(s1.data.ctrl, env.action_to_ctrl(jnp.zeros(12)), atol=1e-6)
    s2 = step(s1, a2)
    np.testing.assert_allclose(s2.data.ctrl, env.action_to_ctrl(a1), atol=1e-6)
    # The observation shows the policy's own last action, not the delayed one.
    np.testing.assert_allclose(s2.obs[LAST], a2, atol=1e-6)
    np.testing.assert_allclose(s2.action_history[0], a2, atol=1e-6)


def test_the_earlier_actions_are_the_two_before_the_last(env, step, start):
    # Latency 1 needs one row of history; the extra keeps three, newest first.
    assert env.history_len == 3 == start.action_history.shape[0]
    a1, a2, a3, a4 = (jnp.full(12, v) for v in (0.1, 0.2, 0.3, 0.4))
    s1 = step(start, a1)
    np.testing.assert_allclose(s1.obs[EARLIER], np.zeros(24), atol=1e-6)
    s2 = step(s1, a2)
    np.testing.assert_allclose(s2.obs[EARLIER], np.r_[a1, np.zeros(12)], atol=1e-6)
    s4 = step(step(s2, a3), a4)
    np.testing.assert_allclose(s4.obs[LAST], a4, atol=1e-6)
    np.testing.assert_allclose(s4.obs[EARLIER], np.r_[a3, a2], atol=1e-6)
    np.testing.assert_allclose(s4.action_history, jnp.stack([a4, a3, a2]), atol=1e-6)


def test_zero_latency_applies_the_action_now(env, step, start):
    a1 = jnp.full(12, 0.5)
    s1 = step(start.replace(latency=jnp.zeros((), jnp.int32)), a1)
    np.testing.assert_allclose(s1.data.ctrl, env.action_to_ctrl(a1), atol=1e-6)


def test_pushes_kick_the_base_horizontally(env):
    qvel = jnp.zeros(env.mj_model.nv)
    dof = env.index.root_dof_adr
    cfg = env.config

    def push(step, key):  # the step's own call (quadjax/env/spot.py)
        return physics.push_kick(qvel, jnp.asarray(step), key, cfg.push_velocity,
                                 cfg.push_interval_steps, dof)  # fmt: skip

    kicked = [push(1, jax.random.PRNGKey(k)) for k in range(20)]
    speeds = [float(jnp.linalg.norm(q[dof : dof + 2])) for q in kicked]
    assert 0 < max(speeds) <= 0.5 + 1e-6 and len(set(speeds)) > 1
    for q in kicked:  # only the base's horizontal velocity changes
        np.testing.assert_array_equal(q[dof + 2 :], 0.0)
    directions = np.array([np.arctan2(q[dof + 1], q[dof]) for q in kicked])
    assert (directions > 0).any() and (directions < 0).any()  # from any direction
    np.testing.assert_array_equal(push(0, jax.random.PRNGKey(0)), 0.0)


def test_action_rate_and_heading_terms_enter_the_reward(env, step, start):
    s1 = step(start, jnp.full(12, 0.5))
    m = {k: float(v) for k, v in s1.metrics.items()}
    assert m["reward/action_rate"] == pytest.approx(-0.1 * 12 * 0.25, rel=1e-4)
    assert m["reward/heading"] <= 0.0 and m["reward/termination"] == 0.0
    paper = m["reward/cog"] + m["reward/velocity"] + m["reward/torque"]
    shaping = m["reward/heading"] + m["reward/action_rate"] + m["reward/termination"]
    shaping += m["reward/torque_headroom"]
    tracking = m["reward/tracking_lin_vel"] + m["reward/tracking_ang_vel"]
    tracking += m["reward/tracking_progress"] + m["reward/tracking_standing"]  # weights 0 here
    tracking += m["reward/tracking_pose"] + m["reward/tracking_still"]  # 0: the command is not 0
    assert 0 < tracking <= 1.5
    assert float(s1.reward) == pytest.approx(paper + shaping + tracking, rel=1e-5, abs=1e-6)


def test_weaker_motors_and_a_payload_reach_the_physics(env, step, start):
    s, payload = float(start.params.motor_strength), np.asarray(start.params.payload)
    assert 0.5 <= s <= 0.6 and 10.0 <= payload[0] <= 12.0 and np.abs(payload[1:]).max() <= 0.02
    model = env.physics_model(start.params)
    base = env.index.base_body_id
    assert float(model.body_mass[base]) > env.mj_model.body_mass[base] + 9.9
    # A full-scale action asks for more than the weakened limit: the force stops at S · limit.
    s1 = step(start.replace(latency=jnp.zeros((), jnp.int32)), jnp.ones(12))
    force = np.abs(np.asarray(s1.next_obs[obs_lib.OBS_SLICES["joint_torque"]]))  # the transition's
    limits = env.index.torque_limits
    assert (force <= s * limits + 1e-3).all() and (force > 0.99 * s * limits).any()
    expected = float(jnp.sum(jnp.square(jnp.maximum(force / (s * limits) - 0.8, 0) / 0.2)))
    assert float(s1.metrics["reward/torque_headroom"]) == pytest.approx(-0.5 * expected, rel=1e-4)
    # The margins are drawn again for every episode.
    ended = start.replace(step=jnp.asarray(env.config.episode_length - 1, jnp.int32))
    again = step(ended, jnp.zeros(12))
    assert float(again.params.motor_strength) != s


def test_a_new_episode_forgets_the_actions(env, step, start):
    ended = start.replace(step=jnp.asarray(env.config.episode_length - 1, jnp.int32))
    s1 = step(ended, jnp.full(12, 0.5))
    assert float(s1.truncated) == 1.0
    np.testing.assert_array_equal(s1.action_history, 0.0)
    np.testing.assert_array_equal(s1.obs[LAST], 0.0)
    np.testing.assert_array_equal(s1.obs[EARLIER], 0.0)


def test_commands_are_observed_resampled_and_redrawn_at_reset(env, step, start):
    np.testing.assert_array_equal(start.obs[-3:], start.command)
    assert float(jnp.abs(start.command).sum()) > 0  # zero_share 0
    s1 = step(start, jnp.zeros(12))  # step 1: the same command
    np.testing.assert_array_equal(s1.command, start.command)
    s2 = step(s1, jnp.zeros(12))  # step 2 = resample_s: a new one, observed at once
    assert not np.array_equal(s2.command, start.command)
    np.testing.assert_array_equal(s2.obs[-3:], s2.command)
    np.testing.assert_array_equal(s2.next_obs[-3:], s2.command)
    ended = s1.replace(step=jnp.asarray(env.config.episode_length - 1, jnp.int32))
    again = step(ended, jnp.zeros(12))  # a new episode draws its own
    assert float(again.truncated) == 1.0 and not np.array_equal(again.command, s1.command)
    np.testing.assert_array_equal(again.obs[-3:], again.command)
    for name in ("tracking_lin_vel_error", "tracking_ang_vel_error"):
        assert name in s1.metrics and float(s1.metrics[name]) >= 0


def test_the_pose_and_still_terms_pay_only_while_told_to_stand(env, step, start):
    told_to_stand = env.set_command(start, jnp.zeros(3))
    s1 = step(told_to_stand, jnp.full(12, 0.5))  # the legs move off the home pose
    joints = env.index.qpos_adr
    off = np.abs(np.asarray(s1.data.qpos)[joints] - np.asarray(env.index.home_qpos)[joints]).sum()
    assert off > 0.01
    assert float(s1.metrics["reward/tracking_pose"]) == pytest.approx(-off, rel=1e-4)
    walking = step(start, jnp.full(12, 0.5))  # a non-zero command: nothing to pay
    assert float(walking.metrics["reward/tracking_pose"]) == 0.0
    speed = np.abs(np.asarray(s1.data.qvel)[env.index.dof_adr]).sum()
    assert speed > 0.1  # the legs are moving after the step
    weight = env.config.command.still_weight
    assert float(s1.metrics["reward/tracking_still"]) == pytest.approx(-weight * speed, rel=1e-4)
    assert float(walking.metrics["reward/tracking_still"]) == 0.0


def test_set_command_reaches_the_observation_in_both_adapters(env, start):
    wanted = jnp.asarray([1.0, -0.3, 0.5])
    driven = env.set_command(start, wanted)
    np.testing.assert_array_equal(driven.command, wanted)
    np.testing.assert_array_equal(driven.obs[-3:], wanted)
    np.testing.assert_array_equal(driven.obs[:-3], start.obs[:-3])
    brax_env = BraxSpotEnv(env=env)
    state = brax_env.set_command(brax_env._wrap(start, {}), wanted)
    np.testing.assert_array_equal(state.obs[-3:], wanted)
    np.testing.assert_array_equal(state.pipeline_state.command, wanted)
    paper = SpotEnv.__new__(SpotEnv)  # only its config matters here: no model is loaded
    paper.config = EnvConfig()
    with pytest.raises(ValueError, match="command.enabled"):
        paper.set_command(start, wanted)
