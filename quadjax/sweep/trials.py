"""Trials as compiled programs: training with the searched values as arguments, and the final eval.

The trainer (``quadjax.ppo.train.make_train``) bakes its config into the program as constants, so a
trial per program would compile once per trial. Here the ``TRACED`` fields (learning rate, gamma,
lambda, clip epsilon, entropy weight) enter as arrays instead: ``make_train`` is called inside the
traced function with those fields set to tracers, so every trial with the same structure (minibatch
size, optimizer, sizes) reuses one executable, and ``G`` such trials run as one ``vmap``ped program
(leading trial axis ``G`` on every state leaf, before the seed axis ``K``). Numerically a lane is
the trainer itself; ``tests/test_sweep.py`` checks it against ``make_train`` with a concrete config.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from typing import Any, Literal

import jax
import jax.numpy as jnp
import numpy as np

from quadjax.config import LoopConfig, RunConfig
from quadjax.ppo.config import PPOConfig
from quadjax.ppo.networks import PPONetworks, make_networks, make_policy
from quadjax.ppo.train import make_train
from quadjax.sweep.space import TRACED, ObjectiveConfig, summarize
from quadjax.train import make_env


@dataclasses.dataclass(frozen=True)
class _TracedPPOConfig(PPOConfig):
    """A ``PPOConfig`` whose ``TRACED`` fields may be tracers. Its concrete counterpart is
    validated before it is built (``run_group``), so the checks, which branch on values, are
    skipped here."""

    def validate(self) -> None:
        return None


def structure_of(config: RunConfig) -> RunConfig:
    """``config`` with the ``TRACED`` fields reset to the defaults: the key of its program."""
    default = PPOConfig()
    return dataclasses.replace(
        config, ppo=dataclasses.replace(config.ppo, **{n: getattr(default, n) for n in TRACED})
    )


def eval_config(config: RunConfig) -> RunConfig:
    """The evaluation's env: nominal physics and noise-free sensors (as ``quadjax.eval``)."""
    randomize = dataclasses.replace(config.env.randomize, enabled=False)
    return dataclasses.replace(config, env=dataclasses.replace(config.env, randomize=randomize))


# ---------------------------------------------------------------------------------------- EVAL


def evaluate_policy(
    env: Any, networks: PPONetworks, params: Any, normalizer: Any, key: jax.Array,
    objective: ObjectiveConfig,
) -> dict[str, jax.Array]:  # fmt: skip
    """Deterministic rollout of ``objective.eval_envs`` envs for ``eval_steps`` steps.

    Returns per-episode ``[N]`` arrays: ``return_per_step`` (rewards up to and including the first
    fall, divided by ``eval_steps``), ``cog_osc_in`` (std of ``cog_dev_in`` over alive steps at
    index >= ``settle_steps``; 0 if none), ``cog_dev_in`` and ``forward_velocity`` (means over
    alive steps), ``fell`` (0/1). A time-limit truncation auto-resets and the episode goes on.
    """
    policy = make_policy(networks, params, normalizer, deterministic=True)
    N, T = objective.eval_envs, objective.eval_steps

    def step(carry, _):
        state, alive = carry
        action, _ = policy(state.obs)
        nxt = jax.vmap(env.step)(state, action)
        out = (nxt.reward, nxt.metrics["cog_dev_in"], nxt.metrics["forward_velocity"], alive)
        return (nxt, alive * (1.0 - nxt.terminated)), out

    state = jax.vmap(env.reset)(jax.random.split(key, N))
    (_, alive_end), (reward, cog, vel, alive) = jax.lax.scan(
        step, (state, jnp.ones((N,), jnp.float32)), None, length=T
    )
    n_alive = jnp.maximum(alive.sum(0), 1.0)
    settled = alive * (jnp.arange(T) >= objective.settle_steps)[:, None]
    n_settled = settled.sum(0)
    safe = jnp.maximum(n_settled, 1.0)
    cog_mean = (cog * settled).sum(0) / safe
    cog_var = (jnp.square(cog - cog_mean) * settled).sum(0) / safe
    return {
        "return_per_step": (reward * alive).sum(0) / T,
        "cog_osc_in": jnp.where(n_settled > 0, jnp.sqrt(cog_var), 0.0),
        "cog_dev_in": (cog * alive).sum(0) / n_alive,
        "forward_velocity": (vel * alive).sum(0) / n_alive,
        "fell": 1.0 - alive_end,
    }


# ---------------------------------------------------------------------------------------- PROGRAMS


@dataclasses.dataclass(frozen=True)
class Programs:
    """The jitted programs of one structure; ``hp`` is ``{name: [G]}`` for the ``TRACED`` names.

    Attributes:
      init: ``init(hp, key) -> state`` (leaves ``[G, K, ...]``; every trial starts from ``key``).
      iteration: ``iteration(hp, state) -> (state, metrics [G, iterations_per_call, K])``.
      evaluate: ``evaluate(state) -> {figure: [G, K, N]}`` (``evaluate_policy`` per trial, seed).
    """

    init: Callable[[dict[str, jax.Array], jax.Array], Any]
    iteration: Callable[[dict[str, jax.Array], Any], tuple[Any, dict[str, jax.Array]]]
    evaluate: Callable[[Any], dict[str, jax.Array]]


NETWORK_FIELDS = (
    "actor_hidden", "critic_hidden", "activation", "init_log_std", "std_min", "std_max",
)  # fmt: skip
"""The ``PPOConfig`` fields the evaluation depends on (through the networks)."""


@functools.lru_cache(maxsize=4)
def _evaluator(config: RunConfig, objective: ObjectiveConfig) -> Callable[[Any, Any], Any]:
    """``evaluate(params, normalizer) -> {figure: [G, K, N]}``, shared by every structure with the
    same env and networks (``config`` holds only what it depends on)."""
    env = make_env(eval_config(config))
    networks = make_networks(env.observation_size, env.action_size, config.ppo)
    key = jax.random.PRNGKey(objective.eval_seed)
    one = lambda p, n: evaluate_policy(env, networks, p, n, key, objective)
    return jax.jit(jax.vmap(jax.vmap(one)))


@functools.lru_cache(maxsize=16)
def programs(structure: RunConfig, objective: ObjectiveConfig) -> Programs:
    """Build (and memoize per process, so resumed or repeated sweeps reuse the executables) the
    programs of ``structure`` (a config from ``structure_of``)."""
    env = make_env(structure)
    base = _TracedPPOConfig(**{f.name: getattr(structure.ppo, f.name)
                               for f in dataclasses.fields(PPOConfig)})  # fmt: skip
    num_seeds = structure.loop.num_seeds

    def build(hp: dict[str, jax.Array]):
        return make_train(env, dataclasses.replace(base, **hp), num_seeds=num_seeds)

    nets = PPOConfig(**{n: getattr(structure.ppo, n) for n in NETWORK_FIELDS})
    evaluate = _evaluator(dataclasses.replace(structure, ppo=nets, loop=LoopConfig()), objective)
    return Programs(
        init=jax.jit(jax.vmap(lambda hp, key: build(hp).init(key), (0, None))),
        iteration=jax.jit(jax.vmap(lambda hp, s: build(hp).iteration_fn(s)), donate_argnums=1),
        evaluate=lambda state: evaluate(state.params, state.normalizer),
    )


# ---------------------------------------------------------------------------------------- RUN


@dataclasses.dataclass(frozen=True)
class TrialResult:
    """How one trial of a group ended.

    Attributes:
      status: ``complete``; ``pruned`` (``report`` asked to stop); ``non_finite`` (a NaN/inf loss
        or parameter).
      iterations: training iterations done.
      figures: ``space.summarize`` output (complete trials only).
    """

    status: Literal["complete", "pruned", "non_finite"]
    iterations: int
    figures: dict[str, float]


Report = Callable[[int, int, float], bool]
"""``report(lane, iteration, value) -> stop``: the intermediate value of lane ``lane`` after
``iteration`` (1-based); returning True stops that lane (pruned)."""


def run_group(
    configs: list[RunConfig], objective: ObjectiveConfig, report: Report
) -> list[TrialResult]:
    """Train and evaluate trials that share a structure, as one vmapped program.

    The intermediate value is the iteration's mean training reward per step (seed mean). Lanes
    that stop keep computing (they are lanes of one program) until every lane stops or training
    ends; stopped lanes are not evaluated.
    """
    structure = structure_of(configs[0])
    for config in configs:
        config.ppo.validate()
        if structure_of(config) != structure:
            raise ValueError("run_group: the trials of a group must share their structure")
    progs = programs(structure, objective)
    hp = {n: jnp.asarray([getattr(c.ppo, n) for c in configs], jnp.float32) for n in TRACED}
    state = progs.init(hp, jax.random.PRNGKey(structure.loop.seed))
    G, ppo = len(configs), structure.ppo
    status: list[str | None] = [None] * G
    iterations = [0] * G
    done = 0
    for _ in range(ppo.num_calls):
        state, metrics = progs.iteration(hp, state)
        metrics = jax.device_get(metrics)
        for i in range(ppo.iterations_per_call):
            done += 1
            for g in range(G):
                if status[g] is not None:
                    continue
                iterations[g] = done
                if np.min(metrics["finite"][g, i]) < 1.0:
                    status[g] = "non_finite"
                elif report(g, done, float(np.mean(metrics["reward_mean"][g, i]))):
                    status[g] = "pruned"
        if all(s is not None for s in status):
            break
    figures: list[dict[str, float]] = [{} for _ in range(G)]
    if any(s is None for s in status):
        episodes = jax.device_get(progs.evaluate(state))
        for g in range(G):
            if status[g] is None:
                figures[g] = summarize({k: v[g] for k, v in episodes.items()}, objective)
    return [TrialResult(s or "complete", n, f) for s, n, f in zip(status, iterations, figures,
                                                                   strict=True)]  # fmt: skip
