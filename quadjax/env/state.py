"""The state of one ``quadjax.env.spot.SpotEnv`` environment (``EnvState``) and a cached
episode start (``Start``): everything that changes lives here, the env itself holds only static
things."""

from __future__ import annotations

from typing import NamedTuple

import jax
from flax import struct
from mujoco import mjx

from quadjax.env import randomize


@struct.dataclass
class EnvState:
    """State of one environment (leading batch axes when vmapped)."""

    data: mjx.Data
    """Physics state (after ``step``: forwarded, so derived fields match ``qpos`` / ``qvel``)."""
    obs: jax.Array
    """[obs_size] observation to act on next (after any auto-reset); 48 without extras."""
    next_obs: jax.Array
    """[obs_size] true successor observation of the last transition (before auto-reset)."""
    reward: jax.Array
    """[] reward of the last transition."""
    terminated: jax.Array
    """[] float 1.0 if the last transition ended in a fall."""
    truncated: jax.Array
    """[] float 1.0 if the last transition hit the time limit without a fall."""
    metrics: dict[str, jax.Array]
    """Per-step values of ``SpotEnv.metric_names`` (``METRIC_NAMES`` plus enabled shaping)."""
    step: jax.Array
    """[] int32, control steps since the episode's reset."""
    params: randomize.DomainParams
    """This episode's randomized physics."""
    key: jax.Array
    """PRNG key for this environment's future draws."""
    action_history: jax.Array
    """[H, 12] the policy's last H actions, newest first (H = ``SpotEnv.history_len``: at least
    1, ``action_latency_max`` and 3 with the ``earlier_actions`` extra; zeros after a reset): row 0
    is the previous action."""
    latency: jax.Array
    """[] int32 this episode's action latency, control steps."""
    start: Start | None = None
    """``reset_mode="cached"``: the start the next episode of this environment begins from."""
    command: jax.Array | None = None
    """[3] velocity command (v_x, v_y, ω_z) the next action answers, with commands on
    (``quadjax.env.command``); None otherwise."""


class Start(NamedTuple):
    """A drawn and forwarded episode start (``reset_mode="cached"``)."""

    qpos: jax.Array
    qvel: jax.Array
    obs: jax.Array
    params: randomize.DomainParams
