"""Multi-process start-up (quadjax/hosts.py): the launch flags, and the stderr guard that turns
JAX's fatal error about a lost process into one line. The real two-process runs are in
tests/test_distributed.py; the samples here are JAX's own text from such runs (jaxlib 0.10.2)."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import jax
import pytest

from quadjax import config as cfg
from quadjax import hosts
from quadjax.ppo.distributed import select_devices

ROOT = Path(__file__).resolve().parents[1]

LOST_COORDINATOR = b"""\
E1217 17:19:38.106927   10998 coordination_service_agent.cc:289] Polled an error from \
coordination service (this can be an error from this or another task).
F1217 17:19:38.165781   10998 client.h:80] Terminating process because the JAX distributed \
service detected fatal errors. This most likely indicates that another task died; see the other \
task logs for more details. Disable Python buffering, i.e. `python -u`, to be sure to see all the \
previous output. absl::Status: UNAVAILABLE: Failed to send RPC to coordination service. Either \
the leader task was preempted/died/restarted unexpectedly or this task is experiencing network \
issues. Check earlier logs from 1) this task, 2) the leader (usually slice 0 task 0), and 3) \
cluster scheduler to debug further.
Additional GRPC error information from remote target coordination_service while calling \
/xla.coordination.CoordinationService/PollForError:
:UNKNOWN:Error received from peer  {grpc_message:"Socket closed", grpc_status:14}
*** Check failure stack trace: ***
    @     0x7fd934c40634  absl::lts_20260107::log_internal::LogMessage::SendToLog()
    @     0x7fd93c4a71f5  (unknown)
"""

LOST_PROCESS = b"""\
E1217 17:09:52.758058    6206 coordination_service.cc:1549] [1583550218110395812] Use error \
polling to propagate the following error to all tasks: UNAVAILABLE: The following tasks are \
unhealthy (stopped sending heartbeats):
1
The tasks have crashed. Check the task logs for an earlier error, or scheduler events (e.g. \
preemption, eviction) to debug further. [type.googleapis.com/tensorflow.CoordinationServiceError='']
E1217 17:09:52.762280    6217 coordination_service_agent.cc:289] Polled an error from \
coordination service (this can be an error from this or another task).
F1217 17:09:52.762608    6217 client.h:80] Terminating process because the JAX distributed \
service detected fatal errors. This most likely indicates that another task died; see the other \
task logs for more details. absl::Status: UNAVAILABLE: The following tasks are unhealthy \
(stopped sending heartbeats):
1
The tasks have crashed. Check the task logs for an earlier error.
*** Check failure stack trace: ***
    @     0x7f1deb440634  absl::lts_20260107::log_internal::LogMessage::SendToLog()
"""

BEFORE = b"it     4  steps        512  return    6.155\n 50%|#####     | 512/1.02k\r"


def run_guard(chunks, label="process 1 of 2"):
    guard, out = hosts.Guard(label, "/runs/dp"), []
    for now, chunk in enumerate(chunks):
        out.append(guard.feed(chunk, float(now) / 10))
    out.append(guard.close())
    return b"".join(out).decode()


@pytest.mark.parametrize("sample, reason", [
    (LOST_COORDINATOR, "lost the coordinator, process 0 (died, was killed or is unreachable)"),
    (LOST_PROCESS, "process 1 stopped sending heartbeats (died, was killed or hung)"),
])  # fmt: skip
def test_jax_fatal_error_becomes_one_line(sample, reason):
    # the records arrive line by line, as the trainer writes them
    lines = [line + b"\n" for line in sample.split(b"\n")[:-1]]
    out = run_guard([BEFORE, *lines, b"    @ more stack\n"])
    assert out == BEFORE.decode() + "\n" + (  # the progress bar's line is ended first
        f"error: process 1 of 2 stops: {reason}; checkpoints: /runs/dp/checkpoints; start every"
        " process again with --resume\n"
    )


def test_everything_else_passes_through_unchanged():
    record = b"E1217 17:09:52.762280 6217 coordination_service_agent.cc:289] Polled an error\n"
    guard = hosts.Guard("this process", "/r")
    assert guard.feed(BEFORE, 0.0) == BEFORE  # a progress bar's \r ends a piece
    assert guard.feed(b"partial", 0.1) == b""
    assert guard.tick(0.2, idle=True) == b"partial"
    # a coordination record with no fatal error after it is held, then passed on
    assert guard.feed(record + b"Traceback (most recent call last):\n", 1.0) == b""
    assert guard.tick(1.0 + hosts.HOLD_S - 0.1) == b""
    assert guard.tick(1.0 + hosts.HOLD_S) == record + b"Traceback (most recent call last):\n"
    assert guard.feed(record, 10.0) == b"" and guard.close() == record
    other = b"W1217 17:09:52.762280 6217 pjrt_client.cc:12] not the coordination layer\n"
    assert run_guard([other]) == other.decode()


def test_the_trainers_own_error_line_is_its_last_word():
    own = b"error: process 0 of 2 stops: a collective with the other processes failed (...)\n"
    assert run_guard([b"it 4\n", own, LOST_PROCESS]) == (b"it 4\n" + own).decode()


def test_guard_process_ignores_signals_and_ends_with_its_input():
    proc = subprocess.Popen([sys.executable, "-m", "quadjax.hosts", "process 0 of 2", "/r"],
                            cwd=ROOT, stdin=subprocess.PIPE, stdout=subprocess.PIPE)  # fmt: skip
    proc.stdin.write(b"hello\n")
    proc.stdin.flush()
    assert proc.stdout.readline() == b"hello\n"  # passed on at once; the guard is in its loop
    proc.send_signal(signal.SIGINT)  # Ctrl-C reaches the whole process group
    proc.send_signal(signal.SIGTERM)
    time.sleep(0.2)
    proc.stdin.write(LOST_PROCESS)
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 0
    (line,) = out.decode().splitlines()
    assert line.startswith("error: process 0 of 2 stops: process 1 stopped sending heartbeats")


# ---------------------------------------------------------------------------------------- FLAGS


def test_launch_flags_are_not_part_of_the_run_config(monkeypatch):
    monkeypatch.delenv(hosts.COORDINATOR_ENV, raising=False)
    inv = cfg.parse_args(["--coordinator", "10.0.0.1:8476", "--num-processes", "2",
                          "--process-id", "1", "--heartbeat-timeout", "30"])  # fmt: skip
    assert inv.launch == hosts.Launch("10.0.0.1:8476", 2, 1, 30) and inv.launch.requested()
    assert inv.launch.label() == "process 1 of 2"
    assert not any("coordinator" in k or "process" in k for k in inv.overrides)
    assert not cfg.parse_args([]).launch.requested()
    monkeypatch.setenv(hosts.COORDINATOR_ENV, "10.0.0.1:8476")
    assert cfg.parse_args([]).launch.requested()


@pytest.mark.parametrize("launch, message", [
    (hosts.Launch(num_processes=1), "--num-processes must be >= 2"),
    (hosts.Launch(num_processes=2, process_id=2), "--process-id must satisfy"),
    (hosts.Launch(coordinator="localhost"), "--coordinator must be HOST:PORT"),
    (hosts.Launch(process_id=0, heartbeat_timeout_s=0), "--heartbeat-timeout must be >= 1"),
])  # fmt: skip
def test_inconsistent_launch_flags_are_refused(launch, message):
    with pytest.raises(ValueError, match=message):
        launch.validate()


def test_configs_written_with_the_old_launch_fields_still_load():
    stored = json.loads((ROOT / "experiments/results/runs/adam/config.json").read_text())
    assert "coordinator_address" in stored["loop"]
    config = cfg.from_dict(stored)
    assert config.loop.devices == stored["loop"]["devices"]
    assert not hasattr(config.loop, "coordinator_address")


def test_a_run_of_several_processes_uses_every_device(monkeypatch):
    both = [jax.devices()[0]] * 2  # one device of each of two processes
    monkeypatch.setattr(jax, "process_count", lambda: 2)
    monkeypatch.setattr(jax, "devices", lambda: both)
    with pytest.raises(ValueError, match=r"of all of them: pass --devices 0 \(all 2\)"):
        select_devices(1)
    assert select_devices(0) == select_devices(2) == both


def test_a_start_that_fails_is_one_line_and_exit_2(tmp_path):
    # A coordinator address alone (no cluster to read the rest from): JAX refuses to start.
    env = {k: v for k, v in os.environ.items() if not k.startswith(("SLURM_", "OMPI_"))}
    argv = [sys.executable, "-m", "quadjax.train", "--preset", "smoke", "--task", "point_mass",
            "--coordinator", "127.0.0.1:9", "--run-dir", str(tmp_path / "run")]  # fmt: skip
    proc = subprocess.run(argv, cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr[-2000:]
    errors = [line for line in proc.stderr.splitlines() if line.startswith("error:")]
    assert errors == ["error: cannot start jax.distributed: Number of processes must be defined."]
    assert proc.stderr.strip().splitlines()[-1] == errors[0]
    assert not (tmp_path / "run").exists()
