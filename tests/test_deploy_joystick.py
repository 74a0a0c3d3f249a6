"""Driving a joystick policy in plain MuJoCo (quadjax/deploy/joystick.py, teleop.py and
``python -m quadjax.eval --command / --command-schedule``): the schedule parser, the tracking
figures on a hand-made series, the teleop key mapping, and the CLI on a tiny random policy of a
short-episode joystick config (no training: an ``.npz`` written here)."""

import dataclasses
import json

import numpy as np
import pytest

from quadjax import config as cfg
from quadjax import eval as eval_cli
from quadjax.deploy import joystick, teleop
from quadjax.deploy.load import env_layout_json
from quadjax.deploy.numpy_policy import NumpyPolicy
from quadjax.env.config import CommandConfig
from quadjax.presets import preset

COMMANDS = CommandConfig(enabled=True)


def _save_policy(config: cfg.RunConfig, path):
    """A policy of ``config`` with 8 random hidden units (it stands, more or less), as ``.npz``."""
    obs_dim = sum(size for _, size in env_layout_json(config.env))
    rng = np.random.default_rng(0)
    policy = NumpyPolicy(
        kernels=(0.01 * rng.standard_normal((obs_dim, 8), np.float32),
                 np.zeros((8, 12), np.float32)),
        biases=(np.zeros(8, np.float32), np.zeros(12, np.float32)),
        activation="tanh", obs_mean=np.zeros(obs_dim, np.float32),
        obs_var=np.ones(obs_dim, np.float32),
        metadata={"config": cfg.to_dict(config), "obs_layout": env_layout_json(config.env)},
    )  # fmt: skip
    policy.save(path)
    return path


@pytest.fixture(scope="module")
def tiny_policy(tmp_path_factory):
    """A joystick-preset policy (random, tiny) whose episodes last 1 s."""
    config = preset("joystick")
    config = dataclasses.replace(config, env=dataclasses.replace(config.env, episode_length=50))
    return _save_policy(config, tmp_path_factory.mktemp("joystick") / "tiny.npz")


# ------------------------------------------------------------------------------- schedules


def test_the_course_and_a_file_schedule_parse(tmp_path):
    course = joystick.parse_schedule("course")
    assert course[0] == joystick.Segment(2.0, (0.0, 0.0, 0.0))  # stand 2 s first
    assert course[-1].command == (0.0, 0.0, 0.0) and joystick.duration(course) == 23.0
    commands = [s.command for s in course]
    assert (1.0, 0.0, 0.0) in commands and any(c[2] > 0 for c in commands)
    assert any(c[2] < 0 for c in commands) and any(c[1] for c in commands)
    assert any(c[0] < 0 for c in commands)  # backs up
    path = tmp_path / "mine.json"
    path.write_text("[[1.5, 0.5, 0, 0], [2, 0, 0, -1]]")
    mine = joystick.parse_schedule(str(path))
    assert mine == (joystick.Segment(1.5, (0.5, 0.0, 0.0)), joystick.Segment(2.0, (0, 0, -1.0)))
    at = joystick.schedule_source(joystick.parse_schedule(str(path)))
    assert at(0.0)[0] == 0 and at(1.49)[0] == 0 and at(1.5)[0] == 1 and at(99.0)[0] == 1
    np.testing.assert_array_equal(at(2.0)[1], [0.0, 0.0, -1.0])
    assert joystick.parse_command("1,-0.2,0.5") == (1.0, -0.2, 0.5)


def test_the_starts_schedule_asks_every_command_from_a_stand():
    starts = joystick.parse_schedule("starts")
    commands = [s.command for s in starts]
    assert commands[0::2] == [(0.0, 0.0, 0.0)] * 9  # a stand before and after every command
    moving = commands[1::2]
    assert all(sum(c != 0 for c in command) == 1 for command in moving)  # one axis each
    for axis in range(3):  # both ways on every axis, a slow command among them
        values = [c[axis] for c in moving if c[axis]]
        assert min(values) < 0 < max(values) and min(abs(v) for v in values) <= 0.4
    assert (1.5, 0.0, 0.0) in moving and (-0.6, 0.0, 0.0) in moving  # the v_x range's ends
    assert all(s.seconds > 2 * joystick.SETTLE_S for s in starts)


def test_the_ladder_asks_each_direction_from_a_stand_at_rising_speeds():
    ladder = joystick.parse_schedule("ladder")
    commands = [s.command for s in ladder]
    assert commands[0::2] == [(0.0, 0.0, 0.0)] * 29 and len(commands) == 57
    moving = commands[1::2]
    assert all(sum(c != 0 for c in command) == 1 for command in moving)  # one axis each
    for axis, speeds in ((0, [0.1, 0.2, 0.3, 0.4, 0.5]), (1, [0.1, 0.2, 0.3, 0.4, 0.5]),
                         (2, [0.2, 0.4, 0.6, 0.8])):  # fmt: skip
        values = [c[axis] for c in moving if c[axis]]
        assert values == [sign * v for v in speeds for sign in (1, -1)]  # slow first, both ways
    assert {s.seconds for s in ladder} == {3.0} and sum(s.seconds for s in ladder) == 171.0


@pytest.mark.parametrize(
    "text",
    ["[]", "{}", "[[1, 0, 0]]", "[[0, 1, 0, 0]]", "[[-1, 1, 0, 0]]", '[[1, "a", 0, 0]]',
     "[[1, true, 0, 0]]", "[[1, NaN, 0, 0]]", "not json", "[[1, 0, 0, 0], 3]"],
)  # fmt: skip
def test_bad_schedules_exit_2_with_one_line(text, tmp_path, capsys):
    path = tmp_path / "bad.json"
    path.write_text(text)
    assert eval_cli.main([str(tmp_path / "absent"), "--command-schedule", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1, err


@pytest.mark.parametrize("argv", [["--command-schedule", "nowhere"], ["--command", "1,2"],
                                  ["--command", "1,x,0"], ["--command", "1,inf,0"],
                                  ["--command", "1,0,0", "--command-schedule", "course"],
                                  ["--teleop"], ["--command", "1,0,0", "--sweep"]])  # fmt: skip
def test_bad_command_flags_exit_2_with_one_line(argv, tmp_path, capsys):
    assert eval_cli.main([str(tmp_path / "absent"), *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1, err


def test_a_policy_without_commands_is_refused(tmp_path, capsys):
    path = _save_policy(preset("cpu"), tmp_path / "walker.npz")
    assert eval_cli.main([str(path), "--command", "1,0,0"]) == 2
    assert "not trained with velocity commands" in capsys.readouterr().err


# ------------------------------------------------------------------------------- figures


def test_tracking_figures_of_a_hand_made_series():
    # Control steps k = 0 … 7 of 0.25 s; sample k is taken at (k + 1) · 0.25 s and belongs to the
    # segment of t = k · 0.25 s (the command the step answered), so segment 1 (from 1 s) has the
    # samples at 1.25 … 2.0 s, settled (> 0.5 s into it) at 1.75 and 2.0 s. It falls in segment 1.
    dt = 0.25
    schedule = (joystick.Segment(1.0, (0.0, 0.0, 0.0)), joystick.Segment(1.0, (1.0, 0.0, 0.5)),
                joystick.Segment(1.0, (0.0, 0.0, 0.0)))  # fmt: skip
    t = dt * np.arange(1, 9)
    segment = np.array([0, 0, 0, 0, 1, 1, 1, 1])
    command = np.array([s.command for s in schedule])[segment]
    error = np.zeros((8, 3))
    error[3] = [0.3, 0.0, 0.0]  # segment 0, settled
    error[4] = [5.0, 5.0, 5.0]  # segment 1 at 1.25 s: inside the settle, left out
    error[6], error[7] = [0.2, -0.1, 0.3], [0.2, 0.1, -0.3]
    offset = np.array([0.1, 0.3, 0.2, 0.2, -0.4, 0.0, 0.2, -0.2])  # every sample counts
    feet = np.zeros((8, 4, 2))
    feet[3, 2] = [0.03, 0.04]  # one foot of four slides 5 cm by the last settled sample
    series = {"time_s": t, "segment": segment, "command": command, "velocity": command - error,
              "base_xy": np.stack([0.1 * t, 0.0 * t], axis=1), "feet_xy": feet,
              "cog_offset_in": offset, "cog_dev_in": np.abs(offset)}  # fmt: skip
    out = joystick.tracking_figures(series, schedule, fell=True, ctrl_dt=dt)
    assert out["segments"][0]["stand_feet_m"] == pytest.approx(0.05)
    assert out["segments"][1]["stand_feet_m"] is None and out["overall"]["stand_feet_m"] == 0.05
    seg0, seg1, seg2 = out["segments"]
    assert seg0["cog_dev_in"] == pytest.approx(0.2) and seg0["cog_offset_in"] == pytest.approx(0.2)
    assert seg1["cog_dev_in"] == pytest.approx(0.2) and seg1["cog_offset_in"] == pytest.approx(-0.1)
    assert seg2["cog_dev_in"] is None and seg2["cog_offset_in"] is None
    assert seg0["rms_vx"] == pytest.approx(np.sqrt(0.09 / 2)) and seg0["rms_wz"] == 0.0
    assert seg0["stand_drift_m"] == pytest.approx(0.1 * (1.0 - 0.75)) and not seg0["fell"]
    assert (seg1["rms_vx"], seg1["rms_vy"]) == (pytest.approx(0.2), pytest.approx(0.1))
    assert seg1["rms_wz"] == pytest.approx(0.3) and seg1["stand_drift_m"] is None
    # The signed means of the same samples: v_x short by 0.2 throughout (all bias), v_y and ω_z
    # wobbling about the command (no bias, all of the RMS the wobble).
    assert seg1["bias_vx"] == pytest.approx(0.2) and seg0["bias_vx"] == pytest.approx(0.15)
    assert seg1["bias_vy"] == pytest.approx(0.0) and seg1["bias_wz"] == pytest.approx(0.0)
    assert seg2["bias_wz"] is None and "bias_vx" not in out["overall"]
    assert seg1["reached"] and seg1["fell"]
    assert not seg2["reached"] and seg2["rms_vx"] is None
    overall = out["overall"]
    assert overall["rms_vx"] == pytest.approx(np.sqrt((0.09 + 0.04 + 0.04) / 4))
    assert overall["rms_wz"] == pytest.approx(np.sqrt(0.18 / 4))
    assert overall["fell"] and overall["stand_drift_m"] == seg0["stand_drift_m"]
    assert overall["seconds"] == pytest.approx(2.0)


# ------------------------------------------------------------------------------- teleop


def test_teleop_keys_map_to_the_command_within_the_ranges():
    c = np.zeros(3, np.float32)
    c = teleop.apply_key(c, teleop.KEY_UP, COMMANDS)
    c = teleop.apply_key(c, teleop.KEY_UP, COMMANDS)
    c = teleop.apply_key(c, teleop.KEY_LEFT, COMMANDS)
    c = teleop.apply_key(c, teleop.KEY_E, COMMANDS)
    np.testing.assert_allclose(c, [0.2, 0.1, -0.2], atol=1e-6)
    np.testing.assert_array_equal(teleop.apply_key(c, ord("Z"), COMMANDS), c)  # not a drive key
    np.testing.assert_array_equal(teleop.apply_key(c, teleop.KEY_SPACE, COMMANDS), 0.0)
    for _ in range(30):  # held down: stops at the trained range
        c = teleop.apply_key(c, teleop.KEY_DOWN, COMMANDS)
        c = teleop.apply_key(c, teleop.KEY_RIGHT, COMMANDS)
        c = teleop.apply_key(c, teleop.KEY_Q, COMMANDS)
    np.testing.assert_allclose(c, [-0.6, -0.5, 1.0], atol=1e-6)
    assert "v_x -0.60" in teleop.label(c)


def test_teleop_drives_the_env_through_the_same_command_path(tiny_policy):
    from quadjax.deploy.gym_env import SpotGymEnv
    from quadjax.deploy.load import load

    bundle = load(tiny_policy)
    env = SpotGymEnv(bundle.config.env)
    keys = teleop.Teleop(bundle.config.env.command)
    presses = {2: teleop.KEY_UP, 4: teleop.KEY_Q, 6: teleop.KEY_SPACE}  # at control step k

    def on_step(k):
        if k in presses:
            keys.key_callback(presses[k])

    _, series = joystick.drive(env, bundle.policy, keys.source, 0.16, seed=0, on_step=on_step)
    # A press after step k reaches the command of step k + 1 (8 steps of 20 ms).
    expected = [[0, 0, 0]] * 2 + [[0.1, 0, 0]] * 2 + [[0.1, 0, 0.2]] * 2 + [[0, 0, 0]] * 2
    np.testing.assert_allclose(series["command"], expected, atol=1e-6)
    env.close()


# ------------------------------------------------------------------------------- CLI


def test_eval_command_and_schedule_write_tracking_json_and_plot(tiny_policy, tmp_path, capsys):
    out = tmp_path / "const.json"
    argv = [str(tiny_policy), "--command", "0.5,0,0.2", "--episodes", "1", "--json", str(out)]
    assert eval_cli.main(argv) == 0
    text = capsys.readouterr().out
    assert "command tracking" in text and "overall" in text
    result = json.loads(out.read_text())
    (seg,) = result["tracking"]["summary"]["segments"]
    assert seg["command"] == [0.5, 0.0, 0.2] and seg["seconds"] == pytest.approx(1.0)
    assert result["tracking"]["summary"]["rms_vx"] >= 0
    assert result["settings"]["schedule"] == [[1.0, 0.5, 0.0, 0.2]]
    assert out.with_suffix(".png").stat().st_size > 1000
    schedule = tmp_path / "two.json"
    schedule.write_text("[[0.6, 0, 0, 0], [0.4, 0.3, 0, 0]]")
    argv = [str(tiny_policy), "--command-schedule", str(schedule), "--episodes", "1",
            "--json", str(tmp_path / "s.json")]  # fmt: skip
    assert eval_cli.main(argv) == 0
    result = json.loads((tmp_path / "s.json").read_text())
    segments = result["tracking"]["episodes"][0]["segments"]
    assert [s["command"] for s in segments] == [[0, 0, 0], [0.3, 0, 0]]
    assert 0 <= segments[0]["stand_feet_m"] < 1 and segments[1]["stand_feet_m"] is None
    assert result["episodes"][0]["steps"] == 50 and "cog_dev_in" in result["summary"]
