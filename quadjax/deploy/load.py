"""One loader for everything deployment reads: a training checkpoint, an exported ``.npz`` or
an exported ``.onnx``.

``load(path)`` returns a ``PolicyBundle``: the policy (numpy, or onnxruntime for ``.onnx``), the
run's config (which fixes the control loop, action mapping and reward) and provenance. Files are
told apart by their extension. Checkpoints are read through ``quadjax.checkpoint``; every failure
(missing, corrupt, incompatible, an unknown extension, onnx not installed) is a ``LoadError`` with
a one-line message, which the CLIs turn into exit code 2.
"""

from __future__ import annotations

import dataclasses
import inspect
from pathlib import Path
from typing import Any

import numpy as np

from quadjax import checkpoint
from quadjax.config import ConfigError, RunConfig, first_line, from_dict, to_dict
from quadjax.deploy.numpy_policy import NumpyPolicy, PolicyFileError, from_flax
from quadjax.deploy.onnx_policy import OnnxPolicy, OnnxUnavailableError
from quadjax.env import obs as obs_lib
from quadjax.env.config import EnvConfig
from quadjax.model import spot as spot_model
from quadjax.ppo import normalize as obs_norm

POLICY_SUFFIXES = (".npz", ".onnx")
"""Extensions of the exported policy files ``load`` reads (and ``quadjax.export`` writes)."""


class LoadError(ValueError):
    """A policy source that is missing, corrupt, or incompatible with this code."""


@dataclasses.dataclass(frozen=True)
class PolicyBundle:
    """A deployable policy and the run it came from.

    Attributes:
      policy: deterministic policy (normalizer + actor): numpy, or onnxruntime for an ``.onnx``;
        ``policy(obs [..., obs_dim]) -> action [..., 12]`` in [−1, 1], float32.
      config: the run's full config; ``config.env`` drives the deployment env.
      source: the path it was loaded from (a checkpoint step directory, an ``.npz`` or ``.onnx``).
      iteration: training iterations behind this policy (None if unknown).
      env_steps: environment steps per seed behind this policy (None if unknown).
    """

    policy: NumpyPolicy | OnnxPolicy
    config: RunConfig
    source: str
    iteration: int | None = None
    env_steps: int | None = None


def obs_layout_json(extras: tuple[str, ...] = (), command: bool = False) -> list[list[Any]]:
    """The observation layout with ``extras`` (``EnvConfig.ordered_obs_extras``) and the velocity
    command (``env.command.enabled``) as ``[[name, size], ...]`` (stored in exports, checked on
    load)."""
    fields = (*obs_lib.OBS_LAYOUT, *(f for f in obs_lib.EXTRA_LAYOUT if f.name in extras))
    fields = (*fields, obs_lib.COMMAND_FIELD) if command else fields
    return [[f.name, f.size] for f in fields]


def env_layout_json(env: EnvConfig) -> list[list[Any]]:
    """``obs_layout_json`` of the env ``env`` configures."""
    return obs_layout_json(env.ordered_obs_extras, env.command.enabled)


def _check_compatible(config: RunConfig, obs_dim: int, action_dim: int, where: str) -> None:
    if config.task != "spot":
        raise LoadError(f"{where} was trained on task {config.task!r}, not the Spot env")
    size = sum(size for _, size in env_layout_json(config.env))
    want = (size, len(spot_model.JOINT_NAMES))
    if (obs_dim, action_dim) != want:
        raise LoadError(f"{where} maps {obs_dim} obs -> {action_dim} actions; the Spot env of its "
                        f"config observes {want[0]} and takes {want[1]}")  # fmt: skip


def _normalizer_defaults() -> tuple[float, float]:
    """``(eps, clip)`` defaults of ``normalize`` (the values the JAX policy uses)."""
    sig = inspect.signature(obs_norm.normalize).parameters
    return float(sig["eps"].default), float(sig["clip"].default)


def policy_from_checkpoint(path: Path | str, seed_index: int = 0) -> PolicyBundle:
    """The deterministic policy of a checkpoint (run dir → latest, or one step directory)."""
    try:
        config, meta, step_dir, params, normalizer = checkpoint.load_params(path, seed_index)
    except checkpoint.CheckpointError as err:
        raise LoadError(first_line(err)) from None
    _check_compatible(config, int(meta["obs_dim"]), int(meta["action_dim"]), str(step_dir))
    eps, clip = _normalizer_defaults()
    idx = spot_model.SpotIndex.from_model(spot_model.load_model())
    metadata = {
        "config": to_dict(config),
        "iteration": meta.get("iteration"),
        "env_steps": meta.get("env_steps"),
        "seed_index": seed_index,
        "source": str(step_dir),
        "obs_layout": env_layout_json(config.env),
        "joint_names": list(spot_model.JOINT_NAMES),
        "action_mapping": {
            "mode": config.env.action_mode,
            "scale": config.env.action_scale,
            "home_ctrl": idx.home_ctrl.tolist(),
            "joint_ranges": idx.joint_ranges.tolist(),
            "ctrl_dt": config.env.ctrl_dt,
            "sim_dt": config.env.sim_dt,
        },
    }
    var = np.asarray(normalizer.var)
    policy = from_flax(params.actor, normalizer.mean, var, config.ppo.activation, metadata)
    policy = dataclasses.replace(policy, norm_eps=eps, norm_clip=clip)
    return PolicyBundle(policy, config, str(step_dir), meta.get("iteration"),
                        meta.get("env_steps"))  # fmt: skip


def policy_from_npz(path: Path | str) -> PolicyBundle:
    """A policy exported by ``python -m quadjax.export``."""
    try:
        policy = NumpyPolicy.load(path)
    except PolicyFileError as err:
        raise LoadError(str(err)) from None
    meta = policy.metadata
    try:
        config = from_dict(meta["config"])
    except (ConfigError, KeyError, TypeError) as err:
        raise LoadError(f"{path}: stored config is incompatible with this code: {err}") from None
    _check_compatible(config, policy.obs_dim, policy.action_dim, str(path))
    if meta.get("obs_layout") != env_layout_json(config.env):
        raise LoadError(f"{path}: observation layout differs from this code's")
    return PolicyBundle(policy, config, str(path), meta.get("iteration"), meta.get("env_steps"))


def policy_from_onnx(path: Path | str) -> PolicyBundle:
    """A policy exported by ``python -m quadjax.export RUN OUT.onnx``, run by onnxruntime. Its
    config comes from the contract in the file's metadata; the graph's input and output sizes must
    be those of the env that config builds."""
    try:
        policy = OnnxPolicy(path)
    except (PolicyFileError, OnnxUnavailableError) as err:
        raise LoadError(str(err)) from None
    meta = policy.metadata
    if "config" not in meta or "observation" not in meta:
        raise LoadError(f"{path}: an ONNX model without quadjax's contract in its metadata")
    try:
        config = from_dict(meta["config"])
        fields = [[f["name"], f["size"]] for f in meta["observation"]["fields"]]
    except (ConfigError, KeyError, TypeError) as err:
        raise LoadError(f"{path}: stored config is incompatible with this code: {err}") from None
    _check_compatible(config, policy.obs_dim, policy.action_dim, str(path))
    if fields != env_layout_json(config.env):
        raise LoadError(f"{path}: observation layout differs from this code's")
    run = meta.get("run") or {}
    return PolicyBundle(policy, config, str(path), run.get("iteration"), run.get("env_steps"))


def load(path: Path | str, seed_index: int = 0) -> PolicyBundle:
    """A checkpoint (run dir, ``checkpoints/`` dir, or step dir) or an exported ``.npz`` /
    ``.onnx`` file (by its extension; a file with another one is a ``LoadError``)."""
    path = Path(path)
    if path.suffix in POLICY_SUFFIXES or path.is_file():
        if path.suffix not in POLICY_SUFFIXES:
            raise LoadError(f"{path}: unknown policy file extension {path.suffix or '(none)'!r}; "
                            f"exported policies end in {' or '.join(POLICY_SUFFIXES)}")  # fmt: skip
        if not path.exists():
            raise LoadError(f"no such policy file: {path}")
        return policy_from_onnx(path) if path.suffix == ".onnx" else policy_from_npz(path)
    return policy_from_checkpoint(path, seed_index)
