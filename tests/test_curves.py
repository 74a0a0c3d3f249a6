"""tools/curves.py on hand-made metrics: the per-seed CSV, the table, the plot, bad input."""

from __future__ import annotations

import csv
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("curves", ROOT / "tools" / "curves.py")
curves = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(curves)

# Two seeds, four iterations of 100 env steps per seed; seed 1's error is twice seed 0's.
ERRORS = [[0.8, 0.6, 0.4, 0.2], [1.6, 1.2, 0.8, 0.4]]


def _two_seed_run(run_dir: Path) -> Path:
    run_dir.mkdir()
    with open(run_dir / "metrics.jsonl", "w") as f:
        for j in range(4):
            per_seed = {"tracking_lin_vel_error": [ERRORS[0][j], ERRORS[1][j]], "kl": [0.01, 0.02]}
            row = {"iteration": j + 1, "env_steps": 100 * (j + 1), "per_seed": per_seed}
            row["tracking_lin_vel_error"] = float(np.mean(per_seed["tracking_lin_vel_error"]))
            f.write(json.dumps(row) + "\n")
        f.write('{"iteration": 5, "env_st')  # a line cut by a kill is skipped
    return run_dir


def test_csv_has_one_column_per_seed(tmp_path):
    run = _two_seed_run(tmp_path / "run")
    out = tmp_path / "curve.csv"
    assert curves.main(["csv", str(run), str(out), "--keys", "tracking_lin_vel_error"]) == 0
    rows = list(csv.DictReader(open(out)))
    assert [r["env_steps_per_seed"] for r in rows] == ["100", "200", "300", "400"]
    assert [float(r["tracking_lin_vel_error_s1"]) for r in rows] == ERRORS[1]
    assert list(rows[0]) == ["iteration", "env_steps_per_seed", "tracking_lin_vel_error_s0",
                             "tracking_lin_vel_error_s1"]  # fmt: skip
    # What csv writes, load reads back as the same curves.
    back = curves.load(out)
    np.testing.assert_allclose(back["tracking_lin_vel_error"], ERRORS)
    np.testing.assert_array_equal(back.steps, [100, 200, 300, 400])


def test_older_csv_formats_read_per_seed_and_single_seed(tmp_path):
    seeds = tmp_path / "seeds.csv"
    seeds.write_text("iteration,env_steps,kl_seed0,kl_seed1\n1,10,0.1,0.2\n2,20,0.3,\n")
    got = curves.load(seeds)
    assert got.seeds == 2
    np.testing.assert_allclose(got["kl"], [[0.1, 0.3], [0.2, np.nan]])
    single = tmp_path / "single.csv"
    single.write_text("iteration,env_steps,sps,kl\n1,10,500,0.1\n2,20,510,0.3\n")
    got = curves.load(single)
    assert got.seeds == 1 and got.values["sps"].shape == (1, 2)
    np.testing.assert_allclose(got["kl"], [[0.1, 0.3]])


def test_table_is_the_trailing_mean_at_the_marks(tmp_path):
    runs = {"a": curves.load(_two_seed_run(tmp_path / "run"))}
    text = curves.table(runs, ["tracking_lin_vel_error"], window=2, at=[250, 400, 10_000])
    lines = text.splitlines()
    # 250 picks iteration 2 (200 steps): mean(0.8, 0.6); 400 and 10 000 both pick iteration 4.
    assert lines[2] == "| a | 0 | 200 | 0.700 |"
    assert lines[3] == "| a | 0 | 400 | 0.300 |"
    assert lines[4] == "| a | 1 | 200 | 1.400 |"
    assert lines[5] == "| a | 1 | 400 | 0.600 |"
    assert len(lines) == 6


def test_plot_writes_a_png(tmp_path):
    run = _two_seed_run(tmp_path / "run")
    out = tmp_path / "curves.png"
    assert curves.main(["plot", str(out), "--keys", "tracking_lin_vel_error,kl", f"a={run}"]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    "argv, message",
    [
        (["table", "--keys", "nope", "a=RUN"], "no metric nope"),
        (["table", "--keys", "kl", "RUN"], "expected LABEL=RUN"),
        (["table", "--keys", "kl", "--window", "0", "a=RUN"], "--window 0"),
        (["table", "--keys", "kl", "a=MISSING"], "no such file or directory"),
    ],
)
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, argv, message):
    run = _two_seed_run(tmp_path / "run")
    argv = [a.replace("MISSING", str(tmp_path / "missing")).replace("RUN", str(run)) for a in argv]
    assert curves.main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
