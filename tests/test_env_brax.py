"""Brax's own PPO trains the env through the adapter, by the bench's Brax section
(``quadjax.bench.brax_ppo.bench_brax``) at tiny sizes: a smoke run, not learning.

The suite's bench run (tests/test_bench.py) leaves Brax out: a Brax start-up is about a minute of
compilation on the CPU, and this one covers both the adapter and the bench's section.
"""

import dataclasses
import math

import pytest

from quadjax.bench.brax_ppo import bench_brax
from quadjax.bench.measure import Geometry
from quadjax.env.brax_env import BraxSpotEnv
from quadjax.env.config import EnvConfig
from quadjax.env.spot import SpotEnv


@pytest.mark.timeout(900)  # all compilation: 54 s idle, 220 s beside a training, > 300 s beside two
def test_brax_ppo_trains_the_env_through_the_bench_section():
    # Episodes of 8 steps, shorter than Brax's 2 epochs of 5-step rollouts: its truncation and
    # auto-reset run.
    env = SpotEnv(EnvConfig(episode_length=8))
    adapter = BraxSpotEnv(env=env)
    assert (adapter.observation_size, adapter.action_size, adapter.backend) == (48, 12, "mjx")
    geo = Geometry(num_envs=4, unroll_length=5, num_minibatches=2, num_epochs=1, iterations=1)
    ppo = dataclasses.replace(geo.ppo(), actor_hidden=(16,), critic_hidden=(16,))
    row = bench_brax(env, ppo, geo.iterations)
    assert row["brax_finite"] is True  # the final parameters and losses
    for key in ("brax_env_steps_per_s", "brax_epoch_env_steps_per_s", "brax_startup_s"):
        assert math.isfinite(row[key]) and row[key] > 0, key
    assert row["brax_total_s"] > row["brax_startup_s"] and row["brax_evals"] == 0
    assert row["brax_timed_compiles"] == 0  # Brax's epochs after the first compile nothing
