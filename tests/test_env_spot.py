"""The batched MJX env: no NaN under random actions, falls terminate and reset, truncation is
separate, and one step matches plain MuJoCo."""

import copy

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from quadjax.env import EnvConfig, SpotEnv, randomize
from quadjax.env.obs import OBS_SLICES
from quadjax.env.spot import METRIC_NAMES

N = 16  # envs of the compiled batch: a batch, and cheap to step 200 times unoptimized (conftest.py)


@pytest.fixture(scope="module")
def env():
    return SpotEnv()


@pytest.fixture(scope="module")
def vstep(env):
    return jax.jit(jax.vmap(env.step))


@pytest.fixture(scope="module")
def start(env):
    return jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), N))


def _set(state, i, **fields):
    """State with env i's entries replaced: data fields by name, or ``step``."""
    data = state.data
    for name, value in fields.items():
        if name != "step":
            data = data.replace(**{name: getattr(data, name).at[i].set(value)})
    state = state.replace(data=data)
    if "step" in fields:
        state = state.replace(step=state.step.at[i].set(fields["step"]))
    return state


def test_reset_state(env, start):
    assert env.observation_size == 48 and env.action_size == 12
    assert start.obs.shape == (N, 48) and start.next_obs.shape == (N, 48)
    assert start.reward.shape == start.terminated.shape == start.truncated.shape == (N,)
    assert set(start.metrics) == set(METRIC_NAMES)
    np.testing.assert_array_equal(start.step, 0)
    idx = env.index
    joints = np.asarray(start.data.qpos[:, idx.qpos_adr])
    offset = joints - idx.home_qpos[idx.qpos_adr]
    assert 0 < np.abs(offset).max() <= env.config.reset_joint_noise + 1e-6  # perturbed, slightly
    np.testing.assert_allclose(start.obs[:, OBS_SLICES["joint_pos"]], joints, rtol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(start.obs[:, OBS_SLICES["orientation"]], axis=1), 1,
                               rtol=1e-5)  # fmt: skip
    # Every env draws its own physics.
    assert len(np.unique(np.asarray(start.params.ground_friction))) == N


def test_200_random_steps_over_16_envs_stay_finite(env, vstep, start):
    rng = np.random.default_rng(0)
    state, ended = start, 0
    for _ in range(200):
        prev_step = np.asarray(state.step)
        action = jnp.asarray(rng.uniform(-1, 1, (N, 12)), jnp.float32)
        state = vstep(state, action)
        for leaf in (state.obs, state.next_obs, state.reward, *state.metrics.values()):
            assert np.all(np.isfinite(np.asarray(leaf)))
        done = np.asarray(state.terminated + state.truncated) > 0
        assert np.all(np.asarray(state.terminated) * np.asarray(state.truncated) == 0)
        np.testing.assert_array_equal(state.step, np.where(done, 0, prev_step + 1))
        ended += done.sum()
    assert np.all(np.isfinite(np.asarray(state.data.qpos)))
    assert np.all(np.asarray(state.truncated) == 0)  # 200 < 1000 steps
    # Random residual actions around the home pose mostly keep Spot up for 4 s.
    assert ended < N
    assert float(jnp.mean(state.metrics["cog_dev_in"])) < 3.0


def test_fall_terminates_and_resets_with_new_physics(env, vstep, start):
    roll90 = jnp.asarray([np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0])
    qpos = start.data.qpos[0].at[3:7].set(roll90)
    state = _set(start, 0, qpos=qpos)
    out = vstep(state, jnp.zeros((N, 12)))
    assert float(out.terminated[0]) == 1.0 and float(out.truncated[0]) == 0.0
    assert np.all(np.asarray(out.terminated[1:]) == 0)
    # next_obs is the fallen successor; obs and data already hold the next episode.
    orient = OBS_SLICES["orientation"]
    assert abs(float(out.next_obs[0, orient][1])) > 0.6
    np.testing.assert_allclose(out.obs[0, orient], [1, 0, 0, 0], atol=1e-6)
    assert int(out.step[0]) == 0
    np.testing.assert_allclose(out.data.qpos[0, :7], env.index.home_qpos[:7], atol=1e-6)
    np.testing.assert_allclose(out.data.time[0], 0.0)
    assert float(out.params.ground_friction[0]) != float(start.params.ground_friction[0])
    assert not np.allclose(out.params.link_mass_scale[0], start.params.link_mass_scale[0])
    # The others continue with their physics.
    np.testing.assert_array_equal(out.step[1:], 1)
    np.testing.assert_array_equal(out.params.ground_friction[1:], start.params.ground_friction[1:])
    np.testing.assert_array_equal(out.obs[1:], out.next_obs[1:])


def test_cached_reset_restarts_from_the_refreshed_start_and_keeps_the_physics(env, vstep):
    cached = SpotEnv(EnvConfig(reset_mode="cached"))
    n = N  # vstep's compiled batch size
    first = jax.jit(jax.vmap(cached.reset))(jax.random.split(jax.random.PRNGKey(1), n))
    state = jax.jit(jax.vmap(cached.refresh_start))(first)
    assert not np.allclose(state.start.params.ground_friction, first.start.params.ground_friction)
    assert not np.allclose(state.start.qpos, first.start.qpos)
    # Until an episode ends, the cached mode (n forward passes) steps exactly like the fresh one.
    cstep = jax.jit(jax.vmap(cached.step))
    a, b = state, state.replace(start=None)
    for _ in range(5):
        a, b = cstep(a, jnp.zeros((n, 12))), vstep(b, jnp.zeros((n, 12)))
        # Same operations, compiled in another graph: float32 rounding apart (joint angles measured
        # within 2e-5 rad; the servo torques, Kp 300, amplify that to a few 1e-3 N·m).
        np.testing.assert_allclose(a.data.qpos, b.data.qpos, atol=1e-4)
        np.testing.assert_allclose(a.next_obs, b.next_obs, rtol=1e-2, atol=1e-2)
        np.testing.assert_allclose(a.reward, b.reward, atol=1e-4)
        np.testing.assert_array_equal(a.terminated, b.terminated)
    # A fall restarts env 0 from its start: pose, first observation, physics, no forward pass.
    roll90 = jnp.asarray([np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0])
    fallen = _set(a, 0, qpos=a.data.qpos[0].at[3:7].set(roll90))
    out = cstep(fallen, jnp.zeros((n, 12)))
    assert float(out.terminated[0]) == 1.0 and int(out.step[0]) == 0
    np.testing.assert_array_equal(out.data.qpos[0], state.start.qpos[0])
    np.testing.assert_array_equal(out.data.qvel[0], state.start.qvel[0])
    np.testing.assert_array_equal(out.obs[0], state.start.obs[0])
    np.testing.assert_array_equal(out.data.ctrl[0], np.float32(env.index.home_ctrl))
    assert float(out.data.time[0]) == 0.0
    got, want = jax.tree.leaves(out.params), jax.tree.leaves(state.start.params)
    for g, w in zip(got, want, strict=True):
        np.testing.assert_array_equal(g[0], w[0])
    np.testing.assert_array_equal(out.step[1:], 6)
    np.testing.assert_array_equal(out.obs[1:], out.next_obs[1:])
    np.testing.assert_array_equal(out.params.ground_friction[1:], a.params.ground_friction[1:])
    # The restarted episode runs on: its next step is an ordinary transition.
    again = cstep(out, jnp.zeros((n, 12)))
    assert float(again.terminated[0]) == 0.0 and int(again.step[0]) == 1
    assert np.all(np.isfinite(np.asarray(again.next_obs)))


def test_time_limit_truncates_without_terminating(env, vstep, start):
    state = _set(start, 2, step=env.config.episode_length - 1)
    out = vstep(state, jnp.zeros((N, 12)))
    assert float(out.truncated[2]) == 1.0 and float(out.terminated[2]) == 0.0
    assert int(out.step[2]) == 0
    assert not np.allclose(out.obs[2], out.next_obs[2])  # next_obs: the successor, for bootstrap
    assert np.all(np.asarray(out.truncated[3:]) == 0)


def test_is_fallen_thresholds(env):
    qpos = np.array(env.index.home_qpos, np.float32)
    assert not bool(env.is_fallen(qpos))
    low = qpos.copy()
    low[2] = env.config.min_base_height - 0.01
    assert bool(env.is_fallen(low))
    tilt = env.config.max_tilt
    for angle, fallen in ((tilt - 0.02, False), (tilt + 0.02, True)):
        q = qpos.copy()
        q[3:7] = [np.cos(angle / 2), 0.0, np.sin(angle / 2), 0.0]  # pitch
        assert bool(env.is_fallen(q)) == fallen


def test_action_mappings():
    residual = SpotEnv()
    idx = residual.index
    lo, hi = idx.joint_ranges[:, 0], idx.joint_ranges[:, 1]
    np.testing.assert_allclose(residual.action_to_ctrl(jnp.zeros(12)), idx.home_ctrl, atol=1e-6)
    up = np.clip(idx.home_ctrl + 0.3, lo, hi)
    np.testing.assert_allclose(residual.action_to_ctrl(jnp.ones(12)), up, atol=1e-6)
    np.testing.assert_allclose(residual.action_to_ctrl(5 * jnp.ones(12)), up, atol=1e-6)
    paper = SpotEnv(EnvConfig(action_mode="paper"))
    a = jnp.full(12, 0.1)
    np.testing.assert_allclose(paper.action_to_ctrl(a), np.clip(0.1 * np.pi, lo, hi), atol=1e-6)
    np.testing.assert_allclose(paper.action_to_ctrl(-jnp.ones(12)), lo, atol=1e-6)


def test_one_step_matches_plain_mujoco(env, vstep, start):
    """The fused substep loop is n × mj_step, with the env's randomized physics written in."""
    rng = np.random.default_rng(1)
    action = jnp.asarray(rng.uniform(-1, 1, (N, 12)), jnp.float32)
    out = vstep(start, action)
    i, idx, t = 5, env.index, env.targets
    m = copy.deepcopy(env.mj_model)
    p = jax.tree.map(lambda x: x[i], start.params)
    randomize.apply_mujoco(m, env.mj_model, p, t)
    d = mujoco.MjData(m)
    d.qpos[:] = start.data.qpos[i]
    d.qvel[:] = start.data.qvel[i]
    d.qacc_warmstart[:] = start.data.qacc_warmstart[i]
    d.ctrl[:] = env.action_to_ctrl(action[i])
    for _ in range(env.config.n_substeps):
        mujoco.mj_step(m, d)
    np.testing.assert_allclose(out.data.qpos[i], d.qpos, atol=2e-4)
    np.testing.assert_allclose(out.data.qvel[i], d.qvel, atol=2e-2)
    com = d.subtree_com[idx.base_body_id, 2]
    dev = abs(com - float(p.com_height)) / 0.0254
    assert float(out.metrics["cog_dev_in"][i]) == pytest.approx(dev, abs=2e-3)
    assert float(out.metrics["forward_velocity"][i]) == pytest.approx(d.qvel[0], abs=2e-3)
    torque = np.abs(d.actuator_force).sum() / idx.torque_limits.sum()
    assert float(out.metrics["torque_term"][i]) == pytest.approx(torque, rel=2e-3)
    joint_torque = OBS_SLICES["joint_torque"]
    np.testing.assert_allclose(out.next_obs[i, joint_torque], d.actuator_force, atol=0.1)
