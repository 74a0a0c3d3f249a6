"""What a result was produced with: the versions of the packages that decide the numbers and the
hash of the dependency lock they were installed from.

Every run directory gets ``provenance.json`` (``quadjax.train``), every result file of
``quadjax.experiments`` and every ``python -m quadjax.eval --json`` carries the same record, so a
"bit-identical rerun" claim can name the package set it holds for. Reads package metadata only:
importing this module starts no JAX backend.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import platform
import re
import sys
from pathlib import Path
from typing import Any

PACKAGES = ("jax", "jaxlib", "mujoco", "mujoco-mjx", "brax", "flax", "optax", "orbax-checkpoint")
"""The distributions recorded, by their package-index names."""

ROOT = Path(__file__).resolve().parents[1]
LOCKS = {(3, 11): "locks/cpu-py311.txt", (3, 12): "locks/gpu-py312.txt"}
"""The committed lock of each Python minor version we run on (``make lock`` writes them)."""

_PIN = re.compile(r"^([A-Za-z0-9_.-]+)==([^\s;\\]+)")


def versions() -> dict[str, str | None]:
    """``{"python": ..., package: version}`` for ``PACKAGES`` (None where not installed)."""
    out: dict[str, str | None] = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = None
    return out


def lock_path(root: Path = ROOT, python: tuple[int, int] | None = None) -> Path | None:
    """The lock file for ``python`` (default: the running interpreter) under ``root``, if any."""
    rel = LOCKS.get(python or sys.version_info[:2])
    if rel is None or not (root / rel).is_file():
        return None
    return root / rel


def lock_hash(root: Path = ROOT, python: tuple[int, int] | None = None) -> str | None:
    """sha256 (hex) of the lock file matching the running Python; None if there is none (e.g. an
    installed wheel without the repository)."""
    path = lock_path(root, python)
    return hashlib.sha256(path.read_bytes()).hexdigest() if path else None


def lock_pins(path: Path) -> dict[str, str]:
    """``name -> version`` of every ``name==version`` line of a pip-compile lock file."""
    pins = {}
    for line in path.read_text().splitlines():
        match = _PIN.match(line)
        if match:
            pins[match[1].lower().replace("_", "-")] = match[2]
    return pins


def record(root: Path = ROOT) -> dict[str, Any]:
    """The provenance record: versions, and the lock (file, sha256, and the recorded packages
    whose installed version differs from the lock's pin; empty when the install is the lock's)."""
    found = versions()
    path = lock_path(root)
    lock = None
    if path is not None:
        pins = lock_pins(path)
        differ = sorted(n for n in PACKAGES if n in pins and found.get(n) != pins[n])
        lock = {"file": path.relative_to(root).as_posix(),
                "sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
                "differs_from_lock": differ}  # fmt: skip
    return {"versions": found, "lock": lock}
