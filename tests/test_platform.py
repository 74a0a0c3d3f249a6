"""quadjax/platform.py: the XLA:CPU deadlock guard holds in this process and in fresh ones; the
known-bad mujoco / mujoco-mjx guard; the filter of mujoco-mjx's Warp import lines."""

import importlib.metadata
import os
import subprocess
import sys
from pathlib import Path

import pytest

from quadjax import platform

ROOT = Path(__file__).resolve().parents[1]


def test_guard_is_active_in_the_test_process():
    if not platform.cpu_only():
        pytest.skip("guard applies to CPU-only runs")
    assert os.environ.get("NPROC") == "1"


def test_guard_respects_an_explicit_user_value(monkeypatch):
    monkeypatch.setenv("NPROC", "4")
    assert platform.apply_cpu_thread_fix() is False
    assert os.environ["NPROC"] == "4"


def test_cpu_only_follows_jax_platforms(monkeypatch):
    monkeypatch.setenv("JAX_PLATFORMS", "cuda,cpu")
    assert platform.cpu_only() is False
    monkeypatch.setenv("JAX_PLATFORMS", "cpu")
    assert platform.cpu_only() is True


def test_deadlock_trigger_completes_with_the_guard():
    """Four independent batched Cholesky calls: hung 3 of 4 fresh processes without the guard."""
    proc = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "cpu_hang_repro.py"), "--runs", "2", "--idle", "20"],
        capture_output=True,
        text=True,
        timeout=280,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "0 / 2 hung" in proc.stdout


@pytest.mark.parametrize(
    ("mujoco", "mjx", "bad"),
    [
        ("4.0.1", "3.17.0", False),  # the locked pair
        ("4.1.0", "3.17.0", True),  # MjModel has no attribute geom_solmix
        ("4.1.2", "3.17.5", True),
        ("5.0.0", "3.17.0", True),
        ("4.1.0", "4.1.0", False),
        ("3.17.0", "3.17.0", False),
        ("4.1.0rc1", "3.17.0", True),
    ],
)
def test_known_bad_pair(mujoco, mjx, bad):
    assert (platform.known_bad_pair(mujoco, mjx) is not None) is bad


def test_guard_raises_one_line_naming_both_versions(monkeypatch):
    real = importlib.metadata.version
    fake = {"mujoco": "4.1.0", "mujoco-mjx": "3.17.0"}
    monkeypatch.setattr(importlib.metadata, "version", lambda n: fake.get(n) or real(n))
    monkeypatch.setattr(sys, "excepthook", sys.excepthook)  # the guard replaces it
    with pytest.raises(platform.IncompatibleVersions) as err:
        platform.check_mujoco_pair()
    message = str(err.value)
    assert "\n" not in message and "mujoco 4.1.0" in message and "mujoco-mjx 3.17.0" in message


def test_import_quadjax_with_a_bad_pair_prints_one_line():
    code = ("import importlib.metadata as m\nreal = m.version\n"
            "m.version = lambda n: '4.1.0' if n == 'mujoco' else real(n)\n"
            "import quadjax")  # fmt: skip
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                          timeout=120)  # fmt: skip
    assert proc.returncode == 1
    assert proc.stderr.splitlines() == [
        "error: mujoco 4.1.0 does not work with mujoco-mjx 3.17.0 (MjModel has no attribute "
        "geom_solmix); install the locked pair: make setup, or pip install -r locks/cpu-py311.txt"
    ]


class _PrintingLoader:
    def create_module(self, spec):
        return None

    def exec_module(self, module):
        print("Failed to import warp: No module named 'warp'")
        print("Failed to import mujoco_warp: No module named 'warp'")
        print("Failed to import warp: libcuda.so.1: cannot open shared object file")


def test_warp_filter_drops_only_the_warp_is_absent_lines(capsys):
    platform._QuietWarpLoader(_PrintingLoader()).exec_module(object())
    assert capsys.readouterr().out.splitlines() == [
        "Failed to import warp: libcuda.so.1: cannot open shared object file"
    ]


def test_importing_mjx_after_quadjax_prints_no_warp_lines():
    proc = subprocess.run([sys.executable, "-c", "import quadjax, mujoco.mjx"], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "warp" not in proc.stdout + proc.stderr
