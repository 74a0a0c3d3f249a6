"""Self-describing orbax checkpoints: ``RUN_DIR/checkpoints/<iteration>/{state,policy,meta}``.

- ``state``: the whole ``TrainState`` (params, optimizer, normalizer, env states, RNG, counters) of
  every seed, so ``--resume`` continues exactly.
- ``policy``: ``{"params", "normalizer"}`` alone (seed axis first), so eval and export restore a
  policy without building the env or the trainer.
- ``meta``: JSON with the full run config and sizes (``obs_dim``, ``action_dim``, ``num_seeds``),
  ``iteration``, ``env_steps``, ``wall_s``.

Saves are synchronous and orbax commits each one by an atomic rename, so a process killed mid-save
leaves the previous checkpoints valid. In a run of several processes each process's ``Checkpointer``
works ``alone`` (orbax confined to that process): process 0 saves the state gathered to its host,
every process restores it. A checkpoint damaged afterwards (a truncated file) is skipped
by ``restore_newest``, which resumes from the newest intact one. Any path problem, mismatch or
failed write raises ``CheckpointError``.
"""

from __future__ import annotations

import logging
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import orbax.checkpoint as ocp

from quadjax.config import ConfigError, RunConfig, first_line, from_dict
from quadjax.ppo import normalize as obs_norm
from quadjax.ppo.networks import make_networks, make_policy

CHECKPOINT_DIR = "checkpoints"
FORMAT_VERSION = 1

# orbax logs every save at INFO; keep the terminal for the progress bar.
logging.getLogger("absl").setLevel(logging.WARNING)


class CheckpointError(RuntimeError):
    """A checkpoint is missing, unreadable, or does not match what is asked of it."""


def _manager(
    directory: Path, max_to_keep: int | None = None, create: bool = False, alone: bool = False
):
    """An orbax manager; ``alone``: confined to this process (no barriers with the others)."""
    multi = ocp.options.MultiprocessingOptions()
    if alone:
        me = jax.process_index()
        multi = ocp.options.MultiprocessingOptions(primary_host=me, active_processes={me})
    options = ocp.CheckpointManagerOptions(
        max_to_keep=max_to_keep, create=create, enable_async_checkpointing=False,
        multiprocessing_options=multi,
    )  # fmt: skip
    return ocp.CheckpointManager(directory, options=options)


def _flat(tree: Any) -> dict[str, Any]:
    """Non-empty leaves keyed by their position. The tree structure comes back from the restore
    target, so any pytree works (orbax refuses zero-size arrays, which ``mjx.Data`` has)."""
    return {f"{i:05d}": x for i, x in enumerate(jax.tree.leaves(tree)) if np.size(x)}


def _abstract_flat(tree: Any) -> dict[str, Any]:
    """``_flat(tree)`` as restore targets on this process's first device, not the sharding stored
    with the checkpoint (which names the devices it was saved from: a run saved on a GPU or on
    several devices would not restore on one CPU); training's ``place`` shards it after."""
    local = jax.sharding.SingleDeviceSharding(jax.local_devices()[0])
    return {k: jax.ShapeDtypeStruct(np.shape(x), x.dtype, sharding=local)
            for k, x in _flat(tree).items()}  # fmt: skip


def _unflat(flat: dict[str, Any], like: Any) -> Any:
    leaves, treedef = jax.tree.flatten(like)
    want = _abstract_flat(like)
    got = {k: (tuple(np.shape(x)), np.dtype(x.dtype)) for k, x in flat.items()}
    if got != {k: (tuple(x.shape), np.dtype(x.dtype)) for k, x in want.items()}:
        raise CheckpointError("the stored arrays do not match the model built from its config")
    out = [flat[f"{i:05d}"] if np.size(x) else jnp.zeros(x.shape, x.dtype)
           for i, x in enumerate(leaves)]  # fmt: skip
    return jax.tree.unflatten(treedef, out)


class Checkpointer:
    """Writes and reads the checkpoints of one run directory.

    ``alone``: this process reads and writes without the other processes of the run (their arrays
    must be whole in this process's memory); only process 0 creates the directory.
    """

    def __init__(self, run_dir: Path | str, max_to_keep: int | None = None, alone: bool = False):
        self.directory = Path(run_dir).absolute() / CHECKPOINT_DIR
        create = not alone or jax.process_index() == 0
        self._mngr = _manager(self.directory, max_to_keep, create=create, alone=alone)

    def latest_step(self) -> int | None:
        """Newest committed checkpoint (its iteration), or None."""
        return self._mngr.latest_step()

    def save(self, step: int, state: Any, meta: dict[str, Any]) -> Path:
        """Save ``state`` (a seed-batched ``TrainState``) and ``meta`` as checkpoint ``step``."""
        policy = {"params": state.params, "normalizer": state.normalizer}
        try:
            self._mngr.save(
                step,
                args=ocp.args.Composite(
                    state=ocp.args.StandardSave(_flat(state)),
                    policy=ocp.args.StandardSave(_flat(policy)),
                    meta=ocp.args.JsonSave({"format": FORMAT_VERSION, **meta}),
                ),
                force=True,
            )
            self._mngr.wait_until_finished()
        except Exception as err:  # orbax and tensorstore wrap OSError in several types
            raise CheckpointError(f"cannot save checkpoint {step}: {first_line(err)}") from err
        return self.directory / str(step)

    def restore(self, abstract_state: Any, step: int | None = None) -> tuple[Any, dict[str, Any]]:
        """``(state, meta)`` of checkpoint ``step`` (default: latest) into ``abstract_state``."""
        step = self.latest_step() if step is None else step
        if step is None:
            raise CheckpointError(f"no checkpoint in {self.directory}")
        try:
            out = self._mngr.restore(
                step,
                args=ocp.args.Composite(
                    state=ocp.args.StandardRestore(_abstract_flat(abstract_state)),
                    meta=ocp.args.JsonRestore(),
                ),
            )
            state = _unflat(out["state"], abstract_state)
        except Exception as err:  # orbax raises many types for mismatched trees
            raise CheckpointError(f"cannot restore {self.directory / str(step)}: {err}") from err
        return state, out["meta"]

    def restore_newest(self, abstract_state: Any) -> tuple[Any, dict[str, Any], list[int]]:
        """``(state, meta, unreadable)`` of the newest checkpoint that restores; ``unreadable``:
        the newer steps that did not (newest first). ``CheckpointError`` when none restores."""
        unreadable, last_err = [], None
        for step in sorted(self._mngr.all_steps(), reverse=True):
            try:
                state, meta = self.restore(abstract_state, step)
            except CheckpointError as err:
                unreadable.append(step)
                last_err = err
                continue
            return state, meta, unreadable
        if last_err is None:
            raise CheckpointError(f"no checkpoint in {self.directory}")
        raise CheckpointError(f"no readable checkpoint in {self.directory}: {first_line(last_err)}")

    def set_aside(self, step: int) -> Path:
        """Move checkpoint ``step`` to ``RUN_DIR/checkpoints.unreadable/<step>[.n]``, so that a
        resumed run can save that iteration again; returns the new path."""
        dest = self.directory.parent / f"{CHECKPOINT_DIR}.unreadable" / str(step)
        dest.parent.mkdir(exist_ok=True)
        n = 0
        while dest.exists():
            n += 1
            dest = dest.with_name(f"{step}.{n}")
        shutil.move(self.directory / str(step), dest)
        self._mngr.reload()
        return dest

    def close(self) -> None:
        """Release the manager."""
        self._mngr.close()


def locate(path: Path | str) -> tuple[Path, int]:
    """``(checkpoints_dir, step)`` for a run dir (latest), a checkpoints dir, or one step dir."""
    path = Path(path).absolute()
    if not path.exists():
        raise CheckpointError(f"no such checkpoint or run directory: {path}")
    if path.name.isdigit() and (path / "meta").is_dir():
        return path.parent, int(path.name)
    if (path / CHECKPOINT_DIR).is_dir():
        path = path / CHECKPOINT_DIR
    try:
        step = _manager(path).latest_step()
    except Exception as err:
        raise CheckpointError(f"cannot read checkpoints in {path}: {err}") from err
    if step is None:
        raise CheckpointError(f"no checkpoint found in {path}")
    return path, step


def load_meta(path: Path | str) -> tuple[RunConfig, dict[str, Any], Path]:
    """``(config, meta, checkpoint_step_dir)`` of the checkpoint at ``path`` (see ``locate``)."""
    directory, step = locate(path)
    try:
        meta = _manager(directory).restore(
            step, args=ocp.args.Composite(meta=ocp.args.JsonRestore())
        )
        meta = dict(meta["meta"])
    except Exception as err:
        raise CheckpointError(f"cannot read {directory / str(step)}/meta: {err}") from err
    if meta.get("format") != FORMAT_VERSION:
        raise CheckpointError(f"checkpoint format {meta.get('format')!r} is not {FORMAT_VERSION}")
    try:
        config = from_dict(meta["config"])
    except (ConfigError, KeyError, TypeError) as err:
        raise CheckpointError(f"checkpoint config is incompatible with this code: {err}") from err
    return config, meta, directory / str(step)


def load_params(
    path: Path | str, seed_index: int = 0
) -> tuple[RunConfig, dict[str, Any], Path, Any, obs_norm.NormalizerState]:
    """``(config, meta, step_dir, params, normalizer)`` of one seed, as numpy arrays.

    Reads only the checkpoint's ``policy`` item (no env, no trainer). ``path`` as in
    ``load_policy``; ``seed_index`` picks one agent of a ``--num-seeds`` run.
    """
    config, meta, step_dir = load_meta(path)
    num_seeds = int(meta.get("num_seeds", 1))
    if not 0 <= seed_index < num_seeds:
        raise CheckpointError(f"seed_index {seed_index} out of range: checkpoint has {num_seeds}")
    try:
        obs_dim, action_dim = int(meta["obs_dim"]), int(meta["action_dim"])
    except (KeyError, TypeError, ValueError):
        raise CheckpointError(f"{step_dir}: meta lacks obs_dim / action_dim") from None
    networks = make_networks(obs_dim, action_dim, config.ppo)

    def fresh():
        keys = jax.random.split(jax.random.PRNGKey(0), num_seeds)
        norms = jax.vmap(lambda _: obs_norm.init(networks.obs_dim))(keys)
        return {"params": jax.vmap(networks.init)(keys), "normalizer": norms}

    like = jax.eval_shape(fresh)
    try:
        flat = _manager(step_dir.parent).restore(
            int(step_dir.name),
            args=ocp.args.Composite(policy=ocp.args.StandardRestore(_abstract_flat(like))),
        )["policy"]
        tree = _unflat(flat, like)
    except Exception as err:  # orbax raises many types for damaged or mismatched trees
        raise CheckpointError(
            f"cannot restore the policy from {step_dir}: {first_line(err)}"
        ) from err
    tree = jax.tree.map(lambda x: np.asarray(x[seed_index]), tree)
    return config, meta, step_dir, tree["params"], tree["normalizer"]


def load_policy(
    path: Path | str, seed_index: int = 0
) -> tuple[RunConfig, Callable[[jax.Array], jax.Array], obs_norm.NormalizerState]:
    """``(config, policy, normalizer)`` for eval: ``policy(obs [..., obs_dim]) -> action [-1, 1]``.

    The policy is deterministic (``clip(mean)``), jitted, and includes observation normalization;
    ``normalizer`` is returned for inspection and export. ``path``: a run dir (latest checkpoint),
    its ``checkpoints/`` dir, or one ``checkpoints/<iteration>`` dir. ``seed_index`` picks one agent
    of a ``--num-seeds`` run.
    """
    config, meta, _, params, normalizer = load_params(path, seed_index)
    networks = make_networks(int(meta["obs_dim"]), int(meta["action_dim"]), config.ppo)
    params, normalizer = jax.tree.map(jnp.asarray, (params, normalizer))
    policy = make_policy(networks, params, normalizer, deterministic=True)
    return config, jax.jit(lambda obs: policy(jnp.asarray(obs, jnp.float32))[0]), normalizer
