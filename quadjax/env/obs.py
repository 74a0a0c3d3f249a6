"""The 48-D observation: its layout table (the single source of truth) and pure builders.

The table ``OBS_LAYOUT`` fixes order, sizes and sources; ``docs/env.md`` embeds its rendering
(``layout_markdown()``) and a test keeps the two equal. The builders take plain arrays, so the MJX
env and plain-MuJoCo evaluation (``mujoco.MjData`` has the same field names) share them.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from quadjax.model.spot import LEG_NAMES, SpotIndex

Array = jax.Array | np.ndarray


class ObsField(NamedTuple):
    name: str
    size: int
    units: str
    source: str


OBS_LAYOUT: tuple[ObsField, ...] = (
    ObsField("joint_pos", 12, "rad", "leg joint angles `qpos`, joint order"),
    ObsField("joint_vel", 12, "rad/s", "leg joint velocities `qvel`, joint order"),
    ObsField("joint_torque", 12, "N·m", "actuator forces `actuator_force`, joint order"),
    ObsField("orientation", 4, "1", "`orientation` sensor: IMU quaternion (w, x, y, z), world"),
    ObsField("gyro", 3, "rad/s", "`gyro` sensor, IMU frame; + N(0, σ²) noise in training"),
    ObsField("accelerometer", 3, "m/s²", "`accelerometer` sensor, IMU frame (reads +g at rest)"),
    ObsField("linvel_xy", 2, "m/s", "`local_linvel` sensor x, y: IMU velocity, IMU frame"),
)
"""Observation fields in order. Joint order is ``quadjax.model.spot.JOINT_NAMES``."""


def _slices(layout: tuple[ObsField, ...]) -> dict[str, slice]:
    out, start = {}, 0
    for field in layout:
        out[field.name] = slice(start, start + field.size)
        start += field.size
    return out


OBS_SLICES: dict[str, slice] = _slices(OBS_LAYOUT)
"""Field name → slice into the observation vector."""
OBS_SIZE: int = sum(field.size for field in OBS_LAYOUT)
"""48."""


def observation(
    joint_pos: Array,
    joint_vel: Array,
    joint_torque: Array,
    orientation: Array,
    gyro: Array,
    accelerometer: Array,
    linvel_xy: Array,
) -> jax.Array:
    """Concatenate the fields of ``OBS_LAYOUT`` (each [..., size]) into [..., 48]."""
    parts = (joint_pos, joint_vel, joint_torque, orientation, gyro, accelerometer, linvel_xy)
    for field, part in zip(OBS_LAYOUT, parts, strict=True):
        if np.shape(part)[-1] != field.size:
            raise ValueError(f"{field.name}: expected size {field.size}, got {np.shape(part)}")
    return jnp.concatenate([jnp.asarray(p) for p in parts], axis=-1)


def observation_from_arrays(
    qpos: Array, qvel: Array, actuator_force: Array, sensordata: Array, index: SpotIndex
) -> jax.Array:
    """The noise-free observation from raw simulator arrays of one environment.

    Args:
      qpos: [nq]; qvel: [nv]; actuator_force: [nu], N·m; sensordata: [nsensordata].
      index: the model's index tables.

    Returns:
      [48] observation laid out as ``OBS_LAYOUT``.
    """
    sensor = index.sensor_slices
    return observation(
        joint_pos=qpos[index.qpos_adr],
        joint_vel=qvel[index.dof_adr],
        joint_torque=actuator_force[index.actuator_ids],
        orientation=sensordata[sensor["orientation"]],
        gyro=sensordata[sensor["gyro"]],
        accelerometer=sensordata[sensor["accelerometer"]],
        linvel_xy=sensordata[sensor["local_linvel"]][:2],
    )


def observation_from_data(data, index: SpotIndex) -> jax.Array:
    """``observation_from_arrays`` of an ``mjx.Data`` or ``mujoco.MjData``."""
    return observation_from_arrays(
        data.qpos, data.qvel, data.actuator_force, data.sensordata, index
    )


EARLIER_ACTIONS = 2
"""Actions before the last one that the ``earlier_actions`` extra shows."""


EXTRA_LAYOUT: tuple[ObsField, ...] = (
    ObsField("projected_gravity", 3, "1", "gravity direction, base frame, from `orientation`"),
    ObsField("last_action", 12, "1", "the policy's previous action in [−1, 1] (0 after reset)"),
    ObsField("foot_contacts", 4, "1", "1 where a foot's touch sensor reads > 0 (fl, fr, hl, hr)"),
    ObsField(
        "earlier_actions",
        12 * EARLIER_ACTIONS,
        "1",
        "the policy's two actions before `last_action`, newer "
        "first (0 after reset): with it, every action a latency of ≤ 3 steps holds back",
    ),
)
"""Optional fields (``EnvConfig.obs_extras``), appended after the 48 in this order."""

_EXTRA_SIZES = {field.name: field.size for field in EXTRA_LAYOUT}

COMMAND_FIELD = ObsField(
    "command", 3, "m/s, m/s, rad/s", "velocity command (v_x, v_y, ω_z), heading frame; last, "
    "with `env.command.enabled` (docs/joystick.md)"
)  # fmt: skip
"""The joystick task's command, appended after everything else (``quadjax.env.command``)."""


def observation_size(extras: tuple[str, ...] = ()) -> int:
    """Observation length with the given extras: 48 + their sizes."""
    return OBS_SIZE + sum(_EXTRA_SIZES[name] for name in extras)


def observation_extras(
    sensordata: Array, actions: Array, index: SpotIndex, extras: tuple[str, ...]
) -> jax.Array:
    """The extras of one environment, concatenated in ``EXTRA_LAYOUT`` order: [k].

    ``sensordata``: [nsensordata]; ``actions``: [H, 12] the policy's latest actions, newest first
    (H ≥ 1, ≥ 1 + ``EARLIER_ACTIONS`` with ``earlier_actions``); ``extras``: names in layout order
    (``EnvConfig.ordered_obs_extras``).
    """
    from quadjax.env.reward import projected_gravity  # reward imports nothing from here

    sensor = index.sensor_slices
    parts = []
    for name in extras:
        if name == "projected_gravity":
            parts.append(projected_gravity(sensordata[sensor["orientation"]]))
        elif name == "last_action":
            parts.append(jnp.asarray(actions[0]))
        elif name == "earlier_actions":
            parts.append(jnp.asarray(actions[1 : 1 + EARLIER_ACTIONS]).reshape(-1))
        elif name == "foot_contacts":
            touch = jnp.stack([sensordata[sensor[f"{leg}_contact"]][0] for leg in LEG_NAMES])
            parts.append((touch > 0).astype(jnp.float32))
        else:
            raise ValueError(f"unknown observation extra {name!r}")
    return jnp.concatenate(parts, axis=-1) if parts else jnp.zeros((0,), jnp.float32)


def add_gyro_noise(obs: Array, key: jax.Array, std: float) -> jax.Array:
    """Add N(0, std²) rad/s to the gyro slice of ``obs`` [..., 48]; identity for std = 0."""
    obs = jnp.asarray(obs)
    if std == 0.0:
        return obs
    gyro = OBS_SLICES["gyro"]
    noise = std * jax.random.normal(key, obs.shape[:-1] + (gyro.stop - gyro.start,), obs.dtype)
    return obs.at[..., gyro].add(noise)


def layout_markdown() -> str:
    """The observation table as Markdown (embedded verbatim in ``docs/env.md``)."""
    rows = ["| index | name | size | units | source |", "|---|---|---|---|---|"]
    for field in OBS_LAYOUT:
        s = OBS_SLICES[field.name]
        rows.append(
            f"| {s.start}–{s.stop - 1} | `{field.name}` | {field.size} | {field.units} "
            f"| {field.source} |"
        )
    return "\n".join(rows)
