"""tools/joystick_band.py (the speed each direction moves off at, from a stand): hand-made
results and the committed ``ladder`` results; no simulation."""

import gzip
import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
import joystick_band as jb  # noqa: E402
from test_joystick_targets import _segment  # noqa: E402  (a one-axis starts segment)


def _write(path: Path, episodes) -> Path:
    stand = _segment((0.0, 0.0, 0.0), 0.0)
    tracking = {"episodes": [{"segments": [stand, *segments]} for segments in episodes]}
    path.write_text(json.dumps({"tracking": tracking}))
    return path


def test_a_direction_moves_off_where_every_faster_command_is_followed(tmp_path):
    # +v_x: 0.1 stood through, 0.2 followed, 0.3 not (a shortfall of 0.6), 0.4 and 0.5 followed.
    first = [_segment((0.1, 0, 0), 0.1), _segment((0.2, 0, 0), 0.05), _segment((0.3, 0, 0), 0.18),
             _segment((0.4, 0, 0), 0.04), _segment((0.5, 0, 0), 0.0),
             _segment((-0.3, 0, 0), -0.3), _segment((0, 0, 0.4), 0.1)]  # fmt: skip
    # A second episode: −v_x 0.3 followed less (0.4 of it) and ω_z 0.4 stood through (0.4).
    second = [_segment((-0.3, 0, 0), -0.12), _segment((0, 0, 0.4), 0.4)]
    path = _write(tmp_path / "a.json", [first, second])
    table = jb.shortfalls(jb.read(path))
    assert table[0] == pytest.approx({0.1: 1.0, 0.2: 0.25, 0.3: 0.6, 0.4: 0.1, 0.5: 0.0})
    assert table[1] == {0.3: 1.0} and table[4] == {0.4: 1.0}  # the larger of two episodes
    assert jb.moves_off(table[0]) == 0.4 and jb.moves_off(table[1]) is None
    assert jb.moves_off({0.2: 0.5, 0.4: 0.1}) == 0.2  # half of a command followed: followed
    rows = jb.report([path]).splitlines()
    assert rows[2] == f"| {path} | 0.4 | > 0.3 | – | – | > 0.4 | – |"
    assert rows[3] == "| **worst** | 0.4 | > 0.3 | – | – | > 0.4 | – |"


def test_segments_not_reached_or_on_two_axes_are_left_out_and_gzip_is_read(tmp_path):
    diagonal = {"command": [0.3, 0.3, 0.0], "reached": True, "bias_vx": 0.3, "bias_vy": 0.3,
                "bias_wz": 0.0}  # fmt: skip
    segments = [_segment((0.2, 0, 0), 0.0), _segment((0.3, 0, 0), 0.3, reached=False), diagonal]
    text = json.dumps({"tracking": {"episodes": [{"segments": segments}]}})
    (tmp_path / "b.json.gz").write_bytes(gzip.compress(text.encode()))
    assert jb.shortfalls(jb.read(tmp_path / "b.json.gz")) == {0: {0.2: 0.0}}


def test_a_file_without_episodes_is_exit_2_with_one_line(tmp_path, capsys):
    (tmp_path / "c.json").write_text(json.dumps({"tracking": {"summary": {}}}))
    assert jb.main([str(tmp_path / "c.json")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and "segments" in err


def test_the_committed_ladders_show_the_band_docs_name():
    """docs/joystick.md "The dead band's width": 44 of the 48 linear directions of the 12
    policies stand through 0.1 m/s; the preset's seed 2 does not back up from a stand below
    0.6 m/s, its seed 0 moves off at 0.4 or less in every direction, and so do the σ-annealed
    seeds."""
    results = ROOT / "docs/results"
    named = ("aim_axis", "aim_stand", "anneal", "stand")  # the section's table, no later folder
    files = sorted(p for n in named for p in results.glob(f"joystick_gpu_{n}/ladder_seed*.json.gz"))
    table = jb.report(files, detail=True)
    rows = {line.split(" | ")[0][2:]: line.split(" | ")[1:] for line in table.splitlines()[2:14]}
    assert len(rows) == 12
    axis = "docs/results/joystick_gpu_aim_axis/ladder_seed"
    assert rows[f"{ROOT}/{axis}2.json.gz"][1] == "> 0.5"
    assert max(float(c.strip(" |")) for c in rows[f"{ROOT}/{axis}0.json.gz"]) == 0.4
    anneal = [v for k, v in rows.items() if "anneal" in k]
    assert len(anneal) == 3 and max(float(c.strip(" |")) for v in anneal for c in v) == 0.4
    assert "| **worst** | 0.4 | > 0.5 | 0.4 | 0.3 | 0.6 | 0.6 |" in table
    tables = [jb.shortfalls(jb.read(p)) for p in files]
    slowest = [t[d][0.1] for t in tables for d in range(4)]  # each linear direction at 0.1 m/s
    assert len(slowest) == 12 * 4 and sum(v > 0.5 for v in slowest) == 44
