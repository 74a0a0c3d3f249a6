"""The suite's timeouts (pyproject.toml, tests/conftest.py), in child pytest runs with this
project's settings: a test past its timeout fails alone and the run goes on; a hang that no signal
reaches still ends the run, with the stacks, at twice the timeout."""

import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

SLOW = """
import time
import pytest

@pytest.mark.timeout(1)
def test_slow():
    time.sleep(60)

def test_after():
    pass
"""

# SIGALRM blocked on the main thread stands for a C++ call that never returns to Python.
HUNG = """
import signal, time
import pytest

@pytest.mark.timeout(1)
def test_hung():
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGALRM})
    time.sleep(60)

def test_never_reached():
    pass
"""


def run_child(tmp_path: Path, source: str) -> subprocess.CompletedProcess:
    shutil.copy(ROOT / "tests" / "conftest.py", tmp_path / "conftest.py")
    (tmp_path / "test_child.py").write_text(source)
    argv = [sys.executable, "-m", "pytest", "-c", str(ROOT / "pyproject.toml"), "-p",
            "no:cacheprovider", str(tmp_path / "test_child.py")]  # fmt: skip
    return subprocess.run(argv, cwd=tmp_path, capture_output=True, text=True, timeout=120)


def test_a_timeout_fails_one_test_and_the_run_goes_on(tmp_path):
    proc = run_child(tmp_path, SLOW)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "timeout method: signal" in proc.stdout
    assert "Failed: Timeout (>1.0s)" in proc.stdout and "1 failed, 1 passed" in proc.stdout


def test_a_hang_past_signals_ends_the_run_at_twice_the_timeout(tmp_path):
    start = time.monotonic()
    proc = run_child(tmp_path, HUNG)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 1, out
    assert time.monotonic() - start < 50  # the hung test would sleep 60 s
    assert "Stack of MainThread" in out and 'test_child.py", line 8, in test_hung' in out
    assert "passed" not in out and "test_never_reached" not in out
