"""Suite-wide settings and shared fixtures.

Compiles, not runs, dominate the suite on a CPU, so before JAX starts (and for every subprocess,
which inherits the environment):

- XLA:CPU compiles without backend optimizations (``quadjax.platform.FAST_COMPILE_XLA_FLAGS``, as
  the tiny experiment scale does); measured on tests/test_env_spot.py: 30 % less CPU time.
- One persistent JAX compilation cache per session: a program compiled once, in this process, a CLI
  child or a re-created closure with the same HLO, is loaded instead of compiled again.

Importing quadjax (which imports no JAX) applies the XLA:CPU deadlock guard (platform.py), which
keeps every process on one XLA:CPU thread: the second core is used by BACKGROUND runs instead
(below).

Timeouts (pyproject.toml): the signal method fails the one test that runs too long; a hang that
keeps the signal from ever being handled ends the run at twice the timeout.
"""

import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pytest

import quadjax  # noqa: F401  (imports no JAX; must precede any JAX computation)
from quadjax.platform import FAST_COMPILE_XLA_FLAGS

# A user's XLA_FLAGS come after these and win.
os.environ["XLA_FLAGS"] = " ".join(
    [*FAST_COMPILE_XLA_FLAGS, os.environ.get("XLA_FLAGS", "")]
).strip()

_OWN_CACHE = "JAX_COMPILATION_CACHE_DIR" not in os.environ
if _OWN_CACHE:  # a developer's own (persistent) cache dir is used as given
    os.environ["JAX_COMPILATION_CACHE_DIR"] = tempfile.mkdtemp(prefix="quadjax-test-jit-")
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "1")

import pytest_timeout  # noqa: E402

# --------------------------------------------------------------------------------------- TIMEOUTS

HARD_FACTOR = 2
"""A test still running at this multiple of its timeout is hung where no signal gets through (a
deadlock in C++): end the run with every thread's stack, as the thread method does."""
_HARD_TIMER = pytest.StashKey[threading.Timer]()


def _end_hung_run(item, settings) -> None:
    _BACKGROUND.stop()
    pytest_timeout.timeout_timer(item, settings)  # dumps the stacks, then os._exit(1)


@pytest.hookimpl
def pytest_timeout_set_timer(item, settings):
    hard = settings._replace(timeout=HARD_FACTOR * settings.timeout)
    timer = threading.Timer(hard.timeout, _end_hung_run, (item, hard))
    timer.daemon = True
    timer.start()
    item.stash[_HARD_TIMER] = timer
    # None: pytest-timeout's own hook then sets the per-test (signal) timer.


@pytest.hookimpl
def pytest_timeout_cancel_timer(item):
    if (timer := item.stash.get(_HARD_TIMER, None)) is not None:
        timer.cancel()


# ------------------------------------------------------------------------------------- BACKGROUND

ROOT = Path(__file__).resolve().parents[1]


class Background:
    """The long subprocess runs that tests check (a CLI training, the bench, the tiny experiment),
    run one after another in a background thread from the end of collection on, on the core this
    process leaves free, while this process runs the other tests.

    A test module declares its runs in ``BACKGROUND = {name: make_run}``; ``make_run(directory)``
    returns the keyword arguments of ``subprocess.run`` (``args`` and ``timeout`` required) for a
    fresh directory. Tests read a run through a fixture that calls ``background.result(name)``,
    which waits for it and gives ``(CompletedProcess, directory)``. Every test of such a module
    counts as a reader of all its runs, unless the module names each run's fixture in
    ``BACKGROUND_READERS = {fixture: name}``: then a test reads the runs of the fixtures it uses,
    and a selection of its tests starts only those (``_background_runs``). Readers (and the tests
    that use ``spot_smoke_run``) run after all the others (by then, their runs have had the most
    time), and the runs start in the order those tests come (a module may set ``BACKGROUND_LAST
    = True`` to come after the others).
    """

    def __init__(self) -> None:
        self._runs: dict[str, tuple[dict, Path]] = {}
        self._done: dict[str, threading.Event] = {}
        self._results: dict[str, subprocess.CompletedProcess | BaseException] = {}
        self._proc: subprocess.Popen | None = None
        self._stopped = False
        self.times: dict[str, tuple[float, float]] = {}  # name: (start, end), time.monotonic()

    def add(self, name: str, make_run) -> None:
        if name not in self._runs:
            directory = Path(tempfile.mkdtemp(prefix=f"quadjax-test-{name}-"))
            self._runs[name] = (make_run(directory), directory)
            self._done[name] = threading.Event()

    def start(self) -> None:
        if self._runs:
            threading.Thread(target=self._lane, name="background runs", daemon=True).start()

    def _lane(self) -> None:
        for name, (kwargs, _) in self._runs.items():
            start = time.monotonic()
            self._results[name] = self._run(**kwargs)
            self.times[name] = (start, time.monotonic())
            self._done[name].set()

    def _run(self, args, timeout, **kwargs) -> subprocess.CompletedProcess | BaseException:
        if self._stopped:
            return RuntimeError("the test session ended before this run started")
        kwargs = {"stdout": subprocess.PIPE, "stderr": subprocess.PIPE, "text": True, **kwargs}
        try:
            with subprocess.Popen(args, **kwargs) as self._proc:
                try:
                    out, err = self._proc.communicate(timeout=timeout)
                except subprocess.TimeoutExpired as exc:
                    self._proc.kill()
                    self._proc.communicate()
                    return exc
            return subprocess.CompletedProcess(args, self._proc.returncode, out, err)
        except Exception as exc:  # handed to the test that reads the run
            return exc

    def result(self, name: str) -> tuple[subprocess.CompletedProcess, Path]:
        if name not in self._runs:
            raise KeyError(f"no background run {name!r} was started for the selected tests")
        self._done[name].wait()
        result = self._results[name]
        if isinstance(result, BaseException):
            raise result
        return result, self._runs[name][1]

    def stop(self) -> None:
        self._stopped = True
        if self._proc is not None and self._proc.poll() is None:
            self._proc.kill()
        for _, directory in self._runs.values():
            shutil.rmtree(directory, ignore_errors=True)


_BACKGROUND = Background()
_SESSION_START = time.monotonic()


def _spot_smoke(directory: Path) -> dict:
    """A smoke-preset training of the real Spot env (2 iterations) through the CLI."""
    argv = [sys.executable, "-m", "quadjax.train", "--preset", "smoke", "--run-dir",
            str(directory / "run")]  # fmt: skip
    return {"args": argv, "cwd": ROOT, "timeout": 900}


def _background_runs(item) -> dict:
    """The background runs ``item`` reads: the smoke training if it uses ``spot_smoke_run``;
    of its module's ``BACKGROUND``, those that the module's ``BACKGROUND_READERS`` ({fixture:
    run name}) name for the fixtures the item uses, or, in a module without it, all of them (a
    test may ask for a reader fixture while it runs, ``request.getfixturevalue``, as
    tests/test_notebooks.py does, so only a module that names its readers is split by them)."""
    runs = {"spot_smoke": _spot_smoke} if "spot_smoke_run" in item.fixturenames else {}
    module = getattr(item.module, "BACKGROUND", {})
    readers = getattr(item.module, "BACKGROUND_READERS", None)
    if readers is None:
        return {**runs, **module}
    chosen = {run: module[run] for fixture, run in readers.items() if fixture in item.fixturenames}
    return {**runs, **chosen}


def pytest_collection_modifyitems(items):
    # Stable: readers of background runs last, those of a module with ``BACKGROUND_LAST`` (whose
    # readers have nothing to do after their run) after the others, so its run goes last too.
    items.sort(key=lambda item: (bool(_background_runs(item)),
                                 getattr(item.module, "BACKGROUND_LAST", False)))  # fmt: skip


def pytest_collection_finish(session):
    if session.config.option.collectonly:
        return
    for item in session.items:
        for name, make_run in _background_runs(item).items():
            _BACKGROUND.add(name, make_run)
    _BACKGROUND.start()


@pytest.fixture(scope="session")
def background() -> Background:
    return _BACKGROUND


# --------------------------------------------------------------------------------------- FIXTURES


@pytest.fixture(scope="session")
def spot_smoke_run(background) -> Path:
    """Run directory of one smoke-preset training of the real Spot env (2 iterations, through
    ``python -m quadjax.train``), shared by every test that needs a Spot run or checkpoint
    (read-only: copy it to change it)."""
    proc, directory = background.result("spot_smoke")
    assert proc.returncode == 0, proc.stderr[-3000:]
    return directory / "run"


def pytest_terminal_summary(terminalreporter):
    """The background lane's runs, when each started and how long it took (seconds from the
    session's start): the lane is as likely as the test process to set the suite's wall time."""
    if not _BACKGROUND.times:
        return
    origin = _SESSION_START
    rows = [f"{name} {start - origin:.0f}+{end - start:.0f} s"
            for name, (start, end) in _BACKGROUND.times.items()]  # fmt: skip
    terminalreporter.write_line("background lane (start+duration): " + ", ".join(rows))


def pytest_unconfigure(config):
    _BACKGROUND.stop()
    if _OWN_CACHE:
        shutil.rmtree(os.environ["JAX_COMPILATION_CACHE_DIR"], ignore_errors=True)
