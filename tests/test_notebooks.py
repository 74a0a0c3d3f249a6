"""The tiny-scale reproduction end to end: ``python -m quadjax.experiments all --scale tiny`` once
(four Spot trainings of 10 iterations, plain-MuJoCo evaluations), its result files, then every
notebook in ``experiments/`` executed with papermill on those files.

Cost: about 4 minutes of one core, nearly all of it the XLA compilation of the four trainings; the
run is a background run of the session (tests/conftest.py), done while the other tests run.
"""

import gzip
import json
import os
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "experiments").glob("0*.ipynb"))
FILES = ("optimizers.json", "training_metrics.json", "ablation.json", "deployment.json")


def _tiny_run(base):
    """One tiny run of every experiment, its results in ``base / "results"``; its trainings take
    the cores that this test process leaves free."""
    argv = [sys.executable, "-m", "quadjax.experiments", "all", "--scale", "tiny",
            "--out", str(base / "results"), "--runs-dir", str(base / "runs"),
            "--cache-dir", str(base / "jax_cache"),
            "--jobs", str(max(1, (os.cpu_count() or 2) - 1))]  # fmt: skip
    return {"args": argv, "cwd": ROOT, "timeout": 1700}


BACKGROUND = {"tiny": _tiny_run}  # runs while the rest of the suite does (tests/conftest.py)


@pytest.fixture(scope="module")
def tiny(background):
    """Result directory of the tiny run (shared by the tests below)."""
    proc, base = background.result("tiny")
    assert proc.returncode == 0, proc.stderr[-4000:]
    return base / "results"


@pytest.mark.slow
@pytest.mark.timeout(1800)
def test_tiny_experiment_writes_every_result_file(tiny):
    for name in FILES:
        data = json.loads((tiny / name).read_text())
        prov = data["provenance"]
        assert prov["command"].startswith("python -m quadjax.experiments all --scale tiny")
        assert prov["device"]["platform"] == "cpu" and prov["commit"] and prov["date"]
        for run in data["runs"].values():
            assert run["complete"] and run["seeds"] == 3 and run["iterations_done"] == 10
    opt = json.loads((tiny / "optimizers.json").read_text())
    assert opt["runs"]["sgd"]["config"]["ppo"]["optimizer"] == "sgd"
    assert opt["runs"]["sgd"]["config"]["ppo"]["learning_rate"] == 0.01
    assert len(opt["curves"]["adam"]["reward_mean"]) == 3
    assert len(opt["curves"]["adam"]["reward_mean"][0]) == 10
    assert len(opt["table3"]["sgd"]["reward_sigma"]["values"]) == 3

    t4 = json.loads((tiny / "training_metrics.json").read_text())
    assert [r["milestone"] for r in t4["table4"]] == [128, 256, 384, 512, 640]
    # each milestone is evaluated from its own checkpoint (iterations 2, 4, …, 10 of 64 steps)
    assert [r["eval"]["env_steps"] for r in t4["table4"]] == [128, 256, 384, 512, 640]
    for row in t4["table4"]:
        assert row["eval"]["episodes"] == 3 and not row["eval"]["errors"]
        assert row["reward_mean"]["n"] == 3 and row["eval"]["cog_dev_in"]["n"] == 3

    abl = json.loads((tiny / "ablation.json").read_text())
    assert abl["runs"]["quadratic"]["config"]["env"]["reward"]["cog_penalty"] == "quadratic"

    dep = json.loads((tiny / "deployment.json").read_text())
    assert not dep["dr"]["errors"] and not dep["nodr"]["errors"]
    assert dep["nodr"]["label"].endswith("no domain randomization")
    assert dep["dr"]["randomized"]["episodes"] == 3 and len(dep["dr"]["sweep"]) == 4
    assert len(dep["trace"]["time_s"]) == 150  # 3 s at 50 Hz, no fall at 10 iterations
    for run in ("adam", "nodr"):  # every seed's final policy, one randomized episode each
        assert dep["transfer_by_seed"][run]["transfer_rate"]["n"] == 3
    assert "difference" in dep["transfer_by_seed"]["dr_minus_nodr"]
    t4_torque = [row["eval"]["torque_var_nm2"]["n"] for row in t4["table4"]]
    assert all(n >= 1 for n in t4_torque)  # seeds that stood past the 2 s settle
    for run in ("adam", "sgd", "quadratic", "nodr"):
        with gzip.open(tiny / "runs" / run / "metrics.jsonl.gz", "rt") as f:
            rows = [json.loads(line) for line in f]
        assert len(rows) == 10 and len(rows[0]["per_seed"]["reward_mean"]) == 3
        prov = json.loads((tiny / "runs" / run / "provenance.json").read_text())
        assert prov["outcome"] == "complete" and "quadjax.train" in prov["train_command"]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_committed_notebooks_are_generated_and_stripped(path, tmp_path):
    subprocess.run([sys.executable, str(ROOT / "experiments" / "build_notebooks.py"),
                    str(tmp_path)], check=True, capture_output=True)  # fmt: skip
    assert (tmp_path / path.name).read_text() == path.read_text(), "rerun build_notebooks.py"
    nb = nbformat.read(path, as_version=4)
    assert sum("parameters" in c.metadata.get("tags", []) for c in nb.cells) == 1
    for cell in nb.cells:
        if cell.cell_type == "code":
            assert cell.outputs == [] and cell.execution_count is None


@pytest.mark.slow
@pytest.mark.timeout(1800)
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_executes_at_tiny_scale(path, request, tmp_path):
    import papermill

    # The reward-shape notebook reads no results; the others share the tiny run.
    results = "" if path.stem.startswith("01") else str(request.getfixturevalue("tiny"))
    out = tmp_path / path.name
    papermill.execute_notebook(str(path), str(out), parameters={"scale": "tiny",
                               "results_dir": results}, kernel_name="python3",
                               cwd=str(path.parent), progress_bar=False,
                               start_timeout=300)  # fmt: skip
    nb = nbformat.read(out, as_version=4)
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    assert any("image/png" in o.get("data", {}) for o in outputs), "no figure"
