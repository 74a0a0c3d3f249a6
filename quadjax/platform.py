"""Process-wide runtime settings that must be in place before JAX creates its CPU client.

The one place where quadjax guards against the XLA:CPU deadlock of jaxlib 0.10.x with batched
MJX (see ``docs/cpu_hang.md``): batched LAPACK calls are split into chunks on XLA:CPU's intra-op
pool and the caller blocks on them; when independent batched Cholesky factorizations occupy every
pool thread, nothing runs the queued chunks. Giving the pool a single thread (``NPROC=1``) means
the split never happens. It is applied only when no CUDA plugin is installed (or
``JAX_PLATFORMS`` asks for the CPU), so GPU hosts keep their full host thread pool.

Also here, for the same reason (they must act before the code they guard runs): the check that
refuses a known-bad mujoco / mujoco-mjx pair, and the filter for the two lines mujoco-mjx prints
when its optional Warp backend is not installed.
"""

from __future__ import annotations

import contextlib
import importlib.abc
import importlib.machinery
import importlib.metadata
import io
import os
import re
import sys
import warnings

_CUDA_PLUGIN_PREFIXES = ("jax-cuda", "jax_cuda")


def _cuda_plugin_installed() -> bool:
    for dist in importlib.metadata.distributions():
        name = (dist.metadata.get("Name") or "").lower()
        if name.startswith(_CUDA_PLUGIN_PREFIXES):
            return True
    return False


def cpu_only() -> bool:
    """True when JAX will run on the CPU (by ``JAX_PLATFORMS`` or for lack of a CUDA plugin)."""
    platforms = os.environ.get("JAX_PLATFORMS", "").lower()
    if platforms:
        return platforms.split(",")[0].strip() == "cpu"
    return not _cuda_plugin_installed()


def _jax_backends_started() -> bool:
    bridge = sys.modules.get("jax._src.xla_bridge")
    return bool(getattr(bridge, "_backends", None))


def apply_cpu_thread_fix() -> bool:
    """Set ``NPROC=1`` for CPU-only runs unless the user chose a value. Returns True if set here."""
    if not cpu_only() or "NPROC" in os.environ:
        return False
    if _jax_backends_started():
        warnings.warn(
            "quadjax was imported after JAX started its CPU client; NPROC=1 cannot take effect and "
            "batched MJX may deadlock on jaxlib 0.10.x. Import quadjax first or export NPROC=1.",
            RuntimeWarning,
            stacklevel=3,
        )
        return False
    os.environ["NPROC"] = "1"
    return True


FAST_COMPILE_XLA_FLAGS = ("--xla_backend_optimization_level=0",
                          "--xla_llvm_disable_expensive_passes=true")  # fmt: skip
"""``XLA_FLAGS`` for programs whose compilation, not their running, is the cost (the tiny experiment
scale, the test suite): unoptimized XLA:CPU code compiles in about two-thirds of the CPU time."""


# ---------------------------------------------------------------------------------------- VERSIONS

KNOWN_BAD = (((3, 17), (4, 1), "MjModel has no attribute geom_solmix"),)
"""``(mujoco-mjx major.minor, first bad mujoco major.minor, symptom)``: measured breakages
(docs/model.md "MuJoCo versions")."""


class IncompatibleVersions(ImportError):
    """The installed mujoco / mujoco-mjx pair is known not to work together."""


def _release(version: str) -> tuple[int, ...]:
    return tuple(int(p) for p in re.findall(r"\d+", version.split("+")[0])[:3])


def known_bad_pair(mujoco: str, mjx: str) -> str | None:
    """Why ``mujoco`` (version string) and ``mujoco-mjx`` do not work together, or None."""
    for mjx_line, first_bad, symptom in KNOWN_BAD:
        if _release(mjx)[:2] == mjx_line and _release(mujoco)[:2] >= first_bad:
            return symptom
    return None


def check_mujoco_pair() -> None:
    """Raise ``IncompatibleVersions`` (one line naming both versions) for a known-bad pair."""
    try:
        mujoco = importlib.metadata.version("mujoco")
        mjx = importlib.metadata.version("mujoco-mjx")
    except importlib.metadata.PackageNotFoundError:
        return  # a deployment-only install without MJX
    symptom = known_bad_pair(mujoco, mjx)
    if symptom is None:
        return
    message = (f"mujoco {mujoco} does not work with mujoco-mjx {mjx} ({symptom}); install the "
               "locked pair: make setup, or pip install -r locks/cpu-py311.txt")  # fmt: skip
    previous = sys.excepthook

    def one_line(kind, err, tb):  # the interpreter's last word is this one line, not a traceback
        if kind is IncompatibleVersions:
            print(f"error: {err}", file=sys.stderr)
        else:
            previous(kind, err, tb)

    sys.excepthook = one_line
    raise IncompatibleVersions(message)


# ------------------------------------------------------------------------------------ WARP NOISE

_WARP_MODULE = "mujoco.mjx.warp"
_WARP_ABSENT = re.compile(r"^Failed to import (warp|mujoco_warp): No module named 'warp'$")


class _QuietWarpLoader(importlib.abc.Loader):
    """Runs ``mujoco.mjx.warp`` with stdout captured, then prints back every line but the two that
    say the optional ``warp`` package is absent (a broken installed Warp still shows)."""

    def __init__(self, inner: importlib.abc.Loader):
        self.inner = inner

    def create_module(self, spec):
        return self.inner.create_module(spec)

    def exec_module(self, module) -> None:
        buffer = io.StringIO()
        try:
            with contextlib.redirect_stdout(buffer):
                self.inner.exec_module(module)
        finally:
            kept = [ln for ln in buffer.getvalue().splitlines() if not _WARP_ABSENT.match(ln)]
            if kept:
                print("\n".join(kept))


class _QuietWarpFinder(importlib.abc.MetaPathFinder):
    def find_spec(self, fullname, path, target=None):
        if fullname != _WARP_MODULE:
            return None
        spec = importlib.machinery.PathFinder.find_spec(fullname, path)
        if spec is not None and spec.loader is not None:
            spec.loader = _QuietWarpLoader(spec.loader)
        return spec


def quiet_missing_warp() -> None:
    """Drop mujoco-mjx's ``Failed to import warp`` / ``mujoco_warp`` lines (printed on every
    import of ``mujoco.mjx`` when the optional Warp backend is not installed; quadjax uses the JAX
    backend). Acts only on that one module, only on those exact lines."""
    if _WARP_MODULE not in sys.modules and not any(
        isinstance(f, _QuietWarpFinder) for f in sys.meta_path
    ):
        sys.meta_path.insert(0, _QuietWarpFinder())
