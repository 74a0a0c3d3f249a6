"""Sim-to-sim: the MJX env and the plain-MuJoCo Gymnasium env agree over 1 s of the same actions.

Both start from the same state (the MJX env's reset) and receive the same open-loop action
sequence: every joint follows 0.5 · sin(2π · 1.5 Hz · t + φ_j), φ_j spread over the 12 joints,
which shifts the base by several centimetres and makes and breaks foot contacts.

Tolerance, and why. MJX runs in float32, MuJoCo in float64, and both run the same Newton solver for
the same fixed number of iterations, so the two trajectories differ by rounding that the contacts
amplify over the 250 physics steps: measured at 1 s, about 1e-5 m on the base, 5e-5 rad on the
joints and 1e-5 m on the COM height. The bounds below (1e-3 m / rad, COM 2.5e-4 m = 0.01 in,
reward 1e-3 per step) leave a 20-100x margin for other CPUs and library versions, and are still
far below what a real mismatch produces: a 10 % change of the action scale or one substep more
per control step moves the trajectory by more than 1e-2 (checked below).
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from quadjax.deploy.gym_env import SpotGymEnv
from quadjax.env import EnvConfig, RandomizeConfig, SpotEnv

EXTRAS = ("projected_gravity", "last_action", "foot_contacts", "earlier_actions")
CONFIG = EnvConfig(randomize=RandomizeConfig(enabled=False), obs_extras=EXTRAS)
CONTACTS = slice(48 + 3 + 12, 48 + 3 + 12 + 4)  # binary flags: may flip at a touchdown instant
SECONDS = 1.0
POS_TOL, COM_TOL, REWARD_TOL = 1e-3, 2.5e-4, 1e-3

pytestmark = pytest.mark.slow


def actions(config: EnvConfig) -> np.ndarray:
    steps = round(SECONDS / config.ctrl_dt)
    t = config.ctrl_dt * np.arange(steps)[:, None]
    phase = np.linspace(0.0, 2.0 * np.pi, 12, endpoint=False)[None]
    return (0.5 * np.sin(2.0 * np.pi * 1.5 * t + phase)).astype(np.float32)


@pytest.fixture(scope="module")
def mjx_run():
    env = SpotEnv(CONFIG)
    state = jax.jit(env.reset)(jax.random.PRNGKey(3))  # eager MJX is far slower than a compile

    def roll(state, acts):
        def one(s, a):
            s = env.transition(s, a)
            com = s.data.subtree_com[env.index.base_body_id, 2]
            return s, (s.data.qpos, s.obs, s.reward, com)

        return jax.lax.scan(one, state, acts)[1]

    qpos, obs, reward, com = jax.device_get(jax.jit(roll)(state, jnp.asarray(actions(CONFIG))))
    start = {"qpos": np.asarray(state.data.qpos), "qvel": np.asarray(state.data.qvel)}
    return start, np.asarray(state.obs), qpos, obs, reward, com


def mujoco_run(config: EnvConfig, start: dict) -> tuple:
    env = SpotGymEnv(config, episode_steps=10_000)
    obs0, _ = env.reset(seed=0, options=start)
    qpos, obs, reward, com = [], [], [], []
    for a in actions(CONFIG):
        o, r, terminated, _, info = env.step(a)
        assert not terminated
        qpos.append(env.data.qpos.copy())
        obs.append(o)
        reward.append(r)
        com.append(info["com_height_m"])
    return obs0, np.array(qpos), np.array(obs), np.array(reward), np.array(com)


def test_mujoco_follows_mjx_for_one_second(mjx_run):
    start, mjx_obs0, mjx_qpos, mjx_obs, mjx_reward, mjx_com = mjx_run
    obs0, qpos, obs, reward, com = mujoco_run(CONFIG, start)
    assert qpos.shape == mjx_qpos.shape == (50, 19)
    # The sequence really moves the robot (otherwise agreement would be trivial).
    assert np.ptp(qpos[:, 0]) > 0.02 and np.ptp(qpos[:, 2]) > 0.02
    np.testing.assert_allclose(obs0, mjx_obs0, atol=1e-3, rtol=1e-4)
    np.testing.assert_allclose(qpos[:, :3], mjx_qpos[:, :3], atol=POS_TOL, rtol=0)
    np.testing.assert_allclose(qpos[:, 3:7], mjx_qpos[:, 3:7], atol=POS_TOL, rtol=0)
    np.testing.assert_allclose(qpos[:, 7:], mjx_qpos[:, 7:], atol=POS_TOL, rtol=0)
    np.testing.assert_allclose(com, mjx_com, atol=COM_TOL, rtol=0)
    np.testing.assert_allclose(reward, mjx_reward, atol=REWARD_TOL, rtol=0)
    # The observation the policy sees: joint angles tightly, the rest relative to its scale.
    np.testing.assert_allclose(obs[:, :12], mjx_obs[:, :12], atol=POS_TOL, rtol=0)
    assert obs.shape[1] == 48 + 3 + 12 + 4 + 24
    continuous = np.r_[0 : CONTACTS.start]
    scale = np.abs(mjx_obs[:, continuous]).max(axis=0) + 1e-3
    assert np.max(np.abs(obs[:, continuous] - mjx_obs[:, continuous]) / scale) < 0.05
    acts = actions(CONFIG)
    np.testing.assert_allclose(obs[:, 51:63], acts, atol=1e-6)  # the last action
    # The two before it, newer first, zeros before the first steps: the same in both simulators.
    padded = np.concatenate([np.zeros((2, 12)), acts])  # row k + 2: the action of step k
    earlier = np.concatenate([padded[1:-1], padded[:-2]], axis=1)
    np.testing.assert_allclose(obs[:, CONTACTS.stop :], earlier, atol=1e-6)
    np.testing.assert_array_equal(obs[:, CONTACTS.stop :], mjx_obs[:, CONTACTS.stop :])
    assert 0 < mjx_obs[:, CONTACTS].mean() < 1  # feet lift and land
    assert np.mean(obs[:, CONTACTS] == mjx_obs[:, CONTACTS]) >= 0.95


@pytest.mark.parametrize(
    "changed",
    [
        dataclasses.replace(CONFIG, action_scale=0.9 * CONFIG.action_scale),
        dataclasses.replace(CONFIG, ctrl_dt=CONFIG.ctrl_dt + CONFIG.sim_dt),
    ],
    ids=["action_scale-10%", "one-more-substep"],
)
def test_tolerance_detects_a_real_mismatch(mjx_run, changed):
    start, _, mjx_qpos, *_ = mjx_run
    _, qpos, *_ = mujoco_run(changed, start)
    assert np.abs(qpos - mjx_qpos).max() > 10 * POS_TOL
