"""The training runner end to end on CPU: artifacts, exact resume, SIGKILL, NaN guard, exit codes.

Most runs use the toy point-mass task (same env contract, compiles in seconds); one short run uses
the real Spot env (the session's ``spot_smoke_run``, tests/conftest.py, also evaluated by
tests/test_deploy_eval.py).
"""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from quadjax import checkpoint
from quadjax.train import main

ROOT = Path(__file__).resolve().parents[1]
TOY = ["--preset", "smoke", "--task", "point_mass", "--num-envs", "4", "--unroll-length", "16",
       "--minibatch-size", "32", "--num-epochs", "2"]  # fmt: skip
PER_ITER = 4 * 16
REQUIRED = ("env_steps", "wall_s", "sps", "reward_mean", "episode_return", "cog_dev_in",
            "forward_velocity", "torque_term", "policy_loss", "value_loss", "entropy", "kl",
            "clip_frac", "explained_var", "grad_norm", "learning_rate")  # fmt: skip
TIMING = ("wall_s", "sps")


def rows(run_dir):
    return [json.loads(line) for line in (Path(run_dir) / "metrics.jsonl").read_text().splitlines()]


def strip_timing(rs):
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rs]


def run_cli(args, **kw):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "quadjax.train", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=280, **kw)  # fmt: skip


@pytest.fixture(scope="module")
def four(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("four")
    assert main([*TOY, "--run-dir", str(run_dir), "--total-steps", str(4 * PER_ITER)]) == 0
    return run_dir


def test_run_writes_every_artifact(four):
    for name in ("config.json", "metrics.jsonl", "metrics.png", "summary.json"):
        assert (four / name).is_file(), name
    assert list(four.glob("events.out.tfevents*"))
    rs = rows(four)
    assert [r["iteration"] for r in rs] == [1, 2, 3, 4]
    assert [r["env_steps"] for r in rs] == [64, 128, 192, 256]
    for r in rs:
        for name in REQUIRED:
            assert isinstance(r[name], float | int), name
    assert checkpoint.locate(four)[1] == 4
    summary = json.loads((four / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["compile_s"] > 0


def test_resume_continues_exactly(four, tmp_path):
    assert main([*TOY, "--run-dir", str(tmp_path), "--total-steps", str(2 * PER_ITER)]) == 0
    assert [r["iteration"] for r in rows(tmp_path)] == [1, 2]
    argv = ["--resume", "--run-dir", str(tmp_path), "--total-steps", str(4 * PER_ITER)]
    assert main(argv) == 0
    assert strip_timing(rows(tmp_path)) == strip_timing(rows(four))
    obs = np.random.default_rng(0).normal(size=(5, 4)).astype(np.float32)
    _, resumed, _ = checkpoint.load_policy(tmp_path)
    _, straight, _ = checkpoint.load_policy(four)
    np.testing.assert_array_equal(resumed(obs), straight(obs))


def test_bad_input_exit_codes(four, tmp_path, capsys):
    assert main([*TOY, "--run-dir", str(four)]) == 2  # exists, neither --resume nor --overwrite
    assert "--resume or --overwrite" in capsys.readouterr().err
    assert main(["--preset", "nope", "--run-dir", str(tmp_path / "a")]) == 2
    assert main([*TOY, "--minibatch-size", "48", "--run-dir", str(tmp_path / "b")]) == 2
    assert main(["--resume", "--run-dir", str(tmp_path / "missing")]) == 2
    assert main(["--resume", "--run-dir", str(four), "--gamma", "0.5"]) == 2
    err = capsys.readouterr().err
    assert "differs from the run being resumed" in err
    with pytest.raises(SystemExit) as exc:
        main(["--no-such-flag"])
    assert exc.value.code == 2
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_cli_exit_code_and_one_line_message(tmp_path):
    proc = run_cli(["--preset", "nope", "--run-dir", str(tmp_path / "x")])
    assert proc.returncode == 2
    err = [line for line in proc.stderr.splitlines() if line.startswith("error:")]
    names = "paper, cpu, gpu, smoke, joystick, joystick-gpu"
    assert err == [f"error: unknown preset 'nope'; choose from {names}"]


def test_nan_guard_stops_and_keeps_last_good_checkpoint(tmp_path, capsys):
    argv = [*TOY, "--run-dir", str(tmp_path), "--total-steps", str(8 * PER_ITER),
            "--checkpoint-every", "1", "--nan-after-steps", "48"]  # fmt: skip
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert "non-finite loss or parameter at iteration 4 (env step 256)" in err
    assert checkpoint.locate(tmp_path)[1] == 3  # iterations 1-3 saw 48 finite steps per env
    _, policy, normalizer = checkpoint.load_policy(tmp_path)
    assert np.all(np.isfinite(policy(np.ones((2, 4), np.float32))))
    assert np.all(np.isfinite(normalizer.mean))
    assert [r["iteration"] for r in rows(tmp_path)] == [1, 2, 3, 4]


def test_load_policy_errors(four, tmp_path):
    with pytest.raises(checkpoint.CheckpointError, match="no such"):
        checkpoint.load_policy(tmp_path / "missing")
    with pytest.raises(checkpoint.CheckpointError, match="no checkpoint"):
        checkpoint.load_policy(tmp_path)
    config, policy, _ = checkpoint.load_policy(four / "checkpoints" / "4")
    assert config.task == "point_mass" and policy(np.zeros(4, np.float32)).shape == (2,)
    with pytest.raises(checkpoint.CheckpointError, match="out of range"):
        checkpoint.load_policy(four, seed_index=1)


def _copy_checkpoint(four, dest):
    step_dir = dest / "checkpoints" / "4"
    shutil.copytree(four / "checkpoints" / "4", step_dir)
    return step_dir


def _edit_meta(step_dir, edit):
    path = step_dir / "meta" / "metadata"
    meta = json.loads(path.read_text())
    edit(meta)
    path.write_text(json.dumps(meta))


def test_corrupt_or_incompatible_checkpoint_raises(four, tmp_path):
    wider = _copy_checkpoint(four, tmp_path / "wider")
    _edit_meta(wider, lambda m: m["config"]["ppo"].update(actor_hidden=[8]))
    with pytest.raises(checkpoint.CheckpointError, match="do not match"):
        checkpoint.load_policy(wider)
    unknown = _copy_checkpoint(four, tmp_path / "unknown")
    _edit_meta(unknown, lambda m: m["config"]["ppo"].update(bogus=1))
    with pytest.raises(checkpoint.CheckpointError, match="incompatible"):
        checkpoint.load_policy(unknown)
    corrupt = _copy_checkpoint(four, tmp_path / "corrupt")
    for f in (corrupt / "policy").rglob("*"):
        if f.is_file() and f.parent.name == "d":
            f.write_bytes(b"garbage")
    with pytest.raises(checkpoint.CheckpointError):
        checkpoint.load_policy(corrupt)


def test_sigkill_mid_run_resumes_from_last_checkpoint(tmp_path):
    args = [*TOY, "--run-dir", str(tmp_path), "--total-steps", str(60 * PER_ITER),
            "--checkpoint-every", "1", "--max-checkpoints", "2", "--log-every", "1000"]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "quadjax.train", *args], cwd=ROOT, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and proc.poll() is None:
            ckpts = [p for p in (tmp_path / "checkpoints").glob("*") if p.name.isdigit()]
            if ckpts and max(int(p.name) for p in ckpts) >= 3:
                break
            time.sleep(0.05)
        assert proc.poll() is None, "the run ended before it could be killed"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    killed_at = checkpoint.locate(tmp_path)[1]
    assert 3 <= killed_at < 60
    # The resume checkpoints less often (a resumable flag): a save costs ~0.3 s, the iteration ms.
    done = run_cli(["--resume", "--run-dir", str(tmp_path), "--checkpoint-every", "20"])
    assert done.returncode == 0, done.stderr[-2000:]
    assert f"resuming from iteration {killed_at}" in done.stderr
    assert [r["iteration"] for r in rows(tmp_path)] == list(range(1, 61))
    assert checkpoint.locate(tmp_path)[1] == 60


@pytest.mark.slow
def test_short_spot_run_writes_every_artifact(spot_smoke_run):
    for name in ("config.json", "metrics.jsonl", "metrics.png", "summary.json"):
        assert (spot_smoke_run / name).is_file(), name
    rs = rows(spot_smoke_run)
    assert len(rs) == 2 and all(r[name] is not None for r in rs for name in REQUIRED)
    config, policy, _ = checkpoint.load_policy(spot_smoke_run)
    assert config.task == "spot"
    action = np.asarray(policy(np.zeros((3, 48), np.float32)))
    assert action.shape == (3, 12) and np.all(np.abs(action) <= 1.0)


def test_num_seeds_run_logs_spread_and_keeps_every_agent(tmp_path):
    argv = [*TOY, "--run-dir", str(tmp_path), "--total-steps", str(PER_ITER), "--num-seeds", "2"]
    assert main(argv) == 0
    (row,) = rows(tmp_path)
    assert row["reward_mean_std"] > 0.0 and row["episode_return_std"] >= 0.0
    obs = np.random.default_rng(1).normal(size=(8, 4)).astype(np.float32)
    first = checkpoint.load_policy(tmp_path, seed_index=0)[1](obs)
    second = checkpoint.load_policy(tmp_path, seed_index=1)[1](obs)
    assert not np.allclose(first, second)
