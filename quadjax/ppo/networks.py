"""Actor and critic MLPs and the one policy function shared by training, eval and checkpoints.

Paper network (defaults): actor 48-200-100-12 and critic 48-200-100-1 with tanh hidden layers.

Actions. The actor outputs the mean ``mu`` of a diagonal Gaussian whose standard deviation is a
learned, state-independent vector: σ = exp(θ) (the default), or bounded, σ = σ_min + (σ_max −
σ_min)·sigmoid(θ) (``PPOConfig.std_max`` > 0); θ is stored as ``NetworkParams.log_std`` either way
and ``PPONetworks.log_std(params)`` gives log σ. Training samples the *raw* action ``u ~ N(mu,
sigma)`` and keeps its log-probability; the env receives ``clip(u, -1, 1)`` (clipping, not
squashing, so the log-probability stays that of the plain Gaussian, as in PureJaxRL and CleanRL).
The deterministic policy (eval, export) returns ``clip(mu, -1, 1)``. The env may clip again; it
never sees more than ``[-1, 1]`` from here.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp
from flax import struct

from quadjax.ppo import normalize as obs_norm
from quadjax.ppo.config import PPOConfig

_ACTIVATIONS = {"tanh": nn.tanh, "relu": nn.relu, "elu": nn.elu}


class MLP(nn.Module):
    """Dense layers with orthogonal init; ``hidden`` widths then a linear ``out`` layer."""

    hidden: Sequence[int]
    out: int
    activation: str = "tanh"
    out_scale: float = 1.0

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        act = _ACTIVATIONS[self.activation]
        for width in self.hidden:
            x = act(nn.Dense(width, kernel_init=nn.initializers.orthogonal(math.sqrt(2.0)))(x))
        return nn.Dense(self.out, kernel_init=nn.initializers.orthogonal(self.out_scale))(x)


@struct.dataclass
class NetworkParams:
    """Parameters of both networks.

    Attributes:
      actor: flax params of the mean network ``[obs_dim] -> [action_dim]``.
      log_std: ``[action_dim]`` θ: log σ of the Gaussian policy, or σ's pre-sigmoid parameter
        when σ is bounded (``PPONetworks.log_std`` maps it).
      critic: flax params of the value network ``[obs_dim] -> []``.
    """

    actor: dict
    log_std: jax.Array
    critic: dict


@struct.dataclass
class PolicyExtras:
    """What training keeps of a sampled action.

    Attributes:
      raw_action: ``[..., action_dim]`` the unclipped Gaussian sample.
      log_prob: ``[...]`` its log-probability under the policy.
    """

    raw_action: jax.Array
    log_prob: jax.Array


Policy = Callable[[jax.Array, jax.Array | None], tuple[jax.Array, PolicyExtras]]


def gaussian_log_prob(x: jax.Array, mean: jax.Array, log_std: jax.Array) -> jax.Array:
    """Log-density of a diagonal Gaussian, summed over the last axis: ``[..., d] -> [...]``."""
    z = (x - mean) * jnp.exp(-log_std)
    return jnp.sum(-0.5 * z**2 - log_std - 0.5 * math.log(2.0 * math.pi), axis=-1)


def gaussian_entropy(log_std: jax.Array) -> jax.Array:
    """Entropy of a diagonal Gaussian (nats), summed over the last axis: ``[d] -> []``."""
    return jnp.sum(log_std + 0.5 * math.log(2.0 * math.pi * math.e), axis=-1)


@dataclasses.dataclass(frozen=True)
class PPONetworks:
    """The static part of the networks (module definitions and sizes); parameters live apart."""

    obs_dim: int
    action_dim: int
    actor: MLP
    critic: MLP
    init_log_std: float = 0.0
    std_min: float = 0.0
    std_max: float = 0.0
    """0: σ = exp(θ); > 0: σ = std_min + (bound − std_min) · sigmoid(θ), bound = ``std_max``."""
    std_max_final: float = 0.0
    """> 0: the bound falls linearly from ``std_max`` (progress 0) to this (progress 1)."""

    def init(self, key: jax.Array) -> NetworkParams:
        """Fresh parameters (σ = exp(init_log_std) either way); ``key`` is consumed."""
        actor_key, critic_key = jax.random.split(key)
        dummy = jnp.zeros((1, self.obs_dim), jnp.float32)
        theta = self.init_log_std
        if self.std_max:  # sigmoid(θ) = (σ0 − σmin) / (σmax − σmin)
            p = (math.exp(self.init_log_std) - self.std_min) / (self.std_max - self.std_min)
            theta = math.log(p / (1.0 - p))
        return NetworkParams(
            actor=self.actor.init(actor_key, dummy),
            log_std=jnp.full((self.action_dim,), theta, jnp.float32),
            critic=self.critic.init(critic_key, dummy),
        )

    def log_std(self, params: NetworkParams, progress: jax.Array | float = 0.0) -> jax.Array:
        """``[action_dim]`` log σ of the policy; ``progress`` ∈ [0, 1] is the share of the run
        done (it moves σ's upper bound only with ``std_max_final``)."""
        if not self.std_max:
            return params.log_std
        bound = self.std_max
        if self.std_max_final:
            share = jnp.clip(progress, 0.0, 1.0)
            bound = self.std_max + (self.std_max_final - self.std_max) * share
        span = bound - self.std_min
        return jnp.log(self.std_min + span * jax.nn.sigmoid(params.log_std))

    def mean(self, params: NetworkParams, obs: jax.Array) -> jax.Array:
        """``[..., obs_dim]`` normalized obs -> ``[..., action_dim]`` action mean."""
        return self.actor.apply(params.actor, obs)

    def value(self, params: NetworkParams, obs: jax.Array) -> jax.Array:
        """``[..., obs_dim]`` normalized obs -> ``[...]`` state value."""
        return self.critic.apply(params.critic, obs)[..., 0]


def make_networks(obs_dim: int, action_dim: int, config: PPOConfig) -> PPONetworks:
    """Networks sized by ``config`` (hidden widths, activation, initial log-std)."""
    return PPONetworks(
        obs_dim=obs_dim,
        action_dim=action_dim,
        actor=MLP(tuple(config.actor_hidden), action_dim, config.activation, out_scale=0.01),
        critic=MLP(tuple(config.critic_hidden), 1, config.activation, out_scale=1.0),
        init_log_std=config.init_log_std,
        std_min=config.std_min,
        std_max=config.std_max,
        std_max_final=config.std_max_final,
    )


def make_policy(
    networks: PPONetworks,
    params: NetworkParams,
    normalizer: obs_norm.NormalizerState,
    deterministic: bool = False,
    progress: jax.Array | float = 0.0,
) -> Policy:
    """``policy(obs [..., obs_dim], key) -> (action in [-1, 1], PolicyExtras)``.

    Raw observations go in (normalization is part of the policy). ``key`` may be None when
    ``deterministic``; then the action is ``clip(mean)`` and the extras hold the mean and its
    log-probability. ``progress``: the share of the run done (``PPONetworks.log_std``).
    """

    def policy(obs: jax.Array, key: jax.Array | None = None) -> tuple[jax.Array, PolicyExtras]:
        mean = networks.mean(params, obs_norm.normalize(normalizer, obs))
        log_std = networks.log_std(params, progress)
        if deterministic:
            raw = mean
        else:
            raw = mean + jnp.exp(log_std) * jax.random.normal(key, mean.shape, mean.dtype)
        extras = PolicyExtras(raw, gaussian_log_prob(raw, mean, log_std))
        return jnp.clip(raw, -1.0, 1.0), extras

    return policy
