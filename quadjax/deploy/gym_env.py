"""Spot as a Gymnasium env over plain MuJoCo (the C engine), with the training env's code paths.

``SpotGymEnv`` compiles the same ``scene.xml`` and runs the same control loop as the MJX env
(``quadjax.env.spot.SpotEnv``): an action in [−1, 1]¹² becomes PD position targets through
``SpotEnv.action_to_ctrl``, then ``EnvConfig.n_substeps`` ``mj_step`` calls of ``sim_dt`` each.
Observation, reward and fall check are the env package's own functions (``obs.observation_from_
arrays``, ``reward.compute_reward``, ``SpotEnv.is_fallen``), jitted once and fed the ``MjData``
arrays. As after ``mjx.step``, sensors, actuator forces and the COM come from the forward pass at
the start of the last substep.

Defaults are those of deployment: nominal physics, no sensor noise. ``randomize=True`` draws the
Table 2 physics at every reset with ``quadjax.env.randomize.draw`` and adds the training gyro noise;
``reset(options={"params": DomainParams})`` fixes the physics instead (see ``fixed_params``).
Robustness options, each on its own: ``push`` (horizontal shoves of the base), ``latency_steps``
(actions applied N control steps late, ``quadjax.deploy.action_delay``), ``motor_strength``
(actuator gains and force limits × S) and ``obs_noise`` (Gaussian noise on the observation); see
``quadjax.deploy.perturb``. ``render()`` returns an RGB frame from the ``track`` camera (headless
machines: ``MUJOCO_GL=egl``).

With ``config.command.enabled`` (the joystick task) the observation ends with the command [3],
which the caller sets with ``set_command`` (it stays until set again; zero at construction: no
resampling here), and the reward adds the tracking terms (``quadjax.env.command``).
"""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path
from typing import Any

import gymnasium
import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from quadjax.deploy import action_delay
from quadjax.deploy.perturb import ObsNoise, PushConfig, obs_noise_std, scale_motors
from quadjax.env import command as command_lib
from quadjax.env import obs as obs_lib
from quadjax.env import randomize as randomize_lib
from quadjax.env import reward
from quadjax.env.config import EnvConfig
from quadjax.env.spot import SpotEnv
from quadjax.model import spot as spot_model

__all__ = ["PushConfig", "SpotGymEnv", "fixed_params"]


RESET_OPTIONS = ("params", "qpos", "qvel")
"""The keys ``SpotGymEnv.reset(options=...)`` reads."""


def fixed_params(
    targets: randomize_lib.DomainTargets,
    ground_friction: float | None = None,
    mass_scale: float = 1.0,
    joint_friction_scale: float = 1.0,
    payload_kg: float = 0.0,
    payload_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> randomize_lib.DomainParams:
    """Deterministic physics: one ground friction μ, one scale for every link mass, one joint-
    friction scale, a payload of ``payload_kg`` on the base (its centre ``payload_offset_m`` from
    the base COM, body frame; ``randomize.with_payload``). The reward's standing COM height follows
    the masses (and the ground, where ``targets`` has a rest table) as in training. Motor strength
    is the env's own option (``motor_strength``)."""
    nominal = randomize_lib.nominal_params(targets)
    mass = jnp.full(len(targets.link_body_ids), mass_scale, jnp.float32)
    ground = targets.nominal_ground_friction if ground_friction is None else ground_friction
    payload = None
    if payload_kg:
        payload = jnp.asarray([payload_kg, *payload_offset_m], jnp.float32)
    com = randomize_lib.standing_com_height(mass, targets, payload, ground)
    return randomize_lib.DomainParams(
        joint_friction_scale=nominal.joint_friction_scale * joint_friction_scale,
        link_mass_scale=mass,
        ground_friction=jnp.asarray(ground, jnp.float32),
        com_height=jnp.asarray(com, jnp.float32),
        payload=payload,
    )


class SpotGymEnv(gymnasium.Env):
    """Gymnasium API over ``mujoco.MjModel`` / ``MjData``; one env, float32 observations [48].

    ``step`` returns ``info`` with every per-step metric of the MJX env (``reward/<term>``,
    ``cog_dev_in``, ``forward_velocity``, ``torque_term``) and ``com_height_m`` (whole-body COM z,
    m), ``cog_offset_in`` (COM height − the reward's standing COM height, in, signed),
    ``base_pos_m`` ([3] base origin, world), ``base_quat`` ([4] base orientation, wxyz),
    ``base_vel_m_s`` ([3] base origin velocity, world), ``abs_torque_nm`` ([12] |actuator force|),
    ``torque_limit_nm`` ([12] the actuators' force limits, motor strength included),
    ``foot_force_n`` ([4] foot touch sensors, N), ``foot_speed_m_s`` ([4] horizontal speed of each
    foot sphere's lowest point, world), ``foot_xy_m`` ([4, 2] each foot sphere's centre, world x,
    y), ``push_n`` (world-y force on the base during the step's last
    substep, N), ``push_xy_n`` ([2] world x, y force), ``action_applied`` ([12] the action that
    drove this step, after the latency queue) and ``time_s``. Feet are in
    ``LEG_NAMES`` order. With commands on, also ``command`` ([3] the command this step answered),
    ``velocity_heading`` ([2] base v_x, v_y in the heading frame, m/s), ``yaw_rate`` (rad/s) and
    the tracking metrics (``reward/tracking_*``, ``tracking_*_error``).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(
        self,
        config: EnvConfig | None = None,
        *,
        model_path: Path | str | None = None,
        randomize: bool = False,
        push: PushConfig | None = None,
        latency_steps: int = 0,
        motor_strength: float = 1.0,
        obs_noise: ObsNoise = 0.0,
        episode_steps: int | None = None,
        reset_noise: bool = True,
        render_mode: str | None = None,
        width: int = 640,
        height: int = 480,
        camera: str = "track",
    ):
        config = config or EnvConfig()
        # The run's config randomizes for training; here the flag is the caller's choice, and it
        # means Table 2 (a run's motor-strength and payload ranges are training margins).
        config = dataclasses.replace(
            config, randomize=dataclasses.replace(config.randomize.table2(), enabled=randomize)
        )
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.config = config
        self.sim = SpotEnv(config, model_path)  # borrowed for its tables and pure functions
        self.model = copy.deepcopy(self.sim.mj_model)  # timestep already set to sim_dt
        self.data = mujoco.MjData(self.model)
        self.index, self.targets = self.sim.index, self.sim.targets
        self.push = push
        self.latency_steps = latency_steps
        """Control steps between an action's choice and its use (read at every reset)."""
        self.episode_steps = config.episode_length if episode_steps is None else episode_steps
        self.reset_noise = reset_noise
        self.render_mode, self.width, self.height, self.camera = render_mode, width, height, camera
        self.metadata = {**self.metadata, "render_fps": round(1.0 / config.ctrl_dt)}
        self._renderer: mujoco.Renderer | None = None
        self._nominal = copy.deepcopy(self.model)  # unrandomized values for apply_mujoco
        self.observation_space = gymnasium.spaces.Box(
            -np.inf, np.inf, (self.sim.observation_size,), np.float32
        )
        self.action_space = gymnasium.spaces.Box(-1.0, 1.0, (SpotEnv.action_size,), np.float32)
        self._to_ctrl = jax.jit(self.sim.action_to_ctrl)
        self._evaluate = jax.jit(self._evaluate_fn)
        self.params = randomize_lib.nominal_params(self.targets)
        self._step_count = 0
        self._actions = np.zeros((self.sim.history_len, SpotEnv.action_size), np.float32)
        self.obs_noise = obs_noise
        self.motor_strength = motor_strength
        # The action whose targets are the home pose: what the latency queue holds at reset.
        self.home_action = np.zeros(SpotEnv.action_size, np.float32)
        if config.action_mode == "paper":
            self.home_action = np.clip(self.index.home_ctrl / np.pi, -1, 1).astype(np.float32)
        self._queue = action_delay.initial_queue(latency_steps, self.home_action)
        self._push_angles = np.zeros(0)
        self._foot_radius = self.model.geom_size[self.index.foot_geom_ids, 0].copy()
        self.command = np.zeros(command_lib.COMMAND_SIZE, np.float32)
        self._obs = np.zeros(self.observation_space.shape, np.float32)

    def set_command(self, command) -> np.ndarray:
        """Command (v_x m/s, v_y m/s, ω_z rad/s) from now on: returns the last observation with
        it (act on that one); the next step's reward tracks it."""
        if not self.config.command.enabled:
            raise ValueError("set_command needs a config with command.enabled (a joystick run)")
        command = np.asarray(command, np.float32).reshape(-1)
        if command.shape != (command_lib.COMMAND_SIZE,) or not np.all(np.isfinite(command)):
            raise ValueError(f"a command is 3 finite numbers (v_x, v_y, w_z), got {command}")
        self.command = command
        self._obs[-command_lib.COMMAND_SIZE :] = command
        return self._obs.copy()

    @property
    def motor_strength(self) -> float:
        """Actuator gains and force limits relative to nominal (``perturb.scale_motors``)."""
        return self._motor_strength

    @motor_strength.setter
    def motor_strength(self, strength: float) -> None:
        scale_motors(self.model, self._nominal, self.index.actuator_ids, strength)
        self._motor_strength = float(strength)

    @property
    def obs_noise(self) -> ObsNoise:
        """σ of the Gaussian noise added to every observation (``perturb.ObsNoise``)."""
        return self._obs_noise

    @obs_noise.setter
    def obs_noise(self, spec: ObsNoise) -> None:
        size = self.observation_space.shape[0]
        self._obs_noise_std = obs_noise_std(spec, obs_lib.OBS_SLICES, size)
        self._obs_noise = spec

    # ---------------------------------------------------------------- pure pieces (jitted)

    def _evaluate_fn(
        self, qpos, qvel, actuator_force, sensordata, com_height, nominal_com, actions, command
    ):
        """Observation (with the config's extras and the command), reward, metrics and fall flag
        of the current ``MjData`` arrays; ``actions`` [history_len, 12] are the policy's latest
        actions, newest first, ``command`` [3] the command (read with commands on)."""
        idx = self.index
        obs = obs_lib.observation_from_arrays(qpos, qvel, actuator_force, sensordata, idx)
        obs = self.sim.with_command(self.sim._with_extras(obs, sensordata, actions), command)
        rew, metrics = reward.compute_reward(
            com_height=com_height,
            nominal_com_height=nominal_com,
            forward_velocity=qvel[idx.root_dof_adr],
            joint_torque=actuator_force[idx.actuator_ids],
            torque_limits=jnp.asarray(idx.torque_limits, jnp.float32),
            config=self.config.reward,
        )
        if self.config.command.enabled:
            tracking, more, velocity_xy, yaw_rate = self.sim.command_tracking(command, qpos, qvel)
            rew = rew + tracking
            metrics = {**metrics, **more, "yaw_rate": yaw_rate}
            metrics.update(velocity_heading_x=velocity_xy[0], velocity_heading_y=velocity_xy[1])
        return obs, rew, metrics, self.sim.is_fallen(qpos)

    def _read(self) -> tuple[np.ndarray, float, dict[str, float], bool]:
        d, idx = self.data, self.index
        obs, rew, metrics, fallen = self._evaluate(
            d.qpos, d.qvel, d.actuator_force, d.sensordata,
            d.subtree_com[idx.base_body_id, 2], self.params.com_height, self._actions,
            self.command,
        )  # fmt: skip
        obs = np.array(obs, np.float32)  # a writable copy
        rand = self.config.randomize
        if rand.enabled and rand.gyro_noise_std > 0:
            gyro = obs_lib.OBS_SLICES["gyro"]
            obs[gyro] += rand.gyro_noise_std * self.np_random.standard_normal(3).astype(np.float32)
        if self._obs_noise_std is not None:
            noise = self.np_random.standard_normal(obs.shape).astype(np.float32)
            obs += self._obs_noise_std * noise
        self._obs = obs.copy()
        return obs, float(rew), {k: float(v) for k, v in metrics.items()}, bool(fallen)

    def _apply_params(self, params: randomize_lib.DomainParams) -> None:
        """Write ``params`` into the ``MjModel`` exactly as ``randomize.apply`` does for MJX (and
        refresh ``body_subtreemass``, which plain MuJoCo's COM depends on)."""
        randomize_lib.apply_mujoco(self.model, self._nominal, params, self.targets)

    def _foot_speeds(self) -> np.ndarray:
        """[4] horizontal speed of the lowest point of each foot sphere (fixed to the shank), m/s.

        v = v_centre + ω × (−r ẑ): zero for a foot rolling without slip, the sliding speed
        otherwise. Velocities from the last forward pass, as the touch sensors.
        """
        vel = np.zeros(6)
        out = np.zeros(len(self.index.foot_geom_ids))
        for i, geom in enumerate(self.index.foot_geom_ids):
            mujoco.mj_objectVelocity(self.model, self.data, mujoco.mjtObj.mjOBJ_GEOM, geom, vel, 0)
            r = self._foot_radius[i]  # vel = [ω (3), v (3)], world frame
            out[i] = np.hypot(vel[3] - r * vel[1], vel[4] + r * vel[0])
        return out

    def _info(self) -> dict[str, Any]:
        d, idx = self.data, self.index
        sensor = idx.sensor_slices
        return {
            "com_height_m": float(d.subtree_com[idx.base_body_id, 2]),
            "base_pos_m": d.qpos[idx.base_pos].copy(),
            "base_quat": d.qpos[idx.base_quat].copy(),
            "base_vel_m_s": d.qvel[idx.base_linvel].copy(),
            "abs_torque_nm": np.abs(d.actuator_force[idx.actuator_ids]),
            "torque_limit_nm": self.model.actuator_forcerange[idx.actuator_ids, 1].copy(),
            "foot_force_n": np.array([d.sensordata[sensor[f"{leg}_contact"]][0]
                                      for leg in spot_model.LEG_NAMES]),
            "foot_speed_m_s": self._foot_speeds(),
            "foot_xy_m": d.geom_xpos[idx.foot_geom_ids, :2].copy(),
            "push_n": float(d.xfrc_applied[idx.base_body_id, 1]),
            "push_xy_n": d.xfrc_applied[idx.base_body_id, :2].copy(),
            "time_s": float(d.time),
        }  # fmt: skip

    # ---------------------------------------------------------------- Gymnasium API

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Home pose (+ the training reset noise unless ``reset_noise=False``).

        ``options``: ``params`` (``DomainParams``: fixed physics for this episode, e.g.
        ``fixed_params(env.targets, payload_kg=14)``), ``qpos`` [nq] / ``qvel`` [nv] (exact initial
        state, overriding the noise); any other key is a ``ValueError``, not ignored.
        """
        options = options or {}
        if unknown := sorted(set(options) - set(RESET_OPTIONS)):
            raise ValueError(
                f"unknown reset option(s) {', '.join(map(repr, unknown))}; known: "
                f"{', '.join(RESET_OPTIONS)} (physics such as a payload go in through "
                "params=fixed_params(env.targets, ...))"
            )
        super().reset(seed=seed)
        if "params" in options:
            params = options["params"]
        else:
            key = jax.random.PRNGKey(int(self.np_random.integers(2**31)))
            params = randomize_lib.draw(key, self.config.randomize, self.targets)
        self.params = jax.tree.map(np.asarray, params)
        self._apply_params(self.params)

        cfg, idx, d = self.config, self.index, self.data
        mujoco.mj_resetData(self.model, d)
        qpos = idx.home_qpos.copy()
        qvel = np.zeros(self.model.nv)
        if self.reset_noise:
            low, high = idx.joint_ranges[:, 0], idx.joint_ranges[:, 1]
            n = cfg.reset_joint_noise
            joints = qpos[idx.qpos_adr] + self.np_random.uniform(-n, n, len(idx.qpos_adr))
            qpos[idx.qpos_adr] = np.clip(joints, low, high)
            qvel = self.np_random.uniform(-cfg.reset_vel_noise, cfg.reset_vel_noise, qvel.shape)
        d.qpos[:] = options.get("qpos", qpos)
        d.qvel[:] = options.get("qvel", qvel)
        d.ctrl[:] = 0.0
        d.ctrl[idx.actuator_ids] = idx.home_ctrl
        mujoco.mj_forward(self.model, d)
        self._step_count = 0
        self._actions = np.zeros_like(self._actions)
        self._queue = action_delay.initial_queue(self.latency_steps, self.home_action)
        obs, _, _, _ = self._read()
        if self.push is not None:  # after the state and observation draws, which it leaves alone
            seconds = self.episode_steps * cfg.ctrl_dt
            self._push_angles = self.push.draw_angles(self.np_random, seconds)
        info = self._info()
        info["action_applied"] = self.home_action.copy()
        info["ground_friction"] = float(self.params.ground_friction)
        info["nominal_com_height_m"] = float(self.params.com_height)
        return obs, info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One control step of ``ctrl_dt`` (``n_substeps`` physics steps)."""
        d, idx = self.data, self.index
        command = self.command  # the command this action answered (as the MJX env's reward)
        action = np.clip(np.asarray(action, np.float32), -1.0, 1.0)
        applied, self._queue = action_delay.delay(self._queue, action)
        d.ctrl[idx.actuator_ids] = np.asarray(self._to_ctrl(applied))
        # The policy's own actions, newest first, as the training observation shows them.
        self._actions = np.concatenate([action[None], self._actions[:-1]])
        warnings_before = int(d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number)
        t0 = self._step_count * self.config.ctrl_dt
        for k in range(self.config.n_substeps):
            t = t0 + k * self.config.sim_dt
            force = self.push.force_at(t, self._push_angles) if self.push else (0.0, 0.0)
            d.xfrc_applied[idx.base_body_id, :2] = force
            mujoco.mj_step(self.model, d)
        self._step_count += 1
        # MuJoCo resets the data itself when accelerations blow up; count that as a fall, as the
        # MJX env does for non-finite states.
        diverged = int(d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number) > warnings_before
        diverged |= not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel)))
        obs, rew, metrics, fallen = self._read()
        if diverged:
            obs, rew = np.zeros_like(obs), 0.0
            metrics = dict.fromkeys(metrics, 0.0)
        terminated = fallen or diverged
        truncated = self._step_count >= self.episode_steps and not terminated
        info = {**metrics, **self._info(), "action_applied": applied, "diverged": diverged}
        nominal = float(self.params.com_height)
        info["cog_offset_in"] = reward.cog_offset_in(info["com_height_m"], nominal)
        if self.config.command.enabled:
            info["command"] = command.copy()
            info["velocity_heading"] = np.array(
                [info.pop("velocity_heading_x"), info.pop("velocity_heading_y")]
            )
        return obs, rew, terminated, truncated, info

    def render(self) -> np.ndarray | None:
        """``[height, width, 3]`` uint8 frame from the tracking camera (``rgb_array`` mode)."""
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, self.height, self.width)
        self._renderer.update_scene(self.data, camera=self.camera)
        return self._renderer.render()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
