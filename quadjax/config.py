"""The run's composed config, JSON round-trip and the CLI generated from the fields (the named
presets: quadjax/presets.py).

``RunConfig`` = task choice + ``EnvConfig`` (quadjax/env/config.py) + ``PointMassConfig`` (the toy
task) + ``PPOConfig`` + ``LoopConfig``. Every leaf field becomes a flag ``--section.field-name``
(``--ppo.learning-rate``), and a section's own fields also ``--field-name`` when that name is
unique across the tree (``--learning-rate``); the help text is the field's docstring, read from
the source, so ``--help`` and the dataclasses cannot drift apart.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import functools
import inspect
import json
import math
import textwrap
import types
import typing
from pathlib import Path
from typing import Any, Literal

from quadjax.env.config import EnvConfig
from quadjax.hosts import Launch
from quadjax.ppo.config import PPOConfig
from quadjax.ppo.toy_env import PointMassConfig


class ConfigError(ValueError):
    """Invalid user input (the CLI turns it into exit code 2 and a one-line message)."""


def first_line(err: BaseException) -> str:
    """The first line of ``err``'s message, or its type's name (for one-line CLI errors)."""
    lines = str(err).strip().splitlines()
    return lines[0] if lines else type(err).__name__


@dataclasses.dataclass(frozen=True)
class LoopConfig:
    """The Python loop around the jitted iteration: seeds, logging, checkpoints."""

    seed: int = 0
    """Random seed of the run (seed i of --num-seeds uses fold_in(seed, i))."""
    num_seeds: int = 1
    """Independent agents trained in one vmapped program."""
    run_dir: str = "runs/default"
    """Directory for config.json, metrics.jsonl, TensorBoard events, checkpoints/, metrics.png."""
    checkpoint_every: int = 10
    """Save a checkpoint every this many iterations (rounded up to whole calls) and at the end."""
    max_checkpoints: int = 3
    """Keep only the newest this many checkpoints."""
    log_every: int = 10
    """Print a metrics line and write TensorBoard scalars every this many iterations."""
    devices: int = 1
    """Devices to split the env batch and minibatches over (data parallel; 0: all, of every
    process); num_envs and minibatch_size are global and must divide by it (docs/distributed.md)."""

    REMOVED = ("coordinator_address", "num_processes", "process_id")
    """Fields of configs written before these became the launch flags ``--coordinator``,
    ``--num-processes``, ``--process-id`` (they differ between the processes of one run);
    ignored when such a config is read."""

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first inconsistent field."""
        if not 0 <= self.seed < 2**32:  # jax.random.PRNGKey keeps only the low 32 bits
            raise ValueError(f"seed must lie in [0, 2**32), got {self.seed}")
        for name in ("num_seeds", "checkpoint_every", "max_checkpoints", "log_every"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.devices < 0:
            raise ValueError(f"devices must be >= 0 (0: all), got {self.devices}")


Task = Literal["spot", "point_mass"]


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """A whole training run."""

    task: Task = "spot"
    """Environment: the MJX Spot (the product) or the toy point mass (tests, smoke)."""
    env: EnvConfig = dataclasses.field(default_factory=EnvConfig)
    point_mass: PointMassConfig = dataclasses.field(default_factory=PointMassConfig)
    ppo: PPOConfig = dataclasses.field(default_factory=PPOConfig)
    loop: LoopConfig = dataclasses.field(default_factory=LoopConfig)

    def validate(self) -> None:
        """Raise ``ConfigError`` on the first inconsistency."""
        check_finite(self)
        if self.task not in typing.get_args(Task):
            raise ConfigError(f"unknown task {self.task!r}; choose from {typing.get_args(Task)}")
        try:
            self.ppo.validate()
            self.loop.validate()
        except ValueError as err:
            raise ConfigError(str(err)) from None
        for name in ("num_envs", "minibatch_size"):
            value = getattr(self.ppo, name)
            if self.loop.devices > 1 and value % self.loop.devices:
                raise ConfigError(
                    f"{name} {value} does not divide by --devices {self.loop.devices}"
                )


def check_finite(config: Any, where: str = "") -> None:
    """``ConfigError`` naming the first float field (also inside tuples) of ``config`` or its
    nested dataclasses that is nan or infinite: every field, so new ones are covered too."""
    for f in dataclasses.fields(config):
        value, path = getattr(config, f.name), f"{where}{f.name}"
        if dataclasses.is_dataclass(value):
            check_finite(value, f"{path}.")
            continue
        for item in value if isinstance(value, tuple) else (value,):
            if isinstance(item, float) and not math.isfinite(item):
                raise ConfigError(f"{path} is {item}; give a finite number (--{_dashed(path)})")


def _dashed(dotted: str) -> str:
    return dotted.replace("_", "-")


# ---------------------------------------------------------------------------------------- JSON


def to_dict(config: Any) -> dict[str, Any]:
    """Plain JSON-able dict of a (nested) config dataclass."""
    return json.loads(json.dumps(dataclasses.asdict(config)))


def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _coerce(tp: Any, value: Any, where: str) -> Any:
    """Convert a JSON / CLI value to the annotated type ``tp`` (raises ``ConfigError``)."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected an object, got {value!r}")
        return merge(tp(), value, where)
    if origin in (typing.Union, types.UnionType):
        if value is None or (isinstance(value, str) and value.lower() == "none"):
            if type(None) in args:
                return None
        inner = [a for a in args if a is not type(None)]
        return _coerce(inner[0], value, where)
    if origin is Literal:
        if value not in args:
            raise ConfigError(f"{where}: {value!r} is not one of {', '.join(map(str, args))}")
        return value
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        item_types = [args[0]] * len(value) if args[-1] is Ellipsis else list(args)
        if len(item_types) != len(value):
            raise ConfigError(f"{where}: expected {len(item_types)} values, got {len(value)}")
        return tuple(_coerce(t, v, where) for t, v in zip(item_types, value, strict=True))
    if isinstance(value, bool) and tp in (int, float):  # JSON true would read as 1
        raise ConfigError(f"{where}: expected a number, got {json.dumps(value)}")
    try:
        if tp is bool:
            if isinstance(value, str):
                if value.lower() not in ("true", "false", "1", "0"):
                    raise ValueError(value)
                return value.lower() in ("true", "1")
            return bool(value)
        if tp is int and isinstance(value, float) and not value.is_integer():
            raise ValueError(value)
        return tp(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: cannot read {value!r} as {tp.__name__}") from None


def merge(config: Any, updates: dict[str, Any], where: str = "config") -> Any:
    """``config`` with the (possibly partial, nested) ``updates`` applied; validates types."""
    if not isinstance(updates, dict):
        kind = type(updates).__name__
        raise ConfigError(f"{where}: expected a JSON object of fields, got a {kind}")
    hints = _hints(type(config))
    changes = {}
    for name, value in updates.items():
        if name in getattr(type(config), "REMOVED", ()):
            continue
        if name not in hints:
            raise ConfigError(f"{where}: unknown field {name!r}")
        current = getattr(config, name)
        if dataclasses.is_dataclass(current) and isinstance(value, dict):
            changes[name] = merge(current, value, f"{where}.{name}")
        else:
            changes[name] = _coerce(hints[name], value, f"{where}.{name}")
    try:
        return dataclasses.replace(config, **changes)
    except (ValueError, ArithmeticError) as err:  # a sub-config's __post_init__ check
        raise ConfigError(f"{where}: {err}") from None


def from_dict(data: dict[str, Any]) -> RunConfig:
    """``RunConfig`` from ``to_dict`` output (missing fields take their defaults)."""
    return merge(RunConfig(), data)


def save_json(config: RunConfig, path: Path) -> None:
    """Write the full resolved config as indented JSON."""
    Path(path).write_text(json.dumps(to_dict(config), indent=2) + "\n")


def load_json(path: Path) -> RunConfig:
    """Read a config written by ``save_json`` (or any partial one)."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise ConfigError(f"cannot read config {path}: {err}") from None
    return from_dict(data)


# ---------------------------------------------------------------------------------------- CLI


@functools.cache
def field_docs(cls: type) -> dict[str, str]:
    """Attribute docstrings of a dataclass (the string literal after each field), from source."""
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    except (OSError, TypeError):
        return {}
    body = tree.body[0].body
    docs = {}
    for stmt, nxt in zip(body, body[1:], strict=False):
        if isinstance(stmt, ast.AnnAssign) and isinstance(stmt.target, ast.Name):
            if isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant):
                docs[stmt.target.id] = " ".join(str(nxt.value.value).split())
    return docs


@dataclasses.dataclass(frozen=True)
class Leaf:
    """One settable config field: its path from the root, type, default and docstring."""

    path: tuple[str, ...]
    type: Any
    default: Any
    doc: str


def leaves(cls: type = RunConfig, prefix: tuple[str, ...] = ()) -> list[Leaf]:
    """Every non-dataclass field under ``cls``, depth first."""
    out = []
    default = cls()
    hints, docs = _hints(cls), field_docs(cls)
    for f in dataclasses.fields(cls):
        value = getattr(default, f.name)
        if dataclasses.is_dataclass(value):
            out.extend(leaves(type(value), (*prefix, f.name)))
        else:
            out.append(Leaf((*prefix, f.name), hints[f.name], value, docs.get(f.name, "")))
    return out


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def _argparse_kwargs(leaf: Leaf) -> dict[str, Any]:
    tp = leaf.type
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    help_text = f"{leaf.doc} (default: {leaf.default})".strip()
    kwargs: dict[str, Any] = {"help": help_text, "default": argparse.SUPPRESS}
    if tp is bool:
        kwargs["action"] = argparse.BooleanOptionalAction
    elif origin is tuple:
        kwargs["nargs"] = "+" if args[-1] is Ellipsis else len(args)
        item = args[0]
        if typing.get_origin(item) is Literal:
            kwargs["metavar"] = "{" + ",".join(map(str, typing.get_args(item))) + "}"
        else:
            kwargs["metavar"] = item.__name__.upper()
    elif origin is Literal:
        kwargs["metavar"] = "{" + ",".join(map(str, args)) + "}"
    elif origin in (typing.Union, types.UnionType):
        kwargs["metavar"] = "|".join(a.__name__.upper() for a in args).replace("NONETYPE", "none")
    else:
        kwargs["metavar"] = tp.__name__.upper()
    return kwargs


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error message (still exit code 2)."""

    def error(self, message: str) -> typing.NoReturn:
        self.exit(2, f"error: {message}\n")


def build_parser(prog: str = "python -m quadjax.train") -> argparse.ArgumentParser:
    """The CLI: run flags, then one flag per config field (help from the field docstrings)."""
    from quadjax.presets import PRESETS  # the presets are built from this module's classes

    parser = _Parser(prog=prog, description="Train Spot (or the toy task) with jitted PPO.")
    run = parser.add_argument_group("run")
    run.add_argument("--preset", default=None, help=f"named config: {', '.join(PRESETS)} "
                     "(default: cpu)")  # fmt: skip
    run.add_argument("--config", default=None, metavar="FILE.json",
                     help="JSON config (full or partial) applied over the preset")  # fmt: skip
    run.add_argument("--resume", action="store_true",
                     help="continue the run in --run-dir from its latest checkpoint")  # fmt: skip
    run.add_argument("--overwrite", action="store_true",
                     help="delete an existing --run-dir and start over")  # fmt: skip
    hosts = parser.add_argument_group("several processes (docs/distributed.md)")
    docs = field_docs(Launch)
    hosts.add_argument("--coordinator", default="", metavar="HOST:PORT", help=docs["coordinator"])
    for name, metavar in ("num_processes", "N"), ("process_id", "I"), ("heartbeat_timeout_s", "S"):
        default = getattr(Launch(), name)
        hosts.add_argument(_flag(name.removesuffix("_s")), dest=name, type=int, default=default,
                           metavar=metavar, help=f"{docs[name]} (default: {default})")  # fmt: skip
    all_leaves = leaves()
    counts: dict[str, int] = {}
    for leaf in all_leaves:
        counts[leaf.path[-1]] = counts.get(leaf.path[-1], 0) + 1
    groups: dict[str, argparse._ArgumentGroup] = {}
    for leaf in all_leaves:
        section = ".".join(leaf.path[:-1]) or "run config"
        group = groups.setdefault(section, parser.add_argument_group(section))
        names = [_flag(".".join(leaf.path))]
        if counts[leaf.path[-1]] == 1 and len(leaf.path) == 2:
            names.insert(0, _flag(leaf.path[-1]))
        group.add_argument(*names, dest=".".join(leaf.path), **_argparse_kwargs(leaf))
    return parser


@dataclasses.dataclass(frozen=True)
class Invocation:
    """What the command line asked for, before it is resolved against a preset or a stored run."""

    preset: str | None
    config_file: str | None
    resume: bool
    overwrite: bool
    overrides: dict[str, Any]
    """Explicitly given fields, dotted path -> raw value (already parsed by argparse)."""
    launch: Launch = Launch()
    """This process's part in a multi-process run (quadjax/hosts.py)."""


def parse_args(argv: list[str] | None = None) -> Invocation:
    """Parse the command line (exits 2 with one line on malformed flags, 0 on --help)."""
    ns = vars(build_parser().parse_args(argv))
    launch = Launch(**{f.name: ns.pop(f.name) for f in dataclasses.fields(Launch)})
    meta = ("preset", "config", "resume", "overwrite")
    overrides = {k: v for k, v in ns.items() if k not in meta}
    return Invocation(ns["preset"], ns["config"], ns["resume"], ns["overwrite"], overrides, launch)


def nest(overrides: dict[str, Any]) -> dict[str, Any]:
    """``{"ppo.learning_rate": x}`` -> ``{"ppo": {"learning_rate": x}}``."""
    out: dict[str, Any] = {}
    for dotted, value in overrides.items():
        *parents, name = dotted.split(".")
        node = out
        for p in parents:
            node = node.setdefault(p, {})
        node[name] = value
    return out


def resolve(inv: Invocation) -> RunConfig:
    """Preset (default ``cpu``), then ``--config FILE``, then explicit flags; validated."""
    from quadjax.presets import preset  # the presets are built from this module's classes

    config = preset(inv.preset or "cpu")
    if inv.config_file:
        try:
            data = json.loads(Path(inv.config_file).read_text())
        except (OSError, json.JSONDecodeError) as err:
            raise ConfigError(f"cannot read --config {inv.config_file}: {err}") from None
        try:
            config = merge(config, data)
        except ConfigError as err:
            raise ConfigError(f"in --config {inv.config_file}: {err}") from None
    config = merge(config, nest(inv.overrides))
    config.validate()
    return config
