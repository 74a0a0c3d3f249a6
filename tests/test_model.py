"""Tests of the authored Spot model, the URDF → MJCF conversion and the index tables."""

from __future__ import annotations

import filecmp
from xml.etree import ElementTree

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from quadjax.model import (
    JOINT_NAMES,
    LEG_NAMES,
    MJCF_DIR,
    SCENE_XML,
    URDF_PATH,
    SpotIndex,
    convert,
    load_model,
)
from quadjax.model.measure import CONTROL_DT, max_inverse_inertia, trot_targets

# Fact-sheet numbers, copied as literals because the fact sheet is not available in CI.
# Source: Boston Dynamics spot-sdk files/spot_with_arm_urdf.zip (base + 4 legs = 31.60 kg), as
# recorded in the project's Spot fact sheet, section 4.
BD_URDF_TOTAL_MASS = 31.60
# Source: mujoco_menagerie boston_dynamics_spot/spot.xml @739206de (= spot_ros2 spot_simple and the
# BD base URDF), fact sheet section 2.3; rad, (lower, upper), in joint order.
FACT_JOINT_RANGES = {
    "fl_hx": (-0.785398, 0.785398),
    "fl_hy": (-0.898845, 2.29511),
    "fl_kn": (-2.7929, -0.254402),
    "fr_hx": (-0.785398, 0.785398),
    "fr_hy": (-0.898845, 2.24363),
    "fr_kn": (-2.7929, -0.255648),
    "hl_hx": (-0.785398, 0.785398),
    "hl_hy": (-0.898845, 2.29511),
    "hl_kn": (-2.7929, -0.247067),
    "hr_hx": (-0.785398, 0.785398),
    "hr_hy": (-0.898845, 2.29511),
    "hr_kn": (-2.7929, -0.248282),
}
# Source: fact sheet section 2.7 (MuJoCo FK of the Menagerie kinematics): foot centres in the base
# frame at home joints (0, 1.04, -1.8), m.
FACT_FOOT_HOME = {
    "fl": (0.266358, 0.1658, -0.427458),
    "fr": (0.266358, -0.1658, -0.427458),
    "hl": (-0.329342, 0.1658, -0.427458),
    "hr": (-0.329342, -0.1658, -0.427458),
}
# Source: spot_description spot_macro.xacro / BD arm URDF effort limits, N·m (hx, hy, kn).
FACT_EFFORT = (45.0, 45.0, 115.0)
# Source: bdaiinstitute/spot_description spot_macro.xacro velocity limits, rad/s.
FACT_VELOCITY = {"hx": 17.647, "hy": 17.647, "kn": 12.0}


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return load_model()


@pytest.fixture(scope="module")
def index(model) -> SpotIndex:
    return SpotIndex.from_model(model)


def test_total_mass_matches_bd_urdf(model):
    assert model.body("body").id == 1
    total = float(np.sum(model.body_mass))
    assert abs(total - BD_URDF_TOTAL_MASS) / BD_URDF_TOTAL_MASS < 0.03
    # The base must be part of the free system (URDF import welds it and its mass disappears).
    assert model.jnt_type[model.joint("root").id] == mujoco.mjtJoint.mjJNT_FREE
    assert model.body_mass[model.body("body").id] > 16.0


def test_joint_order_ranges_and_limits(model, index):
    names = [model.joint(i).name for i in range(model.njnt)]
    assert names == ["root", *JOINT_NAMES]
    assert list(FACT_JOINT_RANGES) == list(JOINT_NAMES)
    assert [model.actuator(i).name for i in range(model.nu)] == list(JOINT_NAMES)
    expected = np.array(list(FACT_JOINT_RANGES.values()))
    np.testing.assert_allclose(index.joint_ranges, expected, atol=1e-6)
    np.testing.assert_array_equal(index.qpos_adr, np.arange(7, 19))
    np.testing.assert_array_equal(index.dof_adr, np.arange(6, 18))
    np.testing.assert_allclose(index.torque_limits, np.tile(FACT_EFFORT, 4))
    np.testing.assert_allclose(model.actuator_ctrlrange, expected, atol=1e-6)
    assert model.opt.timestep == pytest.approx(0.004)


def test_foot_positions_at_home_match_fact_sheet_fk(model, index):
    data = mujoco.MjData(model)
    data.qpos[index.root_qpos_adr + 3] = 1.0
    data.qpos[index.qpos_adr] = np.tile([0.0, 1.04, -1.8], 4)
    mujoco.mj_kinematics(model, data)
    for leg, site, geom in zip(LEG_NAMES, index.foot_site_ids, index.foot_geom_ids, strict=True):
        np.testing.assert_allclose(data.site_xpos[site], FACT_FOOT_HOME[leg], atol=2e-3)
        np.testing.assert_allclose(data.geom_xpos[geom], FACT_FOOT_HOME[leg], atol=2e-3)
        assert model.geom_type[geom] == mujoco.mjtGeom.mjGEOM_SPHERE
        assert model.geom_size[geom, 0] == pytest.approx(0.036)


def test_urdf_limits_and_names():
    root = ElementTree.parse(URDF_PATH).getroot()
    joints = {j.get("name"): j for j in root.iter("joint")}
    assert list(joints) == list(JOINT_NAMES)
    for name, joint in joints.items():
        limit = joint.find("limit")
        kind = name.split("_")[1]
        effort = dict(zip(("hx", "hy", "kn"), FACT_EFFORT, strict=True))[kind]
        assert float(limit.get("effort")) == effort
        assert float(limit.get("velocity")) == FACT_VELOCITY[kind]
    links = {link.get("name") for link in root.iter("link")}
    assert links == {"body", *(f"{leg}_{p}" for leg in LEG_NAMES for p in ("hip", "uleg", "lleg"))}
    # Only the feet are collision geometry in the URDF.
    collisions = [c.get("name") for c in root.iter("collision")]
    assert collisions == [f"{leg}_foot" for leg in LEG_NAMES]


def test_servo_settings_are_stable_and_as_configured(model):
    cfg = convert.ConvertConfig()
    np.testing.assert_allclose(model.actuator_gainprm[:, 0], cfg.kp)
    np.testing.assert_allclose(model.actuator_biasprm[:, :3], [[0.0, -cfg.kp, -cfg.kd]] * 12)
    np.testing.assert_allclose(model.dof_frictionloss[6:], cfg.frictionloss)
    np.testing.assert_allclose(model.dof_armature[6:], cfg.armature)
    assert cfg.frictionloss > 0.0
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    assert (model.opt.iterations, model.opt.ls_iterations) == (cfg.iterations, cfg.ls_iterations)
    # Under Euler the servo damping is explicit: stable while Kd·dt·λmax(M⁻¹) < 2; keep 2× margin.
    margin = cfg.kd * model.opt.timestep * max_inverse_inertia(model, n_poses=50)
    assert margin < 1.0, margin


def test_index_tables(model, index):
    sizes = {name: s.stop - s.start for name, s in index.sensor_slices.items()}
    assert sizes == {
        "gyro": 3,
        "accelerometer": 3,
        "orientation": 4,
        "local_linvel": 3,
        **{f"{leg}_contact": 1 for leg in LEG_NAMES},
    }
    np.testing.assert_allclose(index.home_qpos[7:], np.tile([0.0, 1.04, -1.8], 4))
    np.testing.assert_allclose(index.home_ctrl, index.home_qpos[7:])
    assert model.site_bodyid[index.imu_site_id] == index.base_body_id
    assert model.geom_bodyid[index.floor_geom_id] == 0
    assert 0.3 < index.nominal_com_height < index.home_qpos[2]
    # The base's slices of qpos / qvel: position then a unit quaternion; linear then angular.
    np.testing.assert_allclose(np.linalg.norm(index.home_qpos[index.base_quat]), 1.0)
    assert index.home_qpos[index.base_pos][2] == index.home_qpos[2]
    data = mujoco.MjData(model)
    data.qvel[:6] = np.arange(1.0, 7.0)
    np.testing.assert_array_equal(data.qvel[index.base_linvel], [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(data.qvel[index.base_angvel], [4.0, 5.0, 6.0])


def test_stands_at_home_and_sensors_read_sensibly(model, index):
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    z0 = index.home_qpos[2]
    lo, hi = index.joint_ranges.T
    heights = []
    for _ in range(round(5.0 / model.opt.timestep)):
        mujoco.mj_step(model, data)
        q = data.qpos[index.qpos_adr]
        assert np.all((q >= lo) & (q <= hi)), "joint limit violated while standing"
        heights.append(data.qpos[2])
    assert np.max(np.abs(np.array(heights) - z0)) < 0.02
    # Settled state reproduces the stored nominal COM height.
    com = data.subtree_com[index.base_body_id, 2]
    assert com == pytest.approx(index.nominal_com_height, abs=2e-3)
    # Four touch sensors together carry the robot's weight; the IMU sees gravity and no motion.
    touch = sum(
        float(data.sensordata[index.sensor_slices[f"{leg}_contact"]][0]) for leg in LEG_NAMES
    )
    weight = float(np.sum(model.body_mass)) * 9.81
    assert touch == pytest.approx(weight, rel=0.02)
    assert all(
        data.sensordata[index.sensor_slices[f"{leg}_contact"]][0] > 20.0 for leg in LEG_NAMES
    )
    acc = data.sensordata[index.sensor_slices["accelerometer"]]
    np.testing.assert_allclose(acc, [0.0, 0.0, 9.81], atol=0.3)
    np.testing.assert_allclose(data.sensordata[index.sensor_slices["gyro"]], 0.0, atol=1e-2)
    np.testing.assert_allclose(data.sensordata[index.sensor_slices["local_linvel"]], 0.0, atol=1e-2)
    quat = data.sensordata[index.sensor_slices["orientation"]]
    np.testing.assert_allclose(np.abs(quat @ data.qpos[3:7]), 1.0, atol=1e-6)


def test_only_feet_collide_with_floor(model, index):
    feet = set(index.foot_geom_ids.tolist())
    floor = index.floor_geom_id
    for g in range(model.ngeom):
        if g == floor:
            continue
        can_hit_floor = bool(
            (model.geom_contype[g] & model.geom_conaffinity[floor])
            or (model.geom_contype[floor] & model.geom_conaffinity[g])
        )
        assert can_hit_floor == (g in feet), model.geom(g).name
        for h in range(g + 1, model.ngeom):
            if h != floor and model.geom_bodyid[g] != model.geom_bodyid[h]:
                hits = (model.geom_contype[g] & model.geom_conaffinity[h]) or (
                    model.geom_contype[h] & model.geom_conaffinity[g]
                )
                assert not hits, (model.geom(g).name, model.geom(h).name)
    # The floor governs contact parameters (its friction is what the env randomizes).
    assert np.all(model.geom_priority[floor] > model.geom_priority[index.foot_geom_ids])
    # Dynamically: tip the robot onto its side; every contact still involves a foot and the floor.
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    data.qpos[3:7] = [np.cos(0.6), np.sin(0.6), 0.0, 0.0]
    seen = 0
    for _ in range(300):
        mujoco.mj_step(model, data)
        for c in data.contact[: data.ncon]:
            assert {int(c.geom1), int(c.geom2)} - feet == {floor}
            seen += 1
    assert seen > 0


def test_mjx_matches_mujoco_on_open_loop_rollout(model):
    """1 s (250 steps) of open-loop trotting targets from home, MJX (float32) vs MuJoCo (float64).

    Measured on this model: ≤ 0.04 mm base position, ≤ 1.2e-4 rad joint angle, ≤ 0.02 rad/s joint
    velocity apart (float32 rounding and MJX's own solver loop). The tolerances below leave 10-20×
    room for that and still catch a model-level mismatch: with the implicitfast integrator, for
    instance, MuJoCo drops the damping derivative of a force-clamped servo and MJX does not, and the
    rollouts part by 4 mm, 0.03 rad and 1.6 rad/s within this second.
    """
    substeps = round(CONTROL_DT / model.opt.timestep)
    ctrls = np.array([trot_targets(model, k * CONTROL_DT) for k in range(round(1.0 / CONTROL_DT))])

    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    reference = []
    for ctrl in ctrls:
        data.ctrl[:] = ctrl
        for _ in range(substeps):
            mujoco.mj_step(model, data)
        reference.append(np.concatenate([data.qpos, data.qvel]))
    reference = np.array(reference)

    mx = mjx.put_model(model)
    dx = mjx.make_data(mx).replace(qpos=jnp.asarray(model.key_qpos[0]))

    @jax.jit
    def run(d, ctrl_seq):
        def control_step(d, ctrl):
            d = d.replace(ctrl=ctrl)
            d = jax.lax.fori_loop(0, substeps, lambda _, x: mjx.step(mx, x), d)
            return d, jnp.concatenate([d.qpos, d.qvel])

        return jax.lax.scan(control_step, d, ctrl_seq)[1]

    state = np.asarray(run(dx, jnp.asarray(ctrls, dtype=jnp.float32)))
    assert np.all(np.isfinite(state))
    nq = model.nq
    travel = np.linalg.norm(reference[-1, :2] - reference[0, :2])
    assert travel > 0.05, "the rollout should move the base, or the comparison proves little"
    base_err = np.max(np.linalg.norm(state[:, :3] - reference[:, :3], axis=1))
    joint_err = np.max(np.abs(state[:, 7:nq] - reference[:, 7:nq]))
    base_vel_err = np.max(np.abs(state[:, nq : nq + 6] - reference[:, nq : nq + 6]))
    joint_vel_err = np.max(np.abs(state[:, nq + 6 :] - reference[:, nq + 6 :]))
    assert base_err < 1e-3, base_err
    assert joint_err < 2e-3, joint_err
    assert base_vel_err < 5e-2, base_vel_err
    assert joint_vel_err < 0.2, joint_vel_err


def test_conversion_is_deterministic(tmp_path):
    convert.convert(out_dir=tmp_path)
    for name in ("spot.xml", "scene.xml"):
        assert filecmp.cmp(tmp_path / name, MJCF_DIR / name, shallow=False), name
    assert SCENE_XML.parent == MJCF_DIR
