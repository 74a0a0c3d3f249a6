"""Driving a joystick policy in plain MuJoCo: command schedules, the tracking figures, the plot.

A schedule is a sequence of ``Segment(seconds, (v_x, v_y, ω_z))``: the built-in ``COURSES``, or a
JSON list of ``[seconds, v_x, v_y, w_z]`` rows. ``drive`` runs one episode of a command source (a
schedule, or teleop's keys: anything that maps the time to a command) and returns the existing
gait metrics (``quadjax.deploy.evaluate.episode_metrics``) plus, per segment and overall:

=================  ========================================================================
figure             definition
=================  ========================================================================
rms_vx, rms_vy     RMS of v_cmd − v over the segment's samples more than ``SETTLE_S`` (0.5 s)
                   after its start; v is the base velocity in the heading frame, m/s
rms_wz             the same for the yaw rate about world z, rad/s
bias_vx, bias_vy,  per segment: the mean of v_cmd − v (ω_cmd − ω_z) over the same samples,
bias_wz            signed (+ = below the command on that axis), so that
                   rms² = bias² + the variance about it: a lag or a steady shortfall shows in
                   the bias, the gait's wobble in what is left (not pooled "overall", where the
                   segments' signs would cancel)
fell               the episode fell during the segment (later segments: ``reached`` false)
stand_drift_m      zero-command segments: horizontal distance the base moved from the first
                   settled sample to the segment's end, m (None for moving segments)
stand_feet_m       zero-command segments: the farthest any foot moved horizontally over the
                   same samples, m: near 0 when the base moves over planted feet (a lean or a
                   sway), near the drift or beyond when the robot steps or its feet slide
cog_dev_in         per segment: mean |COM height − standing COM height| over all of the
                   segment's samples, in (the episode's ``cog_dev_in``, split by segment)
cog_offset_in      per segment: the same, signed (+ = taller than the reference), in
=================  ========================================================================

"overall" pools the settled samples of every segment reached; its ``stand_drift_m`` and
``stand_feet_m`` are the largest of the segments'.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from quadjax.config import first_line
from quadjax.deploy import evaluate as ev
from quadjax.deploy import gait, tables

SETTLE_S = 0.5
"""Seconds after every command change that the tracking figures leave out."""
HEIGHT_KEYS = ("cog_dev_in", "cog_offset_in")
"""The per-segment COM height figures (over all of a segment's samples)."""
STAND_KEYS = ("stand_drift_m", "stand_feet_m")
"""The zero-command segments' figures (None elsewhere); ``overall`` takes the largest."""
BIAS_KEYS = ("bias_vx", "bias_vy", "bias_wz")
"""The per-segment signed mean tracking errors (over the settled samples)."""


class ScheduleError(ValueError):
    """A command or schedule that cannot be read (the CLI exits 2 with its one line)."""


class Segment(NamedTuple):
    seconds: float
    command: tuple[float, float, float]
    """(v_x m/s, v_y m/s, ω_z rad/s), heading frame."""


def _each_from_a_stand(commands: Iterable[tuple[float, float, float]]) -> tuple[Segment, ...]:
    """A 3 s stand, then each command for 3 s followed by a 3 s stand."""
    stand = Segment(3.0, (0.0, 0.0, 0.0))
    return (stand, *(segment for command in commands for segment in (Segment(3.0, command), stand)))


COURSES: dict[str, tuple[Segment, ...]] = {
    "course": (
        Segment(2.0, (0.0, 0.0, 0.0)),  # stand
        Segment(4.0, (1.0, 0.0, 0.0)),  # forward
        Segment(3.0, (0.0, 0.0, 0.8)),  # turn left in place
        Segment(3.0, (0.0, 0.0, -0.8)),  # turn right in place
        Segment(3.0, (0.0, 0.4, 0.0)),  # side-step left
        Segment(3.0, (-0.5, 0.0, 0.0)),  # back up
        Segment(5.0, (0.0, 0.0, 0.0)),  # stop
    ),
    "starts": _each_from_a_stand(
        (
            (0.3, 0.0, 0.0),  # walk off slowly
            (-0.3, 0.0, 0.0),  # back off slowly
            (1.5, 0.0, 0.0),  # the forward range's end
            (-0.6, 0.0, 0.0),  # the backward range's end
            (0.0, 0.25, 0.0),  # side-step left, slowly
            (0.0, -0.25, 0.0),  # side-step right, slowly
            (0.0, 0.0, 0.4),  # turn left, slowly
            (0.0, 0.0, -0.4),  # turn right, slowly
        )
    ),
    "ladder": _each_from_a_stand(
        tuple(sign * step if i == axis else 0.0 for i in range(3))
        for axis, steps in (
            (0, (0.1, 0.2, 0.3, 0.4, 0.5)),
            (1, (0.1, 0.2, 0.3, 0.4, 0.5)),
            (2, (0.2, 0.4, 0.6, 0.8)),
        )
        for step in steps
        for sign in (1.0, -1.0)
    ),
}
"""Built-in schedules by name (``--command-schedule course``). ``course`` is the issue's course
(each command from the last one's motion but the first); ``starts`` asks every command from a
stand: slow ones on each axis and the ends of the v_x range, each followed by a stand, so that a
policy which stands through a small command (a dead band about the zero command) shows;
``ladder`` (171 s) measures that band's width: from a stand, each axis both ways at rising
speeds (v_x and v_y 0.1 … 0.5 m/s, ω_z 0.2 … 0.8 rad/s), each followed by a stand
(``tools/joystick_band.py`` reads where each direction moves off)."""


def parse_command(text: str) -> tuple[float, float, float]:
    """``"VX,VY,WZ"`` → three finite floats (``ScheduleError`` otherwise)."""
    parts = text.split(",")
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise ScheduleError(f"--command needs three numbers VX,VY,WZ, got {text!r}")
    return values  # type: ignore[return-value]


def parse_schedule(source: str) -> tuple[Segment, ...]:
    """A built-in course's name or a JSON file of ``[[seconds, vx, vy, wz], ...]``."""
    if source in COURSES:
        return COURSES[source]
    path = Path(source)
    if not path.is_file():
        raise ScheduleError(f"--command-schedule {source!r} is neither a built-in course "
                            f"({', '.join(COURSES)}) nor a file")  # fmt: skip
    try:
        rows = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ScheduleError(f"cannot read schedule {source}: {first_line(err)}") from None
    return schedule_from_rows(rows, source)


def schedule_from_rows(rows: Any, where: str = "schedule") -> tuple[Segment, ...]:
    """Segments of a JSON-decoded ``[[seconds, vx, vy, wz], ...]`` (``ScheduleError`` naming the
    first bad row)."""
    if not isinstance(rows, list) or not rows:
        raise ScheduleError(f"{where}: expected a non-empty JSON list of [seconds, vx, vy, wz]")
    out = []
    for i, row in enumerate(rows):
        ok = isinstance(row, list) and len(row) == 4
        ok = ok and all(isinstance(v, int | float) and not isinstance(v, bool) for v in row)
        ok = ok and all(math.isfinite(v) for v in row) and row[0] > 0
        if not ok:
            raise ScheduleError(f"{where}: row {i} must be [seconds > 0, vx, vy, wz] of finite "
                                f"numbers, got {json.dumps(row)}")  # fmt: skip
        out.append(Segment(float(row[0]), (float(row[1]), float(row[2]), float(row[3]))))
    return tuple(out)


def duration(schedule: Sequence[Segment]) -> float:
    return float(sum(s.seconds for s in schedule))


def schedule_source(schedule: Sequence[Segment]) -> Callable[[float], tuple[int, np.ndarray]]:
    """``t`` (s since reset) → ``(segment index, command [3])``; the last segment holds on."""
    ends = np.cumsum([s.seconds for s in schedule])

    def at(t: float) -> tuple[int, np.ndarray]:
        i = min(int(np.searchsorted(ends, t + 1e-9, side="right")), len(schedule) - 1)
        return i, np.asarray(schedule[i].command, np.float32)

    return at


# ---------------------------------------------------------------------------------------- DRIVING


def drive(
    env,
    policy: ev.Policy,
    source: Callable[[float], tuple[int, np.ndarray]],
    seconds: float,
    seed: int,
    options: dict[str, Any] | None = None,
    on_step: Callable[[int], None] | None = None,
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """One deterministic episode of at most ``seconds``, the command from ``source(t)`` before
    every step (``env.set_command``). Returns ``({"seed", **episode_metrics}, series)``: series
    are per step ``time_s``, ``segment``, ``command`` [n, 3], ``velocity`` [n, 3] (v_x, v_y
    heading frame, ω_z), ``base_xy`` [n, 2], ``feet_xy`` [n, 4, 2], ``cog_dev_in`` and
    ``cog_offset_in``."""
    env.episode_steps = max(1, round(seconds / env.config.ctrl_dt))
    obs, info = env.reset(seed=seed, options=options)
    start = {"start_x_m": float(info["base_pos_m"][0]), "start_y_m": float(info["base_pos_m"][1]),
             "start_yaw_rad": float(gait.yaw(info["base_quat"]))}  # fmt: skip
    trace, fell, k, dt = ev.Trace(), False, 0, env.config.ctrl_dt
    rows: dict[str, list] = {"time_s": [], "segment": [], "command": [], "velocity": [],
                             "base_xy": [], "feet_xy": []}  # fmt: skip
    current = None
    if on_step:
        on_step(0)
    while True:
        segment, command = source(k * dt)
        if current is None or not np.array_equal(command, current):
            obs, current = env.set_command(command), command
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        k += 1
        trace.add(reward, info)
        rows["time_s"].append(k * dt)
        rows["segment"].append(segment)
        rows["command"].append(info["command"])
        rows["velocity"].append([*info["velocity_heading"], info["yaw_rate"]])
        rows["base_xy"].append(info["base_pos_m"][:2])
        rows["feet_xy"].append(info["foot_xy_m"])
        if on_step:
            on_step(k)
        if terminated or truncated:
            fell = bool(terminated)
            break
    metrics = ev.episode_metrics(trace, fell=fell, ctrl_dt=dt, **start)
    series = {name: np.asarray(v, np.float64) for name, v in rows.items()}
    series["segment"] = series["segment"].astype(int)
    for key in HEIGHT_KEYS:  # recorded by the episode's Trace
        series[key] = np.asarray(getattr(trace, key), np.float64)
    return {"seed": seed, **metrics}, series


def drive_episodes(
    env,
    policy: ev.Policy,
    source: Callable[[float], tuple[int, np.ndarray]],
    schedule: Sequence[Segment],
    episodes: int,
    seconds: float,
    seed: int = 0,
    options: dict[str, Any] | None = None,
    on_step: Callable[[int, int], None] | None = None,
) -> list[dict[str, Any]]:
    """``episodes`` runs of ``drive`` (seeds ``seed, seed + 1, …``; ``on_step(episode, k)``),
    each ``{"episode": metrics, "segments", "overall", "series"}`` (``tracking_figures``)."""
    runs = []
    for i in range(episodes):
        hook = (lambda k, i=i: on_step(i, k)) if on_step else None
        episode, series = drive(env, policy, source, seconds, seed + i, options, hook)
        figures = tracking_figures(series, schedule, episode["fell"], env.config.ctrl_dt)
        runs.append({"episode": episode, **figures, "series": series})
    return runs


def tracking_figures(
    series: dict[str, np.ndarray], schedule: Sequence[Segment], fell: bool, ctrl_dt: float
) -> dict[str, Any]:
    """``{"segments": [...], "overall": {...}}`` of the module table from ``drive``'s series."""
    starts = np.concatenate([[0.0], np.cumsum([s.seconds for s in schedule])])
    err = series["command"] - series["velocity"] if len(series["time_s"]) else np.zeros((0, 3))
    settled_all = np.zeros(len(series["time_s"]), bool)
    segments = []
    last = int(series["segment"][-1]) if len(series["segment"]) else -1
    for i, seg in enumerate(schedule):
        row: dict[str, Any] = {"segment": i, "seconds": seg.seconds, "command": list(seg.command),
                               "reached": i <= last, "fell": bool(fell and i == last)}  # fmt: skip
        mine = series["segment"] == i
        settled = mine & (series["time_s"] - starts[i] > SETTLE_S + 1e-9)
        settled_all |= settled
        row.update(_rms(err[settled]))
        row.update(_bias(err[settled]))
        for key in HEIGHT_KEYS:
            row[key] = float(np.mean(series[key][mine])) if mine.any() else None
        row.update(dict.fromkeys(STAND_KEYS))
        if not any(seg.command) and settled.any():
            xy = series["base_xy"][settled]
            row["stand_drift_m"] = float(np.hypot(*(xy[-1] - xy[0])))
            feet = series["feet_xy"][settled]  # [n, 4, 2]
            row["stand_feet_m"] = float(np.max(np.linalg.norm(feet[-1] - feet[0], axis=-1)))
        segments.append(row)
    stands = {key: max((s[key] for s in segments if s[key] is not None), default=None)
              for key in STAND_KEYS}  # fmt: skip
    overall = {**_rms(err[settled_all]), "fell": bool(fell), **stands,
               "seconds": float(len(series["time_s"]) * ctrl_dt)}  # fmt: skip
    return {"segments": segments, "overall": overall}


def _rms(err: np.ndarray) -> dict[str, float | None]:
    names = ("rms_vx", "rms_vy", "rms_wz")
    if not len(err):
        return dict.fromkeys(names)
    values = np.sqrt(np.mean(np.square(err), axis=0))
    return {name: float(v) for name, v in zip(names, values, strict=True)}


def _bias(err: np.ndarray) -> dict[str, float | None]:
    if not len(err):
        return dict.fromkeys(BIAS_KEYS)
    return {name: float(v) for name, v in zip(BIAS_KEYS, np.mean(err, axis=0), strict=True)}


def summarize(results: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Over episodes: the ``evaluate.summarize`` keys, the mean and worst ``overall`` tracking
    figures, and per segment the mean of each figure over the episodes that reached it."""
    out = ev.summarize([r["episode"] for r in results])
    keys = ("rms_vx", "rms_vy", "rms_wz", *STAND_KEYS)
    for key in keys:
        values = [r["overall"][key] for r in results if r["overall"][key] is not None]
        out[key] = float(np.mean(values)) if values else None
        out[f"{key}_worst"] = float(np.max(values)) if values else None
    segments = []
    for i, seg in enumerate(results[0]["segments"]):
        reached = [r["segments"][i] for r in results if r["segments"][i]["reached"]]
        row = {"segment": i, "seconds": seg["seconds"], "command": seg["command"],
               "episodes": len(reached), "falls": sum(s["fell"] for s in reached)}  # fmt: skip
        for key in (*keys, *BIAS_KEYS, *HEIGHT_KEYS):
            values = [s[key] for s in reached if s[key] is not None]
            row[key] = float(np.mean(values)) if values else None
        segments.append(row)
    out["segments"] = segments
    return out


def plot(series: dict[str, np.ndarray], path: Path | str, title: str = "") -> None:
    """Commanded (dashed) vs achieved v_x, v_y and ω_z over time of one episode, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from quadjax.figures import save_png

    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    labels = ("v_x (m/s)", "v_y (m/s)", "ω_z (rad/s)")
    t = series["time_s"]
    for j, ax in enumerate(axes):
        ax.plot(t, series["velocity"][:, j], lw=1.0, label="achieved")
        ax.plot(t, series["command"][:, j], "k--", lw=1.2, label="commanded")
        ax.set_ylabel(labels[j])
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right")
    axes[-1].set_xlabel("time (s)")
    if title:
        axes[0].set_title(title)
    fig.tight_layout()
    save_png(fig, path, dpi=100)
    plt.close(fig)


_TABLE = (
    ("segment", "segment", "d"), ("seconds", "seconds", ".1f"),
    ("command", "command (vx vy wz)", ""), ("episodes", "episodes", "d"),
    ("falls", "falls", "d"), ("rms_vx", "rms_vx m/s", ".3f"), ("rms_vy", "rms_vy m/s", ".3f"),
    ("rms_wz", "rms_wz rad/s", ".3f"), ("stand_drift_m", "stand_drift_m", ".3f"),
    ("stand_feet_m", "stand_feet_m", ".3f"), ("cog_dev_in", "cog_dev_in", ".3f"),
    ("cog_offset_in", "cog_offset_in", "+.3f"),
)  # fmt: skip


def table_lines(summary: dict[str, Any]) -> list[str]:
    """The per-segment table of ``summarize``'s result and a final row of the overall figures."""
    lines = [tables.header(_TABLE)]
    lines += [tables.row(row, _TABLE) for row in summary["segments"]]
    overall = {**summary, "segment": None, "command": None}
    line = tables.row(overall, _TABLE)
    lines.append("overall" + line[len("overall") :])
    return lines
