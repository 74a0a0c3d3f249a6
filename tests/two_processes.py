"""Two training processes on 127.0.0.1, each with 2 CPU devices (``XLA_FLAGS`` from the caller):
the runs that tests/test_distributed.py checks, one after another, as a background run.

``python tests/two_processes.py DIR`` prints one JSON object, per scenario: both exit codes, the
last line of stdout and the stderr of each process and, where one is killed, how long the other
took to exit.

- ``first``: a long run from scratch. Process 0 gets its flags, process 1 only JAX's environment
  (``JAX_COORDINATOR_ADDRESS`` and the variables of a SLURM job step) and a ``--run-dir`` of its
  own that must stay absent: process 0 alone writes. Once the checkpoint of iteration 4 exists,
  process 1 is killed with SIGKILL; process 0 must stop by itself.
- ``resume``: both ``--resume`` the shared run dir from its last checkpoint to iteration 16.
- ``kill_coordinator``: two processes that only start (``quadjax.hosts.initialize``) and wait;
  process 0 is killed, and process 1 must stop. (Training there would compile the iteration a
  third time for nothing: it is the start-up and the loss that are tested.)
- ``spot_env``: two processes that start, build the Spot env (MJX's model and data on the
  process's own device: ``jax.devices()[0]`` is process 0's) and reset one env, each printing
  one JSON line. (The toy env above has no MJX model; a Spot training here would cost minutes.)

The trainers compile their programs afresh (``quadjax.hosts`` turns the persistent compilation
cache off in a run of several CPU processes), which is most of this run's time.
"""

from __future__ import annotations

import ctypes
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

TOY = ["--preset", "smoke", "--task", "point_mass", "--num-envs", "8", "--unroll-length", "16",
       "--minibatch-size", "64", "--num-epochs", "2", "--iterations-per-call", "4",
       "--num-seeds", "2", "--devices", "0", "--checkpoint-every", "4",
       "--log-every", "4"]  # fmt: skip
"""The config of tests/test_distributed.py's 4-device reference run (8 x 16 steps an iteration)."""
PER_ITER = 8 * 16
ITERATIONS = 16
"""Iterations of the resumed run (and of the reference)."""
HEARTBEAT_S = 10
"""The heartbeat timeout of the kill scenarios (how long a lost non-coordinator takes to show)."""
ROOT = Path(__file__).resolve().parents[1]
PR_SET_PDEATHSIG = 1  # linux/prctl.h
WAITER = """
import pathlib, sys, time
from quadjax import hosts
hosts.initialize(hosts.Launch(sys.argv[1], 2, int(sys.argv[2]), int(sys.argv[3])), sys.argv[4])
pathlib.Path(sys.argv[5]).touch()
time.sleep(600)
"""
SPOT = """
import json, sys
from quadjax import hosts
hosts.initialize(hosts.Launch(sys.argv[1], 2, int(sys.argv[2]), int(sys.argv[3])), sys.argv[4])
import jax, numpy as np
from quadjax.env.spot import SpotEnv
env = SpotEnv()
state = jax.jit(env.reset)(jax.random.PRNGKey(int(sys.argv[2])))
mine = set(jax.local_devices())
arrays = (env.model.body_mass, state.data.qpos, state.obs)
print(json.dumps({"process": jax.process_index(), "finite": bool(np.isfinite(state.obs).all()),
                  "own_device": all(a.devices() <= mine for a in arrays)}))
"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _die_with_parent() -> None:
    """In the child before exec: SIGKILL when this driver dies (the suite kills it on a timeout)."""
    ctypes.CDLL(None).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)


def start(argv: list[str], env: dict[str, str], log: Path) -> subprocess.Popen:
    with log.open("w") as err:
        return subprocess.Popen(argv, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=err,
                                text=True, preexec_fn=_die_with_parent)  # fmt: skip


def train_pair(directory: Path, name: str, args: list[str], own: tuple[list[str], list[str]],
               by_env: bool = False) -> list[subprocess.Popen]:  # fmt: skip
    """Processes 0 and 1 of ``python -m quadjax.train``; process 1 by flags, or ``by_env``."""
    address, env = f"127.0.0.1:{free_port()}", dict(os.environ)
    train = [sys.executable, "-m", "quadjax.train", *TOY, *args]
    flags = ["--coordinator", address, "--num-processes", "2", "--process-id"]
    procs = [start([*train, *own[0], *flags, "0"], env, directory / f"{name}-0.err")]
    if by_env:
        slurm = {"SLURM_JOB_ID": "1", "SLURM_STEP_NODELIST": "localhost", "SLURM_NTASKS": "2",
                 "SLURM_PROCID": "1", "SLURM_LOCALID": "1"}  # fmt: skip
        second, env = [*train, *own[1]], {**env, "JAX_COORDINATOR_ADDRESS": address, **slurm}
    else:
        second = [*train, *own[1], *flags, "1"]
    procs.append(start(second, env, directory / f"{name}-1.err"))
    return procs


def finish(procs: list[subprocess.Popen], directory: Path, name: str, timeout: float) -> dict:
    t0, outs = time.monotonic(), []
    for p in procs:
        try:
            outs.append(p.communicate(timeout=max(1.0, timeout - (time.monotonic() - t0)))[0])
        except subprocess.TimeoutExpired:
            p.kill()
            outs.append(p.communicate()[0])
    return {
        "rc": [p.returncode for p in procs],
        "last_line": [(out.strip().splitlines() or [""])[-1] for out in outs],
        "stderr": [(directory / f"{name}-{i}.err").read_text()[-6000:] for i in range(2)],
    }


def kill_when(procs: list[subprocess.Popen], victim: int, ready, deadline_s: float = 600) -> dict:
    """SIGKILL ``victim`` once ``ready()``; wait for the other; when it was killed, exited."""
    t0, killed_at = time.monotonic(), None
    while time.monotonic() - t0 < deadline_s and all(p.poll() is None for p in procs):
        if ready():
            procs[victim].send_signal(signal.SIGKILL)
            killed_at = time.monotonic()
            break
        time.sleep(0.05)
    survivor = procs[1 - victim]
    try:
        survivor.wait(timeout=HEARTBEAT_S + 120)
    except subprocess.TimeoutExpired:
        pass
    gone = killed_at is not None and survivor.poll() is not None
    return {"killed": killed_at is not None,
            "exit_after_s": time.monotonic() - killed_at if gone else None}  # fmt: skip


def script_pair(
    directory: Path, name: str, script: str, extra: tuple[list[str], list[str]] = ([], [])
) -> list[subprocess.Popen]:
    """Processes 0 and 1 of ``python -c SCRIPT ADDRESS I HEARTBEAT_S DIR/NAME [extra[I]]`` (the
    scripts above: they start ``quadjax.hosts`` with these arguments)."""
    address, env = f"127.0.0.1:{free_port()}", dict(os.environ)
    return [start([sys.executable, "-c", script, address, str(i), str(HEARTBEAT_S),
                   str(directory / name), *extra[i]], env, directory / f"{name}-{i}.err")
            for i in range(2)]  # fmt: skip


def main(directory: Path) -> None:
    run_dir, out, t0 = directory / "run", {}, time.monotonic()
    procs = train_pair(directory, "first", ["--total-steps", str(4000 * PER_ITER),
                                            "--heartbeat-timeout", str(HEARTBEAT_S)],
                       (["--run-dir", str(run_dir)], ["--run-dir", str(directory / "elsewhere")]),
                       by_env=True)  # fmt: skip
    saved = run_dir / "checkpoints" / "4"
    kill = kill_when(procs, 1, lambda: (saved / "meta").is_dir())
    out["first"] = {**finish(procs, directory, "first", 30), **kill}
    procs = train_pair(directory, "resume", ["--resume", "--run-dir", str(run_dir),
                                             "--total-steps", str(ITERATIONS * PER_ITER)],
                       ([], []))  # fmt: skip
    out["resume"] = finish(procs, directory, "resume", 600)
    ready = [directory / f"started-{i}" for i in range(2)]
    procs = script_pair(directory, "kill_coordinator", WAITER, ([str(ready[0])], [str(ready[1])]))
    kill = kill_when(procs, 0, lambda: all(p.exists() for p in ready))
    out["kill_coordinator"] = {**finish(procs, directory, "kill_coordinator", 30), **kill}
    procs = script_pair(directory, "spot_env", SPOT)
    out["spot_env"] = finish(procs, directory, "spot_env", 300)
    out["wall_s"] = round(time.monotonic() - t0, 1)
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main(Path(sys.argv[1]))
