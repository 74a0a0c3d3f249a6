"""PPO-clip losses: pure functions of arrays, then the composed minibatch loss."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from quadjax.ppo import normalize as obs_norm
from quadjax.ppo.config import PPOConfig
from quadjax.ppo.networks import NetworkParams, PPONetworks, gaussian_entropy, gaussian_log_prob


@struct.dataclass
class Minibatch:
    """Flat training samples, ``N`` transitions.

    Attributes:
      obs: ``[N, obs_dim]`` raw observations acted on.
      raw_action: ``[N, action_dim]`` unclipped sampled actions.
      log_prob: ``[N]`` their log-probability under the behaviour policy.
      advantage: ``[N]`` GAE advantages.
      target: ``[N]`` value targets (advantage + behaviour value).
    """

    obs: jax.Array
    raw_action: jax.Array
    log_prob: jax.Array
    advantage: jax.Array
    target: jax.Array


@struct.dataclass
class LossMetrics:
    """Scalars of one minibatch loss (means over the minibatch)."""

    total_loss: jax.Array
    policy_loss: jax.Array
    value_loss: jax.Array
    entropy: jax.Array
    kl: jax.Array
    clip_frac: jax.Array


def clipped_policy_loss(
    log_prob: jax.Array, old_log_prob: jax.Array, advantage: jax.Array, clip_eps: float
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """PPO-clip surrogate, to be minimized; all inputs ``[N]``.

    ``loss = -mean(min(r A, clip(r, 1 - eps, 1 + eps) A))``, ``r = exp(log_prob - old_log_prob)``.

    Returns:
      ``(loss, approx_kl, clip_frac)``: ``approx_kl = mean((r - 1) - log r)`` (the non-negative,
      low-variance estimator of KL(old || new)); ``clip_frac`` = fraction with ``|r - 1| > eps``.
    """
    log_ratio = log_prob - old_log_prob
    ratio = jnp.exp(log_ratio)
    unclipped = ratio * advantage
    clipped = jnp.clip(ratio, 1.0 - clip_eps, 1.0 + clip_eps) * advantage
    loss = -jnp.mean(jnp.minimum(unclipped, clipped))
    approx_kl = jnp.mean((ratio - 1.0) - log_ratio)
    clip_frac = jnp.mean((jnp.abs(ratio - 1.0) > clip_eps).astype(jnp.float32))
    return loss, jax.lax.stop_gradient(approx_kl), jax.lax.stop_gradient(clip_frac)


def value_loss(values: jax.Array, targets: jax.Array) -> jax.Array:
    """``0.5 * mean((V - target)^2)``; inputs ``[N]``."""
    return 0.5 * jnp.mean((values - targets) ** 2)


def standardize(x: jax.Array, eps: float = 1e-8) -> jax.Array:
    """``(x - mean) / (std + eps)`` over all elements."""
    return (x - x.mean()) / (x.std() + eps)


def ppo_loss(
    params: NetworkParams,
    networks: PPONetworks,
    normalizer: obs_norm.NormalizerState,
    batch: Minibatch,
    config: PPOConfig,
    progress: jax.Array | float = 0.0,
) -> tuple[jax.Array, LossMetrics]:
    """``total = policy_loss + value_coef * value_loss - entropy_coef * entropy`` on one minibatch.

    ``normalizer`` and ``progress`` (the share of the run done, for σ's bound) are the ones the
    behaviour policy used (neither changes within an iteration, so the probability ratio starts
    at exactly 1).
    """
    obs = obs_norm.normalize(normalizer, batch.obs)
    mean = networks.mean(params, obs)
    log_std = networks.log_std(params, progress)
    log_prob = gaussian_log_prob(batch.raw_action, mean, log_std)
    advantage = standardize(batch.advantage) if config.normalize_advantages else batch.advantage
    pi_loss, kl, clip_frac = clipped_policy_loss(
        log_prob, batch.log_prob, advantage, config.clip_eps
    )
    v_loss = value_loss(networks.value(params, obs), batch.target)
    entropy = gaussian_entropy(log_std)
    total = pi_loss + config.value_coef * v_loss - config.entropy_coef * entropy
    return total, LossMetrics(total, pi_loss, v_loss, entropy, kl, clip_frac)
