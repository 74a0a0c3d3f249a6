"""Spot model files, loading, and name → index tables.

Paths are computed from the package location; nothing is read at import time.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import mujoco
import numpy as np

_REPO_ROOT = Path(__file__).resolve().parents[2]
MODELS_DIR = _REPO_ROOT / "models"
URDF_PATH = MODELS_DIR / "spot_urdf" / "spot.urdf"
MJCF_DIR = MODELS_DIR / "spot_mjcf"
ROBOT_XML = MJCF_DIR / "spot.xml"
SCENE_XML = MJCF_DIR / "scene.xml"

LEG_NAMES: tuple[str, ...] = ("fl", "fr", "hl", "hr")
"""Legs in qpos / ctrl order: front left, front right, hind left, hind right."""
JOINT_NAMES: tuple[str, ...] = tuple(f"{leg}_{j}" for leg in LEG_NAMES for j in ("hx", "hy", "kn"))
"""The 12 leg joints in qpos order after the free joint; actuators carry the same names."""
HOME_LEG: tuple[float, float, float] = (0.0, 1.04, -1.8)
"""Home (hx, hy, kn) of every leg, rad."""
SENSOR_NAMES: tuple[str, ...] = (
    "gyro",
    "accelerometer",
    "orientation",
    "local_linvel",
    *(f"{leg}_contact" for leg in LEG_NAMES),
)


def load_model(path: Path | str = SCENE_XML) -> mujoco.MjModel:
    """Compile an MJCF file (by default the scene: floor + robot) into an ``MjModel``."""
    return mujoco.MjModel.from_xml_path(str(path))


def _ids(model: mujoco.MjModel, obj: mujoco.mjtObj, names: tuple[str, ...]) -> np.ndarray:
    ids = np.array([mujoco.mj_name2id(model, obj, n) for n in names], dtype=np.int32)
    missing = [n for n, i in zip(names, ids, strict=True) if i < 0]
    if missing:
        raise ValueError(f"model lacks {obj.name} {missing}")
    return ids


@dataclasses.dataclass(frozen=True, eq=False)
class SpotIndex:
    """Index tables into an ``MjModel`` / ``MjData`` of the Spot scene (numpy, int32 unless noted).

    Leg-indexed arrays are in ``LEG_NAMES`` order; joint-indexed arrays in ``JOINT_NAMES`` order.
    """

    qpos_adr: np.ndarray
    """[12] qpos addresses of the leg joints."""
    dof_adr: np.ndarray
    """[12] qvel / dof addresses of the leg joints."""
    actuator_ids: np.ndarray
    """[12] actuator ids, joint order."""
    foot_geom_ids: np.ndarray
    """[4] foot sphere geom ids."""
    foot_site_ids: np.ndarray
    """[4] foot-centre site ids."""
    imu_site_id: int
    base_body_id: int
    floor_geom_id: int
    root_qpos_adr: int
    """qpos address of the free joint (position 3, then quaternion wxyz 4)."""
    root_dof_adr: int
    """dof address of the free joint (linear 3 in world frame, then angular 3 in body frame)."""
    sensor_slices: dict[str, slice]
    """Name → slice into ``sensordata`` for every sensor in ``SENSOR_NAMES``."""
    home_qpos: np.ndarray
    """[nq] float64, the ``home`` keyframe."""
    home_ctrl: np.ndarray
    """[12] float64, joint targets of ``home``, rad."""
    torque_limits: np.ndarray
    """[12] float64, symmetric actuator force limits, N·m."""
    joint_ranges: np.ndarray
    """[12, 2] float64, joint (lower, upper) limits, rad."""
    nominal_com_height: float
    """Settled whole-body COM height when standing at ``home``, m."""

    @property
    def base_pos(self) -> slice:
        """Slice of ``qpos``: the base position [3], world frame, m."""
        return slice(self.root_qpos_adr, self.root_qpos_adr + 3)

    @property
    def base_quat(self) -> slice:
        """Slice of ``qpos``: the base orientation [4], quaternion (w, x, y, z)."""
        return slice(self.root_qpos_adr + 3, self.root_qpos_adr + 7)

    @property
    def base_linvel(self) -> slice:
        """Slice of ``qvel``: the base linear velocity [3], world frame, m/s."""
        return slice(self.root_dof_adr, self.root_dof_adr + 3)

    @property
    def base_angvel(self) -> slice:
        """Slice of ``qvel``: the base angular velocity [3], body frame, rad/s."""
        return slice(self.root_dof_adr + 3, self.root_dof_adr + 6)

    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> SpotIndex:
        """Build the tables by name; raises ``ValueError`` if a required name is missing."""
        obj = mujoco.mjtObj
        joints = _ids(model, obj.mjOBJ_JOINT, JOINT_NAMES)
        root = _ids(model, obj.mjOBJ_JOINT, ("root",))[0]
        sensors = _ids(model, obj.mjOBJ_SENSOR, SENSOR_NAMES)
        key = _ids(model, obj.mjOBJ_KEY, ("home",))[0]
        numeric = _ids(model, obj.mjOBJ_NUMERIC, ("nominal_com_height",))[0]
        actuators = _ids(model, obj.mjOBJ_ACTUATOR, JOINT_NAMES)
        slices = {
            name: slice(int(model.sensor_adr[i]), int(model.sensor_adr[i] + model.sensor_dim[i]))
            for name, i in zip(SENSOR_NAMES, sensors, strict=True)
        }
        feet = tuple(f"{leg}_foot" for leg in LEG_NAMES)
        return cls(
            qpos_adr=model.jnt_qposadr[joints].astype(np.int32),
            dof_adr=model.jnt_dofadr[joints].astype(np.int32),
            actuator_ids=actuators,
            foot_geom_ids=_ids(model, obj.mjOBJ_GEOM, feet),
            foot_site_ids=_ids(model, obj.mjOBJ_SITE, feet),
            imu_site_id=int(_ids(model, obj.mjOBJ_SITE, ("imu",))[0]),
            base_body_id=int(_ids(model, obj.mjOBJ_BODY, ("body",))[0]),
            floor_geom_id=int(_ids(model, obj.mjOBJ_GEOM, ("floor",))[0]),
            root_qpos_adr=int(model.jnt_qposadr[root]),
            root_dof_adr=int(model.jnt_dofadr[root]),
            sensor_slices=slices,
            home_qpos=model.key_qpos[key].copy(),
            home_ctrl=model.key_ctrl[key, actuators].copy(),
            torque_limits=model.actuator_forcerange[actuators, 1].copy(),
            joint_ranges=model.jnt_range[joints].copy(),
            nominal_com_height=float(model.numeric_data[model.numeric_adr[numeric]]),
        )
