"""The jitted PPO iteration: rollout -> GAE -> K epochs x M minibatches, one XLA program.

``make_train(env, config)`` works with any env that follows the contract in docs/architecture.md
(``reset(key)``, ``step(state, action)`` with auto-reset, ``obs``/``next_obs``/``reward``/
``terminated``/``truncated``/``metrics`` on the state). The caller keeps the loop:

    trainer = make_train(env, config)
    state = trainer.init(jax.random.PRNGKey(0))
    for _ in range(config.num_calls):
        state, metrics = trainer.iteration(state)   # metrics: [iterations_per_call, (seeds)]

Batch layout. Every array of the env batch keeps the env axis ``B`` (leading in
``TrainState.env_state``, second after time in a rollout), so a later data-parallel version can
shard that axis over a ``jax.sharding`` mesh: the rollout is embarrassingly parallel over it and
the loss is a mean over transitions, so under ``jit`` with a sharded env axis the gradient is the
cross-device mean (quadjax/ppo/distributed.py does this).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import optax
from flax import struct

from quadjax.ppo import normalize as obs_norm
from quadjax.ppo.config import PPOConfig
from quadjax.ppo.gae import compute_gae
from quadjax.ppo.losses import Minibatch, ppo_loss
from quadjax.ppo.networks import NetworkParams, PPONetworks, make_networks, make_policy

# ---------------------------------------------------------------------------------------- STATE


@struct.dataclass
class EpisodeStats:
    """Running episode bookkeeping for the ``B`` envs of one seed.

    Attributes:
      running_return: ``[B]`` undiscounted return of each env's current episode so far.
      running_length: ``[B]`` steps of each env's current episode so far.
      last_return: ``[]`` mean return of the episodes that ended in the latest iteration that had
        any (0 before the first one ends).
      last_length: ``[]`` their mean length (steps).
    """

    running_return: jax.Array
    running_length: jax.Array
    last_return: jax.Array
    last_length: jax.Array


@struct.dataclass
class TrainState:
    """Everything one seed's training carries between iterations (all of it is checkpointed).

    Attributes:
      params: network parameters.
      opt_state: optax state.
      normalizer: running observation statistics.
      env_state: batched env state, leading axis ``B``.
      key: PRNG key (raw uint32 ``[2]``) for the next iteration.
      iteration: ``[]`` int32 iterations done.
      env_steps: ``[]`` int32 environment steps done (this seed).
      episodes: episode bookkeeping.
    """

    params: NetworkParams
    opt_state: Any
    normalizer: obs_norm.NormalizerState
    env_state: Any
    key: jax.Array
    iteration: jax.Array
    env_steps: jax.Array
    episodes: EpisodeStats


@struct.dataclass
class Transition:
    """One rollout step, time-major once stacked: every field gets a leading ``[T, B]``."""

    obs: jax.Array
    next_obs: jax.Array
    raw_action: jax.Array
    log_prob: jax.Array
    reward: jax.Array
    terminated: jax.Array
    truncated: jax.Array
    metrics: dict[str, jax.Array]


# ---------------------------------------------------------------------------------------- PIECES


def make_optimizer(config: PPOConfig) -> tuple[optax.GradientTransformation, optax.Schedule]:
    """Adam (eps 1e-5) or SGD, optional global-norm clipping, constant or linear-decay schedule."""
    if config.lr_schedule == "linear":
        schedule = optax.linear_schedule(config.learning_rate, 0.0, config.num_updates)
    else:
        schedule = optax.constant_schedule(config.learning_rate)
    if config.optimizer == "adam":
        opt = optax.adam(schedule, eps=1e-5)
    else:
        opt = optax.sgd(schedule, momentum=config.sgd_momentum or None)
    if config.max_grad_norm is not None:
        opt = optax.chain(optax.clip_by_global_norm(config.max_grad_norm), opt)
    return opt, schedule


def update_episode_stats(
    stats: EpisodeStats, rewards: jax.Array, dones: jax.Array
) -> tuple[EpisodeStats, jax.Array]:
    """Fold a rollout's ``rewards, dones: [T, B]`` into ``stats``; also return episodes ended."""

    def step(carry, xs):
        ret, length, ended_sum, ended_len, ended = carry
        reward, done = xs
        ret, length = ret + reward, length + 1.0
        carry = (
            ret * (1.0 - done),
            length * (1.0 - done),
            ended_sum + jnp.sum(ret * done),
            ended_len + jnp.sum(length * done),
            ended + jnp.sum(done),
        )
        return carry, None

    zero = jnp.zeros((), jnp.float32)
    init = (stats.running_return, stats.running_length, zero, zero, zero)
    (ret, length, ended_sum, ended_len, ended), _ = jax.lax.scan(step, init, (rewards, dones))
    any_ended = ended > 0
    safe = jnp.maximum(ended, 1.0)
    new = EpisodeStats(
        running_return=ret,
        running_length=length,
        last_return=jnp.where(any_ended, ended_sum / safe, stats.last_return),
        last_length=jnp.where(any_ended, ended_len / safe, stats.last_length),
    )
    return new, ended


def explained_variance(values: jax.Array, targets: jax.Array) -> jax.Array:
    """``1 - Var(target - V) / Var(target)``; 1 is perfect, 0 is no better than a constant."""
    var = jnp.var(targets)
    return jnp.where(var > 0, 1.0 - jnp.var(targets - values) / var, 0.0)


def global_norm(tree: Any) -> jax.Array:
    """``[]`` L2 norm over all leaves of ``tree``."""
    return jnp.sqrt(sum(jnp.sum(jnp.square(x)) for x in jax.tree.leaves(tree)))


def all_finite(tree: Any) -> jax.Array:
    """``[]`` bool: every floating leaf of ``tree`` is finite."""
    leaves = [x for x in jax.tree.leaves(tree) if jnp.issubdtype(x.dtype, jnp.floating)]
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in leaves]))


# ---------------------------------------------------------------------------------------- TRAINER


@dataclasses.dataclass(frozen=True)
class Trainer:
    """What ``make_train`` returns.

    Attributes:
      config: the PPO config.
      networks: static network definitions (for ``make_policy``).
      num_seeds: None for one unbatched agent; K for a leading seed axis on every state leaf.
      init: ``init(key) -> TrainState`` (jitted); with K seeds, seed i uses ``fold_in(key, i)``.
      iteration: ``iteration(state) -> (state, metrics)`` (jitted, donates ``state``): runs
        ``config.iterations_per_call`` iterations; each metric is ``[iterations_per_call]`` or
        ``[iterations_per_call, K]``.
      iteration_fn: the same function before ``jit`` (for AOT compilation and timing).
    """

    config: PPOConfig
    networks: PPONetworks
    num_seeds: int | None
    init: Callable[[jax.Array], TrainState]
    iteration: Callable[[TrainState], tuple[TrainState, dict[str, jax.Array]]]
    iteration_fn: Callable[[TrainState], tuple[TrainState, dict[str, jax.Array]]]


def make_train(
    env: Any,
    config: PPOConfig,
    num_seeds: int | None = None,
    shard_batch: Callable[[Any, int], Any] | None = None,
) -> Trainer:
    """Build the jitted ``init`` and ``iteration`` for ``env`` (see module docstring).

    ``shard_batch(tree, axis)`` (optional) places every leaf of ``tree`` split along ``axis`` (of
    one seed's arrays) over devices; it is applied to the stacked minibatches ``[M, mb, ...]`` so
    that each device computes the gradient of its share of every minibatch
    (quadjax/ppo/distributed.py). It does not change the values computed.
    """
    config.validate()
    networks = make_networks(env.observation_size, env.action_size, config)
    optimizer, schedule = make_optimizer(config)
    B, T = config.num_envs, config.unroll_length
    M, K = config.num_minibatches, config.num_epochs

    def init_one(key: jax.Array) -> TrainState:
        param_key, env_key, key = jax.random.split(key, 3)
        params = networks.init(param_key)
        zeros = jnp.zeros((B,), jnp.float32)
        return TrainState(
            params=params,
            opt_state=optimizer.init(params),
            normalizer=obs_norm.init(env.observation_size),
            env_state=jax.vmap(env.reset)(jax.random.split(env_key, B)),
            key=key,
            iteration=jnp.zeros((), jnp.int32),
            env_steps=jnp.zeros((), jnp.int32),
            episodes=EpisodeStats(zeros, zeros, jnp.zeros(()), jnp.zeros(())),
        )

    # ROLLOUT -------------------------------------------------------------------------------
    # Optional env hook: draw each env's next episode start ahead (SpotEnv, reset_mode="cached").
    refresh_start = getattr(env, "refresh_start", None)

    def rollout(state: TrainState, key: jax.Array, progress: jax.Array) -> tuple[Any, Transition]:
        policy = make_policy(networks, state.params, state.normalizer, progress=progress)
        env_state = state.env_state
        if refresh_start is not None:
            env_state = jax.vmap(refresh_start)(env_state)

        def env_step(env_state, step_key):
            action, extras = policy(env_state.obs, step_key)
            nxt = jax.vmap(env.step)(env_state, action)
            transition = Transition(
                obs=env_state.obs,
                next_obs=nxt.next_obs,
                raw_action=extras.raw_action,
                log_prob=extras.log_prob,
                reward=nxt.reward,
                terminated=nxt.terminated,
                truncated=nxt.truncated,
                metrics=dict(nxt.metrics),
            )
            return nxt, transition

        return jax.lax.scan(env_step, env_state, jax.random.split(key, T))

    # UPDATE --------------------------------------------------------------------------------
    def sgd_step(carry, batch: Minibatch, normalizer, progress):
        params, opt_state = carry
        grad_fn = jax.value_and_grad(ppo_loss, has_aux=True)
        (_, loss_metrics), grads = grad_fn(params, networks, normalizer, batch, config, progress)
        updates, opt_state = optimizer.update(grads, opt_state, params)
        params = optax.apply_updates(params, updates)
        return (params, opt_state), (loss_metrics, global_norm(grads))

    def epoch(carry, key, data: Minibatch, normalizer, progress):
        perm = jax.random.permutation(key, B * T)
        shuffled = jax.tree.map(lambda x: x[perm].reshape(M, -1, *x.shape[1:]), data)
        if shard_batch is not None:
            shuffled = shard_batch(shuffled, 1)
        return jax.lax.scan(lambda c, mb: sgd_step(c, mb, normalizer, progress), carry, shuffled)

    # ITERATION -----------------------------------------------------------------------------
    def iterate_one(state: TrainState) -> tuple[TrainState, dict[str, jax.Array]]:
        key, rollout_key, epoch_key = jax.random.split(state.key, 3)
        # The share of the run done before this iteration (moves σ's bound, ``std_max_final``);
        # the rollout, the loss and the logged σ use the same one.
        progress = state.iteration / jnp.float32(max(config.num_iterations - 1, 1))
        env_state, traj = rollout(state, rollout_key, progress)

        norm = state.normalizer
        values = networks.value(state.params, obs_norm.normalize(norm, traj.obs))
        next_values = networks.value(state.params, obs_norm.normalize(norm, traj.next_obs))
        advantages, targets = compute_gae(
            traj.reward * config.reward_scale, values, next_values,
            traj.terminated, traj.truncated, config.gamma, config.gae_lambda,
        )  # fmt: skip

        flat = lambda x: x.reshape(B * T, *x.shape[2:])
        data = Minibatch(
            obs=flat(traj.obs),
            raw_action=flat(traj.raw_action),
            log_prob=flat(traj.log_prob),
            advantage=flat(advantages),
            target=flat(targets),
        )
        (params, opt_state), (loss_metrics, grad_norms) = jax.lax.scan(
            lambda c, k: epoch(c, k, data, norm, progress),
            (state.params, state.opt_state),
            jax.random.split(epoch_key, K),
        )
        if config.normalize_observations:
            norm = obs_norm.update(norm, traj.obs)

        dones = jnp.maximum(traj.terminated, traj.truncated)
        episodes, ended = update_episode_stats(state.episodes, traj.reward, dones)
        new_state = TrainState(
            params=params,
            opt_state=opt_state,
            normalizer=norm,
            env_state=env_state,
            key=key,
            iteration=state.iteration + 1,
            env_steps=state.env_steps + B * T,
            episodes=episodes,
        )
        losses = jax.tree.map(jnp.mean, loss_metrics)
        log_std = networks.log_std(params, progress)
        metrics = {
            "reward_mean": traj.reward.mean(),
            "episode_return": episodes.last_return,
            "episode_length": episodes.last_length,
            "episodes": ended,
            "termination_rate": traj.terminated.mean(),
            **{name: v.mean() for name, v in traj.metrics.items()},
            "total_loss": losses.total_loss,
            "policy_loss": losses.policy_loss,
            "value_loss": losses.value_loss,
            "entropy": losses.entropy,
            "kl": losses.kl,
            "clip_frac": losses.clip_frac,
            "explained_var": explained_variance(values, targets),
            "grad_norm": grad_norms.mean(),
            "learning_rate": schedule(state.iteration * K * M),
            "action_std": jnp.exp(log_std).mean(),
            "log_std": log_std.mean(),
            "action_clip_frac": (jnp.abs(traj.raw_action) > 1.0).mean(),
            "finite": (all_finite(losses) & all_finite(params)).astype(jnp.float32),
        }
        return new_state, metrics

    if num_seeds is None:
        init, step = init_one, iterate_one
    else:
        seeds = jnp.arange(num_seeds)
        init = lambda key: jax.vmap(init_one)(jax.vmap(jax.random.fold_in, (None, 0))(key, seeds))
        step = jax.vmap(iterate_one)

    def iteration_fn(state: TrainState) -> tuple[TrainState, dict[str, jax.Array]]:
        return jax.lax.scan(lambda s, _: step(s), state, None, length=config.iterations_per_call)

    return Trainer(
        config=config,
        networks=networks,
        num_seeds=num_seeds,
        init=jax.jit(init),
        iteration=jax.jit(iteration_fn, donate_argnums=0),
        iteration_fn=iteration_fn,
    )
