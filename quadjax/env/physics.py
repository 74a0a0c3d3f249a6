"""The physics pieces of a control step of ``quadjax.env.spot.SpotEnv``, as pure functions: the
state a transition is read from (``Snapshot``), the swap of ended episodes for fresh ones
(``restart``), the integration half of ``mjx.step`` (``integrate``) and the random base kick of the
push option (``push_kick``).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from mujoco import mjx

from quadjax.env import randomize

STATE_FIELDS = ("time", "qpos", "qvel", "act", "ctrl", "qacc_warmstart")
"""The ``mjx.Data`` fields a forward pass reads (it recomputes all others); an auto-reset swaps
only these, then forwards."""


class Snapshot(NamedTuple):
    """What a transition's reward, flags and successor observation are computed from."""

    qpos: jax.Array
    qvel: jax.Array
    actuator_force: jax.Array
    sensordata: jax.Array
    com_height: jax.Array
    finite: jax.Array
    terminated: jax.Array
    truncated: jax.Array


def restart(
    done: jax.Array,
    new_data: mjx.Data,
    new_params: randomize.DomainParams,
    data: mjx.Data,
    params: randomize.DomainParams,
) -> tuple[mjx.Data, randomize.DomainParams]:
    """``(data, params)`` with the new episode's state fields and physics where ``done``."""
    pick = lambda new, old: jnp.where(done, new, old)
    data = data.replace(**{f: pick(getattr(new_data, f), getattr(data, f)) for f in STATE_FIELDS})
    return data, jax.tree.map(pick, new_params, params)


def integrate(model: mjx.Model, data: mjx.Data) -> mjx.Data:
    """The integration half of ``mjx.step`` (``data`` must be forwarded)."""
    integrator = model.opt.integrator
    if integrator == mjx.IntegratorType.EULER:
        return mjx.euler(model, data)
    if integrator == mjx.IntegratorType.IMPLICITFAST:
        return mjx.implicit(model, data)
    if integrator == mjx.IntegratorType.RK4:
        return mjx.rungekutta4(model, data)
    raise ValueError(f"integrator {integrator} is not supported (euler, implicitfast or rk4)")


def push_kick(
    qvel: jax.Array, step: jax.Array, key: jax.Array, max_speed: float, every: int, dof: int
) -> jax.Array:
    """``qvel`` [nv] with a horizontal kick ~ U[0, max_speed] m/s in a random direction added to
    the free joint's linear velocity (at ``dof``) when ``step`` (control steps since reset) is a
    positive multiple of ``every``; unchanged otherwise."""
    key_dir, key_mag = jax.random.split(key)
    angle = jax.random.uniform(key_dir, (), minval=0.0, maxval=2.0 * jnp.pi)
    speed = jax.random.uniform(key_mag, (), maxval=max_speed)
    on = (step > 0) & (step % every == 0)
    kick = jnp.where(on, speed, 0.0) * jnp.stack([jnp.cos(angle), jnp.sin(angle)])
    return qvel.at[dof : dof + 2].add(kick)
