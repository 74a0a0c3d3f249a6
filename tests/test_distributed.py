"""Data parallelism (quadjax/ppo/distributed.py): 1 and 4 devices, and 2 processes x 2 devices,
train the same agent.

The 4-device run needs a fresh process with ``XLA_FLAGS=--xla_force_host_platform_device_count=4``
(the device count is fixed when JAX starts), so it runs in a subprocess on the CPU. The two-process
runs (tests/two_processes.py: ``python -m quadjax.train`` twice on 127.0.0.1, 2 CPU devices each,
JAX's gloo collectives between them) train the same config through the runner, resume it, and are
killed mid-run.

Tolerance: on 4 devices every mean over the batch (gradients, advantage standardization, the
normalizer's statistics, metrics) is summed per device and then all-reduced, a different order
of float32 additions than on one device. Each such sum differs by a few ulp (relative ~1e-7);
over 8 iterations of Adam the measured differences stay below 1e-6 absolute, so
``rtol=1e-4, atol=1e-5`` leaves a wide margin while a real divergence (a different shuffle, a
missing cross-device mean, an unsynchronized key) moves the metrics by 1e-2 or more. Two
processes are not bit-equal to one either: gloo's all-reduce adds the partial sums of the four
devices in another order than XLA:CPU's in-process one; the same tolerance applies.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import jax
import numpy as np
import pytest
from two_processes import HEARTBEAT_S, ITERATIONS  # tests/two_processes.py

from quadjax import checkpoint
from quadjax.ppo.config import PPOConfig
from quadjax.ppo.distributed import check_divisible, make_parallel_train
from quadjax.ppo.toy_env import PointMass

RTOL, ATOL = 1e-4, 1e-5

SCRIPT = textwrap.dedent(
    """
    import json, sys
    import quadjax
    import jax, numpy as np
    from quadjax.ppo.config import PPOConfig
    from quadjax.ppo.distributed import make_parallel_train
    from quadjax.ppo.toy_env import PointMass
    from quadjax.metrics_log import iteration_rows

    assert len(jax.devices()) == 4, jax.devices()
    config = PPOConfig(num_envs=8, unroll_length=16, minibatch_size=64, num_epochs=2,
                       iterations_per_call=4, actor_hidden=(32, 32), critic_hidden=(32, 32))
    out = {}
    for devices in (1, 4):
        trainer = make_parallel_train(PointMass(), config, num_seeds=2, devices=devices)
        state = trainer.init(jax.random.PRNGKey(0))
        rows = []
        for _ in range(4):
            state, metrics = trainer.iteration(state)
            rows.append({k: np.asarray(v).tolist() for k, v in jax.device_get(metrics).items()})
        hlo = trainer.iteration.lower(state).compile().as_text()
        out[devices] = {
            "metrics": rows,
            "rows": [r for call in rows for r in iteration_rows({k: np.asarray(v)
                                                                for k, v in call.items()})],
            "params": [np.asarray(x).tolist() for x in jax.tree.leaves(state.params)],
            "env_devices": len(state.env_state.obs.sharding.device_set),
            "all_reduce": "all-reduce" in hlo,
            # a per-device minibatch of 64 / 4 rows through the first 32-wide layer (2 seeds)
            "shard_rows": "f32[2,16,32]" in hlo,
        }
    json.dump(out, sys.stdout)
    """
)


def _cpu_env(devices: int) -> dict[str, str]:
    flags = f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count={devices}"
    return dict(os.environ, JAX_PLATFORMS="cpu", XLA_FLAGS=flags.strip())


def _runs(directory) -> dict:
    return {"args": [sys.executable, "-c", SCRIPT], "env": _cpu_env(4), "timeout": 300}


def _two_processes(directory) -> dict:
    script = Path(__file__).with_name("two_processes.py")
    return {"args": [sys.executable, str(script), str(directory)], "env": _cpu_env(2),
            "timeout": 1200}  # fmt: skip


# Run while the rest of the suite does (tests/conftest.py), in this order.
BACKGROUND = {"distributed": _runs, "two_processes": _two_processes}
BACKGROUND_READERS = {"runs": "distributed", "two": "two_processes"}  # fixture: run


@pytest.fixture(scope="module")
def runs(background) -> dict[str, dict]:
    proc, _ = background.result("distributed")
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout)


@pytest.fixture(scope="module")
def two(background) -> tuple[dict[str, dict], Path]:
    proc, directory = background.result("two_processes")
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout), directory


def test_four_devices_match_one(runs):
    one, four = runs["1"], runs["4"]
    for call_one, call_four in zip(one["metrics"][:2], four["metrics"][:2], strict=True):
        assert call_one.keys() == call_four.keys()
        for name in call_one:
            np.testing.assert_allclose(call_four[name], call_one[name], rtol=RTOL, atol=ATOL,
                                       err_msg=name)  # fmt: skip
    for a, b in zip(one["params"], four["params"], strict=True):
        np.testing.assert_allclose(b, a, rtol=RTOL, atol=ATOL)
    # training happened: the policy moved away from its initialization between the two calls
    assert one["metrics"][0]["policy_loss"] != one["metrics"][1]["policy_loss"]


def test_four_devices_really_split_the_work(runs):
    assert runs["1"]["env_devices"] == 1 and not runs["1"]["all_reduce"]
    assert runs["4"]["env_devices"] == 4
    assert runs["4"]["all_reduce"]
    assert runs["4"]["shard_rows"] and not runs["1"]["shard_rows"]


def test_a_run_saved_from_two_devices_restores_and_resumes_on_one(tmp_path):
    """Eval and export read the policy, and ``--resume`` the whole state, onto this process's
    device, whatever devices it was saved from: two CPU devices here, a GPU in practice (orbax's
    stored sharding names them)."""
    run = tmp_path / "run"
    argv = [sys.executable, "-m", "quadjax.train", "--preset", "smoke", "--task", "point_mass",
            "--num-seeds", "2", "--devices", "2", "--run-dir", str(run)]  # fmt: skip
    proc = subprocess.run(argv, env=_cpu_env(2), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert len(jax.devices()) == 1
    _, meta, _, params, _ = checkpoint.load_params(run, seed_index=1)
    assert meta["num_seeds"] == 2
    assert all(isinstance(x, np.ndarray) and np.isfinite(x).all() for x in jax.tree.leaves(params))
    resume = [*argv[:-4], "--devices", "1", "--run-dir", str(run), "--resume", "--total-steps",
              "256"]  # fmt: skip
    proc = subprocess.run(resume, env=_cpu_env(1), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert _resumed_from(proc.stderr) == 2 and checkpoint.Checkpointer(run).latest_step() == 4


def test_one_device_is_plain_make_train():
    trainer = make_parallel_train(PointMass(), PPOConfig(num_envs=4, minibatch_size=64))
    assert trainer.mesh is None and trainer.sharding is None and trainer.num_devices == 1


def test_sizes_must_divide_by_devices():
    check_divisible(PPOConfig(num_envs=16, minibatch_size=64), 4)
    with pytest.raises(ValueError, match="num_envs 6 does not divide by the 4 devices"):
        check_divisible(PPOConfig(num_envs=6, minibatch_size=64), 4)
    with pytest.raises(ValueError, match="minibatch_size 30"):
        check_divisible(PPOConfig(num_envs=16, unroll_length=15, minibatch_size=30), 4)
    with pytest.raises(ValueError, match="only 1 available"):
        make_parallel_train(PointMass(), PPOConfig(), devices=len(jax.devices()) + 1)


# ------------------------------------------------------------------------------- TWO PROCESSES

TIMING = ("wall_s", "sps")


def _ok(result: dict) -> None:
    for rc, err in zip(result["rc"], result["stderr"], strict=True):
        assert rc == 0, err[-3000:]


def _resumed_from(err: str) -> int:
    line = next(line for line in err.splitlines() if line.startswith("resuming from iteration"))
    return int(line.split()[3])


@pytest.mark.timeout(1500)  # the first reader waits for the background run
def test_two_processes_match_one_process_with_four_devices(two, runs):
    results, directory = two
    _ok(results["resume"])
    run_dir = directory / "run"
    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    reference = runs["4"]["rows"]
    assert [r["iteration"] for r in rows] == list(range(1, ITERATIONS + 1))
    assert len(reference) == ITERATIONS
    for got, want in zip(rows, reference, strict=True):
        assert set(got) - {"iteration", "env_steps", *TIMING} == set(want)
        for name, value in want.items():
            if name != "per_seed":
                np.testing.assert_allclose(got[name], value, rtol=RTOL, atol=ATOL, err_msg=name)
        for name, values in want["per_seed"].items():
            np.testing.assert_allclose(got["per_seed"][name], values, rtol=RTOL, atol=ATOL,
                                       err_msg=name)  # fmt: skip
    assert checkpoint.locate(run_dir)[1] == ITERATIONS
    for seed in range(2):
        params = jax.tree.leaves(checkpoint.load_params(run_dir, seed_index=seed)[3])
        want = [np.asarray(x)[seed] for x in runs["4"]["params"]]
        for a, b in zip(params, want, strict=True):
            np.testing.assert_allclose(a, b, rtol=RTOL, atol=ATOL)


@pytest.mark.timeout(1500)
def test_process_zero_alone_writes_and_every_process_resumes(two):
    results, directory = two
    assert not (directory / "elsewhere").exists()  # process 1's own --run-dir
    names = sorted(p.name for p in (directory / "run").iterdir())
    assert {"config.json", "metrics.jsonl", "summary.json", "checkpoints"} <= set(names), names
    assert any(n.startswith("events.out.tfevents") for n in names)
    resume = results["resume"]
    _ok(resume)
    assert "final" in json.loads(resume["last_line"][0])  # the run's summary: process 0's alone
    assert '"final"' not in resume["last_line"][1]
    # both read the checkpoint the killed run left (iteration 4 or a later one)
    start = _resumed_from(resume["stderr"][0])
    assert start >= 4 and start % 4 == 0 and _resumed_from(resume["stderr"][1]) == start


@pytest.mark.timeout(1500)
@pytest.mark.parametrize("scenario, victim, reason", [
    ("first", 1, "process 1 stopped sending heartbeats"),
    ("kill_coordinator", 0, "lost the coordinator, process 0"),
])  # fmt: skip
def test_a_killed_process_stops_the_other_with_one_line(two, scenario, victim, reason):
    result, survivor = two[0][scenario], 1 - victim
    assert result["killed"], result["stderr"]
    assert result["rc"][victim] == -signal.SIGKILL
    assert result["rc"][survivor] == -signal.SIGABRT, result["stderr"][survivor][-3000:]
    # bounded: the heartbeat timeout for a lost process, at once for a lost coordinator
    bound = HEARTBEAT_S + 30 if victim else 30
    assert result["exit_after_s"] is not None and result["exit_after_s"] < bound
    err = result["stderr"][survivor]
    errors = [line for line in err.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and reason in errors[0], err[-3000:]
    assert errors[0].startswith(f"error: process {survivor} of 2 stops: ")
    assert errors[0].endswith("start every process again with --resume")
    assert "Check failure" not in err and "client.h" not in err, err[-3000:]


@pytest.mark.timeout(1500)
def test_every_process_builds_the_spot_env_on_its_own_device(two):
    result = two[0]["spot_env"]
    _ok(result)
    lines = [json.loads(line) for line in result["last_line"]]
    assert lines == [{"process": i, "finite": True, "own_device": True} for i in range(2)]
