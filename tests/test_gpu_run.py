"""tools/gpu_run.sh at tiny scale on the CPU: its steps, deadlines, packing and output limits."""

import json
import os
import subprocess
import sys
import tarfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.slow


def test_tiny_gpu_run_writes_at_most_eight_flat_files(tmp_path):
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}:{os.environ['PATH']}",
               GPU_RUN_SKIP="bench scaling", GPU_SEEDS="2")  # fmt: skip
    out = tmp_path / "out"
    proc = subprocess.run(["bash", str(ROOT / "tools/gpu_run.sh"), str(out), "--tiny"], env=env,
                          capture_output=True, text=True, timeout=600)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    files = sorted(p.name for p in out.iterdir())
    assert len(files) <= 8 and all((out / f).is_file() for f in files), files
    assert all((out / f).stat().st_size <= 16 * 2**20 for f in files)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["tiny"] is True
    assert summary["steps"]["train"]["rc"] == 0
    assert summary["steps"]["bench"] == {"skipped": "GPU_RUN_SKIP"}
    assert summary["steps"]["scaling"] == {"skipped": "GPU_RUN_SKIP"}
    with tarfile.open(out / "gpu_run.tgz") as tar:
        names = tar.getnames()
    assert any(n.endswith("policy_seed1.npz") for n in names)
    assert any(n.endswith("metrics.jsonl") for n in names)
    assert not any("/state" in n for n in names)  # env states stay behind: the policy is enough
    assert "no GPU" in (out / "card.txt").read_text()
