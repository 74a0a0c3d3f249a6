"""tools/joystick_targets.py (the worst seed against the joystick bounds) and the file layout that
tools/joystick_eval.sh writes for it; no simulation: hand-made summaries, the committed result
files, and the eval script run with a stand-in for Python."""

import dataclasses
import gzip
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
import curves  # noqa: E402
import joystick_band as jb  # noqa: E402
import joystick_targets as jt  # noqa: E402

from quadjax.config import load_json  # noqa: E402
from quadjax.deploy import joystick  # noqa: E402
from quadjax.presets import preset  # noqa: E402

GOOD = {"episodes": 2, "falls": 0, "rms_vx": 0.05, "rms_vy": 0.04, "rms_wz": 0.07,
        "stand_drift_m": 0.02, "cog_dev_in": 0.10}  # fmt: skip
TORQUE = {"torque_p99_max": 0.6, "torque_sat_max": 0.001}  # the eval's gait summary


def _write(folder: Path, name: str, torque: dict | None = None, **summary) -> None:
    path = folder / name
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps({"tracking": {"summary": {**GOOD, **summary}},
                       "summary": {**TORQUE, **(torque or {})}})  # fmt: skip
    if name.endswith(".gz"):  # as docs/results keeps its 20-course files
        path.write_bytes(gzip.compress(text.encode()))
    else:
        path.write_text(text)


def _worst(table: str) -> dict[str, str]:
    """Each condition's worst-seed row of a ``joystick_targets`` table, by the condition."""
    return {line.split(" | ")[0][2:]: line for line in table.splitlines() if "**worst**" in line}


def _verdict(row: str) -> str:
    return row.split(" | ")[-1]


def _missed(table: str) -> dict[str, str]:
    """The verdict of each condition whose worst seed misses (or keeps less than the margin)."""
    verdicts = {name: _verdict(row) for name, row in _worst(table).items()}
    return {name: verdict for name, verdict in verdicts.items() if "met (" not in verdict}


def _courses_met(table: str) -> bool:
    """Every condition of the issue's course met (the ``starts`` schedule left out)."""
    return set(_missed(table)) <= {jt.STARTS}


def _drift_per_seed(table: str, condition: str = "nominal") -> dict[str, float]:
    """A condition's drift while standing, by seed (the worst row left out)."""
    rows = (line.split(" | ") for line in table.splitlines() if line.startswith(f"| {condition} |"))
    return {cells[1]: float(cells[6]) for cells in rows if "worst" not in cells[1]}


def _shortfalls(table: str) -> list[float]:
    """Each seed's ``starts`` shortfall, in the table's order."""
    rows = (line for line in table.splitlines() if "| shortfall " in line)
    return [float(line.split("| shortfall ")[1].split(" ")[0]) for line in rows]


def _each_condition(folder: Path, seed: int):
    """Each condition and its rows of one seed of ``folder`` (which must have them)."""
    for condition, pattern in jt.CONDITIONS:
        rows = [row for row in jt.read_condition([folder], pattern) if row[0] == seed]
        assert rows, condition
        yield condition, rows


def test_the_worst_seed_is_judged_against_the_bounds(tmp_path, capsys):
    _write(tmp_path, "course_seed0.json")
    _write(tmp_path, "course_seed1.json", rms_wz=0.12)
    _write(tmp_path, "course_table2_seed0.json", episodes=20, falls=1)  # 95 %: met
    _write(tmp_path, "course_table2_seed1.json", episodes=20)
    _write(tmp_path, "envelope20/friction035_seed0.json", episodes=20, cog_dev_in=0.16)
    _write(tmp_path, "envelope20/friction035_seed1.json.gz", episodes=20)
    table, ok = jt.report([tmp_path], "gpu")
    rows = _worst(table)
    assert set(rows) == {"nominal", "Table 2", "ground friction 0.35, 20 courses"}
    assert "0.120" in rows["nominal"] and "met (4% spare)" in rows["nominal"]  # 0.12 of 0.125
    assert "1 / 40" in rows["Table 2"] and "met" in rows["Table 2"]
    assert "**cog_dev_in 0.1600 > 0.15**" in rows["ground friction 0.35, 20 courses"]
    assert "| ground friction 0.35, 20 courses | 1 | 0 / 20 |" in table  # the gzipped one
    assert not ok and jt.main([str(tmp_path)]) == 1
    # The same files against the CPU bounds: met; with 50 % to spare asked: ω_z has 52 %, ΔCoG 47 %.
    assert jt.report([tmp_path], "cpu")[1] and jt.main([str(tmp_path), "--bounds", "cpu"]) == 0
    table, ok = jt.report([tmp_path], "cpu", margin=0.5)
    assert not ok and "cog_dev_in 0.1600: 47% spare" in table and "rms_wz 0.1200" not in table
    # Falls fail a condition; Table 2 fails below 95 % survival on any seed.
    _write(tmp_path, "course_seed1.json", falls=1)
    _write(tmp_path, "course_table2_seed1.json", episodes=20, falls=2)
    table, _ = jt.report([tmp_path], "cpu")
    assert "**falls 1**" in table and "**survival 90%**" in table
    capsys.readouterr()
    assert jt.main([str(tmp_path / "nothing_here")]) == 2
    assert "no course result files" in capsys.readouterr().err
    assert jt.main([str(tmp_path), "--margin", "1.5"]) == 2
    _write(tmp_path, "envelope20/friction035_seed1.json", episodes=20)  # beside its .json.gz
    capsys.readouterr()
    assert jt.main([str(tmp_path)]) == 2 and "one seed in two files" in capsys.readouterr().err
    (tmp_path / "envelope20/friction035_seed1.json").unlink()
    _write(tmp_path, "course_seed1.json", stand_drift_m=None)  # a schedule without a stand
    capsys.readouterr()
    assert jt.main([str(tmp_path)]) == 2 and "no stand_drift_m" in capsys.readouterr().err
    _write(tmp_path, "course_seed1.json", torque={"torque_p99_max": None})
    capsys.readouterr()
    assert jt.main([str(tmp_path)]) == 2 and "no torque_p99_max" in capsys.readouterr().err


def _segment(command, bias, reached=True):
    biases = dict(zip(jt._AXES, (bias if c else 0.0 for c in command), strict=True))
    return {"command": list(command), "reached": reached, **biases}


def _write_starts(folder: Path, seed: int, *segments) -> None:
    text = json.dumps({"tracking": {"summary": GOOD, "episodes": [{"segments": list(segments)}]},
                       "summary": TORQUE})  # fmt: skip
    (folder / f"starts_seed{seed}.json").write_text(text)


def test_a_command_stood_through_from_a_stand_misses_the_shortfall(tmp_path, capsys):
    _write(tmp_path, "course_seed0.json")
    _write(tmp_path, "course_seed1.json")
    stand = _segment((0.0, 0.0, 0.0), 0.0)
    _write_starts(tmp_path, 0, stand, _segment((0.3, 0, 0), 0.06), _segment((0, 0, -0.4), -0.1))
    fell = _segment((0, 0.25, 0), 0.25, reached=False)
    _write_starts(tmp_path, 1, stand, _segment((-0.3, 0, 0), -0.3), fell)
    assert jt.start_shortfall([{"segments": [stand]}]) is None  # nothing asked to move
    assert jt._AXES == joystick.BIAS_KEYS  # the eval's names, kept without importing quadjax
    table, ok = jt.report([tmp_path], "gpu")
    assert "| starts from a stand | 0 | 0 / 2 |" in table and "| shortfall 0.25 |" in table
    assert "| shortfall 1.00 |" in table  # seed 1 stood through −0.3 m/s (the fall not counted)
    assert not ok and "**start_shortfall 1.00 > 0.5**" in _worst(table)["starts from a stand"]
    (tmp_path / "starts_seed1.json").unlink()
    table, ok = jt.report([tmp_path], "gpu", margin=0.6)  # 0.25 of 0.5: half of it spare
    assert not ok and "start_shortfall 0.25: 50% spare" in _worst(table)["starts from a stand"]
    assert jt.report([tmp_path], "gpu", margin=0.3)[1]
    _write(tmp_path, "starts_seed1.json")  # a summary without its segments
    assert jt.main([str(tmp_path)]) == 2
    assert "not a starts result" in capsys.readouterr().err


def test_the_torque_headroom_is_shown_everywhere_and_held_at_nominal(tmp_path):
    """The worst joint's p99 |τ| and time at the limit, per seed and worst; nominal holds the
    walker's target (at the limit on ≤ 1 % of the steps), the other conditions only show it."""
    _write(tmp_path, "course_seed0.json", torque={"torque_p99_max": 0.712})
    _write(tmp_path, "course_seed1.json", torque={"torque_sat_max": 0.0084})
    _write(tmp_path, "envelope/strength075_seed0.json", torque={"torque_sat_max": 0.05})
    _write(tmp_path, "envelope/strength075_seed1.json", torque={"torque_p99_max": 0.97})
    table, ok = jt.report([tmp_path], "gpu")
    rows = _worst(table)
    assert ok and "| 0.71 | 0.8% | met (" in rows["nominal"]  # 0.84 %
    assert "| 0.97 | 5.0% | met (" in rows["motor strength 0.75"]  # shown, not judged
    assert "| nominal | 0 | 0 / 2 | 0.050 | 0.040 | 0.070 | 0.020 | 0.100 | 0.71 | 0.1% |" in table
    table, ok = jt.report([tmp_path], "gpu", margin=0.2)  # 0.84 % of 1 %: 16 % spare
    assert not ok and "**at the torque limit 0.8% of steps: 16% spare**" in _worst(table)["nominal"]
    _write(tmp_path, "course_seed1.json", torque={"torque_sat_max": 0.012})
    table, ok = jt.report([tmp_path], "gpu")
    assert not ok and "**at the torque limit 1.2% of steps > 1%**" in _worst(table)["nominal"]


def test_the_committed_joystick_gpu_results_miss_the_two_corners_docs_name():
    """docs/joystick.md "Where the presets stand": of the former preset's (the standing penalty
    at 0.5, 45 M steps) worst seeds, only ω_z at 40 ms
    (0.1252 over 4 courses, 0.128 over 20) and the mean ΔCoG at μ 0.35 (0.167, 0.162) miss on
    the course; from a stand, every seed stands through one of the ``starts`` commands."""
    table, ok = jt.report([ROOT / "docs/results/joystick_gpu_stand"], "gpu")
    missed = _missed(table)
    assert not ok and set(missed) == {
        "latency 40 ms",
        "latency 40 ms, 20 courses",
        "ground friction 0.35",
        "ground friction 0.35, 20 courses",
        jt.STARTS,
    }
    assert "rms_wz 0.1278 > 0.125" in missed["latency 40 ms, 20 courses"]
    assert "cog_dev_in 0.1618 > 0.15" in missed["ground friction 0.35, 20 courses"]
    assert "start_shortfall 1.01 > 0.5" in missed[jt.STARTS]
    assert table.count("| shortfall 1.0") == 3  # each seed's row: 1.00, 1.01, 1.00
    keys = ("rms_wz", "cog_dev_in", "rms_wz", "cog_dev_in", "start_shortfall")  # CONDITIONS' order
    assert all(key in value for value, key in zip(missed.values(), keys, strict=True))


def test_the_committed_aim_results_meet_the_bounds_on_three_seeds_and_not_on_six():
    """docs/joystick.md "Aiming the CoG term lower": the aim's first three seeds meet every bound
    (ω_z at 40 ms with 9.8 % of it to spare, short of the 10 % a preset keeps); of the three
    seeds of ``--seed 1``, seed 2 barely turns right in place, so the nominal ω_z is missed."""
    aim = ROOT / "docs/results/joystick_gpu_aim"
    table, ok = jt.report([aim], "gpu")
    assert _courses_met(table) and "start_shortfall 0.64 > 0.5" in _worst(table)[jt.STARTS]
    table, ok = jt.report([aim], "gpu", margin=0.1)
    worst = _worst(table)
    missed = [row for name, row in worst.items() if "met (" not in row and name != jt.STARTS]
    assert not ok and len(missed) == 1 and "rms_wz 0.1127: 10% spare" in missed[0]
    assert missed[0].startswith("| latency 40 ms, 20 courses |")
    table, ok = jt.report([aim, aim / "seed1"], "gpu")
    assert not ok and "rms_wz 0.2623 > 0.125" in _worst(table)["nominal"]
    assert "| seed1/2 | 0 / 2 | 0.042 | 0.031 | 0.262 |" in table


def test_the_committed_earlier_actions_results_turn_but_do_not_stand_still():
    """docs/joystick.md "Observing the actions in flight": with the aim and the actions in
    flight observed, seven seeds keep the nominal ω_z well inside its bound, not the 40 ms one
    (0.116 over 20 courses), and four of them drift past the bound while told to stand."""
    earlier = ROOT / "docs/results/joystick_gpu_earlier"
    table, ok = jt.report([earlier, earlier / "seed1", earlier / "seed2"], "gpu", margin=0.1)
    drift = _drift_per_seed(table)
    assert len(drift) == 7 and sum(d > 0.05 for d in drift.values()) == 4
    assert drift["joystick_gpu_earlier/2"] == 0.268 and drift["seed1/1"] == 0.004
    worst = _worst(table)
    assert not ok and "| 0.070 | 0.268 |" in worst["nominal"]  # ω_z met, the drift not
    assert "rms_wz 0.1163: 7% spare" in worst["latency 40 ms, 20 courses"]


def test_the_committed_yaw_weight_results_miss_only_the_drift():
    """docs/joystick.md "Three more levers with the aim": the aim with the yaw weight doubled
    and 50.3 M steps meets ω_z at 40 ms with room (0.086 over 20 courses) and every bound but
    the drift, which seed 2 misses on the weak and the loaded robot."""
    table, ok = jt.report([ROOT / "docs/results/joystick_gpu_aim51w"], "gpu", margin=0.1)
    worst = _worst(table)
    missed = _missed(table)
    assert not ok and all(v.count("**") == 2 and "stand_drift_m" in v for v in missed.values())
    assert "stand_drift_m 0.0652 > 0.05" in missed["14 kg payload, 20 courses"]
    assert "stand_drift_m 0.0535 > 0.05" in missed["motor strength 0.75"]
    assert float(worst["latency 40 ms, 20 courses"].split(" | ")[5]) == 0.086  # ω_z, 31 % inside
    # The weak robot's worst joint: p99 |τ| 0.91 of its limit, at the limit on 0.6 % of steps.
    assert "| 0.130 | 0.91 | 0.6% |" in worst["motor strength 0.75"]
    assert "met (34% spare)" in _verdict(worst["ground friction 0.35, 20 courses"])  # ΔCoG 0.0996
    drift = _drift_per_seed(table)
    assert drift["2"] == 0.047 and drift["0"] == 0.014


def test_the_committed_standing_penalty_results_miss_only_the_loaded_drift():
    """docs/joystick.md "The standing penalty at 1.0 with the aim": over seven seeds every bound
    holds but the drift under 14 kg, which two seeds miss; the three of ``--seed 1`` keep 20 %
    of every bound, and the torque headroom is back under 0.8 of the limit."""
    base = ROOT / "docs/results/joystick_gpu_aim_stand"
    folders = [base, base / "seed1", base / "seed2"]
    table, ok = jt.report(folders, "gpu")
    worst = _worst(table)
    missed = _missed(table)
    assert not ok and set(missed) == {"14 kg payload", "14 kg payload, 20 courses", jt.STARTS}
    assert "start_shortfall 1.02 > 0.5" in missed[jt.STARTS]  # 6 of 7 seeds stand through one
    assert "stand_drift_m 0.0629 > 0.05" in missed["14 kg payload, 20 courses"]
    loaded = _drift_per_seed(table, "14 kg payload, 20 courses")
    assert float(worst["14 kg payload, 20 courses"].split(" | ")[6]) == 0.063 and len(loaded) == 7
    assert sorted(k for k, v in loaded.items() if v > 0.05) == ["joystick_gpu_aim_stand/1",
                                                                 "seed2/0"]  # fmt: skip
    assert max(float(row.split(" | ")[8]) for row in worst.values()) == 0.77  # p99 |τ| / limit
    assert _courses_met(jt.report([base / "seed1"], "gpu", margin=0.2)[0])
    assert "rms_wz" not in "".join(missed.values())  # ω_z at 40 ms: 0.099, 21 % inside
    # docs/joystick.md names seed 0 for users: every condition with 10 % to spare, starts too.
    for condition, rows in _each_condition(base, 0):
        assert not jt.judge(rows, jt.BOUNDS["gpu"], condition, 0.1)[1], condition


def test_the_committed_standing_penalty_at_2_results_meet_every_bound_on_three_seeds_only():
    """docs/joystick.md "The standing penalty at 2.0, the stand-still penalty, and starting from
    a stand": seeds 0–2 keep 19 % of every bound of the course and stand through a slow command
    from a stand; two of the three of ``--seed 1`` drift to or past the bound on the nominal
    course; the stand-still penalty beside 1.0 stands still but one seed does not back up on
    μ 0.35."""
    base = ROOT / "docs/results/joystick_gpu_aim_stand2"
    table, ok = jt.report([base], "gpu", margin=0.1)
    worst = _worst(table)
    verdicts = [_verdict(row) for name, row in worst.items() if name != jt.STARTS]
    assert _courses_met(table) and min(int(v.split("(")[1].split("%")[0]) for v in verdicts) == 19
    assert not ok and "start_shortfall 1.01 > 0.5" in worst[jt.STARTS]  # from a stand: no
    table, ok = jt.report([base, base / "seed1"], "gpu")
    drift = _drift_per_seed(table)
    assert not ok and drift["seed1/2"] == 0.058 and drift["seed1/0"] == 0.050  # 0.0501: over
    assert max(v for k, v in drift.items() if "seed1" not in k) < 0.02
    table, ok = jt.report([ROOT / "docs/results/joystick_gpu_aim_still"], "gpu")
    missed = _missed(table)
    assert not ok and set(missed) == {"ground friction 0.35", "ground friction 0.35, 20 courses",
                                      jt.STARTS}  # fmt: skip
    assert "rms_vx 0.1723 > 0.1" in missed["ground friction 0.35"]
    assert max(_drift_per_seed(table, "14 kg payload, 20 courses").values()) == 0.024


def test_the_committed_preset_results_keep_a_fifth_of_every_bound_of_the_course():
    """docs/joystick.md "The progress term and the axis share": the ``joystick-gpu`` preset's
    three seeds before the linear learning-rate schedule (the axis share 0.2 beside the standing
    penalty at 1.0) keep ≥ 21 % of every bound of the course, the drift ≤ 0.030 m everywhere; from
    a stand seed 0 moves off for every command and seeds 1–2 stand through one or two slow ones.
    The progress term instead, six seeds: the drift past its bound on the weak and the loaded
    robot, five stand through one."""
    base = ROOT / "docs/results/joystick_gpu_aim_axis"
    assert json.loads((base / "config.json").read_text())["env"]["command"]["axis_share"] == 0.2
    table, ok = jt.report([base], "gpu", margin=0.1)
    worst = _worst(table)
    spare = [_verdict(row) for name, row in worst.items() if name != jt.STARTS]
    assert _courses_met(table) and min(int(v.split("(")[1].split("%")[0]) for v in spare) == 21
    assert max(float(row.split(" | ")[6]) for row in worst.values()) == 0.030  # the drift, m
    assert not ok and "start_shortfall 1.00 > 0.5" in worst[jt.STARTS]
    assert "| shortfall 0.36 |" in table and "| shortfall 0.99 |" in table
    # seed 0, the policy named for users before the linear schedule: every condition with 25 % to
    # spare, starts too.
    for condition, rows in _each_condition(base, 0):
        assert not jt.judge(rows, jt.BOUNDS["gpu"], condition, 0.25)[1], condition
    prog = ROOT / "docs/results/joystick_gpu_aim_prog"
    table, ok = jt.report([prog, prog / "seed1"], "gpu", margin=0.1)
    missed = _missed(table)
    assert not ok and "stand_drift_m 0.0574 > 0.05" in missed["14 kg payload"]
    assert "start_shortfall 0.99 > 0.5" in missed[jt.STARTS]
    assert table.count("| shortfall 0.9") == 5 and "| shortfall 0.46 |" in table


def test_the_committed_next_six_preset_seeds_miss_only_the_drift_on_two_of_them():
    """docs/joystick.md "The preset's next six seeds, and the axis share at 0.4": over the nine
    seeds of the preset before the linear learning-rate schedule every bound of the course holds
    but the drift while standing, which two seeds miss (seed 2 of ``--seed 1`` and of ``--seed
    2``); from a stand four of nine fall more than half short of a slow command. The axis share at
    0.4 misses v_y on the nominal course and the loaded drift."""
    base = ROOT / "docs/results/joystick_gpu_aim_axis"
    folders = [base, base / "seed1", base / "seed2"]
    for folder, seed in zip(folders, (0, 1, 2), strict=True):
        config = json.loads((folder / "config.json").read_text())
        assert config["loop"]["seed"] == seed and config["env"]["command"]["axis_share"] == 0.2
    table, ok = jt.report(folders, "gpu")
    missed = _missed(table)
    assert not ok and all("stand_drift_m" in v for k, v in missed.items() if k != jt.STARTS)
    assert "stand_drift_m 0.0849 > 0.05" in missed["14 kg payload"]
    conditions = [condition for condition, _ in jt.CONDITIONS if condition != jt.STARTS]
    drifts = [_drift_per_seed(table, condition) for condition in conditions]
    over = {seed for d in drifts for seed, drift in d.items() if drift > 0.05}
    assert over == {"seed1/2", "seed2/2"}
    shortfalls = _shortfalls(table)
    assert len(shortfalls) == 9 and sum(v > 0.5 for v in shortfalls) == 4
    # the nine-seed table committed beside them is this one, at 10 % margin
    nine = (base / "targets_nine_seeds.md").read_text()
    assert nine.strip() == jt.report(folders, "gpu", margin=0.1)[0].strip()
    table, ok = jt.report([ROOT / "docs/results/joystick_gpu_aim_axis04"], "gpu")
    missed = _missed(table)
    assert not ok and "rms_vy 0.0760 > 0.075" in missed["nominal"]
    assert "stand_drift_m 0.0514 > 0.05" in missed["14 kg payload"]


def test_the_committed_earlier_checkpoints_stand_within_the_bound_on_every_seed():
    """docs/joystick.md "The preset's next six seeds, and the axis share at 0.4": at iterations
    500 and 550 all nine seeds stand within the drift bound under 14 kg; the two that creep at
    the end (seed 2 of ``--seed 1`` and of ``--seed 2``) start to only after 550."""
    base = ROOT / "docs/results/joystick_gpu_aim_axis"
    folders = {"seeds012": base, "seed1": base / "seed1", "seed2": base / "seed2"}
    drift = {}
    for name, folder in folders.items():
        for seed in range(3):
            final = jt.load(folder / f"envelope20/payload14_seed{seed}.json.gz")
            row = [jt.load(base / f"earlier_checkpoints/{name}_seed{seed}_it{it}_payload14.json.gz")
                   for it in (500, 550)] + [final]  # fmt: skip
            assert [r["iteration"] for r in row[:2]] == [500, 550] and row[2]["iteration"] > 550
            assert all(r["settings"]["seed_index"] == seed for r in row)
            drift[name, seed] = [r["tracking"]["summary"]["stand_drift_m"] for r in row]
    assert max(d for v in drift.values() for d in v[:2]) < 0.043  # the bound: 0.05
    assert {k for k, v in drift.items() if v[2] > 0.05} == {("seed1", 2), ("seed2", 2)}
    creeping = [v for k, v in drift.items() if k in {("seed1", 2), ("seed2", 2)}]
    assert all(v[1] < 0.033 and v[2] > 0.067 for v in creeping)  # 550: ≤ 0.032 m; the end: ≥ 0.068


def _last_kl(curve: Path, iterations: int = 100) -> float:
    """A curve.csv's KL per iteration, averaged over its seeds and last ``iterations`` rows."""
    return float(curves.load(curve).values["kl"][:, -iterations:].mean())


def test_the_committed_linear_schedule_results_meet_every_bound_of_the_course_on_nine_seeds():
    """docs/joystick.md "The linear learning-rate schedule": the preset as it now is (the learning
    rate falling to 0) over nine seeds meets every bound of the course, the drift while standing
    ≤ 0.046 m on every condition (a constant rate: 0.085 m); the least spare is ΔCoG on the weak
    robot (7 %) and the drift at μ 0.35 (9 %), one seed's hip reaches its torque limit under 14
    kg (p99 0.99), and five of nine fall more than half short of a command from a stand (a
    constant rate: four). The last updates are small: KL per iteration 0.006 against the constant
    rate's 0.036."""
    base = ROOT / "docs/results/joystick_gpu_lr_linear"
    folders = [base, base / "seed1", base / "seed2"]
    for folder, seed in zip(folders, (0, 1, 2), strict=True):
        config = load_json(folder / "config.json")
        assert config.loop.seed == seed and config.ppo.lr_schedule == "linear"
        assert (config.env, config.ppo) == (preset("joystick-gpu").env, preset("joystick-gpu").ppo)
    table, ok = jt.report(folders, "gpu")
    assert not ok and _courses_met(table)
    conditions = [condition for condition, _ in jt.CONDITIONS if condition != jt.STARTS]
    drifts = [d for c in conditions for d in _drift_per_seed(table, c).values()]
    assert len(drifts) == 9 * len(conditions) and max(drifts) == 0.046
    table, ok = jt.report(folders, "gpu", margin=0.1)
    missed = _missed(table)
    assert set(missed) == {"motor strength 0.75", "ground friction 0.35", jt.STARTS}
    assert "cog_dev_in 0.1388: 7% spare" in missed["motor strength 0.75"]
    assert "stand_drift_m 0.0455: 9% spare" in missed["ground friction 0.35"]
    worst = _worst(table)
    assert worst["14 kg payload, 20 courses"].split(" | ")[8] == "0.99"  # p99 |τ| / limit
    hot = [line for line in table.splitlines() if line.split(" | ")[8:9] == ["0.99"]]
    assert {line.split(" | ")[1] for line in hot if "worst" not in line} == {"seed1/0"}
    shortfalls = _shortfalls(table)
    assert len(shortfalls) == 9 and sum(v > 0.5 for v in shortfalls) == 5
    assert (base / "targets_nine_seeds.md").read_text().strip() == table.strip()
    # the policy README.md and docs/joystick.md name for users, seed 1 of ``--seed 1``: every
    # condition with 25 % to spare, starts too, and its worst joint ≤ 0.77 of the limit (p99).
    named = "docs/results/joystick_gpu_lr_linear/seed1/policy_seed1.npz"
    assert (ROOT / named).is_file() and named in (ROOT / "README.md").read_text()
    assert named in (ROOT / "docs/joystick.md").read_text().replace("\n", " ")
    for condition, rows in _each_condition(base / "seed1", 1):
        assert not jt.judge(rows, jt.BOUNDS["gpu"], condition, 0.25)[1], condition
        assert rows[0][1]["torque_p99_max"] < 0.775, condition
    # docs/joystick.md's table per seed is these files' figures
    docs = (ROOT / "docs/joystick.md").read_text()
    conditions = dict(jt.CONDITIONS)
    for folder, run in zip(folders, ("seeds 0–2", "`--seed 1`", "`--seed 2`"), strict=True):
        for physics in ("nominal", "Table 2"):
            rows = jt.read_condition([folder], conditions[physics])
            assert [seed for seed, _ in rows] == [0, 1, 2]
            for seed, s in rows:
                figures = [f"{s[k]:.3f}" for k in jt.ERRORS]
                row = f"| {run}, {seed} | {physics} | {s['falls']} / {s['episodes']} | "
                assert row + " | ".join(figures) + f" | {s['torque_p99_max']:.2f} | " in docs, row
    constant = ROOT / "docs/results/joystick_gpu_aim_axis"
    assert all(_last_kl(folder / "curve.csv") < 0.007 for folder in folders)
    assert all(_last_kl(f / "curve.csv") > 0.035 for f in (constant, constant / "seed1"))


def test_the_committed_cpu_linear_schedule_results_miss_three_cpu_bounds():
    """docs/joystick.md "The linear schedule on the CPU preset (not adopted)": on ``joystick``
    (2.5 M steps) the schedule leaves the policy less trained: v_x, ω_z and the drift past their
    CPU bounds on the nominal course, the drift more than three times the constant rate's."""
    lin, constant = (
        ROOT / "docs/results/joystick_cpu_lr_linear",
        ROOT / "docs/results/joystick_cpu_starts",
    )
    config = load_json(lin / "config.json")
    assert config.ppo.lr_schedule == "linear" and config.loop.num_seeds == 2
    assert (config.env, dataclasses.replace(config.ppo, lr_schedule="constant")) == (
        preset("joystick").env, preset("joystick").ppo)  # fmt: skip
    table, ok = jt.report([lin], "cpu")
    missed = _missed(table)
    assert not ok and "rms_vx 0.2938 > 0.2" in missed["nominal"]
    assert "rms_wz 0.3490 > 0.25" in missed["nominal"] and "falls 1" in missed[jt.STARTS]
    base = jt.report([constant], "cpu")[0]
    assert max(_drift_per_seed(table).values()) > 3 * max(_drift_per_seed(base).values())
    assert (lin / "targets.md").read_text().strip() == table.strip()


def test_the_cpu_preset_trained_afresh_equals_its_committed_seeds_and_misses_the_starts():
    """docs/joystick.md "The standing penalty at 2.0, the stand-still penalty, and starting from a
    stand": two seeds of ``joystick`` trained again give the committed course figures of
    ``joystick_zero30`` to the last digit, and back up from a stand hardly at all."""
    fresh = ROOT / "docs/results/joystick_cpu_starts"
    committed = ROOT / "docs/results/joystick_zero30"
    for seed in (0, 1):
        new, old = (json.loads((d / f"course_seed{seed}.json").read_text())["tracking"]["summary"]
                    for d in (fresh, committed))  # fmt: skip
        shared = [key for key in old if key != "segments"]  # the eval has figures since
        assert len(shared) > 20 and all(new[key] == old[key] for key in shared), seed
    table, ok = jt.report([fresh], "cpu")
    assert not ok and "start_shortfall 0.97 > 0.5" in _worst(table)[jt.STARTS]
    assert "| shortfall 0.81 |" in table


# A stand-in for `python3 -m quadjax.eval RUN ... --json FILE`: records its arguments and writes
# a result file with one summary, as the real evaluation does.
FAKE_EVAL = """import json, sys
args = sys.argv[1:]
with open(sys.argv[0] + ".calls", "a") as f:
    f.write(json.dumps(args) + "\\n")
out = args[args.index("--json") + 1]
summary = {"episodes": int(args[args.index("--episodes") + 1]), "falls": 0, "rms_vx": 0.05,
           "rms_vy": 0.04, "rms_wz": 0.07, "stand_drift_m": 0.02, "cog_dev_in": 0.1}
gait = {"torque_p99_max": 0.6, "torque_sat_max": 0.001}
segments = [{"command": [0.0, 0.0, 0.0], "reached": True, "bias_vx": 0.0, "bias_vy": 0.0,
             "bias_wz": 0.0},
            {"command": [0.3, 0.0, 0.0], "reached": True, "bias_vx": 0.06, "bias_vy": 0.0,
             "bias_wz": 0.0}]
episodes = [{"segments": segments}]
json.dump({"tracking": {"summary": summary, "episodes": episodes}, "summary": gait}, open(out, "w"))
"""


def test_the_eval_script_writes_what_the_targets_tool_reads(tmp_path):
    fake = tmp_path / "fake_eval.py"
    fake.write_text(FAKE_EVAL)
    shim = tmp_path / "python"  # `$PYTHON -m quadjax.eval ...` runs the stand-in
    shim.write_text(f'#!/bin/sh\nshift 2\nexec {sys.executable} {fake} "$@"\n')
    shim.chmod(0o755)
    out = tmp_path / "out"
    script = str(ROOT / "tools/joystick_eval.sh")
    env = {**os.environ, "PYTHON": str(shim)}
    proc = subprocess.run(["bash", script, "RUN", str(out), "0", "2"], env=env,
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    calls = [
        json.loads(line) for line in (tmp_path / "fake_eval.py.calls").read_text().splitlines()
    ]
    assert len(calls) == 22 and all(c[:4] == ["RUN", "--seed-index", c[2], "--command-schedule"]
                                    for c in calls)  # fmt: skip
    schedules = [c[4] for c in calls]
    assert schedules == (["course"] * 9 + ["starts", "ladder"]) * 2
    latency20 = [
        c for c in calls if "--latency-steps" in c and c[c.index("--episodes") + 1] == "20"
    ]
    assert [c[2] for c in latency20] == ["0", "2"]
    table, ok = jt.report([out], "gpu")
    assert ok and table.count("**worst**") == len(jt.CONDITIONS)  # every condition, both seeds
    assert "| latency 40 ms, 20 courses | 2 | 0 / 20 |" in table
    assert "| starts from a stand | 2 | 0 / 2 |" in table and "shortfall 0.20 |" in table
    band = jb.report(sorted(out.glob("ladder_seed*.json")))  # tools/joystick_band.py reads them
    assert band.count("| 0.3 | – | – | – | – | – |") == 3  # each seed's +v_x 0.3, and the worst
    proc = subprocess.run(["bash", script, "RUN", str(out)], capture_output=True, text=True,
                          timeout=60)  # fmt: skip
    assert proc.returncode == 2 and "usage" in proc.stderr
