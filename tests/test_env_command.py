"""Velocity commands (quadjax/env/command.py): sampling, resampling, the heading-frame velocity and
the tracking terms on hand-made states. Pure functions: no env is compiled here (the env path is in
tests/test_env_options.py, on its one compiled step)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from quadjax.env import command
from quadjax.env.config import CommandConfig, EnvConfig
from quadjax.presets import preset

CONFIG = CommandConfig(enabled=True, zero_share=0.25)


def _yaw_quat(psi: float) -> np.ndarray:
    return np.array([math.cos(psi / 2), 0.0, 0.0, math.sin(psi / 2)])


def test_samples_stay_in_the_ranges_with_a_share_of_zeros():
    keys = jax.random.split(jax.random.PRNGKey(0), 4000)
    draws = np.asarray(jax.vmap(lambda k: command.sample(k, CONFIG))(keys))
    zero = np.all(draws == 0.0, axis=1)
    assert abs(zero.mean() - 0.25) < 0.03
    moving = draws[~zero]
    for axis, (low, high) in enumerate((CONFIG.vx_range, CONFIG.vy_range, CONFIG.wz_range)):
        assert moving[:, axis].min() >= low and moving[:, axis].max() <= high
        assert moving[:, axis].min() < low + 0.05 and moving[:, axis].max() > high - 0.05
    assert np.asarray(command.sample(keys[0], CommandConfig(zero_share=1.0))).tolist() == [0, 0, 0]


def test_a_share_of_turns_in_place_zeroes_only_the_linear_part_of_those_draws():
    keys = jax.random.split(jax.random.PRNGKey(0), 4000)
    turning = CommandConfig(enabled=True, zero_share=0.25, turn_share=0.2)
    draws = np.asarray(jax.vmap(lambda k: command.sample(k, turning))(keys))
    plain = np.asarray(jax.vmap(lambda k: command.sample(k, CONFIG))(keys))
    zero = np.all(draws == 0.0, axis=1)
    turn = np.all(draws[:, :2] == 0.0, axis=1) & ~zero
    assert abs(zero.mean() - 0.25) < 0.03 and abs(turn.mean() - 0.2) < 0.03
    # The same uniform number decides both: the zero draws and the others are those of before,
    # a turn keeps its draw's ω_z and drops its v_x, v_y.
    np.testing.assert_array_equal(zero, np.all(plain == 0.0, axis=1))
    np.testing.assert_array_equal(draws[~turn], plain[~turn])
    np.testing.assert_array_equal(draws[turn, 2], plain[turn, 2])
    assert draws[turn, 2].min() < -0.9 and draws[turn, 2].max() > 0.9  # the whole ω_z range
    assert np.all(np.linalg.norm(plain[turn, :2], axis=1) > 0)  # they were moving draws


def test_a_share_of_one_axis_commands_keeps_one_component_of_those_draws():
    keys = jax.random.split(jax.random.PRNGKey(0), 6000)
    config = CommandConfig(enabled=True, zero_share=0.25, turn_share=0.1, axis_share=0.3)
    draws = np.asarray(jax.vmap(lambda k: command.sample(k, config))(keys))
    moving = np.count_nonzero(draws, axis=1)
    assert abs((moving == 0).mean() - 0.25) < 0.03
    # The turns (ω_z alone) of turn_share and a third of the axis draws; v_x or v_y alone: the rest.
    alone = [(moving == 1) & (draws[:, axis] != 0) for axis in range(3)]
    assert abs(alone[2].mean() - (0.1 + 0.3 / 3)) < 0.03
    assert all(abs(alone[axis].mean() - 0.3 / 3) < 0.02 for axis in (0, 1))
    assert abs((moving == 3).mean() - 0.35) < 0.03  # the uniform draws of all three
    for axis, (low, high) in enumerate((config.vx_range, config.vy_range, config.wz_range)):
        values = draws[alone[axis], axis]  # the whole range, slow ones as often as fast ones
        assert values.min() < low + 0.1 and values.max() > high - 0.1
    slow = alone[0] & (np.abs(draws[:, 0]) < 0.35)  # walk off slowly: 0.1 × 0.7 / 2.1 of draws
    assert abs(slow.mean() - 0.1 * 0.7 / 2.1) < 0.01
    # The same uniform number decides: the zero commands and the turns are those without it.
    plain = CommandConfig(enabled=True, zero_share=0.25, turn_share=0.1)
    before = np.asarray(jax.vmap(lambda k: command.sample(k, plain))(keys))
    np.testing.assert_array_equal(moving == 0, np.all(before == 0.0, axis=1))
    turns = np.all(before[:, :2] == 0.0, axis=1) & (before[:, 2] != 0)
    assert np.all(alone[2][turns]) and turns.sum() > 400


def test_resampling_happens_only_on_the_interval():
    old, key = jnp.asarray([0.3, 0.1, -0.2]), jax.random.PRNGKey(1)
    fresh = command.sample(key, CONFIG)
    for step, expected in ((0, old), (1, old), (249, old), (250, fresh), (500, fresh)):
        got = command.resample(old, jnp.asarray(step), key, CONFIG, every=250)
        np.testing.assert_array_equal(got, expected)
    np.testing.assert_array_equal(command.resample(old, jnp.asarray(250), key, CONFIG, 0), old)
    assert EnvConfig(command=CONFIG).command_resample_steps == 250  # 5 s at 50 Hz
    assert EnvConfig(command=CommandConfig(resample_s=0.0)).command_resample_steps == 0


def test_heading_frame_velocity_turns_with_the_base():
    # Facing +y (yaw 90°), moving along world +y at 1 m/s is forward; world −x is to its left.
    v, wz = command.heading_velocity(_yaw_quat(math.pi / 2), [-0.5, 1.0, 0.3], [0.0, 0.0, 0.7])
    np.testing.assert_allclose(v, [1.0, 0.5], atol=1e-6)
    assert float(wz) == pytest.approx(0.7, abs=1e-6)
    # Rolled 90° about x, the body y axis points up: its body-y rate is the world-z rate.
    roll = np.array([math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0])
    _, wz = command.heading_velocity(roll, [0.0, 0.0, 0.0], [0.0, 0.4, 0.0])
    assert float(wz) == pytest.approx(0.4, abs=1e-6)


def test_tracking_terms_by_hand():
    cmd = jnp.asarray([1.0, -0.2, 0.5])
    terms = command.tracking_terms(cmd, jnp.asarray([0.8, 0.0]), jnp.asarray(0.0), CONFIG)
    assert float(terms["tracking_lin_vel"]) == pytest.approx(math.exp(-0.08 / 0.25), rel=1e-5)
    assert float(terms["tracking_ang_vel"]) == pytest.approx(math.exp(-0.25 / 0.25), rel=1e-5)
    assert float(terms["tracking_lin_vel_error"]) == pytest.approx(math.sqrt(0.08), rel=1e-5)
    assert float(terms["tracking_ang_vel_error"]) == pytest.approx(0.5, rel=1e-5)
    total, metrics = command.tracking_reward(cmd, cmd[:2], cmd[2], CONFIG)  # perfect tracking
    assert float(total) == pytest.approx(1.0 + 0.5)
    assert float(metrics["reward/tracking_ang_vel"]) == pytest.approx(0.5)
    assert float(metrics["tracking_lin_vel_error"]) == pytest.approx(0.0, abs=1e-6)
    batch = command.tracking_terms(jnp.zeros((5, 3)), jnp.zeros((5, 2)), jnp.zeros(5), CONFIG)
    assert batch["tracking_lin_vel"].shape == (5,)


def test_progress_is_the_velocity_along_the_command_capped_at_its_speed():
    cmd = jnp.asarray([0.6, 0.8, -0.5])  # 1 m/s along (0.6, 0.8), turning right at 0.5 rad/s
    got = lambda v, w: float(command.progress(cmd, jnp.asarray(v), jnp.asarray(w)))
    assert got([0.0, 0.0], 0.0) == pytest.approx(0.0)  # standing still earns nothing
    assert got([0.3, 0.4], -0.2) == pytest.approx(0.5 + 0.2, rel=1e-5)  # half way, in part
    assert got([0.8, -0.6], 0.0) == pytest.approx(0.0, abs=1e-6)  # across the command
    assert got([1.2, 1.6], -2.0) == pytest.approx(1.0 + 0.5, rel=1e-5)  # capped at the command
    assert got([-0.6, -0.8], 0.5) == pytest.approx(-1.0 - 0.5, rel=1e-5)  # the wrong way costs
    zero = jnp.zeros(3)  # no command, no progress term, whatever the motion
    assert float(command.progress(zero, jnp.asarray([0.7, -0.3]), jnp.asarray(0.4))) == 0.0
    weighted = CommandConfig(enabled=True, progress_weight=0.5)
    total, metrics = command.tracking_reward(cmd, cmd[:2], cmd[2], weighted)
    assert float(metrics["reward/tracking_progress"]) == pytest.approx(0.5 * 1.5, rel=1e-5)
    assert float(total) == pytest.approx(1.0 + 0.5 + 0.75, rel=1e-5)
    _, off = command.tracking_reward(cmd, cmd[:2], cmd[2], CONFIG)
    assert float(off["reward/tracking_progress"]) == 0.0  # off by default


def test_standing_is_the_base_speed_only_while_told_to_stand():
    zero, moving = jnp.zeros(3), jnp.asarray([0.0, 0.0, 0.3])  # a turn in place is not standing
    got = lambda c, v, w: float(command.standing(c, jnp.asarray(v), jnp.asarray(w)))
    assert got(zero, [0.0, 0.0], 0.0) == 0.0  # still: nothing to pay
    assert got(zero, [0.03, -0.04], 0.0) == pytest.approx(0.05, rel=1e-5)  # linear in the drift
    assert got(zero, [0.0, 0.0], -0.2) == pytest.approx(0.2, rel=1e-5)
    assert got(moving, [0.6, 0.8], 0.3) == 0.0  # any command: the tracking terms' business
    batch = command.standing(jnp.stack([zero, moving]), jnp.ones((2, 2)), jnp.zeros(2))
    np.testing.assert_allclose(batch, [math.sqrt(2), 0.0], rtol=1e-5)
    weighted = CommandConfig(enabled=True, standing_weight=2.0)
    total, metrics = command.tracking_reward(zero, jnp.asarray([0.3, 0.4]), jnp.asarray(0.0),
                                             weighted)  # fmt: skip
    assert float(metrics["reward/tracking_standing"]) == pytest.approx(-2.0 * 0.5, rel=1e-5)
    lin, ang = math.exp(-0.25 / 0.25), 0.5  # the kernels at 0.5 m/s off and on the yaw command
    assert float(total) == pytest.approx(lin + ang - 1.0, rel=1e-5)
    _, off = command.tracking_reward(zero, jnp.asarray([0.3, 0.4]), jnp.asarray(0.0), CONFIG)
    assert float(off["reward/tracking_standing"]) == 0.0  # off by default


def test_pose_is_the_distance_from_home_only_while_told_to_stand():
    zero, moving = jnp.zeros(3), jnp.asarray([0.5, 0.0, 0.0])
    offset = jnp.asarray([0.1, -0.2] + [0.0] * 10)  # two joints off the home pose
    assert float(command.pose(zero, offset)) == pytest.approx(0.3, rel=1e-5)  # L1, sign-blind
    assert float(command.pose(zero, jnp.zeros(12))) == 0.0  # on the home pose
    assert float(command.pose(moving, offset)) == 0.0  # walking may leave it
    assert float(command.pose(zero, None)) == 0.0  # no joints given: the term is 0
    batch = command.pose(jnp.stack([zero, moving, zero]), jnp.ones((3, 12)))
    np.testing.assert_allclose(batch, [12.0, 0.0, 12.0], rtol=1e-6)
    weighted = CommandConfig(enabled=True, pose_weight=0.5)
    still = (jnp.zeros(2), jnp.asarray(0.0))  # standing still: the other terms are 1, 0.5, 0, 0
    total, metrics = command.tracking_reward(zero, *still, weighted, joint_offset=offset)
    assert float(metrics["reward/tracking_pose"]) == pytest.approx(-0.5 * 0.3, rel=1e-5)
    assert float(total) == pytest.approx(1.0 + 0.5 - 0.15, rel=1e-5)
    _, off = command.tracking_reward(zero, *still, CONFIG, joint_offset=offset)
    assert float(off["reward/tracking_pose"]) == 0.0  # off by default


def test_still_is_the_legs_speed_only_while_told_to_stand():
    zero, moving = jnp.zeros(3), jnp.asarray([0.0, 0.0, 0.4])
    velocity = jnp.asarray([2.0, -1.5] + [0.0] * 10)  # two joints swinging
    assert float(command.still(zero, velocity)) == pytest.approx(3.5, rel=1e-5)  # L1, sign-blind
    assert float(command.still(zero, jnp.zeros(12))) == 0.0  # legs at rest, in any pose
    assert float(command.still(moving, velocity)) == 0.0  # a turn in place may swing them
    assert float(command.still(zero, None)) == 0.0
    weighted = CommandConfig(enabled=True, still_weight=0.02)
    rest = (jnp.zeros(2), jnp.asarray(0.0))
    total, metrics = command.tracking_reward(zero, *rest, weighted, joint_velocity=velocity)
    assert float(metrics["reward/tracking_still"]) == pytest.approx(-0.02 * 3.5, rel=1e-5)
    assert float(metrics["reward/tracking_pose"]) == 0.0  # no joint offset given
    assert float(total) == pytest.approx(1.0 + 0.5 - 0.07, rel=1e-5)
    _, off = command.tracking_reward(zero, *rest, CONFIG, joint_velocity=velocity)
    assert float(off["reward/tracking_still"]) == 0.0  # off by default


def test_bad_command_configs_are_refused():
    for bad in ({"vx_range": (1.0, -1.0)}, {"zero_share": 1.5}, {"resample_s": -1.0},
                {"turn_share": -0.1}, {"zero_share": 0.8, "turn_share": 0.3},
                {"axis_share": -0.1}, {"zero_share": 0.5, "turn_share": 0.2, "axis_share": 0.4},
                {"linear_sigma": 0.0}, {"angular_weight": -1.0},
                {"progress_weight": -0.1}, {"standing_weight": -1.0},
                {"pose_weight": -0.5}, {"still_weight": -0.01}):  # fmt: skip
        with pytest.raises(ValueError, match="command"):
            CommandConfig(**bad)
    with pytest.raises(ValueError, match="reset_mode"):
        EnvConfig(command=CONFIG, reset_mode="cached")


def test_joystick_presets_track_commands_without_the_walker_terms_that_fight_them():
    for name in ("joystick", "joystick-gpu"):
        env = preset(name).env
        assert env.command.enabled and env.obs_extras == preset("cpu").env.obs_extras
        assert env.command.vx_range[0] <= -0.6 and env.command.vx_range[1] >= 1.5
        assert env.command.vy_range == (-0.5, 0.5) and env.command.wz_range == (-1.0, 1.0)
        r = env.reward
        assert r.velocity_weight == r.heading_weight == r.lateral_velocity_weight == 0.0
        assert r.lateral_speed_weight == r.heading_angle_weight == 0.0  # the linear ones too
    gpu, cpu = preset("joystick-gpu").env, preset("joystick").env
    assert gpu.randomize == preset("gpu").env.randomize  # the margins, on the GPU
    assert gpu.reward.torque_headroom_weight == preset("gpu").env.reward.torque_headroom_weight
    assert cpu.randomize.motor_strength_range == (1.0, 1.0) and cpu.action_latency_max == 1
    assert cpu.randomize.payload_mass_range == (0.0, 0.0) and cpu.reward.torque_headroom_weight == 0
    assert cpu.randomize.enabled and cpu.randomize.ground_friction_range == (0.4, 1.2)  # Table 2
    assert cpu.command.progress_weight == 0.5 and cpu.command.linear_sigma == 0.5
    assert cpu.command.zero_share == gpu.command.zero_share == 0.3
    assert gpu.command.standing_weight == 1.0 and cpu.command.standing_weight == 0.0
    # joystick-gpu: the one-axis share, the yaw weight and the CoG aim (docs/joystick.md "The
    # progress term and the axis share"); the CPU preset has none of them.
    assert (gpu.command.axis_share, gpu.command.angular_weight) == (0.2, 1.0)
    assert gpu.reward.cog_aim_in == -0.1 and cpu.reward.cog_aim_in == 0.0
    assert cpu.command.axis_share == 0.0 and cpu.command.angular_weight == 0.5
    assert preset("joystick-gpu").ppo.num_envs == 4096
    assert not preset("paper").env.command.enabled and not preset("cpu").env.command.enabled
