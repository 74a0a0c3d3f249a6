"""The robustness envelope: the margin rule and the search on a known envelope, then the cells on
the plain-MuJoCo env with a toy policy (hold the home pose), and the gait report's files."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from quadjax.deploy import envelope as envlib
from quadjax.deploy.gym_env import SpotGymEnv

ROOT = Path(__file__).resolve().parents[1]


def test_margin_is_the_last_cell_of_the_surviving_run_from_nominal():
    values = (1.0, 0.9, 0.8, 0.7)
    # A lucky cell after a failed one extends nothing.
    assert envlib.margin(values, [1.0, 0.9, 0.8, 1.0], 0.9) == 0.9
    assert envlib.margin(values, [1.0, 1.0, 1.0, 1.0], 0.9) == 0.7
    assert envlib.margin(values, [0.8, 1.0], 0.9) is None  # not even nominal
    assert envlib.margin(values, [1.0, 1.0], 0.9) == 0.9  # the rest not run
    assert envlib.margin(values, [1.0, None, 1.0], 0.9) == 1.0


def test_search_finds_a_known_envelope_and_stops_early():
    # A toy robot: survives while motor strength >= 0.72 and payload <= 15 kg, half the
    # episodes otherwise.
    calls = []

    def run_cell(axis, value):
        calls.append((axis, value))
        ok = value >= 0.72 if axis == "motor_strength" else value <= 15.0
        return {"survival_rate": 1.0 if ok else 0.5, "episodes": 10}

    axes = [envlib.AXES["motor_strength"], envlib.AXES["payload_kg"]]
    out = envlib.search(run_cell, axes, threshold=0.9, stop_after=2)
    assert out["motor_strength"]["margin"] == 0.75 and out["payload_kg"]["margin"] == 14.0
    # 1.0 … 0.75 pass, 0.7 and 0.65 fail, 0.6 is never run; the payload axis runs 0 … 20.
    assert [v for a, v in calls if a == "motor_strength"] == [1.0, 0.9, 0.8, 0.75, 0.7, 0.65]
    # The nominal cell runs once for both axes.
    assert [v for a, v in calls if a == "payload_kg"] == [5.0, 10.0, 14.0, 17.0, 20.0]
    assert out["payload_kg"]["cells"][0] == {"value": 0.0, "survival_rate": 1.0, "episodes": 10}
    cells = out["motor_strength"]["cells"]
    assert cells[-1] == {"value": 0.65, "survival_rate": 0.5, "episodes": 10}


def hold_home(obs):
    return np.zeros(12, np.float32)


def test_cells_perturb_one_axis_and_restore_the_env():
    env = SpotGymEnv(episode_steps=100)
    run = envlib.cell_runner(env, hold_home, episodes=1, seconds=2.0)
    strong = run("motor_strength", 1.0)
    weak = run("motor_strength", 0.05)  # 5 % of the motors cannot hold the robot up
    assert strong["survival_rate"] == 1.0 and weak["survival_rate"] == 0.0
    assert env.motor_strength == 1.0 and env.latency_steps == 0
    loaded = run("payload_kg", 20.0)
    base = env.index.base_body_id
    assert env.model.body_mass[base] == pytest.approx(env._nominal.body_mass[base] + 20.0)
    assert loaded["torque_mean_nm"] > strong["torque_mean_nm"]  # holding 20 kg more
    slippery = run("ground_friction", 0.2)
    assert float(env.params.ground_friction) == pytest.approx(0.2)
    assert slippery["episodes"] == 1
    with pytest.raises(ValueError, match="unknown envelope axis"):
        run("gravity", 2.0)
    env.close()


@pytest.mark.slow
def test_gait_report_writes_the_envelope(spot_smoke_run, tmp_path):
    out = tmp_path / "report"
    cmd = [sys.executable, str(ROOT / "tools" / "gait_report.py"), "--out", str(out),
           "--conditions", "nominal", "--envelope", "--envelope-axes", "latency_steps",
           "--envelope-episodes", "1", f"smoke={spot_smoke_run}"]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads((out / "envelope.json").read_text())
    cells = result["policies"]["smoke@0"]["latency_steps"]["cells"]
    assert [c["value"] for c in cells][:1] == [0] and result["meta"]["threshold"] == 0.9
    assert "latency" in (out / "envelope.md").read_text()
    assert (out / "envelope.png").stat().st_size > 1000
    gait = json.loads((out / "gait.json").read_text())
    assert "torque_sat_max" in gait["smoke@0"]["nominal"]
    # --combine joins earlier reports without evaluating anything.
    other = tmp_path / "other"
    other.mkdir()
    renamed = {"policies": {"again@0": result["policies"]["smoke@0"]}, "meta": result["meta"]}
    (other / "envelope.json").write_text(json.dumps(renamed))
    (other / "gait.json").write_text(json.dumps({"again@0": gait["smoke@0"]}))
    joint = tmp_path / "joint"
    cmd = [sys.executable, str(ROOT / "tools" / "gait_report.py"), "--out", str(joint),
           "--combine", str(out), str(other)]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert set(json.loads((joint / "envelope.json").read_text())["policies"]) == {
        "smoke@0",
        "again@0",
    }
    assert "again@0" in (joint / "gait.md").read_text() and (joint / "envelope.png").exists()
