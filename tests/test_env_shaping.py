"""Shaping terms beyond the paper on hand-computed values (pure functions, no MJX)."""

import math

import jax.numpy as jnp
import numpy as np
import pytest

from quadjax.env import reward
from quadjax.env.config import EnvConfig, RewardConfig


def _quat_yaw(angle):
    return np.array([math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2)])


def _quat_roll(angle):
    return np.array([math.cos(angle / 2), math.sin(angle / 2), 0.0, 0.0])


def _shaping(quat=None, vel=(0.0, 0.0, 0.0), action=None, last=None, term=0.0, **weights):
    quat = _quat_yaw(0.0) if quat is None else quat
    action = np.zeros(12) if action is None else action
    last = np.zeros(12) if last is None else last
    return reward.shaping_reward(quat, np.asarray(vel), action, last, term, RewardConfig(**weights))


def test_yaw_of_known_rotations():
    for angle in (0.0, 0.3, -1.2, 3.0):
        assert float(reward.yaw(_quat_yaw(angle))) == pytest.approx(angle, abs=1e-6)
    assert float(reward.yaw(_quat_roll(0.4))) == pytest.approx(0.0, abs=1e-7)


def test_projected_gravity_level_and_rolled():
    np.testing.assert_allclose(reward.projected_gravity(_quat_yaw(0.7)), [0, 0, -1], atol=1e-6)
    # Rolled by +a about x: gravity in the body frame tilts towards +y by sin a.
    a = 0.3
    np.testing.assert_allclose(reward.projected_gravity(_quat_roll(a)),
                               [0, -math.sin(a), -math.cos(a)], atol=1e-6)  # fmt: skip


def test_heading_penalty_has_the_right_sign_and_size():
    straight, m0 = _shaping(heading_weight=2.0)
    turned, m1 = _shaping(quat=_quat_yaw(0.5), heading_weight=2.0)
    assert float(straight) == pytest.approx(0.0, abs=1e-9)
    assert float(turned) == pytest.approx(-2.0 * (1 - math.cos(0.5)), rel=1e-5)  # facing away costs
    assert float(turned) < float(straight)
    other_way, _ = _shaping(quat=_quat_yaw(-0.5), heading_weight=2.0)
    assert float(other_way) == pytest.approx(float(turned), rel=1e-5)
    assert set(m1) == {"reward/heading"}


def test_heading_angle_is_linear_in_yaw_either_way():
    for angle in (0.05, -0.3, 2.5):
        r, m = _shaping(quat=_quat_yaw(angle), heading_angle_weight=0.5)
        assert set(m) == {"reward/heading_angle"}
        assert float(r) == pytest.approx(-0.5 * abs(angle), rel=1e-5)
    straight, _ = _shaping(heading_angle_weight=1.0)
    assert float(straight) == pytest.approx(0.0, abs=1e-7)
    # 3° off course: 0.052 a step, where 1 − cos costs 0.0014 at the same weight.
    small = math.radians(3.0)
    linear, _ = _shaping(quat=_quat_yaw(small), heading_angle_weight=1.0)
    cosine, _ = _shaping(quat=_quat_yaw(small), heading_weight=1.0)
    assert float(linear) == pytest.approx(-small, rel=1e-4)
    assert float(cosine) == pytest.approx(-(1 - math.cos(small)), rel=1e-3)
    # Roll alone is no heading error.
    rolled, _ = _shaping(quat=_quat_roll(0.4), heading_angle_weight=1.0)
    assert float(rolled) == pytest.approx(0.0, abs=1e-6)


def test_velocity_orientation_action_rate_and_termination_terms():
    r, m = _shaping(
        quat=_quat_roll(0.3), vel=(1.0, 0.2, -0.1), action=np.full(12, 0.5), term=1.0,
        lateral_velocity_weight=1.0, vertical_velocity_weight=10.0, orientation_weight=3.0,
        action_rate_weight=0.1, termination_penalty=5.0,
    )  # fmt: skip
    assert float(m["reward/lateral_velocity"]) == pytest.approx(-0.04, rel=1e-5)
    assert float(m["reward/vertical_velocity"]) == pytest.approx(-0.1, rel=1e-5)
    assert float(m["reward/orientation"]) == pytest.approx(-3.0 * math.sin(0.3) ** 2, rel=1e-5)
    assert float(m["reward/action_rate"]) == pytest.approx(-0.1 * 12 * 0.25, rel=1e-5)
    assert float(m["reward/termination"]) == pytest.approx(-5.0)
    assert float(r) == pytest.approx(sum(float(v) for v in m.values()), rel=1e-6)


def test_lateral_speed_is_linear_in_either_direction():
    for vy in (0.05, -0.2, 0.5):
        r, m = _shaping(vel=(1.0, vy, 0.0), lateral_speed_weight=0.5)
        assert set(m) == {"reward/lateral_speed"}
        assert float(r) == pytest.approx(-0.5 * abs(vy), rel=1e-5)
    # Near 0 it costs more than the squared term of the same weight: 0.1 against 0.01 at 0.1 m/s.
    linear, _ = _shaping(vel=(0.0, 0.1, 0.0), lateral_speed_weight=1.0)
    squared, _ = _shaping(vel=(0.0, 0.1, 0.0), lateral_velocity_weight=1.0)
    assert float(linear) == pytest.approx(-0.1, rel=1e-5)
    assert float(squared) == pytest.approx(-0.01, rel=1e-4)


def test_torque_headroom_term_by_hand():
    limits = np.tile([45.0, 45.0, 115.0], 4)
    torque = 0.5 * limits  # everything within 80 %: free
    assert float(reward.torque_headroom_term(torque, limits, 0.8)) == 0.0
    torque[0] = -45.0  # one joint saturated (either sign): 1
    torque[2] = 0.9 * 115.0  # half-way into the band: 0.5² = 0.25
    assert float(reward.torque_headroom_term(torque, limits, 0.8)) == pytest.approx(1.25)
    r, m = _shaping_torque(torque, limits, torque_headroom_weight=0.4)
    assert float(m["reward/torque_headroom"]) == pytest.approx(-0.5) and float(r) == float(
        m["reward/torque_headroom"]
    )
    # The band starts where the config says.
    r, _ = _shaping_torque(torque, limits, torque_headroom_weight=1.0, torque_headroom_fraction=0.5)
    assert float(r) == pytest.approx(-(1.0 + ((0.9 - 0.5) / 0.5) ** 2))
    with pytest.raises(ValueError, match="joint_torque"):
        _shaping(torque_headroom_weight=1.0)


def _shaping_torque(torque, limits, **weights):
    quat, zeros = _quat_yaw(0.0), np.zeros(12)
    return reward.shaping_reward(quat, np.zeros(3), zeros, zeros, 0.0, RewardConfig(**weights),
                                 joint_torque=torque, torque_limits=limits)  # fmt: skip


def test_no_shaping_by_default():
    r, m = _shaping(quat=_quat_yaw(1.0), vel=(0.0, 1.0, 1.0), term=1.0)
    assert m == {} and float(r) == 0.0
    assert RewardConfig().shaping_weights == {}


def test_velocity_target_cap_and_kernel():
    v = jnp.array([0.0, 0.6, 1.2, 2.4])
    np.testing.assert_allclose(reward.velocity_term(v), v)  # the paper: v itself
    np.testing.assert_allclose(reward.velocity_term(v, 1.2, "cap"), [0.0, 0.6, 1.2, 1.2])
    np.testing.assert_allclose(reward.velocity_term(v, 1.2, "peak"), [0.0, 0.6, 1.2, 0.0])
    exp = reward.velocity_term(v, 1.2, "exp")
    np.testing.assert_allclose(exp[2], 1.2, rtol=1e-6)
    np.testing.assert_allclose(exp[1], 1.2 * math.exp(-1.0), rtol=1e-5)
    assert float(exp[3]) < float(exp[2])  # overshooting pays less than the target
    # The forward-velocity metric stays the measured velocity, not the shaped term.
    com, limits = 0.4181, np.full(12, 45.0)
    cfg = RewardConfig(velocity_target=1.2)
    _, m = reward.compute_reward(com, com, 2.4, np.zeros(12), limits, cfg)
    assert float(m["forward_velocity"]) == pytest.approx(2.4)
    assert float(m["reward/velocity"]) == pytest.approx(0.25 * 1.2)


def test_cog_aim_moves_the_term_not_the_metric():
    standing, limits, inch = 0.4181, np.full(12, 45.0), reward.INCH
    lower = RewardConfig(cog_aim_in=-0.1)
    # 0.1 in below the standing height: the aimed term is at its peak, the metric reads 0.1 in.
    _, m = reward.compute_reward(standing - 0.1 * inch, standing, 0.0, np.zeros(12), limits, lower)
    assert float(m["reward/cog"]) == pytest.approx(0.72, rel=1e-5)
    assert float(m["cog_dev_in"]) == pytest.approx(0.1, rel=1e-4)
    # At the standing height the aimed term pays exp(-0.1); the paper's pays its peak.
    _, m = reward.compute_reward(standing, standing, 0.0, np.zeros(12), limits, lower)
    assert float(m["reward/cog"]) == pytest.approx(0.72 * math.exp(-0.1), rel=1e-4)
    assert float(m["cog_dev_in"]) == 0.0
    _, paper = reward.compute_reward(standing, standing, 0.0, np.zeros(12), limits, RewardConfig())
    assert float(paper["reward/cog"]) == pytest.approx(0.72, rel=1e-6)
    # Signed: 0.1 in above the standing height is 0.2 in from the aim.
    _, m = reward.compute_reward(standing + 0.1 * inch, standing, 0.0, np.zeros(12), limits, lower)
    assert float(m["reward/cog"]) == pytest.approx(0.72 * math.exp(-0.2), rel=1e-4)


@pytest.mark.parametrize(
    "bad",
    [
        {"cog_aim_in": 1.5},
        {"cog_aim_in": float("nan")},
        {"heading_weight": -1.0},
        {"velocity_target": -0.5},
        {"velocity_kernel": "gauss"},
        {"termination_penalty": -2.0},
        {"torque_headroom_weight": -1.0},
        {"torque_headroom_fraction": 1.0},
    ],
)
def test_reward_config_rejects_bad_values(bad):
    with pytest.raises(ValueError):
        RewardConfig(**bad)


@pytest.mark.parametrize(
    "bad",
    [
        {"obs_extras": ("gait_clock",)},
        {"obs_extras": ("last_action", "last_action")},
        {"action_latency_max": -1},
        {"push_velocity": -0.1},
        {"push_interval_s": 0.0},
    ],
)
def test_env_config_rejects_bad_options(bad):
    with pytest.raises(ValueError):
        EnvConfig(**bad)


def test_obs_extras_come_in_layout_order():
    cfg = EnvConfig(obs_extras=("foot_contacts", "projected_gravity"))
    assert cfg.ordered_obs_extras == ("projected_gravity", "foot_contacts")
