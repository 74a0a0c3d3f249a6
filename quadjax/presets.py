"""The named presets: ``paper`` (the paper's protocol), ``cpu`` and ``gpu`` (the walker with its
options and margins), ``joystick`` and ``joystick-gpu`` (velocity commands) and ``smoke``, each a
function returning a ``RunConfig`` (quadjax/config.py), and the env builders they share
(``walker_env``, ``margin_env``, ``joystick_env``). docs/gait.md and docs/joystick.md measure them;
docs/paper.md lists every deviation from the paper.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from quadjax.config import ConfigError, LoopConfig, RunConfig
from quadjax.env.config import EnvConfig
from quadjax.ppo.config import PPOConfig


def walker_env(env: EnvConfig | None = None) -> EnvConfig:
    """The env options of the ``cpu`` and ``gpu`` presets beyond the paper (chosen by the ablation
    of docs/gait.md; each is a deviation in docs/paper.md): a 1.2 m/s target speed (``peak``
    kernel, velocity weight 0.5), heading, lateral, vertical-velocity, roll/pitch and action-rate
    penalties, a fall penalty, projected gravity, the previous action and foot contacts in the
    observation, up to one control step of action latency and 0.5 m/s pushes every 4 s."""
    env = env or EnvConfig()
    rew = dataclasses.replace(
        env.reward, velocity_weight=0.5, velocity_target=1.2, velocity_kernel="peak",
        heading_weight=1.0, lateral_velocity_weight=2.0, vertical_velocity_weight=2.0,
        orientation_weight=1.0, action_rate_weight=0.01, termination_penalty=5.0,
    )  # fmt: skip
    return dataclasses.replace(
        env, reward=rew, obs_extras=("projected_gravity", "last_action", "foot_contacts"),
        action_latency_max=1, push_velocity=0.5, push_interval_s=4.0,
    )  # fmt: skip


def margin_env(env: EnvConfig) -> EnvConfig:
    """The margins of docs/gait.md ("Margins") over ``env`` (each a deviation in docs/paper.md):
    actuator strength ~ U[0.65, 1.1] and a payload of U[0, 18] kg on the base (centre within
    ± 5 cm of its COM) per episode, ground friction log-uniform on [0.25, 1.2] (Table 2: [0.4,
    1.2]), up to 3 control steps of action latency, and a torque-headroom penalty (weight 0.5 on
    the torque beyond 80 % of each joint's limit)."""
    rand = dataclasses.replace(
        env.randomize, motor_strength_range=(0.65, 1.1), payload_mass_range=(0.0, 18.0),
        payload_com_offset=0.05, ground_friction_range=(0.25, 1.2),
    )  # fmt: skip
    rew = dataclasses.replace(env.reward, torque_headroom_weight=0.5, torque_headroom_fraction=0.8)
    return dataclasses.replace(env, randomize=rand, reward=rew, action_latency_max=3)


WALKER_STD = {"init_log_std": math.log(0.3), "std_min": 0.05, "std_max": 0.4}
"""Bounded exploration of the ``cpu`` and ``gpu`` presets: σ starts at 0.3, stays in [0.05, 0.4]."""


def paper() -> RunConfig:
    """The paper's protocol: 25 envs, 1 M steps, minibatch 64, Adam 3e-4, 48-200-100 networks, with
    the bounded exploration of ``WALKER_STD`` (the paper states no policy σ; docs/paper.md 4.6)."""
    return RunConfig(
        ppo=PPOConfig(**WALKER_STD), loop=LoopConfig(checkpoint_every=25, log_every=10)
    )


CPU_64X64 = {"num_envs": 64, "unroll_length": 64, "minibatch_size": 1024, "max_grad_norm": None}
"""The ``cpu`` preset's geometry before docs/gait.md "Small minibatches": 64 envs × 64 steps, 4
minibatches of 1024 (16 gradient steps an iteration), no gradient clipping; ``joystick`` keeps
it."""


def cpu() -> RunConfig:
    """Sized for ``make train`` on a 2-core CPU: the paper's 1 M steps, with the walker options and
    the margins (``walker_env``, ``margin_env``, ``WALKER_STD``), in the ``gpu`` preset's shape at
    256 envs: 256 envs × 20 steps, 32 minibatches of 160, 4 epochs (128 gradient steps an
    iteration), gradient clipping 1.0 (docs/gait.md "Small minibatches"), and σ's upper bound
    falling from 0.4 to 0.1 over the run (``std_max_final``; docs/gait.md "Exploration noise").
    One seed ran 610–640 env-steps/s on an idle 2-core AMD EPYC (about 29 min for ``make
    train``) and 1,300–1,400 on another (15 min 16 s for a fresh clone's ``make train``;
    docs/gait.md); the 64 × 64 geometry before it took 17 min 25 s on an idle Intel Xeon fresh
    clone (docs/results/cpu_preset); several times slower on a loaded machine."""
    ppo = PPOConfig(num_envs=256, unroll_length=20, total_steps=1_000_000, num_epochs=4,
                    minibatch_size=160, max_grad_norm=1.0, iterations_per_call=5,
                    std_max_final=0.1, **WALKER_STD)  # fmt: skip
    return RunConfig(env=margin_env(walker_env()), ppo=ppo,
                     loop=LoopConfig(checkpoint_every=50, log_every=10))  # fmt: skip


def gpu() -> RunConfig:
    """Thousands of envs on one accelerator: 4096 envs x 20 steps, 32 minibatches, 4 epochs, 20 M
    steps, with the walker options and the margins (``walker_env``, ``margin_env``,
    ``WALKER_STD``) and σ's upper bound falling from 0.4 to 0.1 over the run (``std_max_final``,
    as in ``cpu``; docs/gait.md "The gpu preset"): three seeds in 4 min 25 s on one H200."""
    ppo = PPOConfig(num_envs=4096, unroll_length=20, total_steps=20_000_000, num_epochs=4,
                    minibatch_size=2560, max_grad_norm=1.0, iterations_per_call=1,
                    std_max_final=0.1, **WALKER_STD)  # fmt: skip
    return RunConfig(env=margin_env(walker_env()), ppo=ppo,
                     loop=LoopConfig(checkpoint_every=50, log_every=10))  # fmt: skip


def joystick_env(env: EnvConfig, **command: Any) -> EnvConfig:
    """Velocity commands over ``env`` (docs/joystick.md): commands on (the ``CommandConfig``
    ranges: v_x ∈ [−0.6, 1.5], v_y ∈ [−0.5, 0.5] m/s, ω_z ∈ [−1, 1] rad/s, 15 % zero, a new one
    every 5 s; ``command`` overrides any of its fields) and the walker terms that fight a command
    off: the forward-velocity term, the heading and the lateral penalties (quadratic and
    linear)."""
    rew = dataclasses.replace(
        env.reward, velocity_weight=0.0, velocity_target=0.0, heading_weight=0.0,
        lateral_velocity_weight=0.0, lateral_speed_weight=0.0, heading_angle_weight=0.0,
    )  # fmt: skip
    commands = dataclasses.replace(env.command, enabled=True, **command)
    return dataclasses.replace(env, reward=rew, command=commands)


def joystick() -> RunConfig:
    """The ``cpu`` preset's walker options and its former 64 × 64 geometry (``CPU_64X64``) with
    velocity commands (``joystick_env``) for 2.52 M steps, without the margins (a CPU budget
    learns to follow commands without them, not with them; docs/joystick.md): motor strength 1,
    no payload, Table 2 ground friction, up to one step of latency, no headroom term; tracking
    kernels σ = 0.5, the progress term (weight 0.5), 30 % zero commands, and σ's upper bound
    falling from 0.4 to 0.1 over the run (``std_max_final``; docs/joystick.md, the ninth run)."""
    config = cpu()
    env = joystick_env(
        walker_env(), linear_sigma=0.5, angular_sigma=0.5, progress_weight=0.5, zero_share=0.3
    )
    ppo = dataclasses.replace(config.ppo, total_steps=2_519_040, std_max_final=0.1, **CPU_64X64)
    return dataclasses.replace(config, env=env, ppo=ppo)


def joystick_gpu() -> RunConfig:
    """The ``gpu`` preset (4096 envs, its margins and σ's falling bound) with velocity commands
    (``joystick_env``) for 49.2 M steps (600 iterations): 30 % zero commands and the standing
    penalty at 1.0 (the drift while told to stand), a fifth of the draws along one axis only
    (``axis_share``, the slow commands of one axis), the yaw-tracking weight at 1.0 and the CoG
    term aimed 0.1″ below the standing height (``cog_aim_in``; docs/joystick.md "Aiming the CoG
    term lower"), and the learning rate falling linearly from 3e-4 to 0 (``lr_schedule``: with a
    constant rate two seeds of nine crept past the drift bound in the last updates;
    docs/joystick.md "The linear learning-rate schedule"): three seeds in 8 min 28 s on one H100,
    compile included."""
    config = gpu()
    base = dataclasses.replace(
        config.env, reward=dataclasses.replace(config.env.reward, cog_aim_in=-0.1)
    )
    env = joystick_env(
        base, zero_share=0.3, standing_weight=1.0, axis_share=0.2, angular_weight=1.0
    )
    ppo = dataclasses.replace(config.ppo, total_steps=49_152_000, lr_schedule="linear")
    return dataclasses.replace(config, env=env, ppo=ppo)


def smoke() -> RunConfig:
    """Seconds of training (plus compilation): every artifact, no learning."""
    ppo = PPOConfig(num_envs=4, unroll_length=16, total_steps=128, num_epochs=1,
                    minibatch_size=32, actor_hidden=(32, 32), critic_hidden=(32, 32))  # fmt: skip
    return RunConfig(ppo=ppo, loop=LoopConfig(checkpoint_every=1, log_every=1))


PRESETS = {"paper": paper, "cpu": cpu, "gpu": gpu, "smoke": smoke, "joystick": joystick,
           "joystick-gpu": joystick_gpu}  # fmt: skip


def preset(name: str) -> RunConfig:
    """The named preset; ``ConfigError`` for an unknown name."""
    if name not in PRESETS:
        raise ConfigError(f"unknown preset {name!r}; choose from {', '.join(PRESETS)}")
    return PRESETS[name]()
