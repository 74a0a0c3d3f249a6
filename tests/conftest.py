"""Suite-wide settings and shared fixtures.

Compiles, not runs, dominate the suite on a CPU, so before JAX starts (and for every subprocess,
which inherits the environment):

- XLA:CPU compiles without backend optimizations (FAST_COMPILE), as the tiny experiment scale does
  (quadjax/experiments/plan.py); measured on tests/test_env_spot.py: 30 % less CPU time.
- One persistent JAX compilation cache per session: a program compiled once, in this process, a CLI
  child or a re-created closure with the same HLO, is loaded instead of compiled again.

Then importing quadjax applies the XLA:CPU deadlock guard (platform.py).

Timeouts (pyproject.toml): the signal method fails the one test that runs too long; a hang that
keeps the signal from ever being handled ends the run at twice the timeout.
"""

import os
import shutil
import tempfile
import threading

import pytest

FAST_COMPILE = ("--xla_backend_optimization_level=0", "--xla_llvm_disable_expensive_passes=true")
# A user's XLA_FLAGS come after these and win.
os.environ["XLA_FLAGS"] = " ".join([*FAST_COMPILE, os.environ.get("XLA_FLAGS", "")]).strip()

_OWN_CACHE = "JAX_COMPILATION_CACHE_DIR" not in os.environ
if _OWN_CACHE:  # a developer's own (persistent) cache dir is used as given
    os.environ["JAX_COMPILATION_CACHE_DIR"] = tempfile.mkdtemp(prefix="quadjax-test-jit-")
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "1")

import pytest_timeout  # noqa: E402

import quadjax  # noqa: E402,F401  (must precede any JAX computation)

# --------------------------------------------------------------------------------------- TIMEOUTS

HARD_FACTOR = 2
"""A test still running at this multiple of its timeout is hung where no signal gets through (a
deadlock in C++): end the run with every thread's stack, as the thread method does."""
_HARD_TIMER = pytest.StashKey[threading.Timer]()


@pytest.hookimpl
def pytest_timeout_set_timer(item, settings):
    hard = settings._replace(timeout=HARD_FACTOR * settings.timeout)
    timer = threading.Timer(hard.timeout, pytest_timeout.timeout_timer, (item, hard))
    timer.daemon = True
    timer.start()
    item.stash[_HARD_TIMER] = timer
    # None: pytest-timeout's own hook then sets the per-test (signal) timer.


@pytest.hookimpl
def pytest_timeout_cancel_timer(item):
    if (timer := item.stash.get(_HARD_TIMER, None)) is not None:
        timer.cancel()


def pytest_unconfigure(config):
    if _OWN_CACHE:
        shutil.rmtree(os.environ["JAX_COMPILATION_CACHE_DIR"], ignore_errors=True)
