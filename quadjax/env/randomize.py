"""Domain randomization (Table 2): per-environment physics parameters as a small pytree.

``draw`` samples ``DomainParams`` from a key; ``apply`` writes them into the nominal ``mjx.Model``
with ``.replace``. Both are pure and cheap, so the env re-draws at every reset and a batch of
randomized models is a ``vmap`` with no host work. Gyro noise (also Table 2) is applied in ``obs``.

=================  =========================================  ==================================
parameter          distribution                               applied to
=================  =========================================  ==================================
joint friction     scale ~ U[0.85, 1.15] per joint            ``dof_frictionloss`` of the 12 legs
link masses        scale ~ N(1, 0.05²) clipped to [0.9, 1.1]  ``body_mass`` and ``body_inertia``
ground friction    μ ~ log-uniform [0.4, 1.2]                 sliding friction of floor and feet
=================  =========================================  ==================================

Scaling a body's mass and inertia by one factor keeps its density distribution's shape. The
constraint-regularization weights (``dof_invweight0``, ``body_invweight0``) stay nominal.

Margins beyond Table 2 (``RandomizeConfig``; off unless configured, and then their fields of
``DomainParams`` are None, so the paper's programs and random streams are unchanged):

=================  =========================================  ==================================
parameter          distribution                               applied to
=================  =========================================  ==================================
motor strength     S ~ U[low, high] per episode               kp, kd, actuator and joint force
                                                              limits × S (``scale_motors``)
payload            m ~ U[low, high] kg, centre ~ base COM +   the base's mass, COM (``body_ipos``)
                   U[−d, d]³ m                                and inertia (a box, parallel axes)
=================  =========================================  ==================================
"""

from __future__ import annotations

import copy
import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct
from mujoco import mjx

from quadjax.env.config import PAYLOAD_BOX_M, RandomizeConfig
from quadjax.model.spot import SpotIndex


@struct.dataclass
class DomainParams:
    """Randomized physics of one environment (add leading axes for a batch)."""

    joint_friction_scale: jax.Array
    """[12] multiplier of the leg joints' friction loss."""
    link_mass_scale: jax.Array
    """[n_links] multiplier of each robot body's mass and inertia."""
    ground_friction: jax.Array
    """[] sliding friction coefficient of floor and feet."""
    com_height: jax.Array
    """[] standing whole-body COM height with these masses, m (the reward's nominal height)."""
    motor_strength: jax.Array | None = None
    """[] actuator strength S (kp, kd and force limits × S); None: nominal motors."""
    payload: jax.Array | None = None
    """[4] payload on the base: mass, kg, then its centre's offset from the base COM (body frame,
    x y z), m; None: no payload."""


@dataclasses.dataclass(frozen=True)
class DomainTargets:
    """Static tables (numpy) saying where the parameters go in the model."""

    dof_ids: np.ndarray
    """[12] leg dof addresses."""
    link_body_ids: np.ndarray
    """[n_links] every body of the robot (the base and its descendants)."""
    friction_geom_ids: np.ndarray
    """[5] floor and the four feet."""
    link_mass: np.ndarray
    """[n_links] nominal masses, kg."""
    link_home_com_z: np.ndarray
    """[n_links] height of each body's COM in the ``home`` keyframe, m."""
    nominal_com_height: float
    """Standing whole-body COM height at nominal masses, m."""
    nominal_ground_friction: float
    """The floor's sliding friction in the model."""
    actuator_ids: np.ndarray
    """[12] the leg actuators."""
    actuator_joint_ids: np.ndarray
    """[12] the joint each leg actuator drives."""
    base_body_id: int
    """The base (where a payload goes)."""
    base_inertial_rot: np.ndarray
    """[3, 3] the base's inertial frame (``body_iquat``) as a rotation into the body frame."""
    payload_unit_inertia: np.ndarray
    """[3] the diagonal of a 1 kg ``PAYLOAD_BOX_M`` box's inertia in the base's inertial frame."""
    rest_friction: np.ndarray | None = None
    """[k] ascending ground frictions of ``rest_com_dz``; None: the standing height ignores the
    ground (``RandomizeConfig.standing_height_ground`` off)."""
    rest_com_dz: np.ndarray | None = None
    """[k] the home pose's settled COM height on each of ``rest_friction`` minus on the nominal
    ground, nominal masses, m (``ground_rest_table``)."""

    @classmethod
    def from_model(
        cls, model: mujoco.MjModel, index: SpotIndex, ground_rest: bool = False
    ) -> DomainTargets:
        """Read the tables from the nominal model (runs one ``mj_forward`` at ``home``); with
        ``ground_rest`` also settle the home pose on ``REST_FRICTIONS`` (``ground_rest_table``)."""
        data = mujoco.MjData(model)
        data.qpos[:] = index.home_qpos
        mujoco.mj_forward(model, data)
        links = np.flatnonzero(model.body_rootid == index.base_body_id).astype(np.int32)
        base = index.base_body_id
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, model.body_iquat[base])
        rot = rot.reshape(3, 3)
        x, y, z = np.square(PAYLOAD_BOX_M)
        box = np.diag([y + z, x + z, x + y]) / 12.0  # 1 kg, body frame
        return cls(
            dof_ids=index.dof_adr,
            link_body_ids=links,
            friction_geom_ids=np.concatenate([[index.floor_geom_id], index.foot_geom_ids]).astype(
                np.int32
            ),
            link_mass=model.body_mass[links].copy(),
            link_home_com_z=data.xipos[links, 2].copy(),
            nominal_com_height=index.nominal_com_height,
            nominal_ground_friction=float(model.geom_friction[index.floor_geom_id, 0]),
            actuator_ids=np.asarray(index.actuator_ids, np.int32),
            actuator_joint_ids=model.actuator_trnid[index.actuator_ids, 0].astype(np.int32),
            base_body_id=int(base),
            base_inertial_rot=rot,
            payload_unit_inertia=np.diag(rot.T @ box @ rot).copy(),
            rest_friction=REST_FRICTIONS if ground_rest else None,
            rest_com_dz=ground_rest_table(model, index) if ground_rest else None,
        )


REST_FRICTIONS = np.array([0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.5, 0.6, 0.8, 1.0, 1.2, 1.5, 2.0])
"""The ground frictions ``ground_rest_table`` settles on (the eval's sweeps reach 0.2 and 1.5)."""


def ground_rest_table(
    model: mujoco.MjModel, index: SpotIndex, frictions: np.ndarray = REST_FRICTIONS,
    settle_s: float = 2.0,
) -> np.ndarray:  # fmt: skip
    """[k] the home pose's whole-body COM height settled on each ground friction of ``frictions``
    minus on the model's own, m (plain MuJoCo: from ``home``, ctrl = home, ``settle_s`` seconds,
    the mean of the last quarter). MuJoCo's pyramidal friction cones let a contact sink deeper the
    higher its μ (the Spot model at rest: 1.6 mm at μ 1, 0.2 mm at μ 0.35), so the same pose
    stands taller on slippery ground."""
    model = copy.deepcopy(model)
    data = mujoco.MjData(model)
    geoms = np.concatenate([[index.floor_geom_id], index.foot_geom_ids])
    steps = round(settle_s / model.opt.timestep)

    def settled(mu: float) -> float:
        model.geom_friction[geoms, 0] = mu
        mujoco.mj_resetData(model, data)
        data.qpos[:] = index.home_qpos
        data.ctrl[index.actuator_ids] = index.home_ctrl
        heights = []
        for step in range(steps):
            mujoco.mj_step(model, data)
            if step >= steps * 3 // 4:
                heights.append(data.subtree_com[index.base_body_id, 2])
        return float(np.mean(heights))

    nominal = settled(float(model.geom_friction[index.floor_geom_id, 0]))
    return np.array([settled(float(mu)) - nominal for mu in frictions])


def standing_com_height(
    link_mass_scale: jax.Array,
    targets: DomainTargets,
    payload: jax.Array | None = None,
    ground_friction: jax.Array | float | None = None,
) -> jax.Array:
    """Nominal standing COM height shifted by the mass-weighted change of the home-pose COM, m
    (a ``payload`` [4] counts at the base COM's home height plus its z offset); where ``targets``
    has a rest table and ``ground_friction`` is given, also by the home pose's settled height on
    that ground (``rest_com_dz`` interpolated, × total mass / nominal total mass: measured, the
    shift grows with the load, 0.054″ at μ 0.35 for the nominal robot, 0.080″ with 14 kg)."""
    mass = targets.link_mass * link_mass_scale
    moment, total = jnp.sum(mass * targets.link_home_com_z), jnp.sum(mass)
    if payload is not None:
        base_z = targets.link_home_com_z[_base_link(targets)]
        moment, total = moment + payload[0] * (base_z + payload[3]), total + payload[0]
    nominal_total = np.sum(targets.link_mass)
    nominal = np.sum(targets.link_mass * targets.link_home_com_z) / nominal_total
    height = targets.nominal_com_height + (moment / total - nominal)
    if targets.rest_com_dz is not None and ground_friction is not None:
        dz = jnp.interp(ground_friction, targets.rest_friction, targets.rest_com_dz)
        height = height + dz * total / nominal_total
    return height


def _base_link(targets: DomainTargets) -> int:
    """Position of the base in ``link_body_ids``."""
    return int(np.flatnonzero(targets.link_body_ids == targets.base_body_id)[0])


def nominal_params(targets: DomainTargets) -> DomainParams:
    """Parameters that leave the model as authored."""
    return DomainParams(
        joint_friction_scale=jnp.ones(len(targets.dof_ids)),
        link_mass_scale=jnp.ones(len(targets.link_body_ids)),
        ground_friction=jnp.asarray(targets.nominal_ground_friction, jnp.float32),
        com_height=jnp.asarray(targets.nominal_com_height, jnp.float32),
    )


def draw(key: jax.Array, config: RandomizeConfig, targets: DomainTargets) -> DomainParams:
    """Sample one environment's parameters; nominal ones when randomization is off."""
    if not config.enabled:
        return nominal_params(targets)
    key_margins = jax.random.fold_in(key, 1)  # the Table 2 draws below keep their stream
    key_friction, key_mass, key_ground = jax.random.split(key, 3)
    r = config.joint_friction_range
    friction = jax.random.uniform(key_friction, (len(targets.dof_ids),), minval=1 - r, maxval=1 + r)
    normal = jax.random.normal(key_mass, (len(targets.link_body_ids),))
    c = config.link_mass_clip
    mass = jnp.clip(1.0 + config.link_mass_std * normal, 1 - c, 1 + c)
    low, high = config.ground_friction_range
    ground = jnp.exp(jax.random.uniform(key_ground, (), minval=np.log(low), maxval=np.log(high)))
    key_motor, key_payload, key_offset = jax.random.split(key_margins, 3)
    motor = payload = None
    if config.motor_strength_on:
        low, high = config.motor_strength_range
        motor = jax.random.uniform(key_motor, (), minval=low, maxval=high)
    if config.payload_on:
        low, high = config.payload_mass_range
        d = config.payload_com_offset
        payload = jnp.concatenate([
            jax.random.uniform(key_payload, (1,), minval=low, maxval=high),
            jax.random.uniform(key_offset, (3,), minval=-d, maxval=d),
        ])  # fmt: skip
    if config.margin_share < 1 and (motor is not None or payload is not None):
        # One draw for both: an episode gets the margins or the nominal robot (strength 1, 0 kg).
        on = jax.random.uniform(jax.random.fold_in(key, 2), ()) < config.margin_share
        motor = None if motor is None else jnp.where(on, motor, 1.0)
        payload = None if payload is None else jnp.where(on, payload, 0.0)
    if config.payload_share < 1 and payload is not None:
        loaded = jax.random.uniform(jax.random.fold_in(key, 3), ()) < config.payload_share
        payload = jnp.where(loaded, payload, 0.0)
    return DomainParams(
        joint_friction_scale=friction,
        link_mass_scale=mass,
        ground_friction=ground,
        com_height=standing_com_height(mass, targets, payload, ground),
        motor_strength=motor,
        payload=payload,
    )


def _parallel_axis(r: jax.Array) -> jax.Array:
    """[..., 3] diagonal of |r|² I − r rᵀ (the parallel-axis term per unit mass), m²."""
    sq = jnp.square(r)
    x, y, z = sq[..., 0], sq[..., 1], sq[..., 2]
    return jnp.stack([y + z, x + z, x + y], -1)


def with_payload(
    mass: jax.Array, ipos: jax.Array, inertia: jax.Array, payload: jax.Array, targets: DomainTargets
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """The base's ``(mass, body_ipos [3], body_inertia [3])`` with a ``payload`` [4] added.

    The combined COM moves towards the payload by m_p·d / (m_b + m_p) (body frame); the inertia
    about it is the base's, the box's own and both parallel-axis terms, in the base's inertial
    frame, diagonal only (off-diagonal products of an off-axis offset are dropped; the payload's
    offsets are a few cm).
    """
    m_p, d = payload[0], payload[1:]
    total = mass + m_p
    shift = m_p * d / total
    rot_t = jnp.asarray(targets.base_inertial_rot.T, jnp.float32)
    inertia = (
        inertia
        + mass * _parallel_axis(rot_t @ -shift)
        + m_p * jnp.asarray(targets.payload_unit_inertia, jnp.float32)
        + m_p * _parallel_axis(rot_t @ (d - shift))
    )
    return total, ipos + shift, inertia


def apply(model: mjx.Model, params: DomainParams, targets: DomainTargets) -> mjx.Model:
    """The nominal ``model`` with ``params`` written in (vmap over ``params`` for a batch)."""
    dof, links, geoms = targets.dof_ids, targets.link_body_ids, targets.friction_geom_ids
    mass_scale = params.link_mass_scale
    model = model.replace(
        dof_frictionloss=model.dof_frictionloss.at[dof].multiply(params.joint_friction_scale),
        body_mass=model.body_mass.at[links].multiply(mass_scale),
        body_inertia=model.body_inertia.at[links].multiply(mass_scale[:, None]),
        geom_friction=model.geom_friction.at[geoms, 0].set(params.ground_friction),
    )
    if params.motor_strength is not None:
        ids, joints, s = targets.actuator_ids, targets.actuator_joint_ids, params.motor_strength
        model = model.replace(
            actuator_gainprm=model.actuator_gainprm.at[ids, 0].multiply(s),
            actuator_biasprm=model.actuator_biasprm.at[ids, 1:3].multiply(s),
            actuator_forcerange=model.actuator_forcerange.at[ids].multiply(s),
            jnt_actfrcrange=model.jnt_actfrcrange.at[joints].multiply(s),
        )
    if params.payload is not None:
        b = targets.base_body_id
        mass, ipos, inertia = with_payload(
            model.body_mass[b], model.body_ipos[b], model.body_inertia[b], params.payload, targets
        )
        model = model.replace(
            body_mass=model.body_mass.at[b].set(mass),
            body_ipos=model.body_ipos.at[b].set(ipos),
            body_inertia=model.body_inertia.at[b].set(inertia),
        )
    return model


def apply_mujoco(
    model: mujoco.MjModel, nominal: mujoco.MjModel, params: DomainParams, targets: DomainTargets
) -> None:
    """Write one environment's ``params`` into a plain ``MjModel`` in place, as ``apply`` does.

    ``nominal`` supplies the unrandomized values. Also refreshes ``body_subtreemass``: MuJoCo
    divides by that compile-time constant when computing ``subtree_com`` (the COM the reward
    reads), whereas MJX sums the current masses.
    """
    p = jax.tree.map(lambda x: np.asarray(x, np.float64), params)
    dof, links, geoms = targets.dof_ids, targets.link_body_ids, targets.friction_geom_ids
    model.dof_frictionloss[:] = nominal.dof_frictionloss
    model.dof_frictionloss[dof] *= p.joint_friction_scale
    model.body_mass[:] = nominal.body_mass
    model.body_mass[links] *= p.link_mass_scale
    model.body_inertia[:] = nominal.body_inertia
    model.body_inertia[links] *= p.link_mass_scale[:, None]
    model.geom_friction[:] = nominal.geom_friction
    model.geom_friction[geoms, 0] = p.ground_friction
    model.body_ipos[:] = nominal.body_ipos
    if p.payload is not None:
        b = targets.base_body_id
        mass, ipos, inertia = with_payload(
            model.body_mass[b], model.body_ipos[b], model.body_inertia[b], p.payload, targets
        )
        model.body_mass[b], model.body_ipos[b], model.body_inertia[b] = mass, ipos, inertia
    if p.motor_strength is not None:
        scale_motors(model, nominal, targets.actuator_ids, float(p.motor_strength))
    subtree = model.body_mass.copy()
    for body in range(model.nbody - 1, 0, -1):
        subtree[model.body_parentid[body]] += subtree[body]
    model.body_subtreemass[:] = subtree


def scale_motors(
    model: mujoco.MjModel, nominal: mujoco.MjModel, actuator_ids: np.ndarray, strength: float
) -> None:
    """Motors ``strength`` times as strong as nominal, written into ``model`` from ``nominal``.

    The position servos compute τ = kp·(target − q) − kd·q̇, clipped to ±τ_max. A motor of
    ``strength`` S delivers S·τ and saturates at S·τ_max (a torque constant, gearbox efficiency or
    supply S times nominal), so kp (``gainprm[0]``), the affine bias terms (``biasprm[1:3]`` =
    −kp, −kd), the actuator force range and the joint's actuator force range all scale by S. The
    position targets, hence the policy's action mapping, are unchanged. ``apply`` does the same
    for MJX.
    """
    if not strength > 0:
        raise ValueError(f"motor strength must be positive, got {strength}")
    ids = np.asarray(actuator_ids)
    joints = nominal.actuator_trnid[ids, 0]
    model.actuator_gainprm[ids, 0] = strength * nominal.actuator_gainprm[ids, 0]
    model.actuator_biasprm[ids, 1:3] = strength * nominal.actuator_biasprm[ids, 1:3]
    model.actuator_forcerange[ids] = strength * nominal.actuator_forcerange[ids]
    model.jnt_actfrcrange[joints] = strength * nominal.jnt_actfrcrange[joints]
