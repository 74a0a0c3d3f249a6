"""``python -m quadjax.train``: the training run around the jitted PPO iteration.

The run directory receives ``config.json`` (the resolved config), ``metrics.jsonl`` (one object per
iteration), TensorBoard event files, orbax checkpoints under ``checkpoints/``, and at the end
``metrics.png`` and ``summary.json`` (compile time, wall time, final metrics), plus
``provenance.json`` (package versions and the lock's hash, ``quadjax.provenance``) and ``.lock``
(the writing process, ``quadjax.rundir``). Exit codes: 0 done, or a ``--resume`` of a finished
run (nothing touched); 2 invalid input, a busy, read-only or unusable run dir, or no readable
checkpoint to resume (one line on stderr, nothing written); 1 a non-finite loss or parameter
(training stops, the last good checkpoint stays as it was); 74 a write to the run dir failed
mid-run (disk full; the last checkpoint is named); 130 / 143 stopped by SIGINT / SIGTERM after
writing a checkpoint and ``summary.json`` (``--resume`` continues exactly). In a run of several
processes (``--coordinator``, docs/distributed.md) process 0 alone writes the run dir; when one
process is lost the others stop with one line and exit code 134 (``quadjax.hosts``).

``env_steps`` counts environment steps per seed (the x axis of learning curves); ``sps`` counts the
steps of all seeds per second of the jitted call (throughput, compilation excluded). With
``--num-seeds K > 1`` a row holds seed means, and ``per_seed`` maps every metric to its K values.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import jax

from quadjax import hosts, metrics_log, provenance, rundir
from quadjax.checkpoint import Checkpointer, CheckpointError
from quadjax.config import (
    ConfigError,
    Invocation,
    RunConfig,
    first_line,
    load_json,
    merge,
    nest,
    parse_args,
    resolve,
    save_json,
    to_dict,
)
from quadjax.ppo.distributed import make_parallel_train
from quadjax.ppo.toy_env import PointMass

RESUMABLE = ("ppo.total_steps", "loop.run_dir", "loop.checkpoint_every", "loop.log_every",
             "loop.max_checkpoints", "loop.devices")  # fmt: skip
"""Fields a ``--resume`` may change; any other differing flag is an error (it would not be the
same run). The device layout may change: results differ only by float32 summation order."""

EXIT_WRITE_FAILED = 74
"""Exit code of a run stopped by a failed write (sysexits.h ``EX_IOERR``)."""


def make_env(config: RunConfig) -> Any:
    """The env the config names (the Spot env is imported only when needed)."""
    if config.task == "point_mass":
        return PointMass(config.point_mass)
    from quadjax.env import SpotEnv

    return SpotEnv(config.env)


# ---------------------------------------------------------------------------------------- RESOLVE


def prepare(inv: Invocation) -> tuple[RunConfig, bool]:
    """``(config, resume)`` from the command line; ``ConfigError`` for anything invalid. Reads
    only: the run dir is created, locked and (``--overwrite``) cleared by ``train``."""
    if inv.resume and inv.overwrite:
        raise ConfigError("--resume and --overwrite exclude each other")
    if not inv.resume:
        config = resolve(inv)
        rundir.check_target(Path(config.loop.run_dir), False, inv.overwrite)
        return config, False
    run_dir = Path(inv.overrides.get("loop.run_dir") or resolve(inv).loop.run_dir)
    if not (run_dir / "config.json").is_file():
        raise ConfigError(f"nothing to resume: {run_dir / 'config.json'} does not exist")
    stored = load_json(run_dir / "config.json")
    allowed = {k: v for k, v in inv.overrides.items() if k in RESUMABLE}
    for dotted, value in inv.overrides.items():
        if dotted in allowed:
            continue
        if merge(stored, nest({dotted: value})) != stored:
            raise ConfigError(f"--{dotted.replace('_', '-')} differs from the run being resumed")
    config = merge(stored, nest({**allowed, "loop.run_dir": str(run_dir)}))
    config.validate()
    return config, True


# ---------------------------------------------------------------------------------------- RUN


def lead_process() -> bool:
    """Whether this process writes the run's files: process 0 of a multi-host run."""
    return jax.process_index() == 0


def train(config: RunConfig, resume: bool = False, env: Any = None, overwrite: bool = False) -> int:
    """Run (or continue) training as configured; returns the exit code (module docstring).
    ``ConfigError`` (nothing written) when the devices or the run dir cannot take the run."""
    run_dir = Path(config.loop.run_dir)
    env = env if env is not None else make_env(config)
    try:
        trainer = make_parallel_train(
            env, config.ppo, num_seeds=config.loop.num_seeds, devices=config.loop.devices
        )
    except ValueError as err:
        raise ConfigError(first_line(err)) from None
    # Several processes (hosts): all take part in the program, process 0 alone locks the run dir
    # and writes its files (checkpoints of the state gathered from all), its bar and log lines.
    lead = lead_process()
    lock = rundir.open_run_dir(run_dir, resume, overwrite) if lead else None
    try:
        return _run(config, env, trainer, resume, lead)
    finally:
        if lock is not None:
            lock.release()


def _write_run_files(config: RunConfig, run_dir: Path, resume: bool, start: int) -> list[dict]:
    """Write ``config.json`` and ``provenance.json`` (a resume with other packages is appended to
    its ``resumed_with``), cut ``metrics.jsonl`` to the rows up to ``start`` and return them;
    ``RunDirError`` if the directory takes no writes."""
    path, record = run_dir / "provenance.json", provenance.record()
    try:
        stored = json.loads(path.read_text()) if resume and path.is_file() else None
    except ValueError:
        stored = None
    if stored is not None and {k: stored.get(k) for k in record} != record:
        stored.setdefault("resumed_with", []).append(record)
    kept = metrics_log.read_rows(run_dir / "metrics.jsonl", start)
    try:
        save_json(config, run_dir / "config.json")
        path.write_text(json.dumps(stored or record, indent=2) + "\n")
        (run_dir / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in kept))
    except OSError as err:
        raise rundir.RunDirError(
            f"cannot write to run dir {run_dir} ({err.strerror}); choose a writable --run-dir"
        ) from None
    return kept


def _restore(ckpt: Checkpointer, trainer: Any, key: jax.Array, lead: bool) -> tuple[Any, dict]:
    """The newest readable checkpoint; newer unreadable ones are set aside with one warning."""
    try:
        state, meta, unreadable = ckpt.restore_newest(jax.eval_shape(trainer.init, key))
    except CheckpointError as err:
        raise ConfigError(f"{err}; start over with --overwrite") from None
    if unreadable and lead:
        moved = [ckpt.set_aside(step) for step in unreadable]
        print(f"warning: checkpoint {', '.join(map(str, unreadable))} unreadable (moved to "
              f"{moved[0].parent}); resuming from the newest intact one, iteration "
              f"{meta['iteration']}", file=sys.stderr)  # fmt: skip
    return trainer.place(state), meta


def _run(config: RunConfig, env: Any, trainer: Any, resume: bool, lead: bool) -> int:
    from tqdm import tqdm

    started = time.perf_counter()
    ppo, loop = config.ppo, config.loop
    run_dir = Path(loop.run_dir)
    key = jax.random.PRNGKey(loop.seed)
    several = jax.process_count() > 1
    ckpt = Checkpointer(run_dir, max_to_keep=loop.max_checkpoints, alone=several)

    t0 = time.perf_counter()
    start, wall_offset, last_saved = 0, 0.0, None
    if resume and ckpt.latest_step() is not None:
        try:
            state, meta = _restore(ckpt, trainer, key, lead)
        except ConfigError:
            ckpt.close()
            raise
        start, wall_offset, last_saved = meta["iteration"], meta["wall_s"], meta["iteration"]
        print(f"resuming from iteration {start} ({ckpt.directory / str(last_saved)})",
              file=sys.stderr)  # fmt: skip
    else:
        if several:  # every process compiled before any runs it (hosts.barrier says why)
            trainer.init.lower(key).compile()
            hosts.barrier("init compiled")
        state = jax.block_until_ready(trainer.init(key))
    if several and len(set(starts := hosts.gather_ints(start, "started"))) > 1:
        raise ConfigError(f"the processes start from different iterations {starts}: every "
                          f"process must see the same run dir {run_dir}")  # fmt: skip
    init_s = time.perf_counter() - t0
    rows_path = run_dir / "metrics.jsonl"
    kept = _write_run_files(config, run_dir, resume, start) if lead else []

    # Compile ahead of time to measure it; the loop then calls the jitted function, which reuses
    # this executable and, unlike the AOT object, re-traces if a restored leaf's type differs.
    t0 = time.perf_counter()
    trainer.iteration.lower(state).compile()
    compile_s = time.perf_counter() - t0
    hosts.barrier("iteration compiled")
    if lead:
        print(f"compiled the training iteration ({ppo.iterations_per_call} per call) in "
              f"{compile_s:.1f} s", file=sys.stderr)  # fmt: skip

    K, per_iter = loop.num_seeds, ppo.batch_size
    meta = {"obs_dim": env.observation_size, "action_dim": env.action_size, "num_seeds": K,
            "config": to_dict(config)}  # fmt: skip
    writer: rundir.ScalarWriter | None = None
    bar = tqdm(total=ppo.num_iterations * per_iter * K, initial=start * per_iter * K,
               unit="step", unit_scale=True, dynamic_ncols=True, mininterval=1.0,
               disable=not lead)  # fmt: skip
    done, status, last_row = start, 0, (kept[-1] if kept else None)
    failure: Exception | None = None

    def save(step: int, wall: float) -> None:
        info = {"iteration": step, "env_steps": step * per_iter, "wall_s": wall}
        hosts.barrier(f"checkpoint {step}")
        whole = trainer.gather(state)  # several processes: a collective, so every process calls it
        if lead:
            ckpt.save(step, whole, {**meta, **info})

    # Signals are caught from here on, between jitted calls; before (during the compile) a signal
    # ends the process at once and loses nothing that the last checkpoint does not hold. Not in a
    # multi-host run: a checkpoint is collective, and one signalled process cannot stop the others
    # at the same iteration.
    with rundir.Interrupts(enabled=jax.process_count() == 1) as interrupts:
        try:
            if lead:
                writer = rundir.ScalarWriter(run_dir, purge_step=start * per_iter or None)
            with rows_path.open("a") if lead else open(os.devnull, "w") as out:
                while done < ppo.num_iterations and interrupts.signum is None:
                    t_call = time.perf_counter()
                    state, metrics = trainer.iteration(state)
                    metrics = jax.device_get(metrics)
                    call_s = time.perf_counter() - t_call
                    sps = ppo.iterations_per_call * per_iter * K / call_s
                    wall = wall_offset + time.perf_counter() - started
                    for row in metrics_log.iteration_rows(metrics):
                        done += 1
                        row = {"iteration": done, "env_steps": done * per_iter, "wall_s": wall,
                               "sps": sps, **row}  # fmt: skip
                        out.write(
                            json.dumps({k: metrics_log.clean(v) for k, v in row.items()}) + "\n"
                        )
                        out.flush()
                        for name, value in row.items():
                            if writer is not None and isinstance(value, int | float):
                                writer.add_scalar(f"train/{name}", value, row["env_steps"])
                        last_row = row
                        if row["finite"] < 1.0:
                            status = 1
                            break
                        if lead and done % loop.log_every == 0:
                            tqdm.write(f"it {done:5d}  steps {row['env_steps']:>10,d}  "
                                       f"return {row['episode_return']:8.3f}  "
                                       f"reward {row['reward_mean']:7.4f}  kl {row['kl']:.4f}  "
                                       f"sps {sps:,.0f}")  # fmt: skip
                    bar.update(ppo.iterations_per_call * per_iter * K)
                    bar.set_postfix(sps=f"{sps:,.0f}", ret=f"{last_row['episode_return']:.2f}")
                    if status:
                        break
                    every = loop.checkpoint_every
                    crossed = done // every > (done - ppo.iterations_per_call) // every
                    if crossed or done >= ppo.num_iterations or interrupts.signum is not None:
                        if writer is not None:
                            writer.flush()
                        save(done, wall)
                        last_saved = done
        except (OSError, CheckpointError) as err:  # disk full, a file system gone read-only
            failure = err
    bar.close()
    ckpt.close()
    good = ckpt.directory / str(last_saved) if last_saved is not None else "none"
    # A signal that came after the last iteration stopped nothing: the run is complete.
    stopped = interrupts.name if interrupts.signum and done < ppo.num_iterations else None
    try:
        if writer is not None:
            writer.close()
        if lead and failure is None:
            metrics_log.plot_metrics(metrics_log.read_rows(rows_path), run_dir / "metrics.png")
            outcome = "non-finite" if status else "interrupted" if stopped else "ok"
            summary = {"status": outcome, "iteration": done, "env_steps": done * per_iter,
                       "wall_s": wall_offset + time.perf_counter() - started, "init_s": init_s,
                       "compile_s": compile_s, "last_checkpoint": last_saved,
                       "final": last_row}  # fmt: skip
            if stopped:
                summary["signal"] = stopped
            (run_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    except OSError as err:
        failure = failure or err
    if failure is not None:
        if lead:
            print(f"error: a write to {run_dir} failed at iteration {done} "
                  f"({_failure_reason(failure)}); stopped; last checkpoint: {good}; "
                  "free space and pass --resume", file=sys.stderr)  # fmt: skip
        return EXIT_WRITE_FAILED
    if not lead:
        return 1 if status else interrupts.exit_code if stopped else 0
    if status:
        print(f"error: non-finite loss or parameter at iteration {done} (env step "
              f"{done * per_iter}); stopped; last good checkpoint: {good}",
              file=sys.stderr)  # fmt: skip
        return 1
    if stopped:
        print(f"stopped by {stopped} at iteration {done} ({done * per_iter:,} env steps); "
              f"checkpoint: {good}; continue with: python -m quadjax.train --resume --run-dir "
              f"{run_dir}", file=sys.stderr)  # fmt: skip
        return interrupts.exit_code
    print(json.dumps({"final": last_row, "wall_s": round(summary["wall_s"], 1),
                      "compile_s": round(compile_s, 1)}), flush=True)  # fmt: skip
    print(rundir.report(config, summary, good), file=sys.stderr)
    return 0


def _failure_reason(err: Exception) -> str:
    if isinstance(err, OSError):
        return err.strerror or type(err).__name__
    return first_line(err)


def main(argv: list[str] | None = None) -> int:
    """CLI entry point; returns the process exit code."""
    try:
        inv = parse_args(argv)
        config, resume = prepare(inv)
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    run_dir = Path(config.loop.run_dir)
    summary = rundir.finished(run_dir, config.ppo.num_iterations) if resume else None
    if summary is not None:
        spot = config.task == "spot"
        evaluate = f"evaluate it with python -m quadjax.eval {run_dir}, or " if spot else ""
        print(f"run {run_dir} is already finished ({summary['iteration']} iterations, "
              f"{summary.get('env_steps', 0):,} env steps); nothing to do: {evaluate}train on "
              "with a larger --total-steps", file=sys.stderr)  # fmt: skip
        return 0
    try:
        several = hosts.initialize(inv.launch, str(run_dir))
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    try:
        return train(config, resume=resume, overwrite=inv.overwrite)
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except jax.errors.JaxRuntimeError as err:
        if several:  # a collective or barrier failed: another process is gone
            hosts.lost(err, inv.launch, str(run_dir))
        raise


if __name__ == "__main__":
    sys.exit(main())
