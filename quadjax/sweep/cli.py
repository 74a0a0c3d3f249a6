"""``python -m quadjax.sweep``: the command line (see docs/sweep.md).

Exit codes: 0 done; 2 invalid input (unknown preset, config field or search parameter, an
unreachable storage URL, a study made for another sweep), one line on stderr.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
import typing
import warnings
from pathlib import Path
from typing import Any

import optuna

from quadjax.config import ConfigError, RunConfig, merge, nest
from quadjax.presets import preset
from quadjax.sweep import report
from quadjax.sweep.space import ObjectiveConfig, SearchSpace, parse_fixed
from quadjax.sweep.study import (
    HEARTBEAT_S,
    StudyError,
    Sweep,
    finished_count,
    open_storage,
    open_study,
    redact,
    run_batched,
    run_sequential,
)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> typing.NoReturn:  # one line, exit 2, no usage dump
        self.exit(2, f"error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    """The sweep's flags (the trials' own config comes from --preset, --config and --set)."""
    objective = ObjectiveConfig()
    p = _Parser(prog="python -m quadjax.sweep", description="TPE search of PPO hyper-parameters.")
    p.add_argument(
        "--trials",
        type=int,
        default=50,
        help="finished (complete or pruned) trials the study should hold (default 50)",
    )
    p.add_argument(
        "--steps-per-trial",
        type=int,
        default=None,
        metavar="N",
        help="env steps per seed of each trial (default: the preset's total_steps)",
    )
    p.add_argument(
        "--preset",
        default=None,
        help="base config of the trials (default: gpu on an accelerator, else cpu)",
    )
    p.add_argument(
        "--config",
        default=None,
        metavar="FILE.json",
        help="JSON config (full or partial) applied over the preset",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        dest="set_",
        help="override a config field, e.g. ppo.num_envs=64 (value read as JSON if "
        "it parses, else as a string); repeatable",
    )
    p.add_argument(
        "--fix",
        action="append",
        default=[],
        metavar="PARAM=VALUE",
        help="hold a search parameter at a value, e.g. optimizer=adam; repeatable",
    )
    p.add_argument(
        "--storage",
        default=None,
        metavar="URL",
        help="Optuna RDB URL (default: sqlite:///SWEEP_DIR/study.db); share one "
        "PostgreSQL/MySQL URL between workers for a distributed study",
    )
    p.add_argument(
        "--heartbeat",
        type=int,
        default=HEARTBEAT_S,
        metavar="SECONDS",
        help=f"seconds between a running trial's heartbeats (default {HEARTBEAT_S}); a trial "
        "silent for 3 of them (a killed worker) is failed and retried once",
    )
    p.add_argument("--study-name", default=None, help="study name (default: quadjax-PRESET)")
    p.add_argument(
        "--seed",
        type=int,
        default=None,
        help="seed of the TPE sampler (default: fresh per process, so concurrent "
        "workers propose different trials); trials train from the config's loop.seed",
    )
    p.add_argument(
        "--sweep-dir",
        default=None,
        metavar="DIR",
        help="output directory (default: runs/sweeps/STUDY_NAME)",
    )
    p.add_argument(
        "--trials-per-program",
        type=int,
        default=1,
        metavar="G",
        help="evaluate G trials at once in one vmapped program (default 1)",
    )
    p.add_argument(
        "--tpe-startup-trials",
        type=int,
        default=10,
        help="random trials before TPE models the space (default 10)",
    )
    p.add_argument(
        "--prune-startup-trials",
        type=int,
        default=5,
        help="finished trials before the median pruner acts (default 5)",
    )
    p.add_argument(
        "--prune-warmup",
        type=int,
        default=None,
        metavar="ITERATIONS",
        help="iterations of a trial before it may be pruned (default: a quarter)",
    )
    for field in dataclasses.fields(ObjectiveConfig):
        p.add_argument("--" + field.name.replace("_", "-"), type=type(getattr(objective,
                       field.name)), default=getattr(objective, field.name),
                       help=f"final evaluation: {field.name} (default "
                       f"{getattr(objective, field.name)})")  # fmt: skip
    return p


def _default_preset() -> str:
    import jax

    return "cpu" if jax.default_backend() == "cpu" else "gpu"


def base_config(args: argparse.Namespace) -> tuple[RunConfig, int]:
    """``(trial base config, the preset's total_steps)``; ``ConfigError`` on bad input."""
    config = preset(args.preset or _default_preset())
    if args.config:
        try:
            data = json.loads(Path(args.config).read_text())
        except (OSError, json.JSONDecodeError) as err:
            raise ConfigError(f"cannot read --config {args.config}: {err}") from None
        config = merge(config, data)
    for pair in args.set_:
        field, sep, raw = pair.partition("=")
        if not sep or not field:
            raise ConfigError(f"--set expects FIELD=VALUE, got {pair!r}")
        try:
            value: Any = json.loads(raw)
        except json.JSONDecodeError:
            value = raw
        config = merge(config, nest({field: value}))
    total = config.ppo.total_steps
    if args.steps_per_trial is not None:
        config = merge(config, {"ppo": {"total_steps": args.steps_per_trial}})
    config.validate()
    return config, total


def main(argv: list[str] | None = None) -> int:
    """CLI entry point; returns the process exit code."""
    args = build_parser().parse_args(argv)
    started = time.perf_counter()
    try:
        if args.trials < 1 or args.trials_per_program < 1 or args.heartbeat < 1:
            raise ConfigError("--trials, --trials-per-program and --heartbeat must be >= 1")
        config, train_total = base_config(args)
        objective = ObjectiveConfig(**{f.name: getattr(args, f.name)
                                       for f in dataclasses.fields(ObjectiveConfig)})  # fmt: skip
        objective.validate()
        distributions = SearchSpace().distributions(config.ppo.batch_size)
        fixed = parse_fixed(args.fix, distributions)
        name = args.study_name or f"quadjax-{args.preset or _default_preset()}"
        sweep_dir = Path(args.sweep_dir or f"runs/sweeps/{name}")
        url = args.storage
        if url is None:
            sweep_dir.mkdir(parents=True, exist_ok=True)
            url = f"sqlite:///{(sweep_dir / 'study.db').absolute()}"
        sweep = Sweep(config, distributions, objective, args.trials, args.trials_per_program)
        optuna.logging.set_verbosity(optuna.logging.WARNING)
        sampler: optuna.samplers.BaseSampler = optuna.samplers.TPESampler(
            n_startup_trials=args.tpe_startup_trials, seed=args.seed
        )
        if fixed:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                sampler = optuna.samplers.PartialFixedSampler(fixed, sampler)
        warmup = args.prune_warmup
        warmup = config.ppo.num_iterations // 4 if warmup is None else warmup
        pruner = optuna.pruners.MedianPruner(n_startup_trials=args.prune_startup_trials,
                                             n_warmup_steps=warmup)  # fmt: skip
        storage = open_storage(url, args.trials_per_program == 1, args.heartbeat)
        study = open_study(storage, name, sweep, sampler, pruner, train_total)
    except (ConfigError, StudyError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    before = finished_count(study)
    print(f"study {name!r} at {redact(url)}: {before} of {args.trials} trials finished; "
          f"{config.ppo.num_iterations} iterations per trial", file=sys.stderr)  # fmt: skip
    run = run_sequential if args.trials_per_program == 1 else run_batched
    ran = run(study, sweep)
    wall = time.perf_counter() - started
    summary = report.write(study, sweep_dir, {
        "storage": redact(url), "worker_trials": ran, "worker_wall_s": round(wall, 1),
        "iterations_per_trial": config.ppo.num_iterations,
        "env_steps_per_trial": config.ppo.num_iterations * config.ppo.batch_size,
        "fixed": fixed,
    })  # fmt: skip
    print(json.dumps({k: summary.get(k) for k in ("trials", "best", "worker_trials",
                                                  "worker_wall_s")}))  # fmt: skip
    return 0
