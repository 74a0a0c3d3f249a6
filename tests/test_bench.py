"""``python -m quadjax.bench`` at a tiny size on CPU: every section runs, the JSON is complete.

One bench run (raw, trainer and one lever comparison on the real Spot env) is shared by the tests;
most of its time is XLA compilation, done in the background while the suite runs. It leaves Brax
PPO out (``--skip-brax``): the bench's Brax section runs in tests/test_env_brax.py, which needs a
Brax start-up of its own anyway.
"""

import json
import math
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import pytest

from quadjax.bench import measure, sections
from quadjax.env.brax_env import device_put_replicated, ensure_brax_compat

ROOT = Path(__file__).resolve().parents[1]
REQUIRED = ("device", "num_envs", "raw_env_steps_per_s", "trainer_env_steps_per_s",
            "trainer_over_raw", "trainer_compile_s", "git_commit", "date")  # fmt: skip
TINY = ["--num-envs", "4", "--unroll-length", "4", "--num-minibatches", "2", "--num-epochs", "1",
        "--iterations", "2"]  # fmt: skip


def _bench_run(directory):
    """One tiny bench run, with XLA's backend optimizations off to compile faster (the suite's
    XLA_FLAGS, tests/conftest.py): the figures are then meaningless, only their presence and sign
    are checked."""
    argv = [*TINY, "--json", str(directory / "bench.json"), "--compare", "auto_reset=false",
            "--skip-brax"]  # fmt: skip
    return {"args": [sys.executable, "-m", "quadjax.bench", *argv], "cwd": ROOT, "timeout": 1500}


BACKGROUND = {"bench": _bench_run}  # runs while the rest of the suite does (tests/conftest.py)


@pytest.fixture(scope="module")
def result(background):
    proc, directory = background.result("bench")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "quadjax trainer" in proc.stdout and "Brax PPO" not in proc.stdout
    return json.loads((directory / "bench.json").read_text())


@pytest.mark.slow
@pytest.mark.timeout(1500)
def test_json_has_every_key_and_sane_ratios(result):
    for key in REQUIRED:
        assert result.get(key) is not None, key
    assert result["device"] == jax.devices()[0].device_kind
    assert result["num_envs"] == 4 and result["minibatch_size"] == 8
    for key in ("raw_env_steps_per_s", "trainer_env_steps_per_s", "trainer_over_raw",
                "trainer_compile_s"):  # fmt: skip
        assert math.isfinite(result[key]) and result[key] > 0, key
    rates = (result["trainer_env_steps_per_s"], result["raw_env_steps_per_s"])
    assert result["trainer_over_raw"] == pytest.approx(rates[0] / rates[1])
    # --skip-brax: the Brax figures and ratios stay empty
    assert result["brax_env_steps_per_s"] is result["trainer_over_brax"] is None
    assert result["trainer_finite"] and result["trainer_f64_values"] == 0
    assert result["raw_timed_compiles"] == result["trainer_timed_compiles"] == 0
    assert result["errors"] == []


@pytest.mark.slow
@pytest.mark.timeout(1500)
def test_lever_comparison_runs_raw_only_without_auto_reset(result):
    (row,) = result["variants"]
    assert row["spec"] == "auto_reset=false"
    assert row["raw_env_steps_per_s"] > 0 and row["raw_vs_baseline"] > 0
    assert "trainer_env_steps_per_s" not in row  # the trainer needs the auto-reset contract


def test_parse_variant_and_its_errors():
    geo = measure.default_geometry("cpu")
    variant = sections.parse_variant("ppo.iterations_per_call=3,donate=false", geo)
    assert variant.ppo.steps_per_call == 3 * geo.num_envs * geo.unroll_length
    assert variant.donate is False and variant.auto_reset is True
    assert variant.ppo.minibatch_size == geo.ppo().minibatch_size
    opt = sections.parse_variant("opt.iterations=2", geo).opt_changes
    assert opt == {"iterations": "2"}
    for bad in ("frobnicate=1", "ppo.no_such_field=1", "donate", "donate=maybe",
                "ppo.num_epochs=0"):  # fmt: skip
        with pytest.raises(ValueError):
            sections.parse_variant(bad, geo)


def test_geometry_rejects_minibatch_counts_that_do_not_divide():
    with pytest.raises(ValueError, match="num_minibatches"):
        measure.Geometry(num_envs=4, unroll_length=3, num_minibatches=5, num_epochs=1,
                         iterations=1).ppo()  # fmt: skip
    ppo = measure.default_geometry("gpu").ppo()
    assert (ppo.num_envs, ppo.unroll_length, ppo.num_minibatches, ppo.num_epochs) == (
        4096,
        20,
        32,
        4,
    )


def test_device_put_replicated_stand_in_matches_pmap_outputs():
    tree = {"a": np.arange(3.0, dtype=np.float32), "b": 7, "c": np.zeros(2, bool)}
    out = device_put_replicated(tree, jax.local_devices())
    n = jax.local_device_count()
    assert out["a"].shape == (n, 3) and out["b"].shape == (n,) and out["c"].dtype == bool
    np.testing.assert_array_equal(np.asarray(out["a"][0]), tree["a"])
    # The same sharding as a pmap output, so that Brax's pmapped epoch does not compile twice.
    assert out["a"].sharding == jax.pmap(lambda t: t + 1, axis_name="i")(out["a"]).sharding
    saved = vars(jax).pop("device_put_replicated", None)
    try:
        assert ensure_brax_compat() is True
        assert jax.device_put_replicated(np.ones(2), jax.local_devices()).shape == (n, 2)
        assert ensure_brax_compat() is False
    finally:
        vars(jax).pop("device_put_replicated", None)
        if saved is not None:
            jax.device_put_replicated = saved


def test_cli_rejects_bad_geometry():
    proc = subprocess.run([sys.executable, "-m", "quadjax.bench", "--num-envs", "5",
                           "--unroll-length", "3", "--num-minibatches", "2"],
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert proc.returncode == 2 and "minibatch" in proc.stderr
