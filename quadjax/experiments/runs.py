"""Training runs as ``python -m quadjax.train`` subprocesses, their curves, and provenance.

The experiment process itself never starts a JAX backend: training and evaluation run in child
processes, so on a GPU host each training run owns its share of the accelerator's memory (several
runs may share one GPU, ``XLA_PYTHON_CLIENT_MEM_FRACTION`` split between them) and the evaluations
run on the host CPUs.
"""

from __future__ import annotations

import dataclasses
import datetime
import gzip
import json
import os
import platform
import shlex
import shutil
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from quadjax import config as run_config
from quadjax import provenance as package_provenance
from quadjax.experiments.plan import RUNS, Scale

ROOT = Path(__file__).resolve().parents[2]


# ------------------------------------------------------------------------------------ PROVENANCE


def git_commit() -> str:
    """``HEAD`` (``+dirty`` with uncommitted tracked changes), else ``$QUADJAX_COMMIT``."""
    try:
        head = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=10,
        ).stdout
        return head + ("+dirty" if dirty.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return os.environ.get("QUADJAX_COMMIT", "unknown")


_PROBE = """
import json, quadjax, jax
d = jax.devices()[0]
print(json.dumps({"platform": d.platform, "device_kind": d.device_kind,
                  "device_count": jax.device_count()}))
"""


def probe_device() -> dict[str, Any]:
    """The accelerator a training child sees (its own process, no memory preallocation), and the
    host CPU."""
    env = {**os.environ, "XLA_PYTHON_CLIENT_PREALLOCATE": "false"}
    out: dict[str, Any] = {}
    try:
        proc = subprocess.run(
            [sys.executable, "-c", _PROBE], capture_output=True, text=True, timeout=300, env=env
        )
        out = json.loads(proc.stdout.strip().splitlines()[-1])
    except (OSError, subprocess.SubprocessError, ValueError, IndexError):
        out = {"platform": "unknown", "device_kind": "unknown", "device_count": 0}
    out["host_cpu"] = _cpu_name()
    out["host_cores"] = usable_cores()
    return out


def usable_cores() -> int:
    """CPU cores this process may run on (its affinity mask, e.g. a container's share)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def provenance(argv: Sequence[str], device: dict[str, Any], scale: Scale) -> dict[str, Any]:
    """What every result file carries: command, device, commit, date (UTC), scale, versions and
    the dependency lock (``quadjax.provenance.record``; the CLI adds ``elapsed_s``, the command's
    wall time when the files were written)."""
    return {
        "command": shlex.join(["python", "-m", "quadjax.experiments", *argv]),
        "device": device,
        "commit": git_commit(),
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "scale": scale.name,
        **package_provenance.record(),
    }


# ------------------------------------------------------------------------------------ TRAINING


@dataclasses.dataclass(frozen=True)
class RunStatus:
    """Outcome of one training run."""

    name: str
    run_dir: str
    command: str
    """The ``python -m quadjax.train`` command of the run (a resume adds ``--resume``)."""
    outcome: str
    """``complete`` (every iteration), ``diverged`` (stopped on a non-finite value), ``stopped``
    (deadline or a crash; resumable from its last checkpoint), ``missing`` (never started)."""
    reused: bool
    """The run directory already held this outcome; nothing was trained now."""
    returncode: int | None = None
    train_wall_s: float | None = None

    @property
    def complete(self) -> bool:
        return self.outcome == "complete"


def inspect(run_dir: Path, want: run_config.RunConfig) -> str:
    """What ``run_dir`` holds of a run of exactly ``want``: an outcome of ``RunStatus``."""
    try:
        stored = run_config.load_json(run_dir / "config.json")
    except (OSError, run_config.ConfigError):
        return "missing"
    if stored != want:
        return "missing"
    try:
        summary = json.loads((run_dir / "summary.json").read_text())
    except (OSError, ValueError):
        summary = {}
    if summary.get("status") == "ok" and summary.get("iteration") == want.ppo.num_iterations:
        return "complete"
    if summary.get("status") == "non-finite":
        return "diverged"
    return "stopped" if checkpoints(run_dir) else "missing"


def is_complete(run_dir: Path, want: run_config.RunConfig) -> bool:
    """``run_dir`` holds a finished run of exactly ``want``."""
    return inspect(run_dir, want) == "complete"


def train_runs(
    scale: Scale,
    names: Sequence[str],
    runs_dir: Path,
    jobs: int,
    deadline_s: float | None = None,
    child_env: dict[str, str] | None = None,
    train: bool = True,
    log=print,
) -> dict[str, RunStatus]:
    """Train every run of ``names`` that is not finished, ``jobs`` at a time.

    Each run is ``python -m quadjax.train`` with its log in ``runs_dir/<name>.log``: a run dir that
    already holds the same config is reused when complete or diverged, resumed (``--resume``)
    when stopped, and started over otherwise. At ``deadline_s`` (seconds from now) unfinished runs
    are stopped (SIGTERM: their checkpoints and metrics rows so far stay valid, and the next call
    resumes them) and runs not yet started are skipped. ``train=False`` only reports.
    """
    runs_dir.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    env = {**os.environ, **(child_env or {})}
    if jobs > 1 and "XLA_PYTHON_CLIENT_MEM_FRACTION" not in env:
        env["XLA_PYTHON_CLIENT_MEM_FRACTION"] = f"{0.9 / jobs:.2f}"
    status: dict[str, RunStatus] = {}
    pending = []
    for name in names:
        argv, want = scale.train_argv(RUNS[name], runs_dir), scale.config(RUNS[name], runs_dir)
        run_dir, command = runs_dir / name, shlex.join(["python", *argv[1:]])
        found = inspect(run_dir, want)
        if found in ("complete", "diverged") or not train:
            status[name] = RunStatus(name, str(run_dir), command, found, True)
            log(f"[train] {name}: {found} run in {run_dir}")
        elif found == "stopped":
            resume = [*argv[:3], "--resume", "--run-dir", str(run_dir)]
            pending.append((name, resume, shlex.join(["python", *resume[1:]]), want))
        else:
            pending.append((name, [*argv, "--overwrite"], command, want))
    active: dict[str, tuple[subprocess.Popen, float, Any, str, Any]] = {}
    while pending or active:
        out_of_time = deadline_s is not None and time.monotonic() - started > deadline_s
        while pending and len(active) < jobs and not out_of_time:
            name, argv, command, want = pending.pop(0)
            log_file = (runs_dir / f"{name}.log").open("a")
            proc = subprocess.Popen(
                argv, stdout=log_file, stderr=subprocess.STDOUT, env=env, cwd=ROOT
            )
            active[name] = (proc, time.monotonic(), log_file, command, want)
            log(f"[train] {name}: started ({command})")
        if out_of_time:
            for name, _, command, want in pending:
                found = inspect(runs_dir / name, want)
                status[name] = RunStatus(name, str(runs_dir / name), command, found, False)
                log(f"[train] {name}: not started, out of time")
            pending = []
            for name, (proc, *_) in active.items():
                if proc.poll() is None:
                    proc.terminate()
                    log(f"[train] {name}: stopped at the deadline")
        for name in list(active):
            proc, t0, log_file, command, want = active[name]
            if proc.poll() is None:
                continue
            log_file.close()
            wall = time.monotonic() - t0
            found = inspect(runs_dir / name, want)
            status[name] = RunStatus(
                name, str(runs_dir / name), command, found, False, proc.returncode, wall
            )
            log(f"[train] {name}: {found}, exit {proc.returncode} after {wall:.0f} s "
                f"(log: {runs_dir / name}.log)")  # fmt: skip
            del active[name]
        time.sleep(0.5)
    return {name: status[name] for name in names}


# ------------------------------------------------------------------------------------ CURVES


@dataclasses.dataclass(frozen=True)
class Curves:
    """Per-seed training curves of one run, read from its ``metrics.jsonl``.

    Attributes:
      steps: ``[n]`` env steps per seed at the end of each iteration.
      values: metric name -> ``[S, n]`` per-seed values (NaN where a row has none).
      seeds: S.
    """

    steps: np.ndarray
    values: dict[str, np.ndarray]
    seeds: int

    def __getitem__(self, name: str) -> np.ndarray:
        return self.values[name]


def curves_from_rows(rows: list[dict[str, Any]]) -> Curves:
    """Per-seed curves from runner rows (``per_seed`` when K > 1, else the row's own value)."""
    if not rows:
        raise ValueError("no metrics rows")
    steps = np.asarray([r["env_steps"] for r in rows], np.int64)
    seeds = len(next(iter(rows[0]["per_seed"].values()))) if "per_seed" in rows[0] else 1
    names = (
        rows[0]["per_seed"].keys()
        if "per_seed" in rows[0]
        else [k for k, v in rows[0].items() if isinstance(v, int | float)]
    )
    values = {}
    for name in names:
        table = np.full((seeds, len(rows)), np.nan)
        for j, r in enumerate(rows):
            seed_values = r["per_seed"].get(name) if "per_seed" in r else [r.get(name)]
            if seed_values is not None:
                table[:, j] = [np.nan if v is None else v for v in seed_values]
        values[name] = table
    return Curves(steps, values, seeds)


def archive_run(run_dir: Path, dest: Path, provenance: dict[str, Any], status: RunStatus) -> None:
    """Copy a run's small files (``config.json``, ``summary.json``, gzipped ``metrics.jsonl``)
    and write ``provenance.json`` (the experiment's provenance, the run's command and outcome)."""
    dest.mkdir(parents=True, exist_ok=True)
    info = {**provenance, "train_command": status.command, "outcome": status.outcome}
    (dest / "provenance.json").write_text(json.dumps(info, indent=1, ensure_ascii=False) + "\n")
    for name in ("config.json", "summary.json"):
        if (run_dir / name).is_file():
            shutil.copyfile(run_dir / name, dest / name)
    if (run_dir / "metrics.jsonl").is_file():
        data = (run_dir / "metrics.jsonl").read_bytes()
        with gzip.GzipFile(dest / "metrics.jsonl.gz", "wb", mtime=0) as out:
            out.write(data)


def checkpoints(run_dir: Path) -> dict[int, Path]:
    """Iteration -> checkpoint step directory of a run (committed checkpoints only)."""
    directory = Path(run_dir) / "checkpoints"
    if not directory.is_dir():
        return {}
    found = [p for p in directory.iterdir() if p.name.isdigit() and (p / "meta").is_dir()]
    return {int(p.name): p for p in sorted(found, key=lambda p: int(p.name))}


def checkpoint_at(run_dir: Path, batch_size: int, milestone: int) -> tuple[int, Path] | None:
    """``(env_steps, path)`` of the first checkpoint at or after ``milestone`` env steps."""
    for iteration, path in checkpoints(run_dir).items():
        if iteration * batch_size >= milestone:
            return iteration * batch_size, path
    return None
