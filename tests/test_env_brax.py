"""Brax's own PPO trains the env through the adapter (tiny sizes: a smoke run, not learning)."""

import functools

import jax
import numpy as np
import pytest
from brax.training.agents.ppo import networks as ppo_networks
from brax.training.agents.ppo import train as ppo

from quadjax.env.brax_env import BraxSpotEnv


@pytest.mark.timeout(900)  # all compilation: 54 s idle, 220 s beside a training, > 300 s beside two
def test_brax_ppo_runs_two_iterations():
    env = BraxSpotEnv()
    assert (env.observation_size, env.action_size, env.backend) == (48, 12, "mjx")
    progress = []
    make_policy, params, metrics = ppo.train(
        environment=env,
        num_timesteps=80,  # 2 training steps of 4 envs × 2 minibatches × 5 steps
        episode_length=8,  # shorter than a rollout, so Brax's truncation and auto-reset run
        num_envs=4,
        batch_size=4,
        num_minibatches=2,
        unroll_length=5,
        num_updates_per_batch=1,
        num_evals=1,
        run_evals=False,
        use_pmap_on_reset=False,
        normalize_observations=True,
        network_factory=functools.partial(
            ppo_networks.make_ppo_networks,
            policy_hidden_layer_sizes=(16,),
            value_hidden_layer_sizes=(16,),
        ),
        seed=0,
        progress_fn=lambda step, m: progress.append((step, m)),
    )
    assert progress and progress[-1][0] >= 80
    for name in ("training/policy_loss", "training/v_loss", "training/entropy_loss"):
        assert np.isfinite(float(metrics[name])), name
    leaves = jax.tree.leaves(params)
    assert leaves and all(np.all(np.isfinite(np.asarray(x))) for x in leaves)
    policy = make_policy(params, deterministic=True)
    obs = np.zeros((1, 48), np.float32)
    action, _ = policy(obs, jax.random.PRNGKey(0))
    assert action.shape == (1, 12) and np.all(np.abs(np.asarray(action)) <= 1.0)
