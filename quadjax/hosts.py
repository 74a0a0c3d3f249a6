"""Several processes in one training run: start-up, and one line when a process is lost.

``initialize(launch, run_dir)`` starts ``jax.distributed`` before any other JAX call when a launch
flag (``--coordinator``, ``--num-processes``, ``--process-id``) or JAX's own
``JAX_COORDINATOR_ADDRESS`` asks for it; what the flags leave open JAX reads from the cluster's
environment (SLURM, Open MPI, Kubernetes: ``jax._src.clusters``). On the CPU it selects JAX's
cross-process collectives (``jax_cpu_collectives_implementation = "gloo"``); without them XLA:CPU
cannot run a program over the devices of several processes. There it also turns JAX's persistent
compilation cache off (a cached executable deadlocks gloo, see ``initialize``), and the runner
meets the other processes at a ``barrier`` after each compile.

A lost process. JAX's coordination service ends every other process of the run when one is lost:
at once when the coordinator (process 0) goes, after the heartbeat timeout when another one does.
It ends them by a C++ fatal error: a log record, a stack trace, SIGABRT (exit code 134), and no
Python code runs first. So that a person reads one line instead, ``initialize`` routes this
process's stderr through a small guard process (``python -m quadjax.hosts``) that passes every byte
through, holds back C++ log records (JAX's coordination layer writes several before its fatal
error) for a moment, and replaces them and the fatal error that follows them by one ``error:``
line naming the lost process and the checkpoint to resume from (``Guard`` is the pure part,
tested on JAX's own text).
"""

from __future__ import annotations

import dataclasses
import os
import re
import select
import signal
import subprocess
import sys
import time
import typing

COORDINATOR_ENV = "JAX_COORDINATOR_ADDRESS"
"""JAX's own variable for the coordinator's address (``jax.distributed.initialize`` reads it)."""


@dataclasses.dataclass(frozen=True)
class Launch:
    """How this process takes part in a multi-process run (run flags, not part of the run's config:
    they differ between the processes of one run and between a run and its resume)."""

    coordinator: str = ""
    """Address of process 0, reachable from every process (empty: JAX_COORDINATOR_ADDRESS, or
    the cluster's environment)."""
    num_processes: int = 0
    """Processes of the run (0: from the cluster's environment)."""
    process_id: int = -1
    """This process's index, 0 <= I < N (-1: from the cluster's environment)."""
    heartbeat_timeout_s: int = 100
    """Seconds without a heartbeat after which a process counts as lost (JAX's default)."""

    def requested(self) -> bool:
        """Whether this is a multi-process run: a launch flag or JAX_COORDINATOR_ADDRESS is set."""
        flags = self.coordinator or self.num_processes or self.process_id >= 0
        return bool(flags or os.environ.get(COORDINATOR_ENV))

    def label(self) -> str:
        """``process I of N`` as far as the flags tell (the environment is read by JAX later)."""
        if self.process_id < 0:
            return "this process"
        count = f" of {self.num_processes}" if self.num_processes else ""
        return f"process {self.process_id}{count}"

    def validate(self) -> None:
        """``ValueError`` naming the first inconsistent value."""
        if self.num_processes < 0 or (self.num_processes and self.num_processes < 2):
            raise ValueError(f"--num-processes must be >= 2, got {self.num_processes}")
        if self.process_id < -1 or (self.num_processes and self.process_id >= self.num_processes):
            raise ValueError(
                f"--process-id must satisfy 0 <= I < --num-processes, got {self.process_id}"
            )
        if self.heartbeat_timeout_s < 1:
            raise ValueError(f"--heartbeat-timeout must be >= 1 s, got {self.heartbeat_timeout_s}")
        if self.coordinator and not re.fullmatch(r"\S+:\d+", self.coordinator):
            raise ValueError(f"--coordinator must be HOST:PORT, got {self.coordinator!r}")


def initialize(launch: Launch, run_dir: str) -> bool:
    """Start ``jax.distributed`` if ``launch`` asks for it (before any other JAX call); returns
    whether it did. ``ValueError`` (one line) for inconsistent flags or a failed start."""
    if not launch.requested():
        return False
    launch.validate()
    # The guard first: a fork after jax.distributed has started its gRPC threads stops them.
    guard_stderr(launch.label(), run_dir)
    import jax

    from quadjax.platform import cpu_only

    if cpu_only():
        jax.config.update("jax_cpu_collectives_implementation", "gloo")
        # An executable loaded from JAX's persistent compilation cache runs its collectives in
        # an order of its own in each process (measured, jaxlib 0.10.2: one process in an
        # all-reduce, the other in an all-gather, both waiting for ever), so compile afresh.
        jax.config.update("jax_enable_compilation_cache", False)
    try:
        jax.distributed.initialize(
            coordinator_address=launch.coordinator or None,
            num_processes=launch.num_processes or None,
            process_id=launch.process_id if launch.process_id >= 0 else None,
            heartbeat_timeout_seconds=launch.heartbeat_timeout_s,
        )
    except Exception as err:  # ValueError for missing values, JaxRuntimeError for a timeout
        lines = str(err).strip().splitlines() or [type(err).__name__]
        raise ValueError(f"cannot start jax.distributed: {lines[0]}") from None
    return True


LOST_MARGIN_S = 30
"""After a failed collective, how much longer than the heartbeat timeout ``lost`` waits."""
BARRIER_TIMEOUT_S = 3600
"""How long ``barrier`` waits for the slowest process (a compile of the Spot iteration on a CPU)."""


def barrier(name: str, timeout_s: int = BARRIER_TIMEOUT_S) -> None:
    """Wait until every process of the run has reached ``name`` (one process: return at once).

    Why: JAX's gloo collectives connect the processes at the first run of each program and give
    the others 30 s to arrive (jaxlib 0.10.2, not configurable: ``Gloo context initialization
    failed: GetKeyValue() timed out``), so a process that compiled a program sooner than another
    must not start running it alone. The runner compiles, meets the others here, then runs.
    This uses the client of JAX's coordination service, as orbax does.
    """
    import jax

    if jax.process_count() == 1:
        return
    from jax._src import distributed

    distributed.global_state.client.wait_at_barrier(f"quadjax:{name}", timeout_s * 1000)


def lost(err: Exception, launch: Launch, run_dir: str) -> typing.NoReturn:
    """End this process after a collective (or barrier) with the others failed: a connection to
    a process that died was reset. JAX's coordination service names the lost process within the
    heartbeat timeout (its fatal error, which the guard turns into one line); should it not,
    say so in one line here. Exits without Python's shutdown (``jax.distributed.shutdown`` would
    wait for the lost process)."""
    import jax

    time.sleep(launch.heartbeat_timeout_s + LOST_MARGIN_S)
    label = f"process {jax.process_index()} of {jax.process_count()}"
    reason = (str(err).strip().splitlines() or [type(err).__name__])[0]
    print(f"error: {label} stops: a collective with the other processes failed ({reason}); "
          f"checkpoints: {os.path.join(run_dir, 'checkpoints')}; start every process again with "
          "--resume", file=sys.stderr, flush=True)  # fmt: skip
    sys.stdout.flush()
    os._exit(1)


def gather_ints(value: int, name: str) -> list[int]:
    """Every process's ``value``, by process index, once all have reached ``barrier(name)``."""
    import numpy as np
    from jax.experimental import multihost_utils

    barrier(name)
    return np.asarray(multihost_utils.process_allgather(np.int32(value))).ravel().tolist()


# ---------------------------------------------------------------------------------------- GUARD

RECORD = re.compile(rb"^[IWEF]\d{4} \d\d:\d\d:\d\d\.\d+\s+\d+ [\w.]+:\d+\] ")
"""The prefix of a C++ (absl) log record, ``E1217 17:09:52.758058    6206 client.h:80] ...``:
JAX's coordination layer, its preemption service, XLA."""
FATAL = b"Terminating process because the JAX distributed service detected fatal errors"
HOLD_S = 5.0
"""Held coordination records are passed through after this long without a fatal error."""
TAIL_S = 1.0
"""After the fatal record, lines are read this long (or up to the stack trace) for the reason."""
IDLE_S = 0.1
"""A partial line (no newline yet) is passed through after this long without more output."""


def lost_reason(text: str) -> str:
    """What JAX's coordination error ``text`` says was lost, in a few words."""
    beats = re.search(r"unhealthy \(stopped sending heartbeats\):\s*((?:\d+[\s,]*)+)", text)
    if beats:
        ids = re.findall(r"\d+", beats.group(1))
        who = f"process {ids[0]}" if len(ids) == 1 else f"processes {', '.join(ids)}"
        return f"{who} stopped sending heartbeats (died, was killed or hung)"
    if "leader task" in text or "Failed to send RPC to coordination service" in text:
        return "lost the coordinator, process 0 (died, was killed or is unreachable)"
    status = re.search(r"absl::Status: ([^\n]{1,200})", text)
    return status.group(1).strip() if status else "the JAX distributed service failed"


def fatal_line(label: str, run_dir: str, text: str) -> str:
    """The one line that replaces JAX's fatal error ``text`` (with the records before it)."""
    return (
        f"error: {label} stops: {lost_reason(text)}; checkpoints: "
        f"{os.path.join(run_dir, 'checkpoints')}; start every process again with --resume"
    )


def _pieces(buffer: bytes) -> tuple[list[bytes], bytes]:
    """``buffer`` split after every ``\\n`` or ``\\r`` (a progress bar's line end), and the rest."""
    parts = re.split(rb"(?<=[\n\r])", buffer)
    return [p for p in parts[:-1] if p], parts[-1]


class Guard:
    """The guard's state machine over the bytes of one stderr (``feed`` / ``tick`` / ``close``
    return what to write on)."""

    def __init__(self, label: str, run_dir: str):
        self.label, self.run_dir = label, run_dir
        self.partial = b""
        self.held: list[bytes] = []
        self.held_at = 0.0
        self.fatal: list[bytes] | None = None
        self.fatal_at = 0.0
        self.done = False
        self.mid_line = False  # the last byte passed on was not a newline (a progress bar's \r)

    def _passed(self, data: bytes) -> bytes:
        if data:
            self.mid_line = not data.endswith(b"\n")
        return data

    def feed(self, data: bytes, now: float) -> bytes:
        """Take a chunk of output; return the bytes to pass on now."""
        if self.done:
            return b""
        lines, self.partial = _pieces(self.partial + data)
        out = [self._passed(self._line(line, now)) for line in lines]
        return b"".join(out) + self.tick(now)

    def _line(self, line: bytes, now: float) -> bytes:
        if self.done:
            return b""
        if self.fatal is not None:
            self.fatal.append(line)
            return self._finish() if b"Check failure stack trace" in line else b""
        if FATAL in line:
            self.fatal, self.fatal_at = [line], now
            return b""
        if RECORD.match(line) or self.held:
            if not self.held:
                self.held_at = now
            self.held.append(line)  # a C++ log record, or what follows it
            return b""
        if line.startswith(b"error: "):  # the trainer's last word: nothing after it is news
            self.done = True
        return line

    def _finish(self) -> bytes:
        text = b"".join(self.held + (self.fatal or [])).decode(errors="replace")
        self.done, self.held, self.fatal = True, [], None
        start = "\n" if self.mid_line else ""
        return (start + fatal_line(self.label, self.run_dir, text) + "\n").encode()

    def tick(self, now: float, idle: bool = False) -> bytes:
        """Time passed: release held records after ``HOLD_S``, end the fatal tail after
        ``TAIL_S``, and with ``idle`` pass a waiting partial line on."""
        if self.done:
            return b""
        if self.fatal is not None:
            return self._finish() if now - self.fatal_at >= TAIL_S else b""
        out = b""
        if self.held and now - self.held_at >= HOLD_S:
            out, self.held = b"".join(self.held), []
        if idle and self.partial and not self.held:
            out, self.partial = out + self.partial, b""
        return self._passed(out)

    def close(self) -> bytes:
        """End of output: whatever is still held or waiting."""
        if self.done:
            return b""
        if self.fatal is not None:
            return self._finish()
        rest = b"".join(self.held) + self.partial
        self.held, self.partial = [], b""
        return rest


def guard_stderr(label: str, run_dir: str) -> subprocess.Popen:
    """Route this process's stderr (fd 2) through a guard process writing to the current one;
    ``label`` names this process in the guard's line."""
    sys.stderr.flush()
    read, write = os.pipe()
    guard = subprocess.Popen([sys.executable, "-m", "quadjax.hosts", label, run_dir], stdin=read,
                             stdout=2, close_fds=True)  # fmt: skip
    os.close(read)
    os.dup2(write, 2)
    os.close(write)
    return guard


def _guard_main(argv: list[str]) -> None:
    """The guard process: stdin (the trainer's stderr) to stdout (the original stderr)."""
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):  # live until the trainer is gone
        signal.signal(sig, signal.SIG_IGN)
    guard = Guard(argv[0], argv[1])

    def write(data: bytes) -> None:
        try:
            while data:
                data = data[os.write(1, data) :]
        except OSError:  # the original stderr is gone: nothing left to tell
            pass

    while True:
        ready, _, _ = select.select([0], [], [], IDLE_S)
        if not ready:
            write(guard.tick(time.monotonic(), idle=True))
            continue
        data = os.read(0, 65536)
        if not data:
            write(guard.close())
            return
        write(guard.feed(data, time.monotonic()))


if __name__ == "__main__":
    _guard_main(sys.argv[1:])
