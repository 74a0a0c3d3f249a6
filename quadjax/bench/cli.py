"""The command line: run the sections in order, print the table, write the JSON."""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import importlib.metadata
import json
import math
import os
import subprocess
import sys
import time
import traceback
from pathlib import Path
from typing import Any

import jax

from quadjax import presets
from quadjax.bench.measure import (
    Geometry,
    compile_raw_and_trainer,
    default_geometry,
    device_memory,
    interleave,
    log,
    rates_into,
    trainer_finite,
)
from quadjax.bench.sections import bench_paper, bench_scaling, bench_variant, parse_variant
from quadjax.env import SpotEnv

ROOT = Path(__file__).resolve().parents[2]
SCALING_KEYS = ("raw_env_steps_per_s", "trainer_env_steps_per_s", "trainer_over_raw",
                "raw_program_bytes", "trainer_program_bytes", "device_memory")  # fmt: skip


def git_commit() -> str:
    """``HEAD`` (``+dirty`` with uncommitted tracked changes), else ``$QUADJAX_COMMIT``."""
    try:
        run = lambda *a: subprocess.run(["git", *a], cwd=ROOT, capture_output=True, text=True,
                                        timeout=10, check=True).stdout.strip()  # fmt: skip
        head = run("rev-parse", "HEAD")
        return head + ("+dirty" if run("status", "--porcelain", "--untracked-files=no") else "")
    except (OSError, subprocess.SubprocessError):
        return os.environ.get("QUADJAX_COMMIT", "unknown")


def versions() -> dict[str, str]:
    """Installed versions of the packages the figures depend on."""
    out = {}
    for name in ("jax", "jaxlib", "mujoco", "mujoco-mjx", "brax", "flax", "optax"):
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "missing"
    return out


def ratio(a: float | None, b: float | None) -> float | None:
    """``a / b``, or None when either is missing."""
    return a / b if a and b else None


def print_table(r: dict[str, Any]) -> None:
    """The human-readable summary of a result."""
    raw = r["raw_env_steps_per_s"]
    print(f"\n{r['device']}  B={r['num_envs']} T={r['unroll_length']} M={r['num_minibatches']} "
          f"K={r['num_epochs']}  commit {r['git_commit'][:12]}  {r['date']}")  # fmt: skip
    print(f"{'':22s}{'env-steps/s':>14s}{'/ raw':>8s}{'compile s':>11s}")
    rows = [("raw MJX (env.step)", raw, r.get("raw_compile_s")),
            ("quadjax trainer", r["trainer_env_steps_per_s"], r.get("trainer_compile_s")),
            ("Brax PPO", r.get("brax_env_steps_per_s"), None)]  # fmt: skip
    for name, sps, comp in rows:
        if sps:
            comp_s = f"{comp:11.1f}" if comp is not None else ""
            print(f"{name:22s}{sps:14,.0f}{sps / raw:8.2f}{comp_s}")
    if r.get("trainer_over_brax"):
        print(f"trainer / Brax PPO = {r['trainer_over_brax']:.2f}")
    for v in r.get("variants", []):
        parts = [f"{k} {v[k]:.3f}" for k in ("raw_vs_baseline", "trainer_vs_baseline") if k in v]
        print(f"--compare {v['spec']}: {', '.join(parts)}")
    for p in r.get("paper", []):
        print(f"paper preset, {p['num_seeds']} seed(s): {p['wall_s']:.1f} s for "
              f"{p['iterations_run']}/{p['iterations_total']} iterations (compile "
              f"{p['compile_s']:.1f} s), whole run {p['projected_wall_s']:.1f} s")  # fmt: skip
    for s in r.get("scaling", []):
        mem = (s.get("device_memory") or {}).get("peak_bytes_in_use")
        mem_s = f"  peak {mem / 2**30:6.2f} GiB" if mem else ""
        print(
            f"scaling {s['num_envs']:6d}: raw {s['raw_env_steps_per_s']:12,.0f}  trainer "
            f"{s['trainer_env_steps_per_s']:12,.0f} ({s['trainer_over_raw']:.2f}){mem_s}"
        )
    for e in r.get("errors", []):
        print(f"error in {e}")
    if r.get("skipped"):
        print(f"skipped (deadline): {', '.join(r['skipped'])}")


def _ints(text: str) -> list[int]:
    try:
        return [int(s) for s in text.split(",") if s]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers: {text!r}") from None


def build_parser() -> argparse.ArgumentParser:
    """The CLI (geometry defaults depend on the device: see ``default_geometry``)."""
    desc = "raw batched MJX vs the quadjax trainer vs Brax PPO, in one process"
    p = argparse.ArgumentParser(prog="python -m quadjax.bench", description=desc)
    add = p.add_argument
    add("--num-envs", type=int, help="B (default: 4096 on an accelerator, 16 on the CPU)")
    add("--unroll-length", type=int, help="T (default 20; 8 on the CPU)")
    add("--num-minibatches", type=int, help="M (default 32; 4 on the CPU)")
    add("--num-epochs", type=int, help="K (default 4; 2 on the CPU)")
    add("--iterations", type=int, help="timed jitted calls per figure (default 5; 3 on the CPU)")
    add("--iterations-per-call", type=int, help="training iterations per jitted call (default 1)")
    add("--rounds", type=int, default=3,
        help="timed windows per figure, taken in turn with the programs it is compared with; "
        "figures are medians (default 3)")  # fmt: skip
    add("--json", type=Path, help="write the results to this file")
    add("--skip-brax", action="store_true", help="leave out Brax PPO")
    add(
        "--scaling",
        type=_ints,
        default=[],
        metavar="N,N,...",
        help="num_envs of the scaling table (raw and trainer at each, T, M, K fixed)",
    )
    add(
        "--paper-seeds",
        type=_ints,
        default=[],
        metavar="K,K,...",
        help="wall time of the paper preset with each number of vmapped seeds",
    )
    add(
        "--paper-iterations",
        type=int,
        default=None,
        metavar="N",
        help="stop each paper run after N iterations and project the whole run (default: all)",
    )
    add(
        "--compare",
        action="append",
        default=[],
        metavar="NAME=V[,NAME=V]",
        help="a lever setting timed against the baseline (repeatable): donate=false, "
        "auto_reset=false (raw only), ppo.FIELD=V, env.FIELD=V, opt.FIELD=V (MJX solver "
        "option, e.g. opt.iterations=2)",
    )
    add(
        "--deadline-s",
        type=float,
        default=None,
        metavar="S",
        help="skip sections (and scaling sizes) that would start after S seconds",
    )
    add("--compile-workers", type=int, default=min(8, os.cpu_count() or 1),
        help="threads compiling the scaling programs in parallel")  # fmt: skip
    return p


def resolve_geometry(args: argparse.Namespace, platform: str) -> Geometry:
    """The device's default geometry with the explicit flags applied."""
    names = ("num_envs", "unroll_length", "num_minibatches", "num_epochs", "iterations",
             "iterations_per_call")  # fmt: skip
    given = {n: getattr(args, n) for n in names if getattr(args, n) is not None}
    return dataclasses.replace(default_geometry(platform), **given)


def main(argv: list[str] | None = None) -> int:
    """Run the bench; returns the exit code (2 for invalid arguments, 1 for a failed figure)."""
    started = time.perf_counter()
    args = build_parser().parse_args(argv)
    device = jax.devices()[0]
    geo = resolve_geometry(args, device.platform)
    try:
        ppo = geo.ppo()
        if args.rounds < 1:
            raise ValueError(f"--rounds must be >= 1, got {args.rounds}")
        variants = [parse_variant(spec, geo) for spec in args.compare]
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    env = SpotEnv(presets.gpu().env)
    opt = env.mj_model.opt
    result: dict[str, Any] = {
        "device": device.device_kind, "platform": device.platform,
        "device_count": jax.device_count(), "git_commit": git_commit(),
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        **dataclasses.asdict(geo), "minibatch_size": ppo.minibatch_size,
        "n_substeps": env.config.n_substeps, "solver_iterations": int(opt.iterations),
        "ls_iterations": int(opt.ls_iterations), "randomize": env.config.randomize.enabled,
        "versions": versions(), "xla_flags": os.environ.get("XLA_FLAGS", ""), "rounds": args.rounds,
        "skipped": [], "errors": [], "brax_env_steps_per_s": None, "trainer_over_brax": None,
        "brax_over_raw": None, "variants": [], "paper": [], "scaling": [],
    }  # fmt: skip

    def save() -> None:
        result["elapsed_s"] = time.perf_counter() - started
        if args.json:
            args.json.parent.mkdir(parents=True, exist_ok=True)
            args.json.write_text(json.dumps(result, indent=2) + "\n")

    def guarded(section: str, fn: Any, *fn_args: Any) -> Any:
        """``fn(*fn_args)``, or None after recording its exception (the bench goes on)."""
        if args.deadline_s is not None and time.perf_counter() - started > args.deadline_s:
            result["skipped"].append(section)
            log(f"past --deadline-s: skipping {section}")
            return None
        try:
            out = fn(*fn_args)
        except Exception as err:
            traceback.print_exc()
            result["errors"].append(f"{section}: {type(err).__name__}: {err}")
            return None
        log(f"{section}: {out}")
        return out

    log(f"{device.device_kind}: raw and trainer at {geo.num_envs} envs")
    base, timers, init_state = compile_raw_and_trainer(env, geo, ppo)
    rates_into(base, interleave(timers, args.rounds))
    base.update(trainer_finite=trainer_finite(timers["trainer"]), device_memory=device_memory())
    result.update(base)
    raw, trainer = base["raw_env_steps_per_s"], base["trainer_env_steps_per_s"]
    result["trainer_over_raw"] = ratio(trainer, raw)
    log(f"baseline: {base}")
    save()
    if not args.skip_brax:
        from quadjax.bench.brax_ppo import bench_brax

        row = guarded("brax", bench_brax, env, ppo, geo.iterations)
        if row is not None:
            brax = row["brax_env_steps_per_s"]
            result.update(
                row, trainer_over_brax=ratio(trainer, brax), brax_over_raw=ratio(brax, raw)
            )
        save()
    for v in variants:
        row = guarded(
            f"compare {v.spec}", bench_variant, env, geo, v, timers, init_state, args.rounds
        )
        result["variants"] += [row] if row is not None else []
        save()
    del init_state, timers
    for k in args.paper_seeds:
        row = guarded(f"paper {k}", bench_paper, env, k, args.paper_iterations)
        result["paper"] += [row] if row is not None else []
        save()
    if args.scaling:
        known = {geo.num_envs: {k: result[k] for k in SCALING_KEYS}}
        deadline = None if args.deadline_s is None else started + args.deadline_s
        rows = guarded("scaling", bench_scaling, env, geo, args.scaling, args.compile_workers,
                       known, deadline, result["skipped"])  # fmt: skip
        result["scaling"] = rows or []
    save()
    print_table(result)
    ok = all(math.isfinite(x) and x > 0 for x in (raw, trainer))
    return 0 if ok and not result["errors"] else 1
