"""The pure MJX Spot environment: ``reset(key)`` and ``step(state, action)`` over one environment.

``SpotEnv`` holds only static things (the nominal ``mjx.Model``, index tables, config); everything
that changes lives in ``EnvState``, including the domain-randomized physics parameters, which are
re-drawn whenever the environment resets. The trainer ``vmap``s ``reset`` and ``step``.

Timing: one ``step`` is ``config.n_substeps`` MJX steps (5 × 4 ms = 20 ms, 50 Hz). As in MuJoCo,
after ``mjx.step`` the sensors, actuator forces and COM come from the forward pass at the start of
the last substep; positions and velocities are current. Observation, reward and termination read
exactly that, so the plain-MuJoCo evaluation (``mj_step`` × n, then read ``MjData``) matches.
"""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from quadjax.env import command as command_lib
from quadjax.env import obs as obs_lib
from quadjax.env import physics, randomize, reward
from quadjax.env.config import EnvConfig
from quadjax.env.state import EnvState, Start
from quadjax.model import spot as spot_model

METRIC_NAMES: tuple[str, ...] = (
    *(f"reward/{term}" for term in reward.TERMS),
    "cog_dev_in",
    "forward_velocity",
    "torque_term",
)


class SpotEnv:
    """Spot on flat ground with the paper's reward; see ``docs/env.md``."""

    action_size: int = len(spot_model.JOINT_NAMES)

    def __init__(self, config: EnvConfig | None = None, model_path: Path | str | None = None):
        self.config = config or EnvConfig()
        commands = self.config.command.enabled
        self.observation_size = obs_lib.observation_size(self.config.ordered_obs_extras) + (
            command_lib.COMMAND_SIZE if commands else 0
        )
        command_metrics = (
            (*(f"reward/{term}" for term in command_lib.TERMS), *command_lib.ERROR_METRICS)
            if commands
            else ()
        )
        self.metric_names = (
            METRIC_NAMES
            + tuple(f"reward/{term}" for term in self.config.reward.shaping_weights)
            + command_metrics
        )
        # Rows of the action history (newest first): the latency queue's, and the earlier
        # actions' the observation shows.
        shown = 1 + obs_lib.EARLIER_ACTIONS if "earlier_actions" in self.config.obs_extras else 1
        self.history_len = max(shown, self.config.action_latency_max)
        mj_model = spot_model.load_model(model_path or spot_model.SCENE_XML)
        mj_model.opt.timestep = self.config.sim_dt
        self.mj_model = mj_model
        self.index = spot_model.SpotIndex.from_model(mj_model)
        self.targets = randomize.DomainTargets.from_model(
            mj_model, self.index, ground_rest=self.config.randomize.standing_height_ground
        )
        # This process's own device: in a run of several processes jax.devices()[0], MJX's
        # default, belongs to process 0 and cannot hold this process's arrays.
        device = jax.local_devices()[0]
        self.model = mjx.put_model(mj_model, device=device)

        idx = self.index
        self._home_qpos = jnp.asarray(idx.home_qpos, jnp.float32)
        self._home_ctrl = jnp.asarray(idx.home_ctrl, jnp.float32)
        self._joint_low = jnp.asarray(idx.joint_ranges[:, 0], jnp.float32)
        self._joint_high = jnp.asarray(idx.joint_ranges[:, 1], jnp.float32)
        self._torque_limits = jnp.asarray(idx.torque_limits, jnp.float32)
        data0 = mjx.make_data(self.model, device=device)
        self._data0 = data0.replace(qpos=self._home_qpos, ctrl=self._home_ctrl)

    # ---------------------------------------------------------------- pieces (pure, unbatched)

    def physics_model(self, params: randomize.DomainParams) -> mjx.Model:
        """The ``mjx.Model`` of one environment with its randomized parameters."""
        return randomize.apply(self.model, params, self.targets)

    def torque_limits(self, params: randomize.DomainParams) -> jax.Array:
        """[12] this episode's actuator force limits, N·m (nominal × motor strength)."""
        if params.motor_strength is None:
            return self._torque_limits
        return self._torque_limits * params.motor_strength

    def action_to_ctrl(self, action: jax.Array) -> jax.Array:
        """[12] action in [−1, 1] → [12] joint position targets, rad, within the joint ranges."""
        action = jnp.clip(action, -1.0, 1.0)
        if self.config.action_mode == "residual":
            target = self._home_ctrl + self.config.action_scale * action
        else:
            target = jnp.pi * action
        return jnp.clip(target, self._joint_low, self._joint_high)

    def is_fallen(self, qpos: jax.Array) -> jax.Array:
        """[] bool: base origin below ``min_base_height`` or tilted past ``max_tilt``."""
        height = qpos[self.index.base_pos][2]
        w, x, y, z = qpos[self.index.base_quat]
        norm2 = w * w + x * x + y * y + z * z
        up_z = 1.0 - 2.0 * (x * x + y * y) / norm2  # world-z component of the base z axis
        tilted = up_z < np.cos(self.config.max_tilt)
        return (height < self.config.min_base_height) | tilted

    def observe(
        self, data: mjx.Data, key: jax.Array, actions: jax.Array | None = None
    ) -> jax.Array:
        """[obs_size] observation of forwarded ``data`` (``actions`` [history_len, 12]: the
        policy's latest, newest first; zeros if None), with training noise if randomization is
        on."""
        if actions is None:
            actions = jnp.zeros((self.history_len, self.action_size), jnp.float32)
        base = obs_lib.observation_from_data(data, self.index)
        return self._noisy(self._with_extras(base, data.sensordata, actions), key)

    def with_command(self, obs: jax.Array, command: jax.Array | None) -> jax.Array:
        """``obs`` with the [3] command appended when commands are on (unchanged otherwise)."""
        if not self.config.command.enabled:
            return obs
        return jnp.concatenate([obs, jnp.asarray(command, obs.dtype)])

    def set_command(self, state: EnvState, command: jax.Array) -> EnvState:
        """``state`` acting on ``command`` [3] from now on (its observations' last 3 entries too);
        the config's resampling still applies (``command.resample_s`` 0: never)."""
        if not self.config.command.enabled:
            raise ValueError("set_command needs an env with command.enabled")
        command = jnp.asarray(command, jnp.float32)
        tail = slice(self.observation_size - command_lib.COMMAND_SIZE, None)
        return state.replace(
            command=command,
            obs=state.obs.at[..., tail].set(command),
            next_obs=state.next_obs.at[..., tail].set(command),
        )

    def joint_offset(self, qpos: jax.Array) -> jax.Array:
        """[12] the leg joint angles of ``qpos`` minus the home pose's, rad (the pose term's)."""
        joints = self.index.qpos_adr
        return qpos[joints] - self._home_qpos[joints]

    def command_tracking(
        self, command: jax.Array, qpos: jax.Array, qvel: jax.Array
    ) -> tuple[jax.Array, dict[str, jax.Array], jax.Array, jax.Array]:
        """The tracking reward of ``command`` [3] at the state ``qpos``, ``qvel`` and its metrics
        (``command_lib.tracking_reward``), with the heading-frame base velocity [2] and yaw rate
        it was computed from; the MJX step and the Gymnasium adapter both call this."""
        idx = self.index
        velocity_xy, yaw_rate = command_lib.heading_velocity(
            qpos[idx.base_quat], qvel[idx.base_linvel], qvel[idx.base_angvel]
        )
        tracking, metrics = command_lib.tracking_reward(
            command, velocity_xy, yaw_rate, self.config.command, self.joint_offset(qpos),
            qvel[idx.dof_adr],
        )  # fmt: skip
        return tracking, metrics, velocity_xy, yaw_rate

    def _with_extras(self, base: jax.Array, sensordata: jax.Array, actions: jax.Array) -> jax.Array:
        """``base`` and the config's extras; ``actions`` [history_len, 12], newest first."""
        extras = self.config.ordered_obs_extras
        if not extras:
            return base
        more = obs_lib.observation_extras(sensordata, actions, self.index, extras)
        return jnp.concatenate([base, more])

    def _draw_latency(self, key: jax.Array) -> jax.Array:
        """[] int32 latency ~ U{0, …, action_latency_max}."""
        return jax.random.randint(key, (), 0, self.config.action_latency_max + 1, jnp.int32)

    def _noisy(self, obs: jax.Array, key: jax.Array) -> jax.Array:
        rand = self.config.randomize
        return obs_lib.add_gyro_noise(obs, key, rand.gyro_noise_std if rand.enabled else 0.0)

    def _initial_data(self, key: jax.Array) -> mjx.Data:
        """Home pose plus noise; only the state fields are set (derived ones need a forward)."""
        key_joint, key_vel = jax.random.split(key)
        cfg = self.config
        noise = cfg.reset_joint_noise
        joints = self._home_qpos[self.index.qpos_adr] + jax.random.uniform(
            key_joint, (self.action_size,), minval=-noise, maxval=noise
        )
        joints = jnp.clip(joints, self._joint_low, self._joint_high)
        qpos = self._home_qpos.at[self.index.qpos_adr].set(joints)
        qvel = jax.random.uniform(
            key_vel, (self.mj_model.nv,), minval=-cfg.reset_vel_noise, maxval=cfg.reset_vel_noise
        )
        return self._data0.replace(qpos=qpos, qvel=qvel, ctrl=self._home_ctrl)

    # ---------------------------------------------------------------- the contract

    def _draw_start(
        self, key_params: jax.Array, key_pose: jax.Array, key_noise: jax.Array
    ) -> tuple[mjx.Data, jax.Array, randomize.DomainParams]:
        """``(forwarded data, first observation, physics)`` of a new episode."""
        params = randomize.draw(key_params, self.config.randomize, self.targets)
        data = mjx.forward(self.physics_model(params), self._initial_data(key_pose))
        return data, self.observe(data, key_noise), params

    def reset(self, key: jax.Array) -> EnvState:
        """A fresh episode: new randomized physics, home pose plus a small perturbation."""
        key_params, key_pose, key_noise, key_next = jax.random.split(key, 4)
        data, obs, params = self._draw_start(key_params, key_pose, key_noise)
        zero = jnp.zeros((), jnp.float32)
        latency = jnp.zeros((), jnp.int32)
        if self.config.action_latency_max:
            key_next, key_latency = jax.random.split(key_next)
            latency = self._draw_latency(key_latency)
        command = None
        if self.config.command.enabled:
            key_next, key_command = jax.random.split(key_next)
            command = command_lib.sample(key_command, self.config.command)
            obs = self.with_command(obs, command)
        state = EnvState(
            data=data,
            obs=obs,
            next_obs=obs,
            reward=zero,
            terminated=zero,
            truncated=zero,
            metrics={name: zero for name in self.metric_names},
            step=jnp.zeros((), jnp.int32),
            params=params,
            key=key_next,
            action_history=jnp.zeros((self.history_len, self.action_size), jnp.float32),
            latency=latency,
            command=command,
        )
        return self.refresh_start(state) if self.config.reset_mode == "cached" else state

    def refresh_start(self, state: EnvState) -> EnvState:
        """``reset_mode="cached"``: draw the start of this env's next episode (one forward pass).

        Until the next refresh, every episode of this env that ends restarts from this start, so
        call it between rollouts (the trainer does, once per iteration); a no-op otherwise.
        """
        if self.config.reset_mode != "cached":
            return state
        key_params, key_pose, key_noise, key_next = jax.random.split(state.key, 4)
        data, obs, params = self._draw_start(key_params, key_pose, key_noise)
        return state.replace(start=Start(data.qpos, data.qvel, obs, params), key=key_next)

    def step(self, state: EnvState, action: jax.Array) -> EnvState:
        """One control step; if the episode ended, the returned state holds the next one's reset."""
        return self._step(state, action, auto_reset=True)

    def transition(self, state: EnvState, action: jax.Array) -> EnvState:
        """One control step without auto-reset (``obs`` = ``next_obs``; for wrappers that reset)."""
        return self._step(state, action, auto_reset=False)

    # ---------------------------------------------------------------- one control step

    def _step(self, state: EnvState, action: jax.Array, auto_reset: bool) -> EnvState:
        """Substeps (``_advance``), reward (``_reward``), termination, optional auto-reset."""
        keys = jax.random.split(state.key, 5)
        key_obs, key_reset_obs, key_params, key_pose, key_next = keys
        cfg, idx = self.config, self.index
        step_count = state.step + 1
        # Draws of the options beyond the paper come from key_next, only when they are on, so the
        # paper's random stream is unchanged.
        if cfg.action_latency_max or cfg.push_velocity:
            key_next, key_latency, key_push = jax.random.split(key_next, 3)
        commands = cfg.command.enabled
        if commands:
            key_next, key_resample, key_command = jax.random.split(key_next, 3)
        action = jnp.clip(action, -1.0, 1.0)
        applied = action
        if cfg.action_latency_max:  # row L of (this action, previous ones): L steps late
            queue = jnp.concatenate([action[None], state.action_history])
            applied = queue[state.latency]
        history = jnp.concatenate([action[None], state.action_history[:-1]])

        data = state.data.replace(ctrl=self.action_to_ctrl(applied))
        if cfg.push_velocity:
            qvel = physics.push_kick(data.qvel, state.step, key_push, cfg.push_velocity,
                                     cfg.push_interval_steps, idx.root_dof_adr)  # fmt: skip
            data = data.replace(qvel=qvel)
        cached = auto_reset and cfg.reset_mode == "cached"
        data, params, snap = self._advance(
            state, data, step_count, auto_reset and not cached, cached, key_params, key_pose
        )
        rew, metrics = self._reward(state, snap, action)
        command = state.command
        if commands:
            every = cfg.command_resample_steps
            command = command_lib.resample(command, step_count, key_resample, cfg.command, every)
        next_obs = obs_lib.observation_from_arrays(
            snap.qpos, snap.qvel, snap.actuator_force, snap.sensordata, idx
        )
        next_obs = self.with_command(self._with_extras(next_obs, snap.sensordata, history), command)
        # A diverged simulation ends the episode like a fall, without poisoning the batch.
        rew = jnp.where(snap.finite, rew, 0.0)
        metrics = {name: jnp.where(snap.finite, value, 0.0) for name, value in metrics.items()}
        next_obs = self._noisy(jnp.where(snap.finite, next_obs, 0.0), key_obs)
        obs, latency = next_obs, state.latency
        if auto_reset:
            done = snap.terminated | snap.truncated
            first = state.start.obs if cached else self.observe(data, key_reset_obs)
            if commands:
                fresh_command = command_lib.sample(key_command, cfg.command)
                first = self.with_command(first, fresh_command)
                command = jnp.where(done, fresh_command, command)
            obs = jnp.where(done, first, next_obs)
            step_count = jnp.where(done, 0, step_count)
            history = jnp.where(done, 0.0, history)
            if cfg.action_latency_max:
                latency = jnp.where(done, self._draw_latency(key_latency), latency)
        return EnvState(
            data=data,
            obs=obs,
            next_obs=next_obs,
            reward=rew,
            terminated=snap.terminated.astype(jnp.float32),
            truncated=snap.truncated.astype(jnp.float32),
            metrics=metrics,
            step=step_count.astype(jnp.int32),
            params=params,
            key=key_next,
            action_history=history,
            latency=latency,
            start=state.start,
            command=command,
        )

    def _snapshot(self, data: mjx.Data, step_count: jax.Array) -> physics.Snapshot:
        """The transition read from ``data`` (``step_count``: control steps after it)."""
        finite = jnp.all(jnp.isfinite(data.qpos)) & jnp.all(jnp.isfinite(data.qvel))
        terminated = self.is_fallen(data.qpos) | ~finite
        truncated = (step_count >= self.config.episode_length) & ~terminated
        return physics.Snapshot(
            qpos=data.qpos,
            qvel=data.qvel,
            actuator_force=data.actuator_force,
            sensordata=data.sensordata,
            com_height=data.subtree_com[self.index.base_body_id, 2],
            finite=finite,
            terminated=terminated,
            truncated=truncated,
        )

    def _advance(
        self,
        state: EnvState,
        data: mjx.Data,
        step_count: jax.Array,
        fresh_reset: bool,
        cached: bool,
        key_params: jax.Array,
        key_pose: jax.Array,
    ) -> tuple[mjx.Data, randomize.DomainParams, physics.Snapshot]:
        """The substeps of one control step from ``data`` (its controls set): ``(data, params,
        snapshot)``.

        ``n`` substeps are ``n`` × (forward, integrate), as ``mjx.step``. The transition is read
        from the state they leave (``physics.Snapshot``: positions and velocities current,
        sensors, actuator forces and COM from the last substep's forward pass, as after
        ``mj_step``). With ``fresh_reset`` the loop runs one more forward: where the episode
        ended, the MJX state fields are first swapped for a fresh episode's (drawn from
        ``key_params`` and ``key_pose``), and that forward yields the new episode's first
        observation. Folding it into the loop keeps a single forward pass in the compiled graph,
        whose size dominates compile time. ``cached``: the ended episodes restart from their
        env's start instead, without a forward pass.
        """
        n = self.config.n_substeps
        if fresh_reset:
            fresh_params = randomize.draw(key_params, self.config.randomize, self.targets)
            fresh_data = self._initial_data(key_pose)

            def end_of_transition(carry):
                data, params, _ = carry
                snap = self._snapshot(data, step_count)
                done = snap.terminated | snap.truncated
                data, params = physics.restart(done, fresh_data, fresh_params, data, params)
                return data, params, snap

            def substep(k, carry):
                # k is the loop counter, unbatched under vmap, so both conds stay real branches.
                carry = jax.lax.cond(k == n, end_of_transition, lambda c: c, carry)
                data, params, snap = carry
                model = self.physics_model(params)
                data = mjx.forward(model, data)
                data = jax.lax.cond(k < n, lambda d: physics.integrate(model, d), lambda d: d, data)
                return data, params, snap

            snap0 = jax.eval_shape(self._snapshot, data, step_count)
            snap0 = jax.tree.map(lambda x: jnp.zeros(x.shape, x.dtype), snap0)
            return jax.lax.fori_loop(0, n + 1, substep, (data, state.params, snap0))
        model = self.physics_model(state.params)
        data = jax.lax.fori_loop(0, n, lambda _, d: mjx.step(model, d), data)
        params, snap = state.params, self._snapshot(data, step_count)
        if cached:
            start = state.start
            start_data = self._data0.replace(qpos=start.qpos, qvel=start.qvel)
            done = snap.terminated | snap.truncated
            data, params = physics.restart(done, start_data, start.params, data, params)
        return data, params, snap

    def _reward(
        self, state: EnvState, snap: physics.Snapshot, action: jax.Array
    ) -> tuple[jax.Array, dict[str, jax.Array]]:
        """The transition's reward and metrics: the paper's terms, the enabled shaping terms and,
        with commands on, the tracking of the command the action answered."""
        cfg, idx = self.config, self.index
        rew, metrics = reward.compute_reward(
            com_height=snap.com_height,
            nominal_com_height=state.params.com_height,
            forward_velocity=snap.qvel[idx.root_dof_adr],
            joint_torque=snap.actuator_force[idx.actuator_ids],
            torque_limits=self._torque_limits,
            config=cfg.reward,
        )
        if cfg.reward.shaping_weights:
            shaping, shaping_metrics = reward.shaping_reward(
                base_quat=snap.qpos[idx.base_quat],
                base_velocity=snap.qvel[idx.base_linvel],
                action=action,
                last_action=state.action_history[0],
                terminated=snap.terminated.astype(jnp.float32),
                config=cfg.reward,
                joint_torque=snap.actuator_force[idx.actuator_ids],
                torque_limits=self.torque_limits(state.params),
            )
            rew = rew + shaping
            metrics = {**metrics, **shaping_metrics}
        if cfg.command.enabled:
            tracking, tracking_metrics, _, _ = self.command_tracking(
                state.command, snap.qpos, snap.qvel
            )
            rew = rew + tracking
            metrics = {**metrics, **tracking_metrics}
        return rew, metrics
