"""``python -m quadjax.eval`` and ``quadjax.export`` on checkpoints trained in the test session.

The session's smoke-preset run of the real Spot env (``spot_smoke_run``, tests/conftest.py) gives
the checkpoint; a point-mass run gives a checkpoint of the wrong task.
"""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import pytest

from quadjax import eval as eval_cli
from quadjax import export as export_cli
from quadjax.deploy import evaluate as ev
from quadjax.deploy import tables
from quadjax.deploy.numpy_policy import NumpyPolicy
from quadjax.deploy.perturb import NoisyPolicy
from quadjax.env.reward import INCH
from quadjax.train import main as train_main

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def spot_run(spot_smoke_run):
    return spot_smoke_run


@pytest.fixture(scope="module")
def toy_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("toy")
    argv = ["--preset", "smoke", "--task", "point_mass", "--run-dir", str(run_dir), "--overwrite"]
    assert train_main(argv) == 0
    return run_dir


# ------------------------------------------------------------------------------- metrics


def test_episode_metrics_by_hand():
    dt, nominal = 0.5, 0.40
    trace = ev.Trace()
    heights = [0.30, 0.40, 0.41, 0.39, 0.42, 0.40]  # t = 0.5 … 3.0 s; settled: t > 2 s
    for k, h in enumerate(heights):
        info = {"com_height_m": h, "cog_dev_in": abs(h - nominal) / INCH,
                "cog_offset_in": (h - nominal) / INCH,
                "forward_velocity": 0.1 * k, "abs_torque_nm": np.full(12, float(k)),
                "torque_limit_nm": np.full(12, 45.0),
                "base_pos_m": np.array([0.2 * (k + 1), 0.0, 0.4]),
                "base_quat": np.array([1.0, 0.0, 0.0, 0.0]), "base_vel_m_s": np.zeros(3),
                "foot_force_n": np.zeros(4), "foot_speed_m_s": np.zeros(4)}  # fmt: skip
        trace.add(reward=float(k), info=info)
    m = ev.episode_metrics(trace, start_x_m=0.05, fell=True, ctrl_dt=dt, settle_s=2.0)
    settled = np.array([0.42, 0.40])  # t = 2.5, 3.0
    assert m["steps"] == 6 and m["duration_s"] == 3.0 and m["fell"] is True
    assert m["cog_osc_in"] == pytest.approx(0.02 / INCH)
    assert m["cog_std_in"] == pytest.approx(np.std(settled) / INCH)
    assert m["cog_dev_in"] == pytest.approx(np.mean(np.abs(np.array(heights) - nominal)) / INCH)
    assert m["cog_offset_in"] == pytest.approx((np.mean(heights) - nominal) / INCH)  # −0.013 m
    assert m["forward_velocity"] == pytest.approx(0.25)
    assert m["distance_m"] == pytest.approx(1.2 - 0.05)
    assert m["reward_mean"] == pytest.approx(2.5) and m["return"] == pytest.approx(15.0)
    assert m["torque_mean_nm"] == pytest.approx(2.5)
    assert m["torque_var_nm2"] == pytest.approx(np.var([4.0, 5.0]))  # the settled steps' means
    short = ev.episode_metrics(trace, 0.0, False, ctrl_dt=0.1, settle_s=2.0)
    assert short["cog_osc_in"] is None and short["cog_std_in"] is None
    assert short["torque_var_nm2"] is None


def test_torque_saturation_of_a_hand_made_trace():
    # 100 steps; joint 4 (fr_hy) sits at its 45 N·m limit on 30 steps, joint 2 (fl_kn) reaches
    # 98 % of its 115 N·m limit on 5, the rest stay at half their limits.
    limits = np.tile([45.0, 45.0, 115.0], 4)
    torque = np.tile(0.5 * limits, (100, 1))
    torque[:30, 4] = 45.0
    torque[:5, 2] = 0.98 * 115.0
    torque[5:7, 2] = 0.979 * 115.0  # just below the line: not saturated
    m = ev.torque_headroom(torque, limits)
    expected = np.zeros(12)
    expected[4], expected[2] = 0.30, 0.05
    np.testing.assert_allclose(m["torque_sat"], expected)
    assert m["torque_sat_max"] == pytest.approx(0.30) and m["torque_sat_joint"] == "fr_hy"
    p99 = m["torque_p99"]
    assert p99[4] == pytest.approx(1.0) and p99[0] == pytest.approx(0.5)
    assert m["torque_p99_max"] == pytest.approx(1.0)
    # A weaker motor saturates at its own, lower limit.
    weak = ev.torque_headroom(np.tile(0.5 * limits, (10, 1)), 0.5 * limits)
    assert weak["torque_sat_max"] == 1.0
    # Summaries pool steps: 30 of 100 and 0 of 300 saturated steps make 30 of 400.
    eps = [
        {"fell": False, "steps": 100, **m},
        {"fell": False, "steps": 300, **ev.torque_headroom(np.zeros((300, 12)), limits)},
    ]
    s = ev.summarize(eps)
    assert s["torque_sat"][4] == pytest.approx(30 / 400) and s["torque_sat_joint"] == "fr_hy"
    assert s["torque_p99"][4] == pytest.approx(0.5)  # the mean of the episodes' percentiles
    assert ev.torque_headroom(np.zeros((0, 12)), limits)["torque_sat"] is None


def test_summary_counts_falls_and_skips_missing():
    eps = [
        {"fell": True, "steps": 10, "duration_s": 0.2, "cog_osc_in": None, "cog_std_in": None,
         "cog_dev_in": 1.0, "forward_velocity": 0.0, "distance_m": 0.0, "reward_mean": 0.1,
         "return": 1.0, "torque_mean_nm": 5.0},
        {"fell": False, "steps": 100, "duration_s": 2.0, "cog_osc_in": 0.4, "cog_std_in": 0.1,
         "cog_dev_in": 3.0, "forward_velocity": 0.2, "distance_m": 0.4, "reward_mean": 0.5,
         "return": 50.0, "torque_mean_nm": 7.0},
    ]  # fmt: skip
    s = ev.summarize(eps)
    assert (s["episodes"], s["falls"], s["survival_rate"], s["steps"]) == (2, 1, 0.5, 110)
    assert s["cog_osc_in"] == 0.4 and s["cog_dev_in"] == 2.0 and s["torque_mean_nm"] == 6.0
    # CoG figures only from episodes that did not fall; the rest from all of them.
    eps[0]["cog_osc_in"], eps[0]["cog_std_in"] = 9.0, 3.0
    s = ev.summarize(eps)
    assert s["cog_osc_in"] == 0.4 and s["cog_std_in"] == 0.1 and s["reward_mean"] == 0.3
    assert ev.summarize(eps[:1])["cog_osc_in"] is None
    assert set(s) == set(ev.SUMMARY_KEYS)
    # The fallen episodes' CoG figures are reported apart, never mixed into the walkers'.
    assert s["cog_osc_in_fallen"] == 9.0 and s["cog_std_in_fallen"] == 3.0


def test_summary_of_signed_drifts_and_their_magnitudes():
    eps = [{"fell": False, "steps": 5, "heading_drift_deg": h, "lateral_drift_m": y}
           for h, y in ((30.0, -1.0), (-10.0, 3.0))]  # fmt: skip
    s = ev.summarize(eps)
    assert s["heading_drift_deg"] == 10.0 and s["heading_drift_abs_deg"] == 20.0
    assert s["lateral_drift_m"] == 1.0 and s["lateral_drift_abs_m"] == 2.0
    assert s["cog_osc_in"] is None and s["cog_osc_in_fallen"] is None


def test_noisy_policy_acts_as_in_training():
    class Mean:  # a hand-made policy: the mean is the first 3 entries of the observation
        def mean(self, obs):
            return obs[..., :3]

    obs = np.array([0.2, -1.5, 3.0, 9.0], np.float32)
    np.testing.assert_array_equal(NoisyPolicy(Mean(), 0.0)(obs), np.float32([0.2, -1.0, 1.0]))
    draws = np.array([NoisyPolicy(Mean(), 0.1, seed=s)(obs) for s in range(2000)])
    assert draws.dtype == np.float32 and draws.min() >= -1.0 and draws.max() <= 1.0
    np.testing.assert_allclose(draws[:, 0].mean(), 0.2, atol=0.01)
    np.testing.assert_allclose(draws[:, 0].std(), 0.1, rtol=0.05)
    # The noise goes on the unclipped mean: a mean far past the limit stays clipped.
    assert np.all(draws[:, 2] == 1.0) and np.all(draws[:, 1] == -1.0)
    one, two = NoisyPolicy(Mean(), 0.1, seed=3), NoisyPolicy(Mean(), 0.1, seed=3)
    np.testing.assert_array_equal([one(obs) for _ in range(3)], [two(obs) for _ in range(3)])
    with pytest.raises(ValueError, match="mean"):
        NoisyPolicy(lambda obs: obs, 0.1)  # an ONNX runner has no mean
    with pytest.raises(ValueError, match=">= 0"):
        NoisyPolicy(Mean(), -0.1)


def test_tables_fit_130_characters():
    for columns in (tables.EPISODE_COLUMNS, tables.SWEEP_COLUMNS):
        assert len(tables.header(columns)) <= 130
    row = {"episode": "mean", "fell": "10/10", "heading_drift_deg": -123.456,
           "lateral_drift_m": 45.678, "cog_osc_in": 1.5, "steps": 1000}  # fmt: skip
    line = tables.row(row, tables.EPISODE_COLUMNS)
    assert len(line) == len(tables.header(tables.EPISODE_COLUMNS))
    assert "-123.5" in line and "+45.68" in line


def test_robustness_flags_parse():
    args = eval_cli.build_parser().parse_args(
        ["ckpt", "--latency-steps", "2", "--motor-strength", "0.8", "--obs-noise",
         "gyro=0.05,joint_vel=0.1", "--push-force", "100", "--push-direction", "45",
         "--sweep-latency", "0,1"]
    )  # fmt: skip
    assert (args.latency_steps, args.motor_strength) == (2, 0.8)
    assert args.obs_noise == {"gyro": 0.05, "joint_vel": 0.1}
    assert args.push_direction == {"direction": "fixed", "angle_deg": 45.0}
    assert args.sweep_latency == (0, 1)
    assert eval_cli.build_parser().parse_args(["c", "--obs-noise", "0.01"]).obs_noise == 0.01


# ------------------------------------------------------------------------------- CLI


def run_eval(args, tmp_path, name="out.json"):
    out = tmp_path / name
    code = eval_cli.main([*map(str, args), "--json", str(out)])
    return code, (json.loads(out.read_text()) if out.exists() else None)


@pytest.mark.slow
def test_eval_writes_every_key(spot_run, tmp_path, capsys):
    code, result = run_eval([spot_run, "--episodes", "2", "--seconds", "3"], tmp_path)
    assert code == 0
    table = capsys.readouterr().out
    assert "cog_osc_in" in table and "mean" in table
    for key in ("cog_osc_in", "cog_std_in", "forward_velocity", "distance_m", "falls",
                "reward_mean", "torque_mean_nm", "steps", "heading_drift_deg", "lateral_drift_m",
                "ground_speed", "cog_osc_stride_in", "com_vz_rms", "foot_slip",
                "cog_osc_in_fallen"):  # fmt: skip
        assert key in result["summary"], key
    assert set(result["summary"]) == set(ev.SUMMARY_KEYS)
    assert len(result["episodes"]) == 2
    for e in result["episodes"]:
        assert set(e) == set(ev.EPISODE_KEYS)
    first = result["episodes"][0]
    if not first["fell"]:
        assert first["steps"] == 150 and first["cog_osc_in"] is not None
        assert first["ground_speed"] >= 0 and first["com_vz_rms"] >= 0
    assert result["summary"]["steps"] == sum(e["steps"] for e in result["episodes"])
    assert result["iteration"] == 2 and result["settings"]["randomize"] is False
    assert result["settings"]["latency_steps"] == 0 and result["settings"]["push"] is None
    assert "heading_deg" in table and "speed_m/s" in table
    # Seeds give different reset perturbations, hence different episodes.
    assert result["episodes"][0]["reward_mean"] != result["episodes"][1]["reward_mean"]


@pytest.mark.slow
def test_eval_is_deterministic_and_export_evaluates_identically(spot_run, tmp_path):
    args = [spot_run, "--episodes", "1", "--seconds", "1", "--seed", "3"]
    _, a = run_eval(args, tmp_path, "a.json")
    _, b = run_eval(args, tmp_path, "b.json")
    assert a["episodes"] == b["episodes"]
    npz = tmp_path / "policy.npz"
    assert export_cli.main([str(spot_run), str(npz)]) == 0
    policy = NumpyPolicy.load(npz)
    assert policy.metadata["config"]["task"] == "spot" and policy.obs_dim == 48
    _, c = run_eval([npz, *args[1:]], tmp_path, "c.json")
    assert c["episodes"] == a["episodes"]


def test_export_check_runs_the_jax_policy_in_full_float32(monkeypatch):
    """A GPU's default matmul precision (TF32) puts the JAX actions ~3e-4 off the float32 numpy
    file, over the check's 1e-5: the reference must be computed at "highest"."""
    seen = []

    def fake_load_policy(path, seed_index):
        def policy(obs):
            seen.append(jax.config.jax_default_matmul_precision)
            return np.zeros((len(obs), 12), np.float32)

        return None, policy, None

    monkeypatch.setattr(export_cli.checkpoint, "load_policy", fake_load_policy)
    actions = export_cli.jax_actions("run", np.zeros((3, 48), np.float32))
    assert actions.shape == (3, 12) and seen == ["highest"]
    assert jax.config.jax_default_matmul_precision != "highest"  # restored after the check


@pytest.mark.slow
def test_randomize_and_sweep(spot_run, tmp_path, monkeypatch):
    grid_class = ev.SweepGrid

    def small(latency_steps):
        return grid_class(ground_friction=(0.3, 1.5), mass_scale=(1.25,),
                          push_force_n=(0.0, 400.0), latency_steps=latency_steps)  # fmt: skip

    monkeypatch.setattr(ev, "SweepGrid", small)
    code, result = run_eval([spot_run, "--episodes", "1", "--seconds", "3.5", "--randomize",
                             "--sweep", "--sweep-latency", "0,2"], tmp_path)  # fmt: skip
    assert code == 0 and result["settings"]["randomize"] is True
    cells = result["sweep"]["cells"]
    assert [(c["ground_friction"], c["push_force_n"], c["latency_steps"]) for c in cells] == [
        (f, p, n) for f in (0.3, 1.5) for p in (0.0, 400.0) for n in (0, 2)]  # fmt: skip
    for c in cells:
        assert 0.0 <= c["survival_rate"] <= 1.0 and c["mass_scale"] == 1.25
        assert set(ev.SUMMARY_KEYS) <= set(c)
    # A 400 N push (80 N·s) changes the episode, and so does a 2-step latency.
    assert cells[0]["forward_velocity"] != cells[2]["forward_velocity"]
    assert cells[0]["forward_velocity"] != cells[1]["forward_velocity"]
    assert result["sweep"]["grid"]["push"]["direction"] == "alternate"


@pytest.mark.slow
def test_robustness_options_reach_the_episodes(spot_run, tmp_path, capsys):
    base = [spot_run, "--episodes", "1", "--seconds", "3"]
    _, nominal = run_eval(base, tmp_path, "nominal.json")
    capsys.readouterr()
    options = {
        "latency": ["--latency-steps", "1"],
        "motors": ["--motor-strength", "0.7"],
        "noise": ["--obs-noise", "0.05"],
        "action": ["--action-noise", "0.2"],
        "friction": ["--friction", "0.1"],
        "mass": ["--mass-scale", "1.3"],
        "push": ["--push-force", "300", "--push-direction", "0"],  # last: its settings below
    }
    for name, flags in options.items():
        code, result = run_eval([*base, *flags], tmp_path, f"{name}.json")
        assert code == 0, name
        assert result["episodes"][0]["reward_mean"] != nominal["episodes"][0]["reward_mean"], name
    assert result["settings"]["push"]["direction"] == "fixed"
    # The ground reference moves the yardstick, not the robot: the same episode on μ 0.35, its
    # COM offset lower by the home pose's settled rise there.
    _, slippery = run_eval([*base, "--friction", "0.35"], tmp_path, "mu.json")
    _, ground = run_eval([*base, "--friction", "0.35", "--ground-reference"], tmp_path, "g.json")
    assert ground["settings"]["standing_height_ground"] is True
    assert slippery["settings"]["standing_height_ground"] is False
    a, b = slippery["episodes"][0], ground["episodes"][0]
    assert a["distance_m"] == b["distance_m"] and a["reward_mean"] != b["reward_mean"]
    rise = a["cog_offset_in"] - b["cog_offset_in"]
    assert 0.04 < rise < 0.07  # 0.054″ for the nominal robot (tests/test_env_randomize.py)
    out = capsys.readouterr().out
    assert "pushes 300 N (0 deg)" in out and "action noise sigma 0.2" in out
    assert result["settings"]["action_noise"] == 0.0 and nominal["settings"]["action_noise"] == 0.0
    code, _ = run_eval([*base, "--obs-noise", "elbow=0.1"], tmp_path, "bad.json")
    assert code == 2 and "unknown fields" in capsys.readouterr().err
    for flags in (["--friction", "0.3", "--randomize"], ["--friction", "0"], ["--mass-scale", "0"]):
        code, _ = run_eval([*base, *flags], tmp_path, "bad.json")
        err = capsys.readouterr().err
        assert code == 2 and err.startswith("error:") and err.count("\n") == 1, flags


@pytest.mark.slow
def test_bad_checkpoints_exit_2(spot_run, toy_run, tmp_path, capsys):
    def one_line_error(code):
        err = capsys.readouterr().err.strip()
        assert code == 2 and err.startswith("error:") and "\n" not in err, err
        return err

    assert "no such" in one_line_error(eval_cli.main([str(tmp_path / "absent")]))
    empty = tmp_path / "empty"
    empty.mkdir()
    one_line_error(eval_cli.main([str(empty)]))
    (tmp_path / "junk.npz").write_bytes(b"garbage")
    one_line_error(eval_cli.main([str(tmp_path / "junk.npz")]))
    assert "point_mass" in one_line_error(eval_cli.main([str(toy_run)]))

    broken = tmp_path / "broken"
    shutil.copytree(spot_run, broken)
    for f in (broken / "checkpoints").glob("*/policy/**/*"):
        if f.is_file():
            f.write_bytes(b"\x00" * 16)
    one_line_error(eval_cli.main([str(broken)]))
    one_line_error(export_cli.main([str(broken), str(tmp_path / "x.npz")]))
    assert not (tmp_path / "x.npz").exists()
    no_meta = tmp_path / "no_meta"
    shutil.copytree(spot_run, no_meta)
    for f in (no_meta / "checkpoints").glob("*/meta/*"):
        f.write_text("{not json")
    one_line_error(eval_cli.main([str(no_meta)]))


def test_viewer_without_display_is_a_clear_error(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    assert eval_cli.main([str(tmp_path), "--viewer"]) == 2
    assert "display" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore:os.fork:RuntimeWarning")  # fork + exec of a child process
def test_video_file_is_written(spot_run, tmp_path):
    video = tmp_path / "walk.mp4"
    cmd = [sys.executable, "-m", "quadjax.eval", str(spot_run), "--episodes", "1", "--seconds",
           "0.5", "--video", str(video), "--video-size", "96x64", "--video-fps", "10"]  # fmt: skip
    env = {**os.environ, "MUJOCO_GL": "egl"}
    out = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=240)
    if out.returncode == 1 and "cannot render" in out.stderr:
        pytest.skip(f"EGL rendering unavailable: {out.stderr.strip()}")
    assert out.returncode == 0, out.stderr
    import imageio.v3 as iio

    frames = iio.imread(video)
    # 0.5 s at 50 Hz = 25 control steps; every 5th plus the reset frame.
    assert frames.shape == (6, 64, 96, 3)
    assert frames.std() > 5


def test_table_explains_the_dash_of_a_short_episode(capsys):
    bundle = type("Bundle", (), {"source": "ckpt", "iteration": None, "env_steps": None})()
    settings = {"randomize": False, "seconds": 1.5, "settle_s": 2.0, "ctrl_dt": 0.02}
    settings.update(latency_steps=0, motor_strength=1.0, obs_noise=0.0, push=None)
    short = {"seed": 0, "steps": 75, "fell": False, "cog_osc_in": None, "cog_std_in": None}
    tables.print_table(bundle, settings, [short], {"falls": 0, "steps": 75, "cog_osc_in": None})
    *_, dash_row, footnote = capsys.readouterr().out.splitlines()
    assert " - " in dash_row and footnote.startswith("-: no value") and "2 s settle" in footnote
    long = {**short, "steps": 150, "cog_osc_in": 0.1, "cog_std_in": 0.02}
    tables.print_table(bundle, settings, [long], {"falls": 0, "steps": 150, "cog_osc_in": 0.1})
    assert "no value" not in capsys.readouterr().out
