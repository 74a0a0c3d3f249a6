"""Data-parallel PPO over the devices of one or several hosts, on JAX's own runtime.

One ``jax.sharding.Mesh`` with a single axis ``data``. The env axis ``B`` of the training state
(env states, with their randomized parameters, and the per-env episode counters) is split along
it; everything else (params, optimizer, normalizer, key, counters) is replicated. The iteration is
the single-device program of ``quadjax.ppo.train`` under ``jit`` with these shardings, plus one
sharding constraint that splits every stacked minibatch ``[M, mb, ...]`` along its row axis.

Why ``jit`` with sharding annotations and not ``shard_map`` with ``pmean``: the program keeps the
single-device semantics exactly, and XLA inserts the all-reduce for every cross-device reduction
it contains: the gradient (a mean over the minibatch), the per-minibatch advantage
standardization, the observation normalizer's batch mean and variance, and every metric. A
``shard_map`` version would need a ``pmean`` by hand in each of those places (the loss, the
normalizer, the metrics) and would shuffle minibatches per device, so 1 and N devices would no
longer run the same algorithm. The price is one gather of the rollout batch per epoch (the global
shuffle draws rows from every device), small next to the env steps on an accelerator.

Results on N devices equal those on one device up to the order of float32 sums (per-device partial
sums, then an all-reduce), see tests/test_distributed.py. One device builds no mesh at all: the
trainer is exactly ``make_train``'s.

Several processes (hosts): once ``jax.distributed`` has started (``quadjax.hosts.initialize``,
before anything else touches JAX), ``jax.devices()`` lists the devices of every process and the mesh
spans them all; every process runs the same program on its own devices. ``gather`` brings the state
whole onto every process's host (for a checkpoint that process 0 writes alone) and ``place`` lays a
restored one out again (docs/distributed.md).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from quadjax.ppo.config import PPOConfig
from quadjax.ppo.train import Trainer, TrainState, make_train

DATA_AXIS = "data"
"""Name of the mesh axis the env batch and the minibatches are split along."""


# ---------------------------------------------------------------------------------------- MESH


def select_devices(devices: int) -> list[jax.Device]:
    """The first ``devices`` of ``jax.devices()`` (all of them for 0); ``ValueError`` if too few,
    or, in a run of several processes, if not all (each process computes on its own devices)."""
    available = jax.devices()
    if devices < 0:
        raise ValueError(f"devices must be >= 0 (0: all), got {devices}")
    processes = jax.process_count()
    if processes > 1 and devices not in (0, len(available)):
        raise ValueError(
            f"a run of {processes} processes uses the devices of all of them: pass --devices 0 "
            f"(all {len(available)}), not {devices}"
        )
    if devices > len(available):
        raise ValueError(
            f"asked for {devices} devices, only {len(available)} available "
            f"({available[0].platform}); on CPU, "
            "XLA_FLAGS=--xla_force_host_platform_device_count=N makes N"
        )
    return available[: devices or len(available)]


def check_divisible(config: PPOConfig, num_devices: int) -> None:
    """``ValueError`` unless num_envs and minibatch_size split evenly over ``num_devices``."""
    for name in ("num_envs", "minibatch_size"):
        value = getattr(config, name)
        if value % num_devices:
            raise ValueError(
                f"{name} {value} does not divide by the {num_devices} devices of the data axis; "
                f"choose a multiple of {num_devices}"
            )


def make_mesh(devices: list[jax.Device]) -> Mesh:
    """A 1-D mesh ``(data,)`` over ``devices``."""
    return Mesh(np.asarray(devices), (DATA_AXIS,))


def batch_sharder(mesh: Mesh) -> Callable[[Any, int], Any]:
    """``shard(tree, axis)``: constrain every leaf of ``tree`` to be split along ``axis``."""

    def shard(tree: Any, axis: int) -> Any:
        spec = PartitionSpec(*([None] * axis), DATA_AXIS)
        sharding = NamedSharding(mesh, spec)
        return jax.tree.map(lambda x: jax.lax.with_sharding_constraint(x, sharding), tree)

    return shard


def state_sharding(abstract: TrainState, mesh: Mesh, num_seeds: int | None) -> TrainState:
    """Per-leaf ``NamedSharding`` of a ``TrainState`` (shapes only needed).

    The env axis is leaf axis 0 of ``env_state`` and of the per-env episode counters (axis 1 under
    a leading seed axis); every other leaf is replicated.
    """
    axis = 0 if num_seeds is None else 1
    split = NamedSharding(mesh, PartitionSpec(*([None] * axis), DATA_AXIS))
    replicated = NamedSharding(mesh, PartitionSpec())
    tree = jax.tree.map(lambda _: replicated, abstract)
    return tree.replace(
        env_state=jax.tree.map(lambda _: split, abstract.env_state),
        episodes=tree.episodes.replace(running_return=split, running_length=split),
    )


# ---------------------------------------------------------------------------------------- TRAINER


@dataclasses.dataclass(frozen=True)
class ParallelTrainer(Trainer):
    """A ``Trainer`` whose ``init`` and ``iteration`` run over ``mesh``.

    Attributes:
      mesh: the ``(data,)`` mesh, or None on one device (then this is ``make_train``'s trainer).
      sharding: per-leaf ``NamedSharding`` of the ``TrainState`` (None on one device).
    """

    mesh: Mesh | None = None
    sharding: Any = None

    @property
    def num_devices(self) -> int:
        """Devices of the data axis."""
        return 1 if self.mesh is None else self.mesh.size

    def place(self, state: TrainState) -> TrainState:
        """``state`` (e.g. restored from a checkpoint onto one device or into host memory) laid
        out over the mesh. Several processes: each passes the same whole state and keeps the
        shards of its own devices."""
        if self.sharding is None:
            return state
        if jax.process_count() == 1:
            return jax.device_put(state, self.sharding)

        def one(x: Any, sharding: NamedSharding) -> jax.Array:
            whole = np.asarray(x)
            return jax.make_array_from_callback(whole.shape, sharding, lambda index: whole[index])

        return jax.tree.map(one, state, self.sharding)

    def gather(self, state: TrainState) -> TrainState:
        """``state`` whole, as numpy arrays in every process's memory, in a run of several
        processes (a collective: every process calls it); else ``state`` itself."""
        if jax.process_count() == 1:
            return state
        from jax.experimental import multihost_utils

        return multihost_utils.process_allgather(state, tiled=True)


def make_parallel_train(
    env: Any, config: PPOConfig, num_seeds: int | None = None, devices: int = 1
) -> ParallelTrainer:
    """``make_train`` split over ``devices`` (0: all of ``jax.devices()``).

    ``config.num_envs`` and ``config.minibatch_size`` are global (summed over devices) and must
    divide by the device count. ``init`` returns the state already sharded; ``iteration`` takes
    and returns it sharded (donated) and returns replicated metrics.
    """
    chosen = select_devices(devices)
    if len(chosen) == 1:
        base = make_train(env, config, num_seeds)
        return ParallelTrainer(**{f.name: getattr(base, f.name) for f in dataclasses.fields(base)})
    check_divisible(config, len(chosen))
    mesh = make_mesh(chosen)
    base = make_train(env, config, num_seeds, shard_batch=batch_sharder(mesh))
    sharding = state_sharding(jax.eval_shape(base.init, jax.random.PRNGKey(0)), mesh, num_seeds)
    replicated = NamedSharding(mesh, PartitionSpec())
    return ParallelTrainer(
        config=base.config,
        networks=base.networks,
        num_seeds=num_seeds,
        init=jax.jit(base.init, out_shardings=sharding),
        iteration=jax.jit(
            base.iteration_fn,
            in_shardings=(sharding,),
            out_shardings=(sharding, replicated),
            donate_argnums=0,
        ),
        iteration_fn=base.iteration_fn,
        mesh=mesh,
        sharding=sharding,
    )
