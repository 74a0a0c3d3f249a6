"""Gait metrics on hand-made trajectories: drifts, ground speed, stride CoG, COM v_z, foot slip."""

import numpy as np
import pytest

from quadjax.deploy import evaluate as ev
from quadjax.deploy import gait
from quadjax.env.reward import INCH

DT = 0.02


def quat_z(angle: float, tilt_x: float = 0.0) -> np.ndarray:
    """(w, x, y, z) of a rotation by ``angle`` about world z after ``tilt_x`` about x."""
    qz = np.array([np.cos(angle / 2), 0.0, 0.0, np.sin(angle / 2)])
    qx = np.array([np.cos(tilt_x / 2), np.sin(tilt_x / 2), 0.0, 0.0])
    w1, x1, y1, z1 = qz
    w2, x2, y2, z2 = qx
    return np.array([
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
        w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
    ])  # fmt: skip


def trace_of(steps, pos=None, yaw=None, vel=None, height=None, foot_speed=None, foot_force=None):
    """A Trace of ``steps`` control steps from functions of the step number k = 1 … steps."""
    trace = ev.Trace()
    for k in range(1, steps + 1):
        info = {
            "com_height_m": height(k) if height else 0.5,
            "cog_dev_in": 0.0,
            "cog_offset_in": 0.0,
            "forward_velocity": vel(k)[0] if vel else 0.0,
            "abs_torque_nm": np.zeros(12),
            "torque_limit_nm": np.full(12, 45.0),
            "base_pos_m": np.array([*(pos(k) if pos else (0.0, 0.0)), 0.45]),
            "base_quat": quat_z(yaw(k) if yaw else 0.0),
            "base_vel_m_s": np.array([*(vel(k) if vel else (0.0, 0.0)), 0.0]),
            "foot_force_n": foot_force(k) if foot_force else np.full(4, 80.0),
            "foot_speed_m_s": foot_speed(k) if foot_speed else np.zeros(4),
        }
        trace.add(reward=0.0, info=info)
    return trace


def test_yaw_of_quaternions_ignores_tilt():
    for angle in (0.0, 0.3, -2.0, 3.0):
        assert gait.yaw(quat_z(angle)) == pytest.approx(angle)
        assert gait.yaw(quat_z(angle, tilt_x=0.4)) == pytest.approx(angle)
    np.testing.assert_allclose(gait.yaw(np.stack([quat_z(0.1), quat_z(-0.2)])), [0.1, -0.2])


def test_heading_drift_unwraps_and_keeps_the_sign():
    turn = np.radians(np.linspace(10.0, 410.0, 401))  # a full circle and 40° more, to the left
    wrapped = np.angle(np.exp(1j * turn))
    assert gait.heading_drift_deg(wrapped) == pytest.approx(400.0)
    assert gait.heading_drift_deg(-wrapped) == pytest.approx(-400.0)
    assert gait.heading_drift_deg([0.5]) == 0.0


def test_a_curving_trace_gives_its_heading_and_lateral_drift():
    # Start at (1, 2) facing 10°; end at step 150 facing −30° and 3 m to the right (−y).
    steps = 150
    m = ev.episode_metrics(
        trace_of(steps, pos=lambda k: (1.0 + 0.02 * k, 2.0 - 3.0 * k / steps),
                 yaw=lambda k: np.radians(10.0 - 40.0 * k / steps)),
        start_x_m=1.0, fell=False, ctrl_dt=DT, start_y_m=2.0, start_yaw_rad=np.radians(10.0),
    )  # fmt: skip
    assert m["heading_drift_deg"] == pytest.approx(-40.0)
    assert m["lateral_drift_m"] == pytest.approx(-3.0)
    assert m["distance_m"] == pytest.approx(0.02 * steps)


def test_a_straight_constant_velocity_trace_has_no_drift_and_its_speed():
    # 0.6 m/s forward and 0.8 m/s sideways, facing a constant 0.3 rad: 1 m/s over the ground,
    # no heading drift. The lateral drift is the sideways travel.
    steps, heading = 200, 0.3
    trace = trace_of(steps, pos=lambda k: (0.6 * k * DT, 0.8 * k * DT),
                     yaw=lambda k: heading, vel=lambda k: (0.6, 0.8))  # fmt: skip
    m = ev.episode_metrics(trace, 0.0, False, DT, start_yaw_rad=heading)
    assert m["ground_speed"] == pytest.approx(1.0)
    assert m["forward_velocity"] == pytest.approx(0.6)
    assert m["heading_drift_deg"] == pytest.approx(0.0, abs=1e-9)
    assert m["lateral_drift_m"] == pytest.approx(0.8 * steps * DT)
    straight = trace_of(steps, pos=lambda k: (1.2 * k * DT, 0.0), vel=lambda k: (1.2, 0.0))
    m = ev.episode_metrics(straight, 0.0, False, DT)
    assert m["lateral_drift_m"] == 0.0 and m["heading_drift_deg"] == 0.0
    assert m["ground_speed"] == pytest.approx(1.2)


def test_ground_speed_counts_only_settled_samples():
    # 5 m/s during the 2 s settle (steps 1 … 100), then 1 m/s.
    trace = trace_of(150, vel=lambda k: (5.0, 0.0) if k <= 100 else (0.0, -1.0))
    m = ev.episode_metrics(trace, 0.0, False, DT)
    assert m["ground_speed"] == pytest.approx(1.0)
    assert ev.episode_metrics(trace_of(100), 0.0, False, DT)["ground_speed"] is None


def test_cog_peak_to_peak_per_stride_against_the_whole_episode():
    # After the settle, window j (1 s = 50 samples) holds 0.40 + 0.01·j + 0.005·sin(2π·2.5 Hz·t):
    # the sine's samples reach ±1 exactly (period = 20 samples), so each window spans 0.01 m,
    # while the episode's ptp adds the steps between windows.
    steps, windows = 100 + 3 * 50 + 20, 3  # a trailing partial window of 20 samples is dropped

    def height(k):
        t, j = k * DT, (k - 101) // 50
        return 0.40 + 0.01 * max(j, 0) + 0.005 * np.sin(2 * np.pi * 2.5 * t)

    m = ev.episode_metrics(trace_of(steps, height=height), 0.0, False, DT)
    assert m["cog_osc_stride_in"] == pytest.approx(0.01 / INCH)
    assert m["cog_osc_in"] == pytest.approx((0.01 + 0.01 * windows) / INCH)
    short = trace_of(100 + 49, height=height)  # no whole window after the settle
    assert ev.episode_metrics(short, 0.0, False, DT)["cog_osc_stride_in"] is None


def test_com_vertical_velocity_rms():
    n, amp, omega = 501, 0.01, 2 * np.pi * 2.5  # 500 differences: 25 periods of 2.5 Hz
    heights = 0.4 + amp * np.sin(omega * DT * np.arange(n))
    # Backward differences of a sampled sine: 2A·sin(ωΔt/2)/Δt · cos(…), RMS over whole periods.
    exact = 2 * amp * np.sin(omega * DT / 2) / DT / np.sqrt(2)
    assert gait.com_vz_rms(heights, DT) == pytest.approx(exact, rel=1e-9)
    assert gait.com_vz_rms(heights, DT) == pytest.approx(amp * omega / np.sqrt(2), rel=0.02)
    assert gait.com_vz_rms(0.4 - 0.3 * DT * np.arange(50), DT) == pytest.approx(0.3)
    assert gait.com_vz_rms(np.array([0.4]), DT) is None


def test_foot_slip_averages_the_feet_in_contact():
    speed = np.array([[0.1, 0.2, 3.0, 0.4], [0.3, 5.0, 0.5, 0.1]])
    force = np.array([[80.0, 60.0, 0.0, 40.0], [50.0, 4.0, 70.0, 6.0]])  # ≤ 5 N: in the air
    assert gait.foot_slip(speed, force) == pytest.approx(np.mean([0.1, 0.2, 0.4, 0.3, 0.5, 0.1]))
    assert gait.foot_slip(speed, np.zeros_like(force)) is None
    # In an episode: only settled samples count.
    trace = trace_of(150, foot_speed=lambda k: np.full(4, 1.0 if k <= 100 else 0.05))
    assert ev.episode_metrics(trace, 0.0, False, DT)["foot_slip"] == pytest.approx(0.05)


def test_a_fallen_episode_reports_what_was_simulated():
    def height(k):
        return 0.40 if k <= 120 else 0.40 - 0.01 * (k - 120)  # sinks from t = 2.4 s until 3 s

    m = ev.episode_metrics(trace_of(150, height=height), 0.0, True, DT)
    assert m["fell"] is True
    assert m["cog_osc_in"] == pytest.approx(0.30 / INCH)
    assert m["com_vz_rms"] == pytest.approx(np.sqrt(30 / 49) * 0.5)  # 30 of 49 diffs at 0.5 m/s
    walked = ev.episode_metrics(trace_of(150), 0.0, False, DT)
    s = ev.summarize([m, walked])
    assert s["cog_osc_in"] == 0.0 and s["cog_osc_in_fallen"] == pytest.approx(0.30 / INCH)
    assert s["cog_std_in_fallen"] == pytest.approx(m["cog_std_in"])
    # 50 settled samples: one whole 1 s window, holding the whole sinking.
    assert s["cog_osc_stride_in_fallen"] == pytest.approx(0.30 / INCH)
