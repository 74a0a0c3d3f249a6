"""Velocity commands (the joystick task): drawing them, the base velocity they are tracked against,
and the two tracking reward terms. Pure functions of plain arrays, so the MJX env and the
plain-MuJoCo evaluation share them (docs/joystick.md).

A command is ``[3]`` = (v_x m/s, v_y m/s, ω_z rad/s): v_x forward and v_y left in the base's
heading frame (world frame turned by the base's yaw, so level), ω_z the yaw rate about world z.

    tracking_lin_vel = exp(−‖v_cmd,xy − v_xy‖² / σ_lin)
    tracking_ang_vel = exp(−(ω_cmd − ω_z)² / σ_ang)
    tracking_progress = min(v_xy·ĉ_xy, ‖c_xy‖) + min(ω_z·sgn ω_cmd, |ω_cmd|)   (weight 0: off)
    tracking_standing = [c = 0] · (‖v_xy‖ + |ω_z|)          (a penalty, weight −w; 0: off)
    tracking_pose = [c = 0] · Σ_j |q_j − q_home,j|           (a penalty, weight −w; 0: off)
    tracking_still = [c = 0] · Σ_j |q̇_j|                     (a penalty, weight −w; 0: off)
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from quadjax.env import reward
from quadjax.env.config import CommandConfig

Array = jax.Array | np.ndarray

TERMS: tuple[str, ...] = (
    "tracking_lin_vel",
    "tracking_ang_vel",
    "tracking_progress",
    "tracking_standing",
    "tracking_pose",
    "tracking_still",
)
"""Tracking term names (logged as ``reward/<term>``, weighted)."""
ERROR_METRICS: tuple[str, ...] = ("tracking_lin_vel_error", "tracking_ang_vel_error")
"""Per-step tracking errors, logged unweighted: ‖v_cmd,xy − v_xy‖ m/s and |ω_cmd − ω_z| rad/s."""
COMMAND_SIZE = 3


def sample(key: jax.Array, config: CommandConfig) -> jax.Array:
    """[3] a command ~ U(ranges); zero with probability ``zero_share``, a turn in place
    (v_x = v_y = 0) with probability ``turn_share`` and a command along one axis (chosen
    uniformly, the other two 0) with probability ``axis_share``, all decided by one uniform
    number (in that order)."""
    key_zero, key_value = jax.random.split(key)
    low = jnp.asarray([config.vx_range[0], config.vy_range[0], config.wz_range[0]], jnp.float32)
    high = jnp.asarray([config.vx_range[1], config.vy_range[1], config.wz_range[1]], jnp.float32)
    u = jax.random.uniform(key_zero, ())
    keep = jnp.ones(COMMAND_SIZE)  # which components a draw keeps; the narrowest share wins
    if config.axis_share:  # its own key only when on, so the draws without it are unchanged
        key_value, key_axis = jax.random.split(key_value)
        axis = jax.random.randint(key_axis, (), 0, COMMAND_SIZE)
        along = u < config.zero_share + config.turn_share + config.axis_share
        keep = jnp.where(along, jax.nn.one_hot(axis, COMMAND_SIZE), keep)
    value = jax.random.uniform(key_value, (COMMAND_SIZE,), minval=low, maxval=high)
    if config.turn_share:  # below zero_share the zero command wins anyway
        turn = u < config.zero_share + config.turn_share
        keep = jnp.where(turn, jnp.asarray([0.0, 0.0, 1.0]), keep)
    return jnp.where(u < config.zero_share, 0.0, value * keep)


def resample(
    command: jax.Array, step: jax.Array, key: jax.Array, config: CommandConfig, every: int
) -> jax.Array:
    """[3] a fresh draw when ``step`` (control steps since reset, after this step) is a positive
    multiple of ``every``; ``command`` otherwise (and always when ``every`` is 0)."""
    if not every:
        return command
    due = (step > 0) & (step % every == 0)
    return jnp.where(due, sample(key, config), command)


def heading_velocity(
    base_quat: Array, linear_velocity: Array, angular_velocity: Array
) -> tuple[jax.Array, jax.Array]:
    """``(v_xy [..., 2] m/s in the heading frame, ω_z [...] rad/s about world z)``.

    ``base_quat`` [..., 4] (w, x, y, z); ``linear_velocity`` [..., 3] world frame (MuJoCo's
    free-joint ``qvel[0:3]``); ``angular_velocity`` [..., 3] body frame (``qvel[3:6]``).
    """
    q = jnp.asarray(base_quat)
    q = q / jnp.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    psi = reward.yaw(q)
    v = jnp.asarray(linear_velocity)
    c, s = jnp.cos(psi), jnp.sin(psi)
    v_xy = jnp.stack([c * v[..., 0] + s * v[..., 1], -s * v[..., 0] + c * v[..., 1]], axis=-1)
    om = jnp.asarray(angular_velocity)
    # World z of R(q) ω: the third row of R(q) dotted with the body-frame rate.
    wz = (2 * (x * z - w * y) * om[..., 0] + 2 * (y * z + w * x) * om[..., 1]
          + (1 - 2 * (x * x + y * y)) * om[..., 2])  # fmt: skip
    return v_xy, wz


def tracking_terms(
    command: Array,
    velocity_xy: Array,
    yaw_rate: Array,
    config: CommandConfig,
    joint_offset: Array | None = None,
    joint_velocity: Array | None = None,
) -> dict[str, jax.Array]:
    """The unweighted tracking terms and their errors (``TERMS`` + ``ERROR_METRICS``).

    ``command`` [..., 3]; ``velocity_xy`` [..., 2] heading frame, m/s; ``yaw_rate`` [...] rad/s;
    ``joint_offset`` [..., J] the joint angles minus the home pose's, rad (None: the pose term
    is 0); ``joint_velocity`` [..., J] the joint velocities, rad/s (None: the still term is 0).
    """
    command, velocity_xy, yaw_rate = (jnp.asarray(a) for a in (command, velocity_xy, yaw_rate))
    lin_err2 = jnp.sum(jnp.square(command[..., :2] - velocity_xy), axis=-1)
    ang_err = command[..., 2] - yaw_rate
    return {
        "tracking_lin_vel": jnp.exp(-lin_err2 / config.linear_sigma),
        "tracking_ang_vel": jnp.exp(-jnp.square(ang_err) / config.angular_sigma),
        "tracking_progress": progress(command, velocity_xy, yaw_rate),
        "tracking_standing": standing(command, velocity_xy, yaw_rate),
        "tracking_pose": pose(command, joint_offset),
        "tracking_still": still(command, joint_velocity),
        "tracking_lin_vel_error": jnp.sqrt(lin_err2),
        "tracking_ang_vel_error": jnp.abs(ang_err),
    }


def progress(command: Array, velocity_xy: Array, yaw_rate: Array) -> jax.Array:
    """[...] min(v_xy·ĉ_xy, ‖c_xy‖) + min(ω_z·sgn ω_cmd, |ω_cmd|): the velocity along the
    command (m/s, plus rad/s for the yaw part), capped at the commanded speed; each part is 0
    where its command is 0. Arguments as ``tracking_terms``."""
    command = jnp.asarray(command)
    speed = jnp.linalg.norm(command[..., :2], axis=-1)
    along = jnp.sum(jnp.asarray(velocity_xy) * command[..., :2], axis=-1) / jnp.maximum(speed, 1e-6)
    turn = jnp.asarray(yaw_rate) * jnp.sign(command[..., 2])
    return jnp.minimum(along, speed) + jnp.minimum(turn, jnp.abs(command[..., 2]))


def told_to_stand(command: Array) -> jax.Array:
    """[...] bool: the command [..., 3] is zero (the steps the standing terms pay on)."""
    return jnp.all(jnp.asarray(command) == 0.0, axis=-1)


def standing(command: Array, velocity_xy: Array, yaw_rate: Array) -> jax.Array:
    """[...] ‖v_xy‖ + |ω_z| (m/s plus rad/s) where the command is zero, else 0: the base's speed
    while it is told to stand. Linear, so the slow drift the tracking kernels barely see (0.06 m/s
    costs exp(−0.06²/σ) ≈ 0.99 of the term) is paid for. Arguments as ``tracking_terms``."""
    still = told_to_stand(command)
    speed = jnp.linalg.norm(jnp.asarray(velocity_xy), axis=-1) + jnp.abs(jnp.asarray(yaw_rate))
    return jnp.where(still, speed, 0.0)


def _told_to_stand_l1(command: Array, values: Array | None) -> jax.Array:
    """[...] Σ_j |values_j| where the command is zero, else 0 (0 everywhere for None)."""
    stand = told_to_stand(command)
    if values is None:
        return jnp.zeros(stand.shape, jnp.float32)
    return jnp.where(stand, jnp.sum(jnp.abs(jnp.asarray(values)), axis=-1), 0.0)


def pose(command: Array, joint_offset: Array | None) -> jax.Array:
    """[...] Σ_j |q_j − q_home,j| (rad) where the command is zero, else 0: how far the legs are
    from the home pose while the robot is told to stand, so that it stands on it instead of
    stepping in place (0 everywhere when ``joint_offset`` is None)."""
    return _told_to_stand_l1(command, joint_offset)


def still(command: Array, joint_velocity: Array | None) -> jax.Array:
    """[...] Σ_j |q̇_j| (rad/s) where the command is zero, else 0: how fast the legs move while
    the robot is told to stand, so that it stops stepping without being held to one pose (0
    everywhere when ``joint_velocity`` is None)."""
    return _told_to_stand_l1(command, joint_velocity)


def tracking_reward(
    command: Array,
    velocity_xy: Array,
    yaw_rate: Array,
    config: CommandConfig,
    joint_offset: Array | None = None,
    joint_velocity: Array | None = None,
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """Σ weight · term over ``TERMS`` and the metrics: ``reward/<term>`` (weighted) and the
    unweighted ``ERROR_METRICS``. Arguments as ``tracking_terms``."""
    terms = tracking_terms(command, velocity_xy, yaw_rate, config, joint_offset, joint_velocity)
    total, contributions = reward.combine({name: terms[name] for name in TERMS}, config.weights)
    metrics = {f"reward/{name}": value for name, value in contributions.items()}
    metrics.update({name: terms[name] for name in ERROR_METRICS})
    return total, metrics
