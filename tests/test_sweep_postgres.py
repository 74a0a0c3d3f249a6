"""The sweep on a real PostgreSQL server: several workers on one ``postgresql+psycopg://`` study.

A throw-away server (Debian's binaries, ``/usr/lib/postgresql/*/bin``) runs on a free loopback
port from a temporary data directory, as an unprivileged user (``initdb`` refuses root: as root
the server runs as ``nobody``), and is stopped at the end. Two workers start on the fresh database
at once; worker A is killed (SIGKILL) in the middle of its first trial; worker B finishes the
study. A third worker (in the test process, which has the trial programs compiled already),
started once A's trial has missed 3 heartbeats (``--heartbeat 1``), finds the study usable: the
killed trial is failed and retried once with its values. The winner's
``best_config.json`` trains.

Without the server's binaries the tests skip with a reason that starts ``PostgreSQL
unavailable``; .ci/run installs Debian's ``postgresql`` package first and fails on such a skip.
The trials are the toy ones of tests/test_sweep.py, whose programs the session's compilation
cache then already holds.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import pwd
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import optuna
import pytest
from optuna.trial import TrialState
from test_sweep import EVAL, FIXED, TOY

from quadjax import checkpoint, train
from quadjax.sweep.cli import main
from quadjax.sweep.space import PARAMS
from quadjax.sweep.study import open_storage

ROOT = Path(__file__).resolve().parents[1]
UNAVAILABLE = "PostgreSQL unavailable"
"""Start of every skip reason here (.ci/run fails on it)."""
STUDY = "pg"
TARGET = 6
HEARTBEAT_S = 1


def server_binaries() -> Path | None:
    """The newest ``/usr/lib/postgresql/<version>/bin`` with ``initdb``, or one on ``PATH``."""
    found = [p.parent for p in Path("/usr/lib/postgresql").glob("*/bin/initdb")]
    found.sort(key=lambda p: int(p.parent.name) if p.parent.name.isdigit() else 0)
    if found:
        return found[-1]
    initdb = shutil.which("initdb")
    return Path(initdb).parent if initdb else None


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    """A throw-away PostgreSQL server on 127.0.0.1 (trust authentication, no fsync)."""

    def __init__(self, bin_dir: Path):
        self.bin = bin_dir
        self.root = Path(tempfile.mkdtemp(prefix="quadjax-pg-"))
        self.data = self.root / "data"
        self.prefix: list[str] = []
        if os.geteuid() == 0:  # initdb and postgres refuse to run as root
            nobody = pwd.getpwnam("nobody")
            os.chown(self.root, nobody.pw_uid, nobody.pw_gid)
            self.prefix = ["setpriv", f"--reuid={nobody.pw_uid}", f"--regid={nobody.pw_gid}",
                           "--clear-groups", "--"]  # fmt: skip
        self.port = 0

    def _run(self, *args: str) -> subprocess.CompletedProcess:
        return subprocess.run([*self.prefix, *args], cwd=self.root, capture_output=True,
                              text=True, timeout=120)  # fmt: skip

    def start(self) -> str:
        """initdb, then the server on a free port; returns the SQLAlchemy URL."""
        done = self._run(str(self.bin / "initdb"), "-D", str(self.data), "-U", "quadjax",
                         "-A", "trust", "-E", "UTF8", "--locale=C", "-N")  # fmt: skip
        assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
        for _ in range(3):  # a port taken between free_port() and the bind: try another
            self.port = free_port()
            options = (f"-c listen_addresses=127.0.0.1 -p {self.port} -k {self.root} "
                       "-c fsync=off -c full_page_writes=off")  # fmt: skip
            done = self._run(str(self.bin / "pg_ctl"), "-D", str(self.data), "-l",
                             str(self.root / "server.log"), "-w", "-t", "60", "-o", options,
                             "start")  # fmt: skip
            if done.returncode == 0:
                return f"postgresql+psycopg://quadjax@127.0.0.1:{self.port}/postgres"
        log = (self.root / "server.log").read_text()[-2000:]
        raise AssertionError(f"the PostgreSQL server did not start: {done.stderr}{log}")

    def stop(self) -> None:
        if self.data.is_dir():
            self._run(str(self.bin / "pg_ctl"), "-D", str(self.data), "-m", "immediate", "-w",
                      "stop")  # fmt: skip
        shutil.rmtree(self.root, ignore_errors=True)


@pytest.fixture(scope="module")
def postgres_url():
    bin_dir = server_binaries()
    if bin_dir is None:
        pytest.skip(f"{UNAVAILABLE}: no initdb in /usr/lib/postgresql/*/bin or on PATH "
                    "(Debian package postgresql; .ci/run installs it)")  # fmt: skip
    if os.geteuid() == 0 and shutil.which("setpriv") is None:
        pytest.skip(f"{UNAVAILABLE}: running as root without setpriv to drop to nobody")
    server = Server(bin_dir)
    try:
        yield server.start()
    finally:
        server.stop()


def worker(args: list[str], sweep_dir: Path, seed: int, url: str) -> subprocess.Popen:
    argv = [sys.executable, "-m", "quadjax.sweep", *args, "--storage", url, "--study-name",
            STUDY, "--sweep-dir", str(sweep_dir), "--seed", str(seed), "--heartbeat",
            str(HEARTBEAT_S)]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen(argv, cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)  # fmt: skip


def running_trial_of(study_storage, pid: int) -> optuna.trial.FrozenTrial | None:
    """The RUNNING trial of the worker with process id ``pid`` once all its parameters are drawn."""
    try:
        study = optuna.load_study(study_name=STUDY, storage=study_storage)
    except KeyError:  # the study is not created yet
        return None
    me = f"{socket.gethostname()}:{pid}"
    for trial in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        # Every parameter drawn: the trial is training (the worker names itself before it draws).
        if trial.user_attrs.get("worker") == me and len(trial.params) == len(PARAMS):
            return trial
    return None


@pytest.fixture(scope="module")
def sweep(postgres_url, tmp_path_factory):
    """Workers A and B at once; A killed mid-trial; B finishes; C (in this process) later, with
    one more trial."""
    cfg = tmp_path_factory.mktemp("pgcfg") / "toy.json"
    cfg.write_text(json.dumps(TOY))
    args = ["--preset", "smoke", "--config", str(cfg), *EVAL, *FIXED,
            "--prune-startup-trials", "3"]  # fmt: skip
    dirs = {name: tmp_path_factory.mktemp(f"sweep-{name}") for name in "abc"}
    storage = open_storage(postgres_url, heartbeat=False)  # a third opener of the fresh database
    t0 = time.monotonic()
    a, b = (worker([*args, "--trials", str(TARGET)], dirs[n], seed, postgres_url)
            for n, seed in (("a", 1), ("b", 2)))  # fmt: skip
    killed = None
    try:
        deadline = time.monotonic() + 240
        while killed is None and time.monotonic() < deadline and a.poll() is None:
            killed = running_trial_of(storage, a.pid)
            time.sleep(0.05)
        a.send_signal(signal.SIGKILL)
        killed_at = time.monotonic()
        a_out = a.communicate(timeout=30)
        b_out = b.communicate(timeout=240)
    finally:
        for p in (a, b):
            if p.poll() is None:
                p.kill()
    # until A's trial has missed its heartbeats for the grace period (3 heartbeats)
    time.sleep(max(0.0, 3 * HEARTBEAT_S + 1.0 - (time.monotonic() - killed_at)))
    # C: a worker in this process (whose compiled trial programs tests/test_sweep.py left)
    c_args = [
        *args,
        "--trials",
        str(TARGET + 1),
        "--storage",
        postgres_url,
        "--study-name",
        STUDY,
        "--sweep-dir",
        str(dirs["c"]),
        "--seed",
        "3",
        "--heartbeat",
        str(HEARTBEAT_S),
    ]
    with contextlib.redirect_stdout(io.StringIO()) as c_out:
        c_rc = main(c_args)
    study = optuna.load_study(study_name=STUDY, storage=storage)
    return {"killed": killed, "rc": {"a": a.returncode, "b": b.returncode, "c": c_rc},
            "out": {"a": a_out, "b": b_out, "c": (c_out.getvalue(), "")}, "dirs": dirs,
            "study": study, "wall_s": time.monotonic() - t0}  # fmt: skip


def test_a_worker_killed_mid_trial_leaves_the_study_to_the_others(sweep):
    assert sweep["killed"] is not None, sweep["out"]["a"][1][-2000:]
    assert sweep["rc"]["a"] == -signal.SIGKILL
    for name in "bc":
        assert sweep["rc"][name] == 0, sweep["out"][name][1][-3000:]
    ran = [json.loads(sweep["out"][n][0].splitlines()[-1])["worker_trials"] for n in "bc"]
    assert ran == [TARGET, 1]  # B finished the study alone, C added the one more it was asked


def test_trial_numbers_never_repeat_and_the_total_is_kept(sweep):
    trials = sweep["study"].get_trials(deepcopy=False)
    numbers = sorted(t.number for t in trials)
    assert numbers == list(range(len(numbers)))
    states = [t.state for t in trials]
    finished = sum(s in (TrialState.COMPLETE, TrialState.PRUNED) for s in states)
    assert finished == TARGET + 1  # B alone reached 6 (A died in its first trial), C one more
    assert states.count(TrialState.FAIL) == 1
    assert TrialState.RUNNING not in states and TrialState.WAITING not in states


def test_the_killed_trial_failed_and_ran_again_with_its_values(sweep):
    killed = sweep["study"].trials[sweep["killed"].number]
    assert killed.state == TrialState.FAIL
    retries = [t for t in sweep["study"].trials
               if t.system_attrs.get("failed_trial") == killed.number]  # fmt: skip
    assert len(retries) == 1 and retries[0].params == killed.params
    assert retries[0].state in (TrialState.COMPLETE, TrialState.PRUNED)


def test_best_config_trains(sweep, tmp_path):
    best = sweep["dirs"]["c"] / "best_config.json"
    summary = json.loads((sweep["dirs"]["c"] / "summary.json").read_text())
    assert summary["best"]["number"] == sweep["study"].best_trial.number
    run_dir = tmp_path / "run"
    assert train.main(["--config", str(best), "--run-dir", str(run_dir),
                       "--total-steps", "256"]) == 0  # fmt: skip
    config, _, _ = checkpoint.load_policy(run_dir)
    for name, value in sweep["study"].best_trial.params.items():
        assert getattr(config.ppo, name) == value, name
