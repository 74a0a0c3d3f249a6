"""``python -m quadjax.eval CHECKPOINT``: deploy a trained policy in plain MuJoCo and measure it.

CHECKPOINT is a run directory (its latest checkpoint), one ``checkpoints/<iteration>`` directory,
or a ``.npz`` written by ``python -m quadjax.export``. Everything else (control loop, action
mapping, observation layout, normalizer, network) comes from it. Actions are deterministic (the
policy mean); physics are nominal and sensors noise-free unless ``--randomize``. Metric
definitions: ``quadjax/deploy/evaluate.py`` and ``docs/deploy.md``.

Exit codes: 0 done; 2 a missing, corrupt or incompatible checkpoint, or bad flags (one line on
stderr); 1 rendering or the viewer failed.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from quadjax import provenance
from quadjax.deploy import evaluate as ev
from quadjax.deploy.load import LoadError, PolicyBundle, load

# (key, header, format): the column width is the header's.
_EPISODE_COLUMNS = (
    ("episode", "episode", "d"), ("seed", " seed", "d"), ("steps", "steps", "d"),
    ("fell", " fell", ""), ("cog_osc_in", "cog_osc_in", ".3f"), ("cog_std_in", "cog_std_in", ".3f"),
    ("forward_velocity", "fwd_vel_m/s", ".3f"), ("distance_m", "distance_m", ".2f"),
    ("reward_mean", "reward_mean", ".4f"), ("torque_mean_nm", "torque_nm", ".2f"),
)  # fmt: skip
_SWEEP_COLUMNS = (
    ("ground_friction", "friction", ".2f"), ("mass_scale", "mass_scale", ".2f"),
    ("push_force_n", "push_N", ".0f"), ("push_impulse_ns", "impulse_Ns", ".1f"),
    ("survival_rate", "survival", ".2f"), ("cog_osc_in", "cog_osc_in", ".3f"),
    ("cog_std_in", "cog_std_in", ".3f"), ("forward_velocity", "fwd_vel_m/s", ".3f"),
)  # fmt: skip


def _cell(value: Any, spec: str) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int | float) and spec:
        return format(value, spec)
    return str(value)


def _header(columns) -> str:
    return "  ".join(head for _, head, _ in columns)


def _row(values: dict[str, Any], columns) -> str:
    return "  ".join(_cell(values.get(k), spec).rjust(len(h)) for k, h, spec in columns)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2 (as argparse, without the usage dump)
        self.exit(2, f"error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="python -m quadjax.eval", description=__doc__.split("\n\n")[0])
    p.add_argument("checkpoint", help="run dir, checkpoint step dir, or exported .npz")
    p.add_argument("--episodes", type=int, default=5, help="episodes (per sweep cell too)")
    p.add_argument("--seconds", type=float, default=None,
                   help="episode length, s (default: the run's episode length)")  # fmt: skip
    p.add_argument("--seed", type=int, default=0, help="episode i uses seed + i")
    p.add_argument("--seed-index", type=int, default=0, help="agent of a --num-seeds run")
    p.add_argument("--json", metavar="FILE", help="write per-episode results and the summary")
    p.add_argument("--video", metavar="FILE.mp4", help="record the first episode")
    p.add_argument("--video-fps", type=int, default=25, help="frames per second of the video")
    p.add_argument("--video-size", default="640x480", metavar="WxH", help="video resolution")
    p.add_argument("--viewer", action="store_true", help="watch in the interactive viewer")
    p.add_argument("--randomize", action="store_true",
                   help="Table 2 physics and gyro noise, re-drawn every episode")  # fmt: skip
    p.add_argument("--sweep", action="store_true",
                   help="robustness grid: friction x mass scale x lateral push")  # fmt: skip
    return p


def print_table(bundle: PolicyBundle, settings: dict[str, Any], episodes, summary) -> None:
    """The per-episode table with a final row of means (and falls / episodes)."""
    trained = ""
    if bundle.iteration is not None:
        trained = f" (iteration {bundle.iteration}, {bundle.env_steps:,} env steps)"
    physics = "Table 2 randomization" if settings["randomize"] else "nominal physics"
    print(f"{bundle.source}{trained}")
    print(f"plain MuJoCo, {physics}, {settings['seconds']:g} s episodes, deterministic actions")
    print(_header(_EPISODE_COLUMNS))
    for i, e in enumerate(episodes):
        print(_row({"episode": i, **e}, _EPISODE_COLUMNS))
    falls = f"{summary['falls']}/{len(episodes)}"
    steps = round(summary["steps"] / len(episodes))
    mean = {**summary, "episode": "mean", "seed": None, "fell": falls, "steps": steps}
    print(_row(mean, _EPISODE_COLUMNS))
    if any(e.get("cog_osc_in") is None for e in (*episodes, summary)):
        print(f"-: no value; cog_osc_in counts only the steps after the {settings['settle_s']:g} s "
              "settle (an episode that ended sooner has none), its mean only episodes that did "
              "not fall")  # fmt: skip


class _Video:
    """Collects frames of episode 0 every ``stride`` control steps into an mp4."""

    def __init__(self, env, path: str, fps: int):
        import warnings

        import imageio

        # imageio starts ffmpeg with fork + exec; JAX's warning about fork does not apply.
        warnings.filterwarnings("ignore", message="os.fork", category=RuntimeWarning)
        control_hz = 1.0 / env.config.ctrl_dt
        self.env, self.stride = env, max(1, round(control_hz / fps))
        self.writer = imageio.get_writer(path, fps=control_hz / self.stride, codec="libx264",
                                         macro_block_size=8)  # fmt: skip
        self.frames = 0

    def __call__(self, episode: int, k: int) -> None:
        if episode == 0 and k % self.stride == 0:
            self.writer.append_data(self.env.render())
            self.frames += 1

    def close(self) -> None:
        self.writer.close()


def _has_display() -> bool:
    if sys.platform == "darwin" or os.name == "nt":
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _viewer_hook(env):
    import mujoco.viewer

    viewer = mujoco.viewer.launch_passive(env.model, env.data)
    state = {"t": time.perf_counter()}

    def hook(episode: int, k: int) -> None:
        if not viewer.is_running():
            raise KeyboardInterrupt
        viewer.sync()
        state["t"] += env.config.ctrl_dt  # real time
        time.sleep(max(0.0, state["t"] - time.perf_counter()))

    return viewer, hook


def main(argv: list[str] | None = None) -> int:
    """CLI entry point; returns the process exit code."""
    args = build_parser().parse_args(argv)
    if args.episodes < 1 or (args.seconds is not None and args.seconds <= 0):
        print("error: --episodes and --seconds must be positive", file=sys.stderr)
        return 2
    try:
        width, height = (int(v) for v in args.video_size.lower().split("x"))
    except ValueError:
        print(f"error: --video-size must look like 640x480, got {args.video_size!r}",
              file=sys.stderr)  # fmt: skip
        return 2
    if args.viewer and not _has_display():
        print("error: --viewer needs a display (DISPLAY or WAYLAND_DISPLAY is unset); "
              "use --video FILE.mp4 on headless machines", file=sys.stderr)  # fmt: skip
        return 2
    try:
        bundle = load(args.checkpoint, args.seed_index)
    except LoadError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2

    from quadjax.deploy.gym_env import SpotGymEnv

    env_config = bundle.config.env
    seconds = args.seconds or env_config.episode_length * env_config.ctrl_dt
    render_mode = "rgb_array" if args.video else None
    env = SpotGymEnv(env_config, randomize=args.randomize, render_mode=render_mode,
                     width=width, height=height)  # fmt: skip
    settings = {"episodes": args.episodes, "seconds": seconds, "seed": args.seed,
                "randomize": args.randomize, "seed_index": args.seed_index,
                "settle_s": ev.SETTLE_S, "ctrl_dt": env_config.ctrl_dt}  # fmt: skip

    hooks, video, viewer = [], None, None
    try:
        if args.video:
            video = _Video(env, args.video, args.video_fps)
            hooks.append(video)
        if args.viewer:
            viewer, hook = _viewer_hook(env)
            hooks.append(hook)
    except Exception as err:  # GL context creation fails in several ways
        print(f"error: cannot render ({type(err).__name__}: {err}); on a headless machine "
              "set MUJOCO_GL=egl", file=sys.stderr)  # fmt: skip
        return 1

    def on_step(i: int, k: int) -> None:
        for hook in hooks:
            hook(i, k)

    policy = bundle.policy
    try:
        episodes = ev.evaluate(env, policy, args.episodes, seconds, args.seed, on_step=on_step)
    except KeyboardInterrupt:
        print("viewer closed", file=sys.stderr)
        return 0
    except Exception as err:
        if video is None:
            raise
        print(f"error: cannot render ({type(err).__name__}: {err}); on a headless machine "
              "set MUJOCO_GL=egl", file=sys.stderr)  # fmt: skip
        return 1
    finally:
        if video is not None:
            video.close()
        if viewer is not None:
            viewer.close()
        env.close()
    summary = ev.summarize(episodes)
    print_table(bundle, settings, episodes, summary)
    if video is not None:
        print(f"video: {args.video} ({video.frames} frames)")

    result: dict[str, Any] = {
        "source": bundle.source,
        "iteration": bundle.iteration,
        "env_steps": bundle.env_steps,
        "settings": settings,
        "episodes": episodes,
        "summary": summary,
    }
    if args.sweep:
        grid = ev.SweepGrid()
        print(f"\nrobustness sweep: {args.episodes} episode(s) of {seconds:g} s per cell, pushes "
              f"of {grid.push.duration_s:g} s every {grid.push.interval_s:g} s from "
              f"t = {grid.push.start_s:g} s")  # fmt: skip
        print(_header(_SWEEP_COLUMNS))
        sweep_env = SpotGymEnv(env_config)
        cells = ev.sweep(
            sweep_env,
            policy,
            grid,
            args.episodes,
            seconds,
            args.seed,
            on_cell=lambda row: print(_row(row, _SWEEP_COLUMNS), flush=True),
        )
        result["sweep"] = {"grid": ev.clean_json(_grid_json(grid)), "cells": cells}
    if args.json:
        result["provenance"] = provenance.record()
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(ev.clean_json(result), indent=2) + "\n")
    return 0


def _grid_json(grid: ev.SweepGrid) -> dict[str, Any]:
    import dataclasses

    return dataclasses.asdict(grid)


if __name__ == "__main__":
    np.set_printoptions(precision=4, suppress=True)
    sys.exit(main())
