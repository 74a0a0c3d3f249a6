"""Brax PPO (``brax.training.agents.ppo.train``) on the Spot env with our hyper-parameters, timed.

Used by ``quadjax.bench.cli``. The settings follow ``PPOConfig`` one to one where Brax has the knob:
B envs, unroll T, ``num_minibatches`` M with ``batch_size`` B / M sequences of T steps (so a
minibatch holds B·T/M transitions, as ours), K ``num_updates_per_batch``, the same discount,
GAE λ, clip ε, entropy / value weights, reward scale, gradient clipping, learning rate,
observation normalization, and actor / critic widths and activation with a Gaussian policy
whose log standard deviation is a state-independent parameter. What differs is Brax's own
design: its ``AutoResetWrapper`` restores each env's first state (a ``where`` over the whole
physics state every step, no re-drawn domain parameters), GAE is computed per minibatch and
minibatches are shuffled by sequence.

Timing. ``num_evals`` is set so that Brax runs ``iterations + 1`` training epochs of
``iterations_per_call`` iterations each (its ``num_training_steps_per_epoch``), ``run_evals`` is
False (no eval rollouts at all), and ``progress_fn`` records a timestamp after each epoch. The
first epoch includes Brax's compilation; the rate is taken over the later ones, so it includes
the host work Brax does between epochs. Brax's own ``training/sps`` (the jitted epoch alone) is
reported too. ``brax_finite`` says whether Brax's final parameters and losses are finite.

Compatibility. Brax 0.14.2 calls ``jax.device_put_replicated``, which jax 0.10 turned into an
error and jax 0.11 removed. ``quadjax.env.brax_env.ensure_brax_compat`` installs, only when the
attribute is missing, a stand-in with the same meaning: the value broadcast to a leading axis of
one entry per device, copied out of an identity ``pmap`` over Brax's axis name.
"""

from __future__ import annotations

import functools
import math
import time
from typing import Any

import jax
import numpy as np

from quadjax.bench.measure import compiles
from quadjax.env.brax_env import ensure_brax_compat
from quadjax.ppo.config import PPOConfig

LOSSES = ("training/policy_loss", "training/v_loss", "training/entropy_loss")
"""Brax's training losses in the metrics ``train`` returns (checked by ``brax_finite``)."""


def bench_brax(env: Any, ppo: PPOConfig, iterations: int, seed: int = 0) -> dict[str, Any]:
    """Brax PPO env-steps/s on ``env`` (a ``SpotEnv``) with ``ppo``'s geometry and settings."""
    import flax.linen as nn
    from brax.training.agents.ppo import networks as brax_networks
    from brax.training.agents.ppo import train as brax_ppo

    from quadjax.env.brax_env import BraxSpotEnv

    shimmed = ensure_brax_compat()
    B, T, M = ppo.num_envs, ppo.unroll_length, ppo.num_minibatches
    if B % M:
        raise ValueError(f"Brax needs num_envs {B} divisible by num_minibatches {M}")
    activation = {"tanh": nn.tanh, "relu": nn.relu, "elu": nn.elu}[ppo.activation]
    factory = functools.partial(
        brax_networks.make_ppo_networks,
        policy_hidden_layer_sizes=tuple(ppo.actor_hidden),
        value_hidden_layer_sizes=tuple(ppo.critic_hidden),
        activation=activation,
        distribution_type="normal",
        noise_std_type="log",
        init_noise_std=math.exp(ppo.init_log_std),
    )
    epochs = iterations + 1
    steps_per_epoch = ppo.iterations_per_call * B * T
    stamps: list[tuple[float, int, float, int]] = []

    def progress(step: int, metrics: dict[str, Any]) -> None:
        sps = float(metrics.get("training/sps", math.nan))
        stamps.append((time.perf_counter(), int(step), sps, compiles()))

    compiles()  # start counting before Brax compiles anything
    t0 = time.perf_counter()
    _, params, metrics = brax_ppo.train(
        environment=BraxSpotEnv(env=env),
        num_timesteps=epochs * steps_per_epoch,
        num_envs=B,
        episode_length=env.config.episode_length,
        action_repeat=1,
        learning_rate=ppo.learning_rate,
        entropy_cost=ppo.entropy_coef,
        discounting=ppo.gamma,
        unroll_length=T,
        batch_size=B // M,
        num_minibatches=M,
        num_updates_per_batch=ppo.num_epochs,
        normalize_observations=ppo.normalize_observations,
        reward_scaling=ppo.reward_scale,
        clipping_epsilon=ppo.clip_eps,
        gae_lambda=ppo.gae_lambda,
        max_grad_norm=ppo.max_grad_norm,
        normalize_advantage=ppo.normalize_advantages,
        vf_loss_coefficient=ppo.value_coef,
        network_factory=factory,
        seed=seed,
        num_evals=epochs + 1,
        run_evals=False,
        progress_fn=progress,
    )
    total_s = time.perf_counter() - t0
    if len(stamps) != epochs or stamps[-1][1] != epochs * steps_per_epoch:
        raise RuntimeError(
            f"Brax ran {len(stamps)} epochs / {stamps[-1][1]} steps, expected "
            f"{epochs} / {epochs * steps_per_epoch}"
        )
    timed_s = stamps[-1][0] - stamps[0][0]
    return {
        "brax_env_steps_per_s": iterations * steps_per_epoch / timed_s,
        "brax_epoch_env_steps_per_s": float(np.mean([s[2] for s in stamps[1:]])),
        "brax_timed_compiles": stamps[-1][3] - stamps[0][3],
        "brax_startup_s": stamps[0][0] - t0,
        "brax_total_s": total_s,
        "brax_evals": 0,
        "brax_shim_installed": shimmed,
        "brax_finite": _finite(params, metrics),
    }


def _finite(params: Any, metrics: dict[str, Any]) -> bool:
    """Brax's final parameters and training losses all finite (as ``trainer_finite`` for ours)."""
    values = [*jax.tree.leaves(params), *(metrics[k] for k in LOSSES)]
    return all(bool(np.all(np.isfinite(np.asarray(x)))) for x in values)
