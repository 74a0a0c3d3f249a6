"""``python -m quadjax.experiments {optimizers,metrics,ablation,deployment,all}``: the results.

Trains the runs the experiments need (``python -m quadjax.train`` children, ``--jobs`` at a time,
finished runs with the same config reused), evaluates their checkpoints in plain MuJoCo on CPU
worker processes, and writes one JSON file per experiment into ``--out``, plus each run's
``config.json``, ``summary.json`` and gzipped ``metrics.jsonl`` under ``--out/runs/<run>/``. Every
file carries the command, device, commit and date. Exit codes: 0 done (also when some evaluation
tasks failed: they are listed in the files); 1 a needed run produced no metrics; 2 bad flags.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from quadjax.experiments import context, deployment, plan, reports, runs
from quadjax.experiments.evaluation import run_tasks

EXPERIMENT_FILES = {
    "optimizers": ("optimizers.json", reports.optimizers_tasks, reports.optimizers_report),
    "metrics": ("training_metrics.json", reports.metrics_tasks, reports.metrics_report),
    "ablation": ("ablation.json", reports.ablation_tasks, reports.ablation_report),
    "deployment": ("deployment.json", deployment.deployment_tasks, deployment.deployment_report),
}
"""experiment -> (result file, its evaluation tasks, its report)."""
EXPERIMENTS = tuple(EXPERIMENT_FILES)


def default_out(scale: str) -> Path:
    """``experiments/results`` for the full scale (committed), ``runs/experiments/tiny/results``
    for the tiny one (ignored by git)."""
    if scale == "full":
        return runs.ROOT / "experiments" / "results"
    return runs.ROOT / "runs" / "experiments" / scale / "results"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m quadjax.experiments", description=__doc__.split("\n\n")[0]
    )
    p.add_argument(
        "experiment",
        choices=[*EXPERIMENTS, "all", "train"],
        help="one experiment, all of them, or only the training runs of all",
    )
    p.add_argument(
        "--scale",
        choices=sorted(plan.SCALES),
        default="full",
        help="full: paper preset, 1 M steps, 5 seeds; tiny: seconds on a CPU",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="result directory (default: experiments/results for full, "
        "runs/experiments/<scale>/results otherwise)",
    )
    p.add_argument(
        "--runs-dir",
        type=Path,
        default=None,
        help="training run directories (default: runs/experiments/<scale>)",
    )
    p.add_argument(
        "--jobs",
        type=int,
        default=None,
        help="training runs at once (default: all of them on a GPU, 2 on a CPU)",
    )
    p.add_argument(
        "--eval-workers",
        type=int,
        default=None,
        help="evaluation processes (default: the usable CPU cores)",
    )
    p.add_argument(
        "--extra-runs",
        nargs="*",
        default=[],
        choices=sorted(plan.RUNS),
        help="more runs to train (e.g. adam_lr3e-3 for claim 13)",
    )
    p.add_argument(
        "--no-train",
        action="store_true",
        help="train nothing: report on whatever the run directories hold",
    )
    p.add_argument(
        "--train-deadline-s",
        type=float,
        default=None,
        help="stop unfinished training runs after this many seconds",
    )
    p.add_argument(
        "--eval-timeout-s",
        type=float,
        default=None,
        help="stop evaluation workers after this many seconds",
    )
    p.add_argument(
        "--cache-dir",
        default=os.environ.get("JAX_COMPILATION_CACHE_DIR"),
        help="JAX persistent compilation cache for the children",
    )
    return p


def _log(t0: float):
    def log(message: str) -> None:
        print(f"[{time.monotonic() - t0:6.0f} s] {message}", file=sys.stderr, flush=True)

    return log


def _accelerator(device: dict) -> bool:
    return device.get("platform") not in ("cpu", "unknown", None)


def main(argv: list[str] | None = None) -> int:
    """CLI entry point; returns the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    t0 = time.monotonic()
    log = _log(t0)
    scale = plan.SCALES[args.scale]
    out = (args.out or default_out(scale.name)).resolve()
    runs_dir = (args.runs_dir or runs.ROOT / "runs" / "experiments" / scale.name).resolve()
    experiments = EXPERIMENTS if args.experiment in ("all", "train") else (args.experiment,)
    extra = scale.extra_runs if "deployment" in experiments else ()
    names = plan.runs_for(experiments, (*extra, *args.extra_runs))

    device = runs.probe_device()
    log(
        f"device: {device.get('device_kind')} ({device.get('platform')}), host "
        f"{device.get('host_cores')} cores; runs: {', '.join(names)}"
    )
    jobs = args.jobs or (len(names) if _accelerator(device) else 2)
    provenance = runs.provenance(argv, device, scale)
    child_env = scale.child_env(not _accelerator(device), args.cache_dir)
    status = runs.train_runs(scale, names, runs_dir, jobs, args.train_deadline_s, child_env,
                             train=not args.no_train, log=log)  # fmt: skip
    out.mkdir(parents=True, exist_ok=True)
    missing = []
    for name in names:
        run_dir = runs_dir / name
        if (run_dir / "metrics.jsonl").is_file():
            runs.archive_run(run_dir, out / "runs" / name, provenance, status[name])
        else:
            missing.append(name)
    if args.experiment == "train":
        return 1 if missing else 0

    ctx = context.Context(scale, runs_dir, out, status, provenance)
    tasks: dict[str, dict] = {}
    for name in experiments:
        for task in EXPERIMENT_FILES[name][1](ctx):
            tasks.setdefault(task["id"], task)
    results = run_tasks(
        list(tasks.values()),
        args.eval_workers or runs.usable_cores(),
        child_env,
        args.eval_timeout_s,
        log,
    )

    from quadjax.deploy.evaluate import clean_json

    provenance["elapsed_s"] = round(time.monotonic() - t0, 1)
    for name in experiments:
        filename, _, report = EXPERIMENT_FILES[name]
        body = report(ctx, results)
        (out / filename).write_text(context.to_json(clean_json(body)) + "\n")
        log(f"wrote {out / filename}")
    if missing:
        log(f"error: no metrics from run(s) {', '.join(missing)}; see {runs_dir}/<run>.log")
        return 1
    return 0
