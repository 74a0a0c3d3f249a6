"""Suite-wide settings. Importing quadjax first applies the XLA:CPU deadlock guard (platform.py).

Timeouts (pyproject.toml): the signal method fails the one test that runs too long; a hang that
keeps the signal from ever being handled ends the run at twice the timeout.
"""

import threading

import pytest
import pytest_timeout

import quadjax  # noqa: F401  (must precede any JAX computation)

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
