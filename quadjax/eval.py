"""``python -m quadjax.eval CHECKPOINT``: deploy a trained policy in plain MuJoCo and measure it.

CHECKPOINT is a run directory (its latest checkpoint), one ``checkpoints/<iteration>`` directory,
or a ``.npz`` or ``.onnx`` written by ``python -m quadjax.export`` (an ``.onnx`` runs in
onnxruntime). Everything else (control loop, action mapping, observation layout, normalizer,
network) comes from it. Actions are deterministic (the policy mean; ``--action-noise SIGMA`` acts
as in training instead); physics are nominal and sensors noise-free unless ``--randomize``
(Table 2); latency, motor strength, a payload, ground friction, link masses, observation noise
and pushes are off unless asked for. Metric and option definitions: ``quadjax/deploy/evaluate.py``
and ``docs/deploy.md``; the JSON holds every metric, the table the main ones. A joystick run
(docs/joystick.md) is driven by ``--command VX,VY,WZ``, by ``--command-schedule course|FILE.json``
(tracking figures per segment, and a plot beside the JSON) or by hand with ``--viewer --teleop``.

Exit codes: 0 done; 2 a missing, corrupt or incompatible checkpoint or policy file (also an
unknown extension, a file that is not ONNX, a model whose input size is not the env's), or bad
flags (one line on stderr); 1 rendering or the viewer failed.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from quadjax import provenance
from quadjax.deploy import evaluate as ev
from quadjax.deploy import joystick, tables
from quadjax.deploy.load import LoadError, load
from quadjax.deploy.perturb import NoisyPolicy, PushConfig, parse_obs_noise


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2 (as argparse, without the usage dump)
        self.exit(2, f"error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="python -m quadjax.eval", description=__doc__.split("\n\n")[0])
    p.add_argument("checkpoint", help="run dir, checkpoint step dir, or exported .npz / .onnx")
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
    p.add_argument("--latency-steps", type=int, default=0, metavar="N",
                   help="apply actions N control steps late (queue starts at home)")  # fmt: skip
    p.add_argument("--motor-strength", type=float, default=1.0, metavar="S",
                   help="actuator gains and force limits x S")  # fmt: skip
    p.add_argument("--payload", type=float, default=0.0, metavar="KG",
                   help="a box of KG kg on the base (its mass, COM and inertia)")  # fmt: skip
    p.add_argument("--friction", type=float, default=None, metavar="MU",
                   help="sliding mu of floor and feet (default: nominal)")  # fmt: skip
    p.add_argument("--mass-scale", type=float, default=1.0, metavar="X",
                   help="every link's mass and inertia x X")  # fmt: skip
    p.add_argument("--ground-reference", action="store_true",
                   help="measure the CoG against the home pose's settled height on the "
                        "episode's ground, whatever the run trained with "
                        "(env.randomize.standing_height_ground)")  # fmt: skip
    p.add_argument("--obs-noise", type=parse_obs_noise, default=0.0, metavar="SIGMA",
                   help="Gaussian noise on every observation entry, or per field: "
                        "gyro=0.05,joint_vel=0.1 (field units)")  # fmt: skip
    p.add_argument("--action-noise", type=float, default=0.0, metavar="SIGMA",
                   help="act as in training: Gaussian noise of SIGMA on the action mean before "
                        "the clip (seeded by --seed; 0: deterministic)")  # fmt: skip
    p.add_argument("--push-force", type=float, default=0.0, metavar="N",
                   help="push the base: N newtons, 0.2 s every 2.5 s from 2.5 s")  # fmt: skip
    p.add_argument("--push-direction", type=_direction, default=None, metavar="DIR",
                   help="random (per push, seeded; --push-force default), alternate (+y/-y; "
                        "--sweep default) or a heading in degrees (0 = +x, 90 = +y)")  # fmt: skip
    p.add_argument("--sweep", action="store_true",
                   help="robustness grid: friction x mass scale x push (x latency)")  # fmt: skip
    p.add_argument("--sweep-latency", type=_int_list, default=None, metavar="N,N",
                   help="sweep latency axis (default: --latency-steps)")  # fmt: skip
    p.add_argument("--command", default=None, metavar="VX,VY,WZ",
                   help="joystick runs: a constant command (m/s, m/s, rad/s)")  # fmt: skip
    p.add_argument("--command-schedule", default=None, metavar="NAME|FILE",
                   help=f"joystick runs: a built-in course ({', '.join(joystick.COURSES)}) or a "
                        "JSON list of [seconds, vx, vy, wz]")  # fmt: skip
    p.add_argument("--teleop", action="store_true",
                   help="joystick runs, with --viewer: drive by keys")  # fmt: skip
    return p


def _direction(text: str) -> dict[str, Any]:
    if text in ("random", "alternate"):
        return {"direction": text}
    try:
        return {"direction": "fixed", "angle_deg": float(text)}
    except ValueError:
        raise argparse.ArgumentTypeError(f"random, alternate or degrees, got {text!r}") from None


def _int_list(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"comma-separated integers, got {text!r}") from None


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


def _viewer_hook(env, teleop=None):
    import mujoco.viewer

    keys = None if teleop is None else teleop.key_callback
    viewer = mujoco.viewer.launch_passive(env.model, env.data, key_callback=keys)
    state = {"t": time.perf_counter()}

    def hook(episode: int, k: int) -> None:
        if not viewer.is_running():
            raise KeyboardInterrupt
        if teleop is not None:
            from quadjax.deploy import teleop as teleop_lib

            font, pos = mujoco.mjtFontScale, mujoco.mjtGridPos
            viewer.set_texts([
                (font.mjFONTSCALE_150, pos.mjGRID_TOPLEFT, "command",
                 teleop_lib.label(teleop.command)),
                (font.mjFONTSCALE_100, pos.mjGRID_BOTTOMLEFT, "keys", teleop_lib.HELP),
            ])  # fmt: skip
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
    latencies = args.sweep_latency or (args.latency_steps,)
    if (min(args.latency_steps, *latencies) < 0 or args.push_force < 0 or args.payload < 0
            or args.motor_strength <= 0 or not args.action_noise >= 0 or args.mass_scale <= 0
            or (args.friction is not None and args.friction <= 0)):  # fmt: skip
        print("error: latencies, --push-force, --payload and --action-noise must be >= 0, "
              "--motor-strength, --friction and --mass-scale > 0",
              file=sys.stderr)  # fmt: skip
        return 2
    fixed = {"payload_kg": args.payload, "ground_friction": args.friction,
             "mass_scale": args.mass_scale}  # fmt: skip
    physics = args.payload or args.friction is not None or args.mass_scale != 1.0
    if physics and (args.randomize or args.sweep):
        print("error: --payload, --friction and --mass-scale set the physics; they do not "
              "combine with --randomize or --sweep", file=sys.stderr)  # fmt: skip
        return 2
    driving = args.command is not None or args.command_schedule is not None or args.teleop
    try:
        schedule = _schedule(args)
    except joystick.ScheduleError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if driving and args.sweep:
        print("error: --command, --command-schedule and --teleop do not combine with --sweep",
              file=sys.stderr)  # fmt: skip
        return 2
    if args.teleop and not args.viewer:
        print("error: --teleop drives in the viewer: add --viewer", file=sys.stderr)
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

    from quadjax.deploy.gym_env import SpotGymEnv, fixed_params

    env_config = bundle.config.env
    if args.ground_reference:
        env_config = dataclasses.replace(env_config, randomize=dataclasses.replace(
            env_config.randomize, standing_height_ground=True))  # fmt: skip
    if driving and not env_config.command.enabled:
        print(f"error: {bundle.source} was not trained with velocity commands (a joystick "
              "preset); --command, --command-schedule and --teleop need one",
              file=sys.stderr)  # fmt: skip
        return 2
    seconds = args.seconds or env_config.episode_length * env_config.ctrl_dt
    teleop = None
    if args.teleop:
        from quadjax.deploy.teleop import Teleop

        teleop, seconds = Teleop(env_config.command), args.seconds or 3600.0
    elif schedule is not None and args.command_schedule is not None:
        seconds = args.seconds or joystick.duration(schedule)
    elif schedule is not None:
        schedule = (joystick.Segment(seconds, schedule[0].command),)
    render_mode = "rgb_array" if args.video else None
    push = None
    if args.push_force > 0:
        direction = args.push_direction or {"direction": "random"}
        push = PushConfig(force_n=args.push_force, **direction)
    robust = {"latency_steps": args.latency_steps, "motor_strength": args.motor_strength,
              "obs_noise": args.obs_noise}  # fmt: skip
    try:
        env = SpotGymEnv(env_config, randomize=args.randomize, render_mode=render_mode,
                         width=width, height=height, push=push, **robust)  # fmt: skip
    except ValueError as err:  # an unknown --obs-noise field
        print(f"error: {err}", file=sys.stderr)
        return 2
    settings = {"episodes": args.episodes, "seconds": seconds, "seed": args.seed,
                "randomize": args.randomize, "seed_index": args.seed_index,
                "payload_kg": args.payload, "ground_friction": args.friction,
                "mass_scale": args.mass_scale, "action_noise": args.action_noise,
                "standing_height_ground": env_config.randomize.standing_height_ground,
                "settle_s": ev.SETTLE_S, "ctrl_dt": env_config.ctrl_dt, **robust,
                "push": None if push is None else dataclasses.asdict(push)}  # fmt: skip

    hooks, video, viewer = [], None, None
    try:
        if args.video:
            video = _Video(env, args.video, args.video_fps)
            hooks.append(video)
        if args.viewer:
            viewer, hook = _viewer_hook(env, teleop)
            hooks.append(hook)
    except Exception as err:  # GL context creation fails in several ways
        print(f"error: cannot render ({type(err).__name__}: {err}); on a headless machine "
              "set MUJOCO_GL=egl", file=sys.stderr)  # fmt: skip
        return 1

    def on_step(i: int, k: int) -> None:
        for hook in hooks:
            hook(i, k)

    policy = bundle.policy
    if args.action_noise:
        try:
            policy = NoisyPolicy(policy, args.action_noise, args.seed)
        except ValueError as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
    options = None
    if physics:
        options = {"params": fixed_params(env.targets, **fixed)}
    try:
        if driving:
            source = teleop.source if teleop else joystick.schedule_source(schedule)
            schedule = schedule or (joystick.Segment(seconds, (0.0, 0.0, 0.0)),)
            runs = joystick.drive_episodes(env, policy, source, schedule, args.episodes, seconds,
                                           args.seed, options, on_step)  # fmt: skip
            episodes = [r["episode"] for r in runs]
        else:
            episodes = ev.evaluate(env, policy, args.episodes, seconds, args.seed, options, on_step)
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
    tables.print_table(bundle, settings, episodes, summary)
    if video is not None:
        print(f"video: {args.video} ({video.frames} frames)")
    if driving:
        tracking = joystick.summarize(runs)
        print(f"\ncommand tracking (RMS after a {joystick.SETTLE_S:g} s settle per change; "
              "stand_drift_m, stand_feet_m: zero-command segments)")  # fmt: skip
        print("\n".join(joystick.table_lines(tracking)))
        settings["schedule"] = [[s.seconds, *s.command] for s in schedule]

    result: dict[str, Any] = {
        "source": bundle.source,
        "iteration": bundle.iteration,
        "env_steps": bundle.env_steps,
        "settings": settings,
        "episodes": episodes,
        "summary": summary,
    }
    if driving:
        result["tracking"] = {"summary": tracking, "episodes": [
            {"segments": r["segments"], "overall": r["overall"]} for r in runs]}  # fmt: skip
    if args.sweep:
        grid = ev.SweepGrid(latency_steps=latencies)
        if args.push_direction:
            grid = dataclasses.replace(grid, push=PushConfig(**args.push_direction))
        print(f"\nrobustness sweep: {args.episodes} episode(s) of {seconds:g} s per cell, pushes "
              f"of {grid.push.duration_s:g} s every {grid.push.interval_s:g} s from "
              f"t = {grid.push.start_s:g} s ({grid.push.direction})"
              f"{tables.conditions({**settings, 'latency_steps': 0, 'push': None})}")  # fmt: skip
        print(tables.header(tables.SWEEP_COLUMNS))
        sweep_env = SpotGymEnv(env_config, motor_strength=args.motor_strength,
                               obs_noise=args.obs_noise)  # fmt: skip
        cells = ev.sweep(
            sweep_env,
            policy,
            grid,
            args.episodes,
            seconds,
            args.seed,
            on_cell=lambda row: print(tables.row(row, tables.SWEEP_COLUMNS), flush=True),
        )
        result["sweep"] = {"grid": ev.clean_json(dataclasses.asdict(grid)), "cells": cells}
    if args.json:
        result["provenance"] = provenance.record()
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(ev.clean_json(result), indent=2) + "\n")
        if driving:
            png = Path(args.json).with_suffix(".png")
            name = "/".join(Path(str(bundle.source)).parts[-3:])  # no machine's absolute path
            title = f"{name}, seed index {args.seed_index}, episode seed {args.seed}"
            joystick.plot(runs[0]["series"], png, title)
            print(f"plot: {png}")
    return 0


def _schedule(args) -> tuple[joystick.Segment, ...] | None:
    """The segments ``--command`` or ``--command-schedule`` ask for (``ScheduleError`` if bad);
    a ``--command`` is one segment, its length set once the episode length is known."""
    if args.command is not None and args.command_schedule is not None:
        raise joystick.ScheduleError("give --command or --command-schedule, not both")
    if args.command is not None:
        return (joystick.Segment(0.0, joystick.parse_command(args.command)),)
    if args.command_schedule is not None:
        return joystick.parse_schedule(args.command_schedule)
    return None


if __name__ == "__main__":
    np.set_printoptions(precision=4, suppress=True)
    sys.exit(main())
