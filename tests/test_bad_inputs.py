"""Bad input and bad circumstances: every case exits with its code and one line on stderr, and
writes nothing it should not.

The table runs the CLIs in-process (stderr captured at the file descriptor, so library noise would
count too); its cases fail before any compilation. The run-dir cases (a finished run, a corrupt
newest checkpoint, a failed write, SIGINT / SIGTERM) train the toy point-mass task for a few
iterations.
"""

import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import jax
import numpy as np
import pytest

import quadjax.metrics_log
import quadjax.train
from quadjax import checkpoint, config, export, rundir
from quadjax.presets import preset
from quadjax.train import main

ROOT = Path(__file__).resolve().parents[1]
TOY = ["--preset", "smoke", "--task", "point_mass", "--num-envs", "4", "--unroll-length", "16",
       "--minibatch-size", "32", "--num-epochs", "2"]  # fmt: skip
PER_ITER = 4 * 16
TIMING = ("wall_s", "sps")


def rows(run_dir):
    return [json.loads(line) for line in (Path(run_dir) / "metrics.jsonl").read_text().splitlines()]


def strip_timing(rs):
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rs]


def snapshot(*dirs):
    """Every file and directory under ``dirs`` with its size and modification time."""
    out = {}
    for d in dirs:
        for p in sorted(Path(d).rglob("*")):
            st = p.lstat()
            out[str(p)] = (p.is_dir(), st.st_size, st.st_mtime_ns)
    return out


def stderr_lines(capfd):
    return [line for line in capfd.readouterr().err.splitlines() if line.strip()]


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A completed 4-iteration toy run, checkpoints 2, 3 and 4."""
    run_dir = tmp_path_factory.mktemp("finished")
    argv = [*TOY, "--run-dir", str(run_dir), "--total-steps", str(4 * PER_ITER),
            "--checkpoint-every", "1"]  # fmt: skip
    assert main(argv) == 0
    return run_dir


# ---------------------------------------------------------------------------------------- TABLE


def _write(tmp, name, text):
    (tmp / name).write_text(text)
    return str(tmp / name)


def _file(tmp):
    (tmp / "a_file").write_text("keep me\n")
    return str(tmp / "a_file")


def _more_devices():
    """Flags asking for 4x the devices present, with batch sizes that split over them."""
    n = str(4 * len(jax.devices()))
    return ["--devices", n, "--num-envs", n, "--minibatch-size", n]


# (id, argv from (tmp, finished run), expected exit code, text the one stderr line contains)
TRAIN_CASES = [
    ("config-json-list", lambda t, f: ["--config", _write(t, "c.json", "[1, 2]")], 2,
     "expected a JSON object"),
    ("config-json-bool-int", lambda t, f: ["--config", _write(t, "c.json",
     '{"ppo": {"num_envs": true}}')], 2, "ppo.num_envs: expected a number, got true"),
    ("config-json-nan", lambda t, f: ["--config", _write(t, "c.json",
     '{"ppo": {"value_coef": NaN}}')], 2, "ppo.value_coef is nan"),
    ("sim-dt-zero", lambda t, f: ["--sim-dt", "0"], 2, "sim_dt must be > 0"),
    ("sim-dt-negative", lambda t, f: ["--sim-dt", "-0.004"], 2, "sim_dt must be > 0"),
    ("ctrl-dt-negative", lambda t, f: ["--ctrl-dt", "-0.02"], 2, "sim_dt must be > 0"),
    ("episode-length-zero", lambda t, f: ["--env.episode-length", "0"], 2, "episode_length"),
    ("episode-length-negative", lambda t, f: ["--env.episode-length", "-10"], 2,
     "episode_length"),
    ("seed-too-big", lambda t, f: ["--seed", "99999999999999999999"], 2, "seed must lie in"),
    ("seed-negative", lambda t, f: ["--seed", "-1"], 2, "seed must lie in"),
    ("learning-rate-nan", lambda t, f: ["--learning-rate", "nan"], 2, "ppo.learning_rate is nan"),
    ("learning-rate-inf", lambda t, f: ["--learning-rate", "inf"], 2, "ppo.learning_rate is inf"),
    ("clip-eps-nan", lambda t, f: ["--clip-eps", "nan"], 2, "ppo.clip_eps is nan"),
    ("entropy-coef-nan", lambda t, f: ["--entropy-coef", "nan"], 2, "ppo.entropy_coef is nan"),
    ("init-log-std-nan", lambda t, f: ["--init-log-std", "nan"], 2, "ppo.init_log_std is nan"),
    ("max-grad-norm-nan", lambda t, f: ["--max-grad-norm", "nan"], 2, "max_grad_norm is nan"),
    ("reward-weight-nan", lambda t, f: ["--env.reward.cog-weight", "nan"], 2,
     "env.reward.cog_weight is nan"),
    ("reward-weight-inf", lambda t, f: ["--env.reward.torque-weight=-inf"], 2,
     "env.reward.torque_weight is -inf"),
    ("devices-more-than-present", lambda t, f: [*TOY, *_more_devices()], 2,
     "devices, only"),
    ("run-dir-is-a-file", lambda t, f: [*TOY, "--run-dir", _file(t), "--overwrite"], 2,
     "is a file, not a directory"),
    ("resume-and-overwrite", lambda t, f: ["--resume", "--overwrite"], 2, "exclude each other"),
    ("exists-without-resume", lambda t, f: [*TOY, "--run-dir", str(f)], 2,
     "--resume or --overwrite"),
    ("resume-changed-config", lambda t, f: ["--resume", "--run-dir", str(f), "--gamma", "0.5"], 2,
     "differs from the run being resumed"),
    ("resume-finished-run", lambda t, f: ["--resume", "--run-dir", str(f)], 0,
     "is already finished"),
]  # fmt: skip


@pytest.mark.parametrize(("argv", "code", "text"), [c[1:] for c in TRAIN_CASES],
                         ids=[c[0] for c in TRAIN_CASES])  # fmt: skip
def test_train_bad_input(argv, code, text, finished, tmp_path, capfd):
    args = argv(tmp_path, finished)
    if "--run-dir" not in args:
        args = [*args, "--run-dir", str(tmp_path / "run")]
    capfd.readouterr()
    before = snapshot(tmp_path, finished)
    assert main(args) == code
    (line,) = stderr_lines(capfd)
    assert text in line and (code == 0 or line.startswith("error: "))
    assert snapshot(tmp_path, finished) == before, "something was written"


EXPORT_CASES = [
    ("onto-a-directory", lambda t: str(t), "names a directory"),
    ("into-a-missing-directory", lambda t: str(t / "missing" / "p.npz"), "does not exist"),
    ("trailing-slash", lambda t: str(t / "new") + "/", "names a directory"),
    ("unknown-extension", lambda t: str(t / "policy.pt"), "unknown output format '.pt'"),
]


@pytest.mark.parametrize(("out", "text"), [c[1:] for c in EXPORT_CASES],
                         ids=[c[0] for c in EXPORT_CASES])  # fmt: skip
def test_export_bad_output(out, text, finished, tmp_path, capfd):
    capfd.readouterr()
    before = snapshot(tmp_path, finished)
    assert export.main([str(finished), out(tmp_path)]) == 2
    (line,) = stderr_lines(capfd)
    assert line.startswith("error: ") and text in line
    assert snapshot(tmp_path, finished) == before


def test_every_float_field_is_checked_for_finiteness():
    # Generic over the tree: a tuple of floats deep in the env config, no check written for it.
    base = preset("smoke")
    randomize = base.env.randomize.__class__(ground_friction_range=(0.4, float("inf")))
    bad = base.__class__(env=base.env.__class__(randomize=randomize))
    with pytest.raises(config.ConfigError, match="env.randomize.ground_friction_range is inf"):
        bad.validate()


# ---------------------------------------------------------------------------------------- LOCK


def test_second_writer_exits_2_naming_the_holder(finished, tmp_path, capfd):
    run = tmp_path / "busy"
    shutil.copytree(finished, run)
    holder = subprocess.Popen(
        [sys.executable, "-c", "import fcntl, os, sys, time\n"
         "fd = os.open(sys.argv[1], os.O_RDWR | os.O_CREAT)\n"
         "fcntl.flock(fd, fcntl.LOCK_EX)\nos.ftruncate(fd, 0)\n"
         "os.write(fd, str(os.getpid()).encode())\nprint('held', flush=True)\ntime.sleep(60)",
         str(run / rundir.LOCK_NAME)], stdout=subprocess.PIPE, text=True)  # fmt: skip
    try:
        assert holder.stdout.readline().strip() == "held"
        capfd.readouterr()
        before = snapshot(run)
        longer = ["--total-steps", str(6 * PER_ITER)]
        for argv in (["--resume", "--run-dir", str(run), *longer],
                     [*TOY, "--run-dir", str(run), "--overwrite"]):  # fmt: skip
            assert main(argv) == 2
            (line,) = stderr_lines(capfd)
            assert f"is in use by pid {holder.pid}" in line
        assert snapshot(run) == before  # --overwrite deleted nothing
    finally:
        holder.kill()
        holder.wait()


def test_stale_lock_of_a_dead_process_does_not_block(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)  # fmt: skip
    (tmp_path / rundir.LOCK_NAME).write_text(dead.stdout)
    lock = rundir.open_run_dir(tmp_path, resume=True, overwrite=False)
    try:
        assert (tmp_path / rundir.LOCK_NAME).read_text().strip() == str(os.getpid())
        with pytest.raises(rundir.RunDirError, match=f"in use by pid {os.getpid()}"):
            rundir.RunDirLock(tmp_path).acquire()
    finally:
        lock.release()
    rundir.RunDirLock(tmp_path).acquire()  # released: free again


def test_read_only_run_dir_exits_2_and_writes_nothing(tmp_path, monkeypatch, capfd):
    # As root, permission bits do not stop writes; a read-only file system is simulated for
    # everything under ro/ (verified by hand on a real `mount -o ro` tmpfs: the same message).
    ro = tmp_path / "ro"
    ro.mkdir()
    real_open, real_mkdir = os.open, os.mkdir

    def refuse(real):
        def call(path, *args, **kwargs):
            if str(path).startswith(str(ro)):
                raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(path))
            return real(path, *args, **kwargs)

        return call

    monkeypatch.setattr(os, "open", refuse(real_open))
    monkeypatch.setattr(os, "mkdir", refuse(real_mkdir))
    capfd.readouterr()
    assert main([*TOY, "--run-dir", str(ro / "run")]) == 2
    (line,) = stderr_lines(capfd)
    assert "cannot write to run dir" in line and "Read-only file system" in line
    assert list(ro.iterdir()) == []


# ---------------------------------------------------------------------------------------- RESUME


def test_run_dir_records_provenance(finished):
    prov = json.loads((finished / "provenance.json").read_text())
    assert prov["versions"]["jax"] == jax.__version__ and "orbax-checkpoint" in prov["versions"]
    assert "lock" in prov


def test_corrupt_newest_checkpoint_falls_back_to_the_newest_intact_one(finished, tmp_path, capfd):
    run = tmp_path / "corrupt"
    shutil.copytree(finished, run)
    (run / "summary.json").unlink()  # a run killed after writing checkpoint 4
    for f in (run / "checkpoints" / "4" / "state").rglob("*"):
        if f.is_file() and f.parent.name == "d":
            f.write_bytes(f.read_bytes()[:10])  # truncated
    capfd.readouterr()
    assert main(["--resume", "--run-dir", str(run)]) == 0
    warnings = [ln for ln in stderr_lines(capfd) if ln.startswith("warning:")]
    assert len(warnings) == 1 and "checkpoint 4 unreadable" in warnings[0]
    assert "iteration 3" in warnings[0]
    assert (run / "checkpoints.unreadable" / "4").is_dir()
    assert checkpoint.locate(run)[1] == 4  # iteration 4 again, from 3
    assert strip_timing(rows(run)) == strip_timing(rows(finished))


def test_resume_with_no_readable_checkpoint_exits_2(finished, tmp_path, capfd):
    run = tmp_path / "all_corrupt"
    shutil.copytree(finished, run)
    (run / "summary.json").unlink()
    for f in (run / "checkpoints").rglob("*"):
        if f.is_file() and f.parent.name == "d":
            f.write_bytes(b"")
    capfd.readouterr()
    before = snapshot(run)
    assert main(["--resume", "--run-dir", str(run)]) == 2
    errors = [ln for ln in stderr_lines(capfd) if ln.startswith("error:")]
    assert len(errors) == 1 and "no readable checkpoint" in errors[0]
    assert "--overwrite" in errors[0]
    after = snapshot(run)
    assert {k: v for k, v in after.items() if k.startswith(str(run / "checkpoints"))} == {
        k: v for k, v in before.items() if k.startswith(str(run / "checkpoints"))
    }


def test_write_failure_mid_run_names_the_last_checkpoint(tmp_path, monkeypatch, capfd):
    real_save = checkpoint.Checkpointer.save

    def save(self, step, state, meta):
        if step >= 3:  # what orbax raises on a full disk, as Checkpointer.save reports it
            raise checkpoint.CheckpointError(
                f"cannot save checkpoint {step}: [Errno 28] No space left on device"
            )
        return real_save(self, step, state, meta)

    monkeypatch.setattr(checkpoint.Checkpointer, "save", save)
    argv = [*TOY, "--run-dir", str(tmp_path), "--total-steps", str(6 * PER_ITER),
            "--checkpoint-every", "1"]  # fmt: skip
    capfd.readouterr()
    assert main(argv) == quadjax.train.EXIT_WRITE_FAILED
    errors = [ln for ln in stderr_lines(capfd) if "error" in ln.lower() or "Traceback" in ln]
    assert len(errors) == 1 and "No space left on device" in errors[0]
    assert f"last checkpoint: {tmp_path.absolute() / 'checkpoints' / '2'}" in errors[0]
    assert checkpoint.locate(tmp_path)[1] == 2


# ---------------------------------------------------------------------------------------- SIGNALS


def test_sigint_writes_a_checkpoint_and_resume_continues_exactly(finished, tmp_path, monkeypatch,
                                                                  capfd):  # fmt: skip
    real_rows, calls = quadjax.metrics_log.iteration_rows, []

    def rows_then_ctrl_c(metrics):
        calls.append(1)
        if len(calls) == 2:
            signal.raise_signal(signal.SIGINT)  # Ctrl-C during the second jitted call
        return real_rows(metrics)

    monkeypatch.setattr(quadjax.metrics_log, "iteration_rows", rows_then_ctrl_c)
    argv = [*TOY, "--run-dir", str(tmp_path), "--total-steps", str(4 * PER_ITER),
            "--checkpoint-every", "1000"]  # fmt: skip
    capfd.readouterr()
    handler = signal.getsignal(signal.SIGINT)
    assert main(argv) == 130
    (stop,) = [ln for ln in stderr_lines(capfd) if "SIGINT" in ln]
    assert "stopped by SIGINT at iteration 2" in stop and "--resume" in stop
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert (summary["status"], summary["iteration"], summary["signal"]) == (
        "interrupted", 2, "SIGINT")  # fmt: skip
    assert checkpoint.locate(tmp_path)[1] == 2
    assert signal.getsignal(signal.SIGINT) is handler  # restored

    monkeypatch.setattr(quadjax.metrics_log, "iteration_rows", real_rows)
    assert main(["--resume", "--run-dir", str(tmp_path)]) == 0
    assert strip_timing(rows(tmp_path)) == strip_timing(rows(finished))
    obs = np.random.default_rng(0).normal(size=(5, 4)).astype(np.float32)
    _, resumed, _ = checkpoint.load_policy(tmp_path)
    _, straight, _ = checkpoint.load_policy(finished)
    np.testing.assert_array_equal(resumed(obs), straight(obs))


def test_sigterm_from_outside_checkpoints_and_exits_143(tmp_path):
    args = [*TOY, "--run-dir", str(tmp_path), "--total-steps", str(100_000 * PER_ITER),
            "--checkpoint-every", "100000", "--log-every", "100000"]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "quadjax.train", *args], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and proc.poll() is None:
            path = tmp_path / "metrics.jsonl"
            if path.exists() and len(path.read_text().splitlines()) >= 3:
                break
            time.sleep(0.05)
        assert proc.poll() is None, "the run ended before it could be stopped"
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 143, err[-2000:]
    lines = [ln for ln in err.replace("\r", "\n").splitlines() if ln.strip() and "%|" not in ln]
    assert "Traceback" not in err and "warp" not in out + err
    assert lines[-1].startswith("stopped by SIGTERM at iteration ")
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["signal"] == "SIGTERM"
    assert checkpoint.locate(tmp_path)[1] == summary["iteration"] == len(rows(tmp_path))
