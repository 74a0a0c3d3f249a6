"""The run directory's life cycle around training: one writer at a time, set-up that fails
cleanly, a finished run left alone, and SIGINT / SIGTERM turned into a checkpoint.

- ``RUN_DIR/.lock`` holds an ``fcntl.flock`` of the process writing the run, and that process's
  pid (for the message a second writer gets). The kernel drops the lock when its holder exits, by
  any means, so a lock file left by a dead process never blocks.
- ``open_run_dir`` creates or clears the directory only after taking the lock, and turns any
  ``OSError`` (read-only, not a directory, no space) into a one-line ``RunDirError``.
- ``Interrupts`` records the first SIGINT / SIGTERM; the training loop checks it between jitted
  calls. A second signal of the same kind ends the process at once, as without the handler.
- ``report`` is what a person reads at the end of a run: steps, time, final metrics, where the
  checkpoint and the curves are, the command to run next.
- ``ScalarWriter`` writes TensorBoard scalars from the calling thread, so a full disk raises an
  ``OSError`` where the loop can handle it (tensorboardX's ``SummaryWriter`` writes from a thread
  that dies with a traceback, after which its queue fills and the next scalar blocks for ever).
"""

from __future__ import annotations

import fcntl
import json
import os
import shutil
import signal
import time
from pathlib import Path
from types import FrameType
from typing import Any

from quadjax.config import ConfigError, RunConfig

LOCK_NAME = ".lock"


class RunDirError(ConfigError):
    """The run directory cannot be used now (busy, read-only, not a directory)."""


def _reason(err: OSError) -> str:
    return err.strerror or type(err).__name__


class RunDirLock:
    """An exclusive, non-blocking ``flock`` on ``RUN_DIR/.lock``; ``RunDirError`` names the pid
    holding it."""

    def __init__(self, run_dir: Path):
        self.path = Path(run_dir) / LOCK_NAME
        self._fd: int | None = None

    def acquire(self) -> None:
        """Take the lock (``RunDirError`` if another process holds it) and write our pid."""
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            raise RunDirError(
                f"run dir {self.path.parent} is in use by pid {holder}; wait for it to finish "
                "or choose another --run-dir"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._fd = fd

    def release(self) -> None:
        """Drop the lock (the file stays; its pid is then stale and harmless)."""
        if self._fd is not None:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None


def _has_content(path: Path) -> bool:
    return path.exists() and (not path.is_dir() or any(p.name != LOCK_NAME for p in path.iterdir()))


def check_target(run_dir: Path, resume: bool, overwrite: bool) -> None:
    """``RunDirError`` if ``run_dir`` cannot take this run (checked before anything is written)."""
    if run_dir.exists() and not run_dir.is_dir():
        raise RunDirError(f"--run-dir {run_dir} is a file, not a directory; choose another path")
    if not resume and not overwrite and _has_content(run_dir):
        raise RunDirError(f"run dir {run_dir} exists; pass --resume or --overwrite")


def open_run_dir(run_dir: Path, resume: bool, overwrite: bool) -> RunDirLock:
    """Create ``run_dir``, lock it, and with ``overwrite`` empty it (all but the lock file).
    Returns the held lock; ``RunDirError`` (nothing deleted) if busy or not writable."""
    check_target(run_dir, resume, overwrite)
    lock = RunDirLock(run_dir)
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
        lock.acquire()
    except OSError as err:
        raise RunDirError(
            f"cannot write to run dir {run_dir} ({_reason(err)}); choose a writable --run-dir"
        ) from None
    try:
        if overwrite:
            for entry in run_dir.iterdir():
                if entry.name == LOCK_NAME:
                    continue
                if entry.is_dir() and not entry.is_symlink():
                    shutil.rmtree(entry)
                else:
                    entry.unlink()
    except OSError as err:
        lock.release()
        raise RunDirError(f"cannot clear {run_dir} for --overwrite ({_reason(err)})") from None
    return lock


def finished(run_dir: Path, num_iterations: int) -> dict[str, Any] | None:
    """The run's ``summary.json`` if it records a completed run of at least ``num_iterations``
    iterations (so a ``--resume`` has nothing to do), else None."""
    try:
        summary = json.loads((Path(run_dir) / "summary.json").read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(summary, dict) or summary.get("status") != "ok":
        return None
    if not isinstance(summary.get("iteration"), int) or summary["iteration"] < num_iterations:
        return None
    return summary


def _duration(seconds: float) -> str:
    minutes, sec = divmod(round(seconds), 60)
    hours, minutes = divmod(minutes, 60)
    if hours:
        return f"{hours} h {minutes} min"
    return f"{minutes} min {sec} s" if minutes else f"{seconds:.1f} s"


def report(config: RunConfig, summary: dict[str, Any], checkpoint: Path | str) -> str:
    """The few lines a person reads at the end of a run (``summary`` as in ``summary.json``)."""
    run_dir, final = Path(config.loop.run_dir), summary.get("final") or {}

    def number(name: str, spec: str) -> str:
        value = final.get(name)
        return "-" if value is None else format(value, spec)

    lines = [
        f"trained {summary['env_steps']:,} env steps per seed ({summary['iteration']} "
        f"iterations) in {_duration(summary['wall_s'])} (compile {summary['compile_s']:.1f} s)",
        f"final: reward/step {number('reward_mean', '.4f')}, episode return "
        f"{number('episode_return', '.3f')}, CoG deviation {number('cog_dev_in', '.3f')} in",
        f"checkpoint: {checkpoint}",
        f"curves:     {run_dir / 'metrics.png'}  (TensorBoard: tensorboard --logdir {run_dir})",
    ]
    if config.task == "spot":
        lines.append(f"next:       python -m quadjax.eval {run_dir}")
    return "\n".join(lines)


SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupts:
    """Context manager: while active, the first SIGINT / SIGTERM only sets ``signum``; a second
    one of the same kind falls back to the default action (the process ends at once). Outside
    the main thread, or with ``enabled=False``, it installs nothing."""

    def __init__(self, enabled: bool = True) -> None:
        self.signum: int | None = None
        self.enabled = enabled
        self._previous: dict[int, Any] = {}

    @property
    def exit_code(self) -> int:
        """The shell's convention for a process ended by a signal: 128 + its number."""
        return 128 + (self.signum or 0)

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name if self.signum else ""

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self.signum is not None:
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)
            return
        self.signum = signum

    def __enter__(self) -> Interrupts:
        if not self.enabled:
            return self
        try:
            for sig in SIGNALS:
                self._previous[sig] = signal.signal(sig, self._handle)
        except ValueError:  # not the main thread: leave signals to the host program
            self._previous.clear()
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()


class ScalarWriter:
    """TensorBoard scalars in ``LOGDIR/events.out.tfevents.*``, written synchronously.

    ``purge_step``: a resumed run's first step; TensorBoard then hides the events at or after it
    that an interrupted earlier process wrote (as ``SummaryWriter(purge_step=...)`` does).
    """

    def __init__(self, logdir: Path | str, purge_step: int | None = None):
        from tensorboardX.event_file_writer import EventsWriter
        from tensorboardX.proto import event_pb2

        self._event = event_pb2.Event
        self._writer = EventsWriter(os.path.join(str(logdir), "events"))
        if purge_step is not None:
            start = event_pb2.SessionLog(status=event_pb2.SessionLog.START)
            self._writer.write_event(self._event(step=purge_step, session_log=start))

    def add_scalar(self, tag: str, value: float, step: int) -> None:
        """Append one scalar (buffered; ``flush`` or ``close`` writes it out)."""
        from tensorboardX.summary import scalar

        event = self._event(wall_time=time.time(), step=step, summary=scalar(tag, value))
        self._writer.write_event(event)

    def flush(self) -> None:
        self._writer.flush()

    def close(self) -> None:
        self._writer.close()
