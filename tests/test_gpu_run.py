"""tools/gpu_run.sh and tools/gpu_paper.sh at tiny scale on the CPU: their steps, deadlines,
packing and output limits."""

import json
import os
import re
import shutil
import subprocess
import sys
import tarfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.slow


def _tiny(script: str, directory, **env: str) -> dict:
    """A background run of ``bash tools/SCRIPT DIR/out --tiny`` with this venv's python first on
    PATH and ``env`` added."""
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}:{os.environ['PATH']}", **env)
    argv = ["bash", str(ROOT / "tools" / script), str(directory / "out"), "--tiny"]
    return {"args": argv, "env": env, "timeout": 600}


def _tiny_gpu_run(directory):
    """tools/gpu_run.sh --tiny with two vmapped seeds, bench, ablation and scaling left out (the
    ablation is more trainings of the same command; its plumbing is checked by hand), and the
    train step's deadline set by GPU_RUN_DEADLINES and two extra arguments by GPU_RUN_TRAIN_ARGS."""
    return _tiny("gpu_run.sh", directory, GPU_RUN_SKIP="bench ablation joystick scaling",
                 GPU_SEEDS="2", GPU_RUN_DEADLINES="120 300 240",
                 GPU_RUN_TRAIN_ARGS="--std-max 2.0 --std-max-final 1.5")  # fmt: skip


def _tiny_gpu_paper(directory):
    """tools/gpu_paper.sh --tiny, one run at a time, stopped at a 10 s deadline."""
    return _tiny("gpu_paper.sh", directory, GPU_PAPER_DEADLINE_S="10", GPU_PAPER_JOBS="1",
                 GPU_PAPER_RUNS=str(directory / "runs"))  # fmt: skip


# Both run while the rest of the suite does (conftest.py), last: their readers only check files.
BACKGROUND = {"tiny_gpu_paper": _tiny_gpu_paper, "tiny_gpu_run": _tiny_gpu_run}
BACKGROUND_READERS = {"paper_run": "tiny_gpu_paper", "gpu_run": "tiny_gpu_run"}  # fixture: run
BACKGROUND_LAST = True


@pytest.fixture(scope="module")
def paper_run(background):
    return background.result("tiny_gpu_paper")


@pytest.fixture(scope="module")
def gpu_run(background):
    return background.result("tiny_gpu_run")


def test_tiny_gpu_paper_packs_each_started_run_without_trainer_state(paper_run):
    """The plumbing of tools/gpu_paper.sh (setup, deadline, one pack per run, summary), not the
    training (tests/test_notebooks.py)."""
    proc, directory = paper_run
    out = directory / "out"
    files = sorted(p.name for p in out.iterdir())
    assert len(files) <= 8 and all((out / f).is_file() for f in files), files
    assert {"card.txt", "paper.log", "summary.json"} <= set(files)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scale"] == "tiny" and summary["deadline_s"] == 10
    assert proc.returncode == summary["rc"] == 1, proc.stderr[-2000:]  # the runs did not finish
    assert summary["packed"] and all(f"paper_{name}.tgz" in files for name in summary["packed"])
    log = (out / "paper.log").read_text()
    assert "stopped at the deadline" in log or "not started, out of time" in log
    started = sorted(p.stem for p in (directory / "runs").glob("*.log"))  # the runner's logs
    assert sorted(summary["packed"]) == started, (summary["packed"], started)
    for name in summary["packed"]:
        with tarfile.open(out / f"paper_{name}.tgz") as tar:
            names = tar.getnames()
        # Its log always; its run dir where it got that far (a loaded machine may stop the
        # first run at the 10 s deadline before it writes one).
        assert f"{name}.log" in names and (name in names) == (directory / "runs" / name).is_dir()
        assert not any("/state" in n for n in names), names


def test_tiny_gpu_run_writes_at_most_eight_flat_files(gpu_run):
    proc, directory = gpu_run
    out = directory / "out"
    assert proc.returncode == 0, proc.stderr[-2000:]
    files = sorted(p.name for p in out.iterdir())
    assert len(files) <= 8 and all((out / f).is_file() for f in files), files
    assert all((out / f).stat().st_size <= 16 * 2**20 for f in files)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["tiny"] is True
    assert summary["steps"]["train"]["rc"] == 0
    assert summary["steps"]["train"]["deadline_s"] == 300  # GPU_RUN_DEADLINES, not --tiny's 240
    assert summary["steps"]["bench"] == {"skipped": "GPU_RUN_SKIP"}
    assert summary["steps"]["scaling"] == {"skipped": "GPU_RUN_SKIP"}
    assert summary["steps"]["ablation"] == {"skipped": "GPU_RUN_SKIP"}
    with tarfile.open(out / "gpu_run.tgz") as tar:
        names = tar.getnames()
        config = json.load(tar.extractfile(next(n for n in names if n.endswith("gpu/config.json"))))
    assert any(n.endswith("policy_seed1.npz") for n in names)
    assert any(n.endswith("metrics.jsonl") for n in names)
    assert config["ppo"]["std_max"] == 2.0 and config["ppo"]["std_max_final"] == 1.5  # extra args
    assert not any("/state" in n for n in names)  # env states stay behind: the policy is enough
    card = (out / "card.txt").read_text()
    assert "no GPU" in card and summary["card"] == "no GPU"
    assert "wheels installed: none (mujoco importable)" in card  # nothing installed over the venv
    # the suite's own compilation cache, kept; on a GPU host the checkout's .jax_cache/
    assert f"compilation cache: {os.environ['JAX_COMPILATION_CACHE_DIR']}, " in card


def test_card_names_the_tree_that_ran_even_under_an_older_git(tmp_path):
    """tools/gpu_setup.sh's card line 2 in a scratch repository: HEAD's commit and tree when the
    files are HEAD's; "+changes" and the files' own tree when they differ, as on a device whose
    copy of the checkout carries an older .git (files of commit B, HEAD at A); a given
    QUADJAX_COMMIT is kept."""
    repo = tmp_path / "repo"
    (repo / "tools").mkdir(parents=True)
    shutil.copy(ROOT / "tools/gpu_setup.sh", repo / "tools/gpu_setup.sh")
    shim = tmp_path / "bin/python3"  # "mujoco importable" and a version line, without the imports
    shim.parent.mkdir()
    shim.write_text("#!/bin/sh\necho jax 0 mujoco 0\n")
    shim.chmod(0o755)
    env = dict(os.environ, PATH=f"{shim.parent}:{os.environ['PATH']}",
               GIT_AUTHOR_NAME="t", GIT_AUTHOR_EMAIL="t@t", GIT_COMMITTER_NAME="t",
               GIT_COMMITTER_EMAIL="t@t")  # fmt: skip
    env.pop("QUADJAX_COMMIT", None)

    def git(*args: str) -> str:
        return subprocess.run(["git", "-C", str(repo), *args], env=env, check=True,
                              capture_output=True, text=True).stdout.strip()  # fmt: skip

    def card(name: str, **extra: str) -> tuple[str, str]:
        out = tmp_path / name
        subprocess.run(["bash", "-c", f". tools/gpu_setup.sh {out}"], cwd=repo, check=True,
                       env={**env, **extra}, capture_output=True, timeout=120)  # fmt: skip
        line = (out / "card.txt").read_text().splitlines()[1]
        match = re.fullmatch(r"commit (\S+), tree ([0-9a-f]{12})", line)
        assert match, line
        return match.groups()

    git("init", "-q")
    (repo / "a.txt").write_text("a\n")
    git("add", "-A")
    git("commit", "-qm", "A")
    a = git("rev-parse", "--short", "HEAD")
    assert card("clean") == (a, git("rev-parse", "HEAD^{tree}")[:12])
    (repo / "a.txt").write_text("b\n")
    git("commit", "-qam", "B")
    b_tree = git("rev-parse", "HEAD^{tree}")[:12]
    git("reset", "-q", "--soft", a)  # B's files under A's .git
    assert card("stale") == (f"{a}+changes", b_tree)
    assert card("given", QUADJAX_COMMIT="0123abc") == ("0123abc", b_tree)
    (repo / "new.txt").write_text("untracked, not ignored: it runs too\n")
    commit, tree = card("untracked")
    assert commit == f"{a}+changes" and tree != b_tree
