"""``SpotEnv`` behind Brax's ``Env`` interface, so ``brax.training.agents.ppo.train`` trains it.

Brax adds its own wrappers (vmap, episode length, auto-reset), so this adapter steps with
``SpotEnv.transition`` (no auto-reset inside) and reports ``done`` = fall or our own time limit,
with ``info['truncation']`` set (Brax's ``EpisodeWrapper`` overwrites it with its own time limit).

Brax's ``AutoResetWrapper`` resets an environment to the state it had after its first reset, so
under Brax each environment keeps the physics it drew at the start of the run (Brax's usual domain
randomization) instead of re-drawing at every reset as ``SpotEnv.step`` does. The PRNG key lives in
``info['key']`` rather than in the restored physics state, so sensor noise stays fresh across
resets.

Brax 0.14.2's PPO calls ``jax.device_put_replicated``, which jax 0.10 turned into an error and
jax 0.11 removed. Constructing a ``BraxSpotEnv`` calls ``ensure_brax_compat()``, which installs a
stand-in with the same meaning only where the attribute is missing.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
from brax.envs import base as brax_base

from quadjax.env.config import EnvConfig
from quadjax.env.spot import EnvState, SpotEnv

BRAX_PMAP_AXIS = "i"
"""The axis name of Brax PPO's ``pmap`` (``_PMAP_AXIS_NAME`` in ``brax/training/agents/ppo``)."""


def device_put_replicated(x: Any, devices: list[Any], axis_name: str = BRAX_PMAP_AXIS) -> Any:
    """``x`` (a pytree) with a new leading axis of ``len(devices)``, one copy on each device.

    The copies come out of an identity ``pmap`` over ``axis_name``, so they carry exactly the
    sharding that Brax's pmapped epoch returns; a plainly ``device_put`` array would differ (in the
    mesh axis name) and make that epoch compile a second time on its second call.
    """
    n = len(devices)
    stacked = jax.tree.map(lambda v: jnp.broadcast_to(jnp.asarray(v), (n, *jnp.shape(v))), x)
    copy = jax.pmap(lambda t: jax.tree.map(jnp.copy, t), axis_name=axis_name, devices=devices)
    return copy(stacked)


def ensure_brax_compat() -> bool:
    """Give jax back ``device_put_replicated`` if this jax lacks it; True if installed here."""
    try:
        jax.device_put_replicated  # noqa: B018  (raises AttributeError where removed)
        return False
    except AttributeError:
        jax.device_put_replicated = device_put_replicated
        return True


class BraxSpotEnv(brax_base.Env):
    """Brax ``Env`` over one Spot environment; ``pipeline_state`` is the ``EnvState``."""

    def __init__(
        self,
        config: EnvConfig | None = None,
        model_path: Path | str | None = None,
        env: SpotEnv | None = None,
    ):
        ensure_brax_compat()
        self.env = env if env is not None else SpotEnv(config, model_path)

    def _wrap(self, inner: EnvState, info: dict) -> brax_base.State:
        done = ((inner.terminated + inner.truncated) > 0).astype(inner.reward.dtype)
        return brax_base.State(
            pipeline_state=inner,
            obs=inner.obs,
            reward=inner.reward,
            done=done,
            metrics=dict(inner.metrics),
            info={**info, "truncation": inner.truncated, "key": inner.key},
        )

    def reset(self, rng: jax.Array) -> brax_base.State:
        """Brax state of a fresh episode (new physics drawn from ``rng``)."""
        return self._wrap(self.env.reset(rng), {})

    def step(self, state: brax_base.State, action: jax.Array) -> brax_base.State:
        """One control step, no reset; Brax's wrappers handle episode ends."""
        inner = state.pipeline_state.replace(key=state.info["key"])
        return self._wrap(self.env.transition(inner, action), state.info)

    def set_command(self, state: brax_base.State, command: jax.Array) -> brax_base.State:
        """``state`` acting on the velocity command [3] (v_x, v_y m/s, ω_z rad/s) from now on
        (``SpotEnv.set_command``; needs ``command.enabled``)."""
        inner = self.env.set_command(state.pipeline_state, command)
        return state.replace(pipeline_state=inner, obs=inner.obs)

    @property
    def observation_size(self) -> int:
        return self.env.observation_size

    @property
    def action_size(self) -> int:
        return self.env.action_size

    @property
    def backend(self) -> str:
        return "mjx"

    @property
    def dt(self) -> float:
        """Control period, s."""
        return self.env.config.ctrl_dt
