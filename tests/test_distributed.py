"""Data parallelism (quadjax/ppo/distributed.py): 1 and 4 devices train the same agent.

The 4-device run needs a fresh process with ``XLA_FLAGS=--xla_force_host_platform_device_count=4``
(the device count is fixed when JAX starts), so it runs in a subprocess on the CPU.

Tolerance: on 4 devices every mean over the batch (gradients, advantage standardization, the
normalizer's statistics, metrics) is summed per device and then all-reduced, a different order
of float32 additions than on one device. Each such sum differs by a few ulp (relative ~1e-7);
over 8 iterations of Adam the measured differences stay below 1e-6 absolute, so
``rtol=1e-4, atol=1e-5`` leaves a wide margin while a real divergence (a different shuffle, a
missing cross-device mean, an unsynchronized key) moves the metrics by 1e-2 or more.
"""

from __future__ import annotations

import json
import os
import sys
import textwrap

import jax
import numpy as np
import pytest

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

    assert len(jax.devices()) == 4, jax.devices()
    config = PPOConfig(num_envs=8, unroll_length=16, minibatch_size=64, num_epochs=2,
                       iterations_per_call=4, actor_hidden=(32, 32), critic_hidden=(32, 32))
    out = {}
    for devices in (1, 4):
        trainer = make_parallel_train(PointMass(), config, num_seeds=2, devices=devices)
        state = trainer.init(jax.random.PRNGKey(0))
        rows = []
        for _ in range(2):
            state, metrics = trainer.iteration(state)
            rows.append({k: np.asarray(v).tolist() for k, v in jax.device_get(metrics).items()})
        hlo = trainer.iteration.lower(state).compile().as_text()
        out[devices] = {
            "metrics": rows,
            "params": [np.asarray(x).tolist() for x in jax.tree.leaves(state.params)],
            "env_devices": len(state.env_state.obs.sharding.device_set),
            "all_reduce": "all-reduce" in hlo,
            # a per-device minibatch of 64 / 4 rows through the first 32-wide layer (2 seeds)
            "shard_rows": "f32[2,16,32]" in hlo,
        }
    json.dump(out, sys.stdout)
    """
)


def _runs(directory) -> dict:
    flags = f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count=4"
    env = dict(os.environ, JAX_PLATFORMS="cpu", XLA_FLAGS=flags.strip())
    return {"args": [sys.executable, "-c", SCRIPT], "env": env, "timeout": 300}


BACKGROUND = {"distributed": _runs}  # runs while the rest of the suite does (tests/conftest.py)


@pytest.fixture(scope="module")
def runs(background) -> dict[str, dict]:
    proc, _ = background.result("distributed")
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout)


def test_four_devices_match_one(runs):
    one, four = runs["1"], runs["4"]
    for call_one, call_four in zip(one["metrics"], four["metrics"], strict=True):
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
