"""The paper's reward, one pure function per term, combined from the config's weight table.

    R_t = 0.72 · exp(−ΔCoG_t) + 0.25 · v_t − 0.11 · τ_t

ΔCoG_t: |whole-body COM height − nominal standing COM height|, in inches.
v_t:    forward velocity, m/s: the world-frame x velocity of the base (the direction the robot faces
        at reset), so turning away from the course costs reward.
τ_t:    joint-torque term over the 12 actuator forces: Σ|τ| / Σ τ_max (default) or Σ|τ| in N·m.

Beyond the paper, optional shaping penalties (``shaping_reward``; all off by default and in the
``paper`` preset): heading error (1 − cos yaw or |yaw|), lateral (squared or absolute) and
vertical base velocity, roll/pitch, action rate and a termination penalty, a torque-headroom penalty
(``torque_headroom_term``), a target speed for the velocity term (``velocity_target``), and an
aim for the CoG term off the standing height (``cog_aim_in``).

Every function takes plain arrays (numpy or JAX, unbatched or with leading batch axes), so the MJX
env and the plain-MuJoCo evaluation compute the same numbers with the same code.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from quadjax.env.config import CogPenalty, RewardConfig, TorqueTerm, VelocityKernel

Array = jax.Array | np.ndarray

INCH = 0.0254
"""Metres per inch."""

TERMS: tuple[str, ...] = ("cog", "velocity", "torque")
"""Reward term names; each is logged as ``reward/<term>`` (weighted contribution)."""


def cog_offset_in(com_height: Array | float, nominal_com_height: Array | float) -> Array | float:
    """Signed ΔCoG, inches: COM height − the standing COM height (+ = taller). Plain arithmetic,
    so host floats stay host floats (the plain-MuJoCo eval) and arrays stay arrays."""
    return (com_height - nominal_com_height) / INCH


def cog_deviation_in(com_height: Array, nominal_com_height: Array | float) -> jax.Array:
    """ΔCoG, inches. ``com_height``: [...] whole-body COM z, m; ``nominal_com_height``: m."""
    return jnp.abs(cog_offset_in(jnp.asarray(com_height), nominal_com_height))


def cog_term(deviation_in: Array, penalty: CogPenalty = "exp") -> jax.Array:
    """CoG term from ΔCoG in inches: exp(−Δ) (paper) or 1 − Δ² (quadratic ablation); 1 at Δ = 0."""
    deviation_in = jnp.asarray(deviation_in)
    if penalty == "exp":
        return jnp.exp(-deviation_in)
    if penalty == "quadratic":
        return 1.0 - jnp.square(deviation_in)
    raise ValueError(f"unknown cog penalty {penalty!r}")


def velocity_term(
    forward_velocity: Array, target: float = 0.0, kernel: VelocityKernel = "cap"
) -> jax.Array:
    """Velocity term, m/s. [...] → [...].

    ``target`` 0: the forward velocity itself (the paper). ``target`` v* > 0: ``cap`` min(v, v*);
    ``peak`` v* − |v − v*|; ``exp`` v* · exp(−(v − v*)² / (v*/2)²) (≈ 0.37 v* half a target away).
    """
    v = jnp.asarray(forward_velocity)
    if target <= 0:
        return v
    if kernel == "cap":
        return jnp.minimum(v, target)
    if kernel == "peak":
        return target - jnp.abs(v - target)
    if kernel == "exp":
        return target * jnp.exp(-jnp.square((v - target) / (0.5 * target)))
    raise ValueError(f"unknown velocity kernel {kernel!r}")


def torque_term(
    joint_torque: Array, torque_limits: Array, mode: TorqueTerm = "normalized"
) -> jax.Array:
    """Torque term from ``joint_torque`` [..., 12] N·m and ``torque_limits`` [12] N·m → [...].

    ``normalized``: Σ|τ| / Σ τ_max, dimensionless in [0, 1]; ``literal``: Σ|τ|, N·m.
    """
    total = jnp.sum(jnp.abs(jnp.asarray(joint_torque)), axis=-1)
    if mode == "normalized":
        return total / jnp.sum(jnp.asarray(torque_limits))
    if mode == "literal":
        return total
    raise ValueError(f"unknown torque term {mode!r}")


def combine(terms: dict[str, jax.Array], weights: dict[str, float]) -> tuple[jax.Array, dict]:
    """Weighted sum of the terms. Returns (reward [...], {name: weighted contribution [...]})."""
    if set(terms) != set(weights):
        raise ValueError(f"terms {sorted(terms)} do not match weights {sorted(weights)}")
    contributions = {name: weights[name] * terms[name] for name in terms}
    reward = sum(contributions[name] for name in sorted(contributions))
    return reward, contributions


def compute_reward(
    com_height: Array,
    nominal_com_height: Array | float,
    forward_velocity: Array,
    joint_torque: Array,
    torque_limits: Array,
    config: RewardConfig,
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """The paper's reward and its per-step metrics.

    Args:
      com_height: [...] whole-body COM height, m.
      nominal_com_height: [...] or scalar, standing COM height, m.
      forward_velocity: [...] base world-x velocity, m/s.
      joint_torque: [..., 12] actuator forces, N·m.
      torque_limits: [12] actuator force limits, N·m.
      config: weights and term variants.

    Returns:
      reward [...] and metrics: ``reward/<term>`` (weighted), ``cog_dev_in`` (inches, from the
      standing height whatever ``config.cog_aim_in``),
      ``forward_velocity`` (m/s), ``torque_term`` (unweighted τ term).
    """
    offset = cog_offset_in(jnp.asarray(com_height), nominal_com_height)
    deviation = jnp.abs(offset)  # ΔCoG, the metric: from the standing height
    aimed = jnp.abs(offset - config.cog_aim_in)  # the term's ΔCoG: from its aim (0: the same)
    velocity = velocity_term(forward_velocity, config.velocity_target, config.velocity_kernel)
    torque = torque_term(joint_torque, torque_limits, config.torque_term)
    terms = {"cog": cog_term(aimed, config.cog_penalty), "velocity": velocity, "torque": torque}
    reward, contributions = combine(terms, config.weights)
    metrics = {f"reward/{name}": value for name, value in contributions.items()}
    metrics.update(
        cog_dev_in=deviation, forward_velocity=jnp.asarray(forward_velocity), torque_term=torque
    )
    return reward, metrics


# ---------------------------------------------------------------------------------------- SHAPING


def yaw(quat_wxyz: Array) -> jax.Array:
    """Heading of a body, rad in (−π, π]: its x axis's angle about world z. [..., 4] → [...]."""
    q = jnp.asarray(quat_wxyz)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return jnp.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def projected_gravity(quat_wxyz: Array) -> jax.Array:
    """Gravity direction (world −z) in the body frame: [..., 4] → [..., 3]; level: (0, 0, −1)."""
    q = jnp.asarray(quat_wxyz)
    q = q / jnp.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    # Third row of R(q), negated: R^T (0, 0, -1).
    return -jnp.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)


def torque_headroom_term(
    joint_torque: Array, torque_limits: Array, fraction: float = 0.8
) -> jax.Array:
    """Σ_j (max(0, |τ_j| / τ_max,j − f) / (1 − f))²: [..., 12] N·m and [..., 12] or [12] N·m →
    [...]; 0 while every joint stays within the fraction f of its limit, 1 per saturated joint."""
    ratio = jnp.abs(jnp.asarray(joint_torque)) / jnp.asarray(torque_limits)
    excess = jnp.maximum(ratio - fraction, 0.0) / (1.0 - fraction)
    return jnp.sum(jnp.square(excess), axis=-1)


def shaping_terms(
    base_quat: Array,
    base_velocity: Array,
    action: Array,
    last_action: Array,
    terminated: Array,
    joint_torque: Array | None = None,
    torque_limits: Array | None = None,
    headroom_fraction: float = 0.8,
) -> dict[str, jax.Array]:
    """Every shaping penalty, unweighted and >= 0 (``torque_headroom`` only with torques).

    Args:
      base_quat: [..., 4] base orientation (w, x, y, z), world.
      base_velocity: [..., 3] base linear velocity, world frame, m/s.
      action: [..., 12] this step's policy action; last_action: [..., 12] the previous one.
      terminated: [...] 1.0 on a step that ends in a fall.
      joint_torque: [..., 12] actuator forces, N·m; torque_limits: their limits, N·m.
      headroom_fraction: f of ``torque_headroom_term``.
    """
    v = jnp.asarray(base_velocity)
    gravity = projected_gravity(base_quat)
    psi = yaw(base_quat)
    extra = {}
    if joint_torque is not None:
        extra["torque_headroom"] = torque_headroom_term(
            joint_torque, torque_limits, headroom_fraction
        )
    return {
        **extra,
        "heading": 1.0 - jnp.cos(psi),
        "heading_angle": jnp.abs(psi),
        "lateral_velocity": jnp.square(v[..., 1]),
        "lateral_speed": jnp.abs(v[..., 1]),
        "vertical_velocity": jnp.square(v[..., 2]),
        "orientation": jnp.sum(jnp.square(gravity[..., :2]), axis=-1),
        "action_rate": jnp.sum(jnp.square(jnp.asarray(action) - last_action), axis=-1),
        "termination": jnp.asarray(terminated, jnp.float32),
    }


def shaping_reward(
    base_quat: Array,
    base_velocity: Array,
    action: Array,
    last_action: Array,
    terminated: Array,
    config: RewardConfig,
    joint_torque: Array | None = None,
    torque_limits: Array | None = None,
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """Σ of the enabled shaping penalties (``config.shaping_weights``; 0 with none) and their
    weighted contributions as ``reward/<term>``. Arguments as ``shaping_terms`` (the torques are
    needed when ``torque_headroom_weight`` is set)."""
    weights = config.shaping_weights
    if not weights:
        return jnp.zeros(jnp.shape(terminated), jnp.float32), {}
    if "torque_headroom" in weights and joint_torque is None:
        raise ValueError("torque_headroom_weight needs joint_torque and torque_limits")
    terms = shaping_terms(base_quat, base_velocity, action, last_action, terminated,
                          joint_torque, torque_limits, config.torque_headroom_fraction)  # fmt: skip
    total, contributions = combine({k: terms[k] for k in weights}, weights)
    return total, {f"reward/{name}": value for name, value in contributions.items()}
