"""The plain-MuJoCo Gymnasium env: API checks, seeding, physics, pushes, falls, rendering, and the
robustness options (latency, motor strength, observation noise, pushes from any direction)."""

import dataclasses
import os
import subprocess
import sys

import gymnasium
import jax
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from mujoco import mjx

import quadjax.deploy  # noqa: F401  (registers the env id)
from quadjax.deploy import action_delay, perturb
from quadjax.deploy.gait import yaw
from quadjax.deploy.gym_env import PushConfig, SpotGymEnv, fixed_params
from quadjax.env import randomize
from quadjax.env.config import EnvConfig, RandomizeConfig
from quadjax.env.obs import OBS_SIZE, OBS_SLICES


@pytest.fixture(scope="module")
def env():
    e = SpotGymEnv(episode_steps=20)
    yield e
    e.close()


@pytest.mark.filterwarnings("ignore:.*Box observation space:UserWarning")  # unbounded sensors
def test_passes_gymnasium_env_checker(env):
    check_env(env, skip_render_check=True)


def test_registered_id_makes_the_env():
    made = gymnasium.make("quadjax/Spot-v0", episode_steps=3)
    obs, _ = made.reset(seed=0)
    assert obs.shape == (48,) and made.unwrapped.config.randomize.enabled is False
    made.close()


def test_reset_is_seeded_and_noise_free_observations_by_default(env):
    a, _ = env.reset(seed=5)
    b, _ = env.reset(seed=5)
    c, _ = env.reset(seed=6)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)  # the training reset perturbation differs by seed
    # Same state, same observation: no sensor noise unless randomize=True.
    state = {"qpos": env.data.qpos.copy(), "qvel": env.data.qvel.copy()}
    d1, _ = env.reset(seed=1, options=state)
    d2, _ = env.reset(seed=2, options=state)
    np.testing.assert_array_equal(d1, d2)


def test_an_unknown_reset_option_is_an_error_not_ignored(env):
    """``options={"payload_kg": 14}`` would otherwise run nominal physics without a word."""
    with pytest.raises(ValueError, match=r"'payload_kg'.*known: params, qpos, qvel.*fixed_params"):
        env.reset(seed=0, options={"payload_kg": 14.0})
    obs, _ = env.reset(seed=0, options={"params": fixed_params(env.targets, payload_kg=14.0)})
    assert np.isfinite(obs).all() and env.params.payload is not None


def test_step_info_and_truncation(env):
    env.reset(seed=0)
    home = env.index.home_ctrl
    for k in range(20):
        obs, reward, terminated, truncated, info = env.step(np.zeros(12, np.float32))
        assert not terminated
        assert truncated == (k == 19)
    np.testing.assert_allclose(env.data.ctrl, home, atol=1e-6)  # zero residual action = home
    for name in ("reward/cog", "reward/velocity", "reward/torque", "cog_dev_in",
                 "forward_velocity", "torque_term", "com_height_m"):  # fmt: skip
        assert np.isfinite(info[name]), name
    assert reward == pytest.approx(info["reward/cog"] + info["reward/velocity"]
                                   + info["reward/torque"], abs=1e-5)  # fmt: skip
    # Standing at home: COM near the standing height, almost the full CoG reward.
    assert info["cog_dev_in"] < 0.5 and info["time_s"] == pytest.approx(20 * 0.02)
    # The signed offset is the reward's ΔCoG with its sign (float32 there, float64 here).
    assert abs(info["cog_offset_in"]) == pytest.approx(info["cog_dev_in"], abs=1e-3)


def test_fall_terminates(env):
    qpos = env.index.home_qpos.copy()
    adr = env.index.root_qpos_adr
    qpos[adr + 3 : adr + 7] = [0.0, 1.0, 0.0, 0.0]  # upside down
    env.reset(seed=0, options={"qpos": qpos})
    _, _, terminated, truncated, _ = env.step(np.zeros(12, np.float32))
    assert terminated and not truncated


def test_physics_parameters_match_the_mjx_apply(env):
    """Writing DomainParams into the MjModel gives exactly the fields randomize.apply gives MJX."""
    params = randomize.draw(jax.random.PRNGKey(4), RandomizeConfig(), env.targets)
    env.reset(seed=0, options={"params": params})
    want = randomize.apply(mjx.put_model(env.sim.mj_model), params, env.targets)
    for name in ("dof_frictionloss", "body_mass", "body_inertia", "geom_friction"):
        np.testing.assert_allclose(getattr(env.model, name), getattr(want, name), rtol=1e-6)
    assert env.params.com_height == pytest.approx(float(params.com_height))
    # Plain MuJoCo's COM divides by body_subtreemass: it must follow the randomized masses.
    assert env.model.body_subtreemass[env.index.base_body_id] == pytest.approx(
        float(np.sum(want.body_mass)), rel=1e-6
    )
    env.reset(seed=0)  # randomize=False: back to the nominal model
    for name in ("body_mass", "geom_friction"):
        np.testing.assert_array_equal(getattr(env.model, name), getattr(env.sim.mj_model, name))


def test_fixed_params_scale_every_link_and_set_the_ground(env):
    params = fixed_params(env.targets, ground_friction=0.3, mass_scale=1.25)
    env.reset(seed=0, options={"params": params})
    links = env.targets.link_body_ids
    np.testing.assert_allclose(env.model.body_mass[links], 1.25 * env.targets.link_mass, rtol=1e-6)
    assert np.all(env.model.geom_friction[env.targets.friction_geom_ids, 0] == pytest.approx(0.3))
    # A uniform mass scale leaves the COM where it was.
    assert float(params.com_height) == pytest.approx(env.targets.nominal_com_height, abs=1e-6)


def test_the_ground_reference_takes_the_friction_out_of_a_motionless_stance():
    """The home pose held on slippery ground stands taller under MuJoCo's pyramidal cones; with
    ``standing_height_ground`` the reference moves with it, so holding still scores ≈ 0 on any
    ground (the mean COM offset of the last second of three, in inches)."""
    config = EnvConfig(randomize=RandomizeConfig(standing_height_ground=True))
    ground = SpotGymEnv(config, episode_steps=150, reset_noise=False)
    plain = SpotGymEnv(episode_steps=150, reset_noise=False)

    def held_offset(e: SpotGymEnv, mu: float) -> float:
        e.reset(seed=0, options={"params": fixed_params(e.targets, ground_friction=mu)})
        offsets = [e.step(np.zeros(12, np.float32))[4]["cog_offset_in"] for _ in range(150)]
        return float(np.mean(offsets[-50:]))

    assert abs(held_offset(plain, 1.0)) < 0.01 and abs(held_offset(ground, 1.0)) < 0.01
    assert held_offset(plain, 0.35) > 0.04  # measured +0.054″
    assert abs(held_offset(ground, 0.35)) < 0.01  # measured +0.004″
    ground.close()
    plain.close()


def test_randomize_draws_new_physics_per_episode_and_adds_gyro_noise():
    env = SpotGymEnv(randomize=True, episode_steps=5)
    frictions = {env.reset(seed=s)[1]["ground_friction"] for s in range(4)}
    assert len(frictions) == 4 and all(0.4 <= f <= 1.2 for f in frictions)
    state = {"qpos": env.data.qpos.copy(), "qvel": env.data.qvel.copy()}
    a, _ = env.reset(seed=1, options=state)
    b, _ = env.reset(seed=2, options=state)
    gyro = OBS_SLICES["gyro"]
    assert not np.array_equal(a[gyro], b[gyro])
    # Only the gyro is noisy; the other sensors differ only through the drawn physics.
    assert np.abs(a[:24] - b[:24]).max() < 1e-6


def test_push_profile_and_effect():
    push = PushConfig(force_n=80.0, duration_s=0.1, interval_s=1.0, start_s=0.5)
    assert push.force_at(0.49) == (0.0, 0.0)
    assert push.force_at(0.5) == (0.0, 80.0) and push.force_at(0.59) == (0.0, 80.0)
    assert push.force_at(0.61) == (0.0, 0.0) and push.force_at(1.55) == (0.0, -80.0)
    assert PushConfig(force_n=0.0).force_at(3.0) == (0.0, 0.0)

    def lateral_velocity(p):
        env = SpotGymEnv(push=p, reset_noise=False, episode_steps=100)
        env.reset(seed=0)
        vy, forces = [], []
        for _ in range(int(0.7 / env.config.ctrl_dt)):
            _, _, _, _, info = env.step(np.zeros(12, np.float32))
            vy.append(env.data.qvel[1])
            forces.append(info["push_n"])
            assert info["push_xy_n"][0] == 0.0 and info["push_xy_n"][1] == info["push_n"]
        return np.array(vy), np.array(forces)

    calm, no_force = lateral_velocity(None)
    pushed, force = lateral_velocity(push)
    assert np.all(no_force == 0.0) and force.max() == 80.0
    # 80 N for 0.1 s on 31.6 kg: about +0.25 m/s of lateral velocity (feet friction takes some).
    assert pushed.max() - calm.max() > 0.1


def test_push_directions_fixed_and_random():
    fixed = PushConfig(force_n=10.0, direction="fixed", angle_deg=30.0, start_s=0.0)
    np.testing.assert_allclose(fixed.force_at(0.1), (10 * np.cos(np.pi / 6), 5.0))
    rand = PushConfig(force_n=10.0, duration_s=0.1, interval_s=1.0, start_s=0.5, direction="random")
    assert rand.count(0.5) == 0 and rand.count(0.51) == 1 and rand.count(3.0) == 3
    angles = rand.draw_angles(np.random.default_rng(0), 3.0)
    assert angles.shape == (3,) and np.all((angles >= 0) & (angles < 2 * np.pi))
    np.testing.assert_allclose(rand.force_at(1.5, angles), 10 * np.array(
        [np.cos(angles[1]), np.sin(angles[1])]))  # fmt: skip
    with pytest.raises(ValueError, match="heading"):
        rand.force_at(0.5)
    with pytest.raises(ValueError):
        PushConfig(direction="sideways")


def _displacement(push, steps=30):
    env = SpotGymEnv(push=push, reset_noise=False, episode_steps=100)
    _, info = env.reset(seed=0)
    start = info["base_pos_m"][:2].copy()
    forces = []
    for _ in range(steps):
        _, _, terminated, _, info = env.step(np.zeros(12, np.float32))
        forces.append(info["push_xy_n"])
        assert not terminated
    return info["base_pos_m"][:2] - start, np.array(forces)


@pytest.mark.parametrize("angle_deg", [0.0, 90.0, 225.0])
def test_a_push_from_a_given_direction_moves_the_robot_that_way(angle_deg):
    push = PushConfig(force_n=150.0, duration_s=0.2, interval_s=10.0, start_s=0.2,
                      direction="fixed", angle_deg=angle_deg)  # fmt: skip
    moved, forces = _displacement(push)
    calm, _ = _displacement(None)
    moved -= calm
    heading = np.degrees(np.arctan2(moved[1], moved[0]))
    assert np.linalg.norm(moved) > 0.03  # 30 N·s on 31.6 kg: ~1 m/s before the feet resist
    assert abs((heading - angle_deg + 180.0) % 360.0 - 180.0) < 25.0, heading
    assert np.max(np.linalg.norm(forces, axis=1)) == pytest.approx(150.0)


def test_random_pushes_are_seeded_and_change_direction():
    push = PushConfig(force_n=50.0, duration_s=0.04, interval_s=0.1, start_s=0.0,
                      direction="random")  # fmt: skip

    def headings(seed):
        env = SpotGymEnv(push=push, episode_steps=25)
        env.reset(seed=seed)
        out = []
        for _ in range(25):  # one push every 5 control steps, each held for 2 steps
            info = env.step(np.zeros(12, np.float32))[4]
            if np.any(info["push_xy_n"]):
                assert np.linalg.norm(info["push_xy_n"]) == pytest.approx(50.0)
                out.append(np.arctan2(info["push_xy_n"][1], info["push_xy_n"][0]))
        return np.array(out)

    a, b, c = headings(3), headings(3), headings(4)
    np.testing.assert_array_equal(a, b)
    assert len(a) == 10 and np.array_equal(a[::2], a[1::2])  # one heading through a push
    assert len(np.unique(a)) == 5 and not np.allclose(a, c)
    # Drawn after the reset perturbation: the episode's start does not depend on the pushes.
    plain, pushed = SpotGymEnv(episode_steps=25), SpotGymEnv(push=push, episode_steps=25)
    np.testing.assert_array_equal(plain.reset(seed=3)[0], pushed.reset(seed=3)[0])


def test_action_queue_delays_by_exactly_n_steps():
    home = np.zeros(3, np.float32)
    queue = action_delay.initial_queue(2, home)
    applied = []
    for k in range(1, 6):
        out, queue = action_delay.delay(queue, np.full(3, k, np.float32))
        applied.append(out[0])
    assert applied == [0.0, 0.0, 1.0, 2.0, 3.0]
    same, empty = action_delay.delay(action_delay.initial_queue(0, home), np.ones(3))
    assert np.all(same == 1.0) and empty.shape == (0, 3)
    # The same functions under jit (a JAX env can carry the queue in its state).
    jq = action_delay.initial_queue(1, jax.numpy.zeros(3))
    out, jq = jax.jit(action_delay.delay)(jq, jax.numpy.ones(3))
    assert np.all(np.asarray(out) == 0.0) and np.all(np.asarray(jq) == 1.0)


@pytest.mark.parametrize("latency", [0, 1, 3])
def test_latency_applies_each_action_n_steps_later(latency):
    env = SpotGymEnv(latency_steps=latency, reset_noise=False, episode_steps=20)
    _, info = env.reset(seed=0)
    np.testing.assert_array_equal(info["action_applied"], env.home_action)
    rng = np.random.default_rng(0)
    sent = [rng.uniform(-0.5, 0.5, 12).astype(np.float32) for _ in range(8)]
    for k, action in enumerate(sent):
        info = env.step(action)[4]
        want = sent[k - latency] if k >= latency else env.home_action
        np.testing.assert_array_equal(info["action_applied"], want)
        ctrl = np.clip(env.index.home_ctrl + 0.3 * want, *env.index.joint_ranges.T)
        np.testing.assert_allclose(env.data.ctrl[env.index.actuator_ids], ctrl, atol=1e-6)
    # A new episode starts from a fresh queue of home actions.
    env.reset(seed=0)
    applied = env.step(np.ones(12, np.float32))[4]["action_applied"]
    np.testing.assert_array_equal(applied, np.ones(12) if latency == 0 else env.home_action)


def test_paper_action_mode_queues_the_action_of_the_home_targets():
    env = SpotGymEnv(EnvConfig(action_mode="paper"), latency_steps=1, reset_noise=False)
    env.reset(seed=0)
    env.step(np.zeros(12, np.float32))
    ctrl = env.data.ctrl[env.index.actuator_ids]
    np.testing.assert_allclose(ctrl, env.index.home_ctrl, atol=1e-6)


def test_motor_strength_scales_torque_and_its_limit():
    env = SpotGymEnv(reset_noise=False, episode_steps=50)
    knee = env.index.qpos_adr[2]  # fl_kn, limit 115 N·m, kp = 300 N·m/rad
    ids = env.index.actuator_ids

    def torque_at(offset):
        qpos = env.index.home_qpos.copy()
        qpos[knee] += offset
        _, info = env.reset(seed=0, options={"qpos": qpos, "qvel": np.zeros(env.model.nv)})
        return info["abs_torque_nm"][2]

    assert torque_at(0.2) == pytest.approx(60.0, rel=1e-6) and torque_at(0.5) == 115.0
    env.motor_strength = 0.5
    assert env.model.actuator_gainprm[ids[0], 0] == 150.0
    np.testing.assert_allclose(env.model.actuator_biasprm[ids[0], :3], [0.0, -150.0, -3.0])
    assert torque_at(0.2) == pytest.approx(30.0, rel=1e-6)  # the same error, half the torque
    assert torque_at(0.5) == pytest.approx(57.5)  # 75 N·m asked, saturates at half the limit
    assert env.sim.mj_model.actuator_gainprm[ids[0], 0] == 300.0  # the nominal model untouched
    env.motor_strength = 0.3  # too weak to hold the stance: it sinks
    env.reset(seed=0)
    for _ in range(50):
        info = env.step(np.zeros(12, np.float32))[4]
    assert info["com_height_m"] < env.targets.nominal_com_height - 0.1
    env.motor_strength = 1.0
    np.testing.assert_array_equal(env.model.jnt_actfrcrange, env.sim.mj_model.jnt_actfrcrange)
    with pytest.raises(ValueError):
        env.motor_strength = 0.0


def test_observation_noise_whole_and_per_field():
    assert perturb.parse_obs_noise("0.02") == 0.02
    assert perturb.parse_obs_noise("gyro=0.1, joint_vel=0.2") == {"gyro": 0.1, "joint_vel": 0.2}
    std = perturb.obs_noise_std({"gyro": 0.1}, OBS_SLICES, OBS_SIZE)
    assert std[OBS_SLICES["gyro"]].tolist() == pytest.approx([0.1] * 3) and std.sum() == 0.1 * 3
    assert perturb.obs_noise_std(0.0, OBS_SLICES, OBS_SIZE) is None
    with pytest.raises(ValueError, match="unknown"):
        perturb.obs_noise_std({"elbow": 0.1}, OBS_SLICES, OBS_SIZE)

    clean = SpotGymEnv(reset_noise=False)
    truth = clean.reset(seed=0)[0]
    env = SpotGymEnv(reset_noise=False, obs_noise=0.05)
    noisy, again = env.reset(seed=0)[0], env.reset(seed=0)[0]
    np.testing.assert_array_equal(noisy, again)  # seeded
    assert 0.03 < np.std(noisy - truth) < 0.07 and np.all(noisy != truth)
    env.obs_noise = {"gyro": 0.1}
    noisy = env.reset(seed=0)[0]
    gyro = np.zeros(OBS_SIZE, bool)
    gyro[OBS_SLICES["gyro"]] = True
    np.testing.assert_array_equal(noisy[~gyro], truth[~gyro])
    assert np.all(noisy[gyro] != truth[gyro])


def test_foot_contact_and_speed_info(env):
    env.reset(seed=0, options={"qpos": env.index.home_qpos, "qvel": np.zeros(env.model.nv)})
    for _ in range(25):
        info = env.step(np.zeros(12, np.float32))[4]
    # Standing still: every foot carries its share of the 31.6 kg, none slides.
    assert np.all(info["foot_force_n"] > 40) and info["foot_force_n"].sum() == pytest.approx(
        env.model.body_subtreemass[env.index.base_body_id] * 9.81, rel=0.05)  # fmt: skip
    assert np.all(info["foot_speed_m_s"] < 0.01)
    # The feet's world x, y in LEG_NAMES order (fl, fr, hl, hr): front ahead of the base, left
    # to its left, where the sphere centres are.
    rel = info["foot_xy_m"] - info["base_pos_m"][:2]
    assert rel.shape == (4, 2) and np.all(rel[:2, 0] > 0.2) and np.all(rel[2:, 0] < -0.2)
    assert np.all(rel[[0, 2], 1] > 0.05) and np.all(rel[[1, 3], 1] < -0.05)
    np.testing.assert_array_equal(
        info["foot_xy_m"], env.data.geom_xpos[env.index.foot_geom_ids, :2]
    )
    # In the air, the base moving at 1 m/s along x and spinning at ω (body frame = world frame at
    # the home orientation): each foot's lowest point moves at v + ω × (p − base), horizontally.
    qpos = env.index.home_qpos.copy()
    qpos[env.index.root_qpos_adr + 2] = 2.0
    qvel = np.zeros(env.model.nv)
    omega = np.array([2.0, -1.5, 0.7])
    qvel[env.index.root_dof_adr : env.index.root_dof_adr + 6] = [1.0, 0.0, 0.0, *omega]
    _, info = env.reset(seed=0, options={"qpos": qpos, "qvel": qvel})
    assert np.all(info["foot_force_n"] == 0.0)
    base = env.data.xpos[env.index.base_body_id]
    lowest = env.data.geom_xpos[env.index.foot_geom_ids] - [0, 0, 0.036]
    v = np.array([1.0, 0.0, 0.0]) + np.cross(omega, lowest - base)
    np.testing.assert_allclose(info["foot_speed_m_s"], np.hypot(v[:, 0], v[:, 1]), atol=1e-9)
    assert yaw(info["base_quat"]) == pytest.approx(0.0, abs=1e-12)


RENDER = """
import numpy as np
from quadjax.deploy.gym_env import SpotGymEnv
env = SpotGymEnv(render_mode="rgb_array", width=96, height=64, episode_steps=2)
env.reset(seed=0)
frame = env.render()
print(frame.shape, frame.dtype, frame.std() > 5, SpotGymEnv(episode_steps=1).render() is None)
"""


def test_render_rgb_array():
    """In a child process: the GL backend is chosen when mujoco is first imported."""
    out = subprocess.run([sys.executable, "-c", RENDER], capture_output=True, text=True,
                         timeout=120, env={**os.environ, "MUJOCO_GL": "egl"})  # fmt: skip
    if out.returncode and ("EGL" in out.stderr or "OpenGL" in out.stderr):
        pytest.skip(f"EGL rendering unavailable: {out.stderr.strip().splitlines()[-1]}")
    assert out.returncode == 0, out.stderr
    assert out.stdout.splitlines()[-1].split() == ["(64,", "96,", "3)", "uint8", "True", "True"]


def test_env_config_drives_the_control_loop():
    config = EnvConfig(ctrl_dt=0.04, sim_dt=0.004, action_scale=0.5)
    env = SpotGymEnv(config, reset_noise=False)
    env.reset(seed=0)
    action = np.full(12, 0.5, np.float32)
    _, _, _, _, info = env.step(action)
    assert info["time_s"] == pytest.approx(0.04)  # 10 substeps of 4 ms
    want = np.clip(env.index.home_ctrl + 0.25, env.index.joint_ranges[:, 0],
                   env.index.joint_ranges[:, 1])  # fmt: skip
    np.testing.assert_allclose(env.data.ctrl, want, atol=1e-6)
    assert dataclasses.replace(config, randomize=env.config.randomize) == env.config
