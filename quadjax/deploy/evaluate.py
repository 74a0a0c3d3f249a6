"""Deployment rollouts in plain MuJoCo and the metrics that summarize them.

An episode (the paper's Algorithm 2): reset, then act deterministically until a fall or
``seconds`` have passed. Per-episode metrics (all from the per-step ``info`` of ``SpotGymEnv``;
"settled": the samples at t > settle, 2 s):

==================  =========================================================================
metric              definition
==================  =========================================================================
steps               control steps taken (``ctrl_dt`` each)
duration_s          steps · ctrl_dt, s
fell                the episode ended in a fall (base too low or tilted, or a diverged sim)
cog_osc_in          max − min of the whole-body COM height over the settled samples, in
cog_std_in          population std of the same samples, in
cog_osc_stride_in   mean over whole 1 s windows of the settled samples of max − min COM height, in
cog_dev_in          mean |COM height − standing COM height| over all steps (the reward's ΔCoG), in
cog_offset_in       mean COM height − standing COM height over all steps, in, signed (+ = standing
                    taller than the reference, − = crouching): the sign of ``cog_dev_in``
com_vz_rms          RMS of the COM's vertical velocity (differences of settled heights), m/s
forward_velocity    mean over steps of the base's world-x velocity (the reward's v), m/s
ground_speed        mean over settled samples of the base's horizontal speed |(v_x, v_y)|, m/s
distance_m          base x at the last step − base x at reset (world frame), m
lateral_drift_m     base y at the last step − base y at reset (world frame), m, signed
heading_drift_deg   unwrapped base yaw at the last step − yaw at reset, degrees (+ = left)
foot_slip           mean horizontal speed of feet in contact (touch > 5 N), settled samples, m/s
reward_mean         mean per-step reward (the training reward function)
return              sum of the per-step rewards
torque_mean_nm      mean over steps and the 12 joints of |actuator force|, N·m
torque_var_nm2      variance over the settled steps of the per-step mean |actuator force| over the
                    12 joints, (N·m)² (the paper's "torque variance", §3)
torque_sat          [12] per joint, the fraction of steps with |actuator force| ≥ 98 % of its
                    limit (``SAT_FRACTION``; the limit includes the motor strength), joint order
torque_sat_max      the largest of ``torque_sat`` (the worst joint), ``torque_sat_joint`` its name
torque_p99          [12] per joint, the 99th percentile over steps of |actuator force| / limit
torque_p99_max      the largest of ``torque_p99``
==================  =========================================================================

COM samples are taken after each control step at t = k · ctrl_dt, k = 1 … steps; a fallen
episode's figures cover what was simulated up to the fall. The summary counts ``falls`` and adds
``survival_rate`` and total ``steps``; it averages the settled gait figures (``cog_osc_in``,
``cog_std_in``, ``cog_osc_stride_in``, ``torque_var_nm2``) over the episodes that did not fall
(and lasted past the settle) and reports the same figures of the fallen episodes as
``<key>_fallen``; every other metric is averaged over all episodes, the drifts also as means of
their magnitudes (``heading_drift_abs_deg``, ``lateral_drift_abs_m``). The torque figures pool
the steps of all episodes: ``torque_sat`` counts every step, ``torque_p99`` is the mean of the
episodes' percentiles, and the ``_max`` and ``_joint`` figures are taken over those.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from quadjax.deploy import gait
from quadjax.deploy.gym_env import PushConfig, SpotGymEnv, fixed_params
from quadjax.env.reward import INCH
from quadjax.model.spot import JOINT_NAMES

SETTLE_S = 2.0
"""Seconds after reset excluded from the settled figures (the stance settles)."""
SAT_FRACTION = 0.98
"""A joint counts as saturated at |actuator force| ≥ this share of its limit."""

EPISODE_KEYS: tuple[str, ...] = (
    "seed", "steps", "duration_s", "fell", "cog_osc_in", "cog_std_in", "cog_dev_in",
    "cog_offset_in", "forward_velocity", "distance_m", "reward_mean", "return", "torque_mean_nm",
    "cog_osc_stride_in", "com_vz_rms", "ground_speed", "lateral_drift_m", "heading_drift_deg",
    "foot_slip", "torque_var_nm2", "torque_sat", "torque_sat_max", "torque_sat_joint",
    "torque_p99", "torque_p99_max",
)  # fmt: skip
_TORQUE_KEYS = ("torque_sat", "torque_sat_max", "torque_sat_joint", "torque_p99", "torque_p99_max")
_CORE_KEYS = (
    "duration_s", "cog_osc_in", "cog_std_in", "cog_dev_in", "cog_offset_in", "forward_velocity",
    "distance_m", "reward_mean", "return", "torque_mean_nm", "cog_osc_stride_in", "com_vz_rms",
    "ground_speed", "lateral_drift_m", "heading_drift_deg", "foot_slip", "torque_var_nm2",
)  # fmt: skip
_GAIT_KEYS = ("cog_osc_in", "cog_std_in", "cog_osc_stride_in", "torque_var_nm2")
"""Settled gait figures averaged over the surviving episodes (``<key>_fallen``: over the fallen
ones)."""
_ABS_KEYS = {"heading_drift_abs_deg": "heading_drift_deg", "lateral_drift_abs_m": "lateral_drift_m"}
SUMMARY_KEYS: tuple[str, ...] = (
    "episodes", "falls", "survival_rate", "steps", *_CORE_KEYS, *_ABS_KEYS,
    *(f"{k}_fallen" for k in _GAIT_KEYS), *_TORQUE_KEYS,
)  # fmt: skip

Policy = Callable[[np.ndarray], np.ndarray]


@dataclasses.dataclass
class Trace:
    """Per-step records of one episode (one entry per control step)."""

    com_height_m: list[float] = dataclasses.field(default_factory=list)
    cog_dev_in: list[float] = dataclasses.field(default_factory=list)
    cog_offset_in: list[float] = dataclasses.field(default_factory=list)
    forward_velocity: list[float] = dataclasses.field(default_factory=list)
    reward: list[float] = dataclasses.field(default_factory=list)
    abs_torque_nm: list[np.ndarray] = dataclasses.field(default_factory=list)
    torque_limit_nm: list[np.ndarray] = dataclasses.field(default_factory=list)
    base_x_m: list[float] = dataclasses.field(default_factory=list)
    base_y_m: list[float] = dataclasses.field(default_factory=list)
    yaw_rad: list[float] = dataclasses.field(default_factory=list)
    base_vel_xy: list[np.ndarray] = dataclasses.field(default_factory=list)
    foot_force_n: list[np.ndarray] = dataclasses.field(default_factory=list)
    foot_speed_m_s: list[np.ndarray] = dataclasses.field(default_factory=list)

    def add(self, reward: float, info: dict[str, Any]) -> None:
        self.com_height_m.append(info["com_height_m"])
        self.cog_dev_in.append(info["cog_dev_in"])
        self.cog_offset_in.append(info["cog_offset_in"])
        self.forward_velocity.append(info["forward_velocity"])
        self.reward.append(reward)
        self.abs_torque_nm.append(np.asarray(info["abs_torque_nm"]))
        self.torque_limit_nm.append(np.asarray(info["torque_limit_nm"]))
        self.base_x_m.append(float(info["base_pos_m"][0]))
        self.base_y_m.append(float(info["base_pos_m"][1]))
        self.yaw_rad.append(float(gait.yaw(info["base_quat"])))
        self.base_vel_xy.append(np.asarray(info["base_vel_m_s"][:2]))
        self.foot_force_n.append(np.asarray(info["foot_force_n"]))
        self.foot_speed_m_s.append(np.asarray(info["foot_speed_m_s"]))


def _mean(values: Sequence[float]) -> float | None:
    return float(np.mean(values)) if len(values) else None


def torque_headroom(abs_torque_nm: np.ndarray, torque_limit_nm: np.ndarray) -> dict[str, Any]:
    """Saturation figures of [steps, 12] |actuator force| against [steps, 12] (or [12]) limits,
    N·m: ``torque_sat`` [12], ``torque_sat_max``, ``torque_sat_joint``, ``torque_p99`` [12] and
    ``torque_p99_max`` (module table); None for an empty trace."""
    ratio = np.asarray(abs_torque_nm, np.float64) / np.asarray(torque_limit_nm, np.float64)
    if ratio.size == 0:
        return dict.fromkeys(_TORQUE_KEYS)
    sat = np.mean(ratio >= SAT_FRACTION, axis=0)
    p99 = np.percentile(ratio, 99, axis=0)
    return _torque_figures(sat, p99)


def _torque_figures(sat: np.ndarray, p99: np.ndarray) -> dict[str, Any]:
    worst = int(np.argmax(sat))
    return {
        "torque_sat": [float(v) for v in sat],
        "torque_sat_max": float(sat[worst]),
        "torque_sat_joint": JOINT_NAMES[worst],
        "torque_p99": [float(v) for v in p99],
        "torque_p99_max": float(np.max(p99)),
    }


def episode_metrics(
    trace: Trace,
    start_x_m: float,
    fell: bool,
    ctrl_dt: float,
    settle_s: float = SETTLE_S,
    start_y_m: float = 0.0,
    start_yaw_rad: float = 0.0,
) -> dict[str, Any]:
    """The metrics of the module table from one episode's ``trace`` and its reset pose."""
    steps = len(trace.reward)
    heights = gait.settled(trace.com_height_m, ctrl_dt, settle_s)
    osc = float(np.ptp(heights)) / INCH if heights.size else None
    std = float(np.std(heights)) / INCH if heights.size else None
    torque = np.mean(np.stack(trace.abs_torque_nm)) if steps else None
    per_step_torque = np.mean(np.stack(trace.abs_torque_nm), axis=1) if steps else np.zeros(0)
    settled_torque = gait.settled(per_step_torque, ctrl_dt, settle_s)
    vel_xy = gait.settled(np.reshape(trace.base_vel_xy, (steps, 2)), ctrl_dt, settle_s)
    feet = (np.reshape(getattr(trace, f), (steps, -1)) for f in ("foot_speed_m_s", "foot_force_n"))
    speed, force = (gait.settled(f, ctrl_dt, settle_s) for f in feet)
    return {
        "steps": steps,
        "duration_s": steps * ctrl_dt,
        "fell": bool(fell),
        "cog_osc_in": osc,
        "cog_std_in": std,
        "cog_dev_in": _mean(trace.cog_dev_in),
        "cog_offset_in": _mean(trace.cog_offset_in),
        "forward_velocity": _mean(trace.forward_velocity),
        "distance_m": (trace.base_x_m[-1] - start_x_m) if steps else 0.0,
        "reward_mean": _mean(trace.reward),
        "return": float(np.sum(trace.reward)),
        "torque_mean_nm": None if torque is None else float(torque),
        "cog_osc_stride_in": gait.cog_ptp_per_stride_in(heights, ctrl_dt),
        "com_vz_rms": gait.com_vz_rms(heights, ctrl_dt),
        "ground_speed": gait.ground_speed(vel_xy),
        "lateral_drift_m": (trace.base_y_m[-1] - start_y_m) if steps else 0.0,
        "heading_drift_deg": gait.heading_drift_deg([start_yaw_rad, *trace.yaw_rad]),
        "foot_slip": gait.foot_slip(speed, force),
        "torque_var_nm2": float(np.var(settled_torque)) if settled_torque.size else None,
        **torque_headroom(
            np.reshape(trace.abs_torque_nm, (steps, -1)),
            np.reshape(trace.torque_limit_nm, (steps, -1)),
        ),
    }


def run_episode(
    env: SpotGymEnv,
    policy: Policy,
    seed: int,
    seconds: float,
    options: dict[str, Any] | None = None,
    on_step: Callable[[int], None] | None = None,
) -> dict[str, Any]:
    """One deterministic episode of at most ``seconds``; returns ``{"seed", **episode_metrics}``.

    ``on_step(k)`` is called after the reset (k = 0) and after every control step k ≥ 1 (for
    video frames or a viewer).
    """
    env.episode_steps = max(1, round(seconds / env.config.ctrl_dt))
    obs, info = env.reset(seed=seed, options=options)
    start = {"start_x_m": float(info["base_pos_m"][0]), "start_y_m": float(info["base_pos_m"][1]),
             "start_yaw_rad": float(gait.yaw(info["base_quat"]))}  # fmt: skip
    trace, fell, k = Trace(), False, 0
    if on_step:
        on_step(0)
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        k += 1
        trace.add(reward, info)
        if on_step:
            on_step(k)
        if terminated or truncated:
            fell = terminated
            break
    return {"seed": seed, **episode_metrics(trace, fell=fell, ctrl_dt=env.config.ctrl_dt, **start)}


def summarize(episodes: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The summary keys of the module docstring (means ignore missing values)."""
    n = len(episodes)
    falls = sum(int(e["fell"]) for e in episodes)
    out: dict[str, Any] = {
        "episodes": n,
        "falls": falls,
        "survival_rate": (n - falls) / n if n else None,
        "steps": int(sum(e["steps"] for e in episodes)),
    }

    def mean(key: str, pool: Sequence[dict[str, Any]], fn=float) -> float | None:
        return _mean([fn(e[key]) for e in pool if e.get(key) is not None])

    walked = [e for e in episodes if not e["fell"]]
    fallen = [e for e in episodes if e["fell"]]
    for key in _CORE_KEYS:
        # The gait's CoG figures come from the episodes that kept walking; a fall would swamp them.
        out[key] = mean(key, walked if key in _GAIT_KEYS else episodes)
    for key, signed in _ABS_KEYS.items():
        out[key] = mean(signed, episodes, abs)
    for key in _GAIT_KEYS:
        out[f"{key}_fallen"] = mean(key, fallen)
    timed = [e for e in episodes if e.get("torque_sat") is not None]
    if timed:  # every step counts once: episode fractions weighted by their steps
        weights = np.array([e["steps"] for e in timed], np.float64)
        sat = np.average([e["torque_sat"] for e in timed], axis=0, weights=weights)
        out.update(_torque_figures(sat, np.mean([e["torque_p99"] for e in timed], axis=0)))
    else:
        out.update(dict.fromkeys(_TORQUE_KEYS))
    return out


def evaluate(
    env: SpotGymEnv,
    policy: Policy,
    episodes: int,
    seconds: float,
    seed: int = 0,
    options: dict[str, Any] | None = None,
    on_step: Callable[[int, int], None] | None = None,
) -> list[dict[str, Any]]:
    """``episodes`` episodes with seeds ``seed, seed + 1, …``; ``on_step(episode, k)``."""
    results = []
    for i in range(episodes):
        hook = (lambda k, i=i: on_step(i, k)) if on_step else None
        results.append(run_episode(env, policy, seed + i, seconds, options, hook))
    return results


# ---------------------------------------------------------------------------------------- SWEEP


@dataclasses.dataclass(frozen=True)
class SweepGrid:
    """The robustness grid: every combination of the four axes is one cell."""

    ground_friction: tuple[float, ...] = (0.3, 0.6, 1.0, 1.5)
    """Sliding friction μ of floor and feet (training draws from [0.4, 1.2])."""
    mass_scale: tuple[float, ...] = (0.8, 1.0, 1.25)
    """One scale for every link mass and inertia (training: 0.9–1.1 per link)."""
    push_force_n: tuple[float, ...] = (0.0, 50.0, 100.0, 200.0)
    """Push force, N, held for ``push.duration_s`` every ``push.interval_s``."""
    latency_steps: tuple[int, ...] = (0,)
    """Action latency, control steps (``SpotGymEnv.latency_steps``)."""
    push: PushConfig = PushConfig()
    """Timing and direction of the pushes (its ``force_n`` is replaced by each cell's force)."""

    def cells(self) -> list[tuple[float, float, float, int]]:
        """``(ground_friction, mass_scale, push_force_n, latency_steps)`` of every cell."""
        axes = (self.ground_friction, self.mass_scale, self.push_force_n, self.latency_steps)
        return list(itertools.product(*axes))


def sweep(
    env: SpotGymEnv,
    policy: Policy,
    grid: SweepGrid,
    episodes: int,
    seconds: float,
    seed: int = 0,
    on_cell: Callable[[dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """Evaluate every cell of ``grid`` (the same seeds in every cell); ``on_cell`` per result.

    A row holds the cell (``ground_friction``, ``mass_scale``, ``push_force_n``,
    ``push_impulse_ns``, ``latency_steps``) and the ``summarize`` keys of its episodes.
    """
    saved = env.push, env.latency_steps
    rows = []
    try:
        for friction, mass, force, latency in grid.cells():
            env.push = dataclasses.replace(grid.push, force_n=force) if force else None
            env.latency_steps = latency
            params = fixed_params(env.targets, ground_friction=friction, mass_scale=mass)
            results = evaluate(env, policy, episodes, seconds, seed, {"params": params})
            row = {
                "ground_friction": friction,
                "mass_scale": mass,
                "push_force_n": force,
                "push_impulse_ns": force * grid.push.duration_s,
                "latency_steps": latency,
                **summarize(results),
            }
            rows.append(row)
            if on_cell:
                on_cell(row)
    finally:
        env.push, env.latency_steps = saved
    return rows


def clean_json(value: Any) -> Any:
    """Replace non-finite floats by None and numpy scalars by Python ones (strict JSON)."""
    if isinstance(value, dict):
        return {k: clean_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [clean_json(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
