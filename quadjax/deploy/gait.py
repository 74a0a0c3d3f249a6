"""Gait metrics of one episode: pure numpy functions of per-step traces (definitions and units in
``docs/deploy.md``).

Samples are taken after each control step, at t = k · ctrl_dt, k = 1 … steps; "settled" samples
are those with t > settle (``quadjax.deploy.evaluate.SETTLE_S``).
"""

from __future__ import annotations

import numpy as np

from quadjax.env.reward import INCH

STRIDE_WINDOW_S = 1.0
"""Length of the windows of the per-stride CoG peak-to-peak, s."""
CONTACT_FORCE_N = 5.0
"""A foot is in contact when its touch sensor reads more than this, N (standing load ≈ 78 N)."""


def yaw(quat_wxyz: np.ndarray) -> np.ndarray:
    """[...] heading (rotation about world z) of [..., 4] unit quaternions (w, x, y, z), rad."""
    w, x, y, z = np.moveaxis(np.asarray(quat_wxyz, np.float64), -1, 0)
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def heading_drift_deg(yaws_rad: np.ndarray) -> float:
    """Unwrapped yaw at the last sample − yaw at the first, degrees, signed (+ = turned left).

    ``yaws_rad`` [n ≥ 1] starts with the reset's yaw. Unwrapping follows the trace, so a full
    circle reads ±360 (the yaw changes by far less than π per 20 ms control step).
    """
    unwrapped = np.unwrap(np.asarray(yaws_rad, np.float64))
    return float(np.degrees(unwrapped[-1] - unwrapped[0]))


def settled(values: np.ndarray, ctrl_dt: float, settle_s: float) -> np.ndarray:
    """The samples [steps, ...] with t = k · ctrl_dt > ``settle_s`` (k = 1 … steps)."""
    values = np.asarray(values)
    times = ctrl_dt * np.arange(1, len(values) + 1)
    return values[times > settle_s + 1e-9]


def _mean(values: np.ndarray) -> float | None:
    return float(np.mean(values)) if np.size(values) else None


def ground_speed(base_vel_xy: np.ndarray) -> float | None:
    """Mean of |(v_x, v_y)| over the samples [n, 2] of the base's world velocity, m/s."""
    return _mean(np.hypot(*np.asarray(base_vel_xy, np.float64).T)) if len(base_vel_xy) else None


def cog_ptp_per_stride_in(heights_m: np.ndarray, ctrl_dt: float) -> float | None:
    """Mean over consecutive ``STRIDE_WINDOW_S`` windows of the COM height's max − min, inches.

    ``heights_m`` [n] are the settled samples; only whole windows count (a trailing partial window
    is dropped); None without a whole window.
    """
    per_window = max(1, round(STRIDE_WINDOW_S / ctrl_dt))
    windows = len(heights_m) // per_window
    if windows == 0:
        return None
    blocks = np.asarray(heights_m[: windows * per_window]).reshape(windows, per_window)
    return float(np.mean(np.ptp(blocks, axis=1))) / INCH


def com_vz_rms(heights_m: np.ndarray, ctrl_dt: float) -> float | None:
    """RMS of the COM's vertical velocity, m/s, from consecutive height samples [n] (backward
    differences over ``ctrl_dt``); None with fewer than two samples."""
    if len(heights_m) < 2:
        return None
    vz = np.diff(np.asarray(heights_m, np.float64)) / ctrl_dt
    return float(np.sqrt(np.mean(vz * vz)))


def foot_slip(foot_speed_m_s: np.ndarray, foot_force_n: np.ndarray) -> float | None:
    """Mean horizontal speed of the feet while in contact, m/s, over every (sample, foot) pair
    [n, 4] whose touch force exceeds ``CONTACT_FORCE_N``; None if no foot touched."""
    contact = np.asarray(foot_force_n) > CONTACT_FORCE_N
    return _mean(np.asarray(foot_speed_m_s)[contact])
