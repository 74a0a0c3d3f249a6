"""ONNX export: the graph equals the numpy and JAX policies, carries its contract, drives plain
MuJoCo as the numpy policy does, and every bad input is one line and exit code 2.

The checkpoint is the session's smoke-preset Spot run (``spot_smoke_run``, tests/conftest.py); the
recorded observations come from one plain-MuJoCo episode of it.
"""

import ast
import dataclasses
import json
import re
import shlex
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import onnx
import pytest

from quadjax import checkpoint
from quadjax import eval as eval_cli
from quadjax import export as export_cli
from quadjax.config import to_dict
from quadjax.deploy import onnx_policy
from quadjax.deploy.contract import SECTIONS
from quadjax.deploy.load import LoadError, env_layout_json, load
from quadjax.deploy.numpy_policy import NumpyPolicy, from_flax
from quadjax.ppo.networks import make_networks, make_policy
from quadjax.presets import preset

ROOT = Path(__file__).resolve().parents[1]
OBS_DIM, ACT_DIM = 48, 12
EPISODE_STEPS = 500
"""Control steps of the recorded plain-MuJoCo episodes (10 s)."""
SHIPPED = ROOT / "docs" / "results" / "joystick_gpu_stand" / "policy_seed0.npz"
"""A trained joystick-gpu policy that the repository ships as an exported ``.npz``."""


def random_policy(activation: str, hidden=(64, 32), seed=0) -> NumpyPolicy:
    """Weights that drive the actions across [−1, 1] (some clipped), normalizer statistics far
    from the identity."""
    rng = np.random.default_rng(seed)
    sizes = (OBS_DIM, *hidden, ACT_DIM)
    kernels = tuple((1.5 * rng.standard_normal((a, b)) / np.sqrt(a)).astype(np.float32)
                    for a, b in zip(sizes, sizes[1:], strict=False))  # fmt: skip
    biases = tuple((0.1 * rng.standard_normal(b)).astype(np.float32) for b in sizes[1:])
    mean = rng.standard_normal(OBS_DIM).astype(np.float32)
    var = rng.uniform(0.01, 5.0, OBS_DIM).astype(np.float32)
    return NumpyPolicy(kernels, biases, activation, mean, var)


def one_line_error(capfd) -> str:
    err = [line for line in capfd.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and err[0].startswith("error: "), err
    return err[0]


# ------------------------------------------------------------------------------- the graph


@pytest.mark.parametrize("activation", ["tanh", "relu", "elu"])
def test_onnx_graph_equals_the_numpy_policy(activation, tmp_path):
    policy = random_policy(activation)
    path = tmp_path / "p.onnx"
    onnx_policy.save(policy, path, {"note": {"n": 1}})
    model = onnx.load_model(str(path))
    onnx.checker.check_model(model, full_check=True)
    assert [(o.domain, o.version) for o in model.opset_import] == [("", onnx_policy.OPSET)]
    (inp,), (out,) = model.graph.input, model.graph.output
    for value, size in ((inp, OBS_DIM), (out, ACT_DIM)):
        dims = value.type.tensor_type.shape.dim
        assert value.type.tensor_type.elem_type == onnx.TensorProto.FLOAT
        assert (dims[0].dim_param, dims[1].dim_value) == (onnx_policy.BATCH, size)
    ops = {n.op_type for n in model.graph.node}
    assert ops == {"Sub", "Div", "Clip", "MatMul", "Add", {"tanh": "Tanh", "relu": "Relu",
                                                          "elu": "Elu"}[activation]}  # fmt: skip
    run = onnx_policy.OnnxPolicy(path)
    assert run.metadata == {"note": {"n": 1}} and (run.obs_dim, run.action_dim) == (48, 12)
    rng = np.random.default_rng(1)
    std = np.sqrt(policy.obs_var)
    obs = np.concatenate([policy.obs_mean + std * rng.standard_normal((500, OBS_DIM)),
                          policy.obs_mean + 30 * std * rng.standard_normal((100, OBS_DIM))]
                         ).astype(np.float32)  # fmt: skip
    want, got = policy(obs), run(obs)
    assert got.dtype == np.float32 and got.shape == (600, ACT_DIM)
    np.testing.assert_allclose(got, want, atol=1e-5, rtol=0)
    assert np.abs(want).max() == 1.0 and np.std(want) > 0.3  # clipped and spread: not vacuous
    # Dynamic batch: one observation, unbatched or [1, 48], and odd batch sizes give the same.
    np.testing.assert_array_equal(run(obs[3]), got[3])
    np.testing.assert_array_equal(run(obs[3:4]), got[3:4])
    np.testing.assert_allclose(run(obs[:7]), got[:7], atol=1e-6)
    with pytest.raises(ValueError, match=r"\[\.\.\., 48\]"):
        run(obs[:, :40])


def test_onnx_graph_detects_a_wrong_normalizer(tmp_path):
    """The parity check can fail: an export that skipped the normalizer is far off."""
    policy = random_policy("tanh")
    raw = NumpyPolicy(policy.kernels, policy.biases, "tanh", np.zeros(OBS_DIM, np.float32),
                      np.ones(OBS_DIM, np.float32) - np.float32(policy.norm_eps))  # fmt: skip
    onnx_policy.save(raw, tmp_path / "raw.onnx")
    obs = np.random.default_rng(2).standard_normal((64, OBS_DIM)).astype(np.float32)
    gap = np.abs(onnx_policy.OnnxPolicy(tmp_path / "raw.onnx")(obs) - policy(obs)).max()
    assert gap > 0.1


def imported_at_import_time(tree: ast.AST) -> set[str]:
    """Top-level package names a module imports outside its function bodies."""
    found: set[str] = set()
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            continue
        if isinstance(node, ast.Import):
            found |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            found.add((node.module or "").split(".")[0])
        else:
            found |= imported_at_import_time(node)
    return found


def test_import_quadjax_imports_no_onnx():
    """onnx and onnxruntime are optional (the GPU host's lock lacks them): no module of the package
    imports them at import time, and ``import quadjax`` with the ONNX modules loads neither."""
    for path in sorted((ROOT / "quadjax").rglob("*.py")):
        found = imported_at_import_time(ast.parse(path.read_text()))
        assert not found & {"onnx", "onnxruntime"}, path
    assert "onnx" in imported_at_import_time(ast.parse("if True:\n    import onnx.helper"))
    code = (
        "import sys, quadjax, quadjax.deploy.onnx_policy, quadjax.deploy.contract\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('onnx', 'onnxruntime')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


# ------------------------------------------------------------------------------- bad input


def test_bad_policy_files_exit_2_with_one_line(tmp_path, capfd):
    capfd.readouterr()
    (tmp_path / "junk.onnx").write_bytes(b"\x08\x07garbage, not a protobuf \xff\xfe")
    (tmp_path / "empty.onnx").write_bytes(b"")
    (tmp_path / "policy.pt").write_bytes(b"anything")
    foreign = tmp_path / "foreign.onnx"
    onnx_policy.save(random_policy("tanh", hidden=(8,)), foreign)  # a graph without a contract
    cases = {
        "junk.onnx": "is not an ONNX model",
        "empty.onnx": "is not an ONNX model",
        "policy.pt": "unknown policy file extension",
        "foreign.onnx": "without quadjax's contract",
        "absent.onnx": "no such policy file",
    }
    for name, text in cases.items():
        assert eval_cli.main([str(tmp_path / name)]) == 2, name
        assert text in one_line_error(capfd), name
    for name in ("junk.onnx", "policy.pt", "absent.onnx"):
        assert export_cli.main(["--describe", str(tmp_path / name)]) == 2, name
        assert cases[name] in one_line_error(capfd), name
    assert export_cli.main(["--describe", str(foreign)]) == 2
    assert "no quadjax deployment contract" in one_line_error(capfd)
    assert export_cli.main([str(tmp_path), str(tmp_path / "p.pt")]) == 2
    assert "unknown output format '.pt'" in one_line_error(capfd)
    assert export_cli.main([]) == 2
    assert "give CHECKPOINT and OUT" in one_line_error(capfd)
    # Converting an exported file: only .npz to .onnx, and only of a file with a contract.
    paper = preset("paper")
    meta = {"config": to_dict(paper), "obs_layout": env_layout_json(paper.env)}
    bare = dataclasses.replace(random_policy("tanh", hidden=(8,)), metadata=meta)
    bare.save(tmp_path / "bare.npz")
    convert = {
        (SHIPPED, "p.npz"): "is an exported .npz already; name an .onnx OUT",
        (foreign, "p.onnx"): "is an ONNX file already",
        (tmp_path / "absent.npz", "p.onnx"): "no such policy file",
        (tmp_path / "bare.npz", "p.onnx"): "holds no quadjax deployment contract",
    }
    for (source, out), text in convert.items():
        assert export_cli.main([str(source), str(tmp_path / out)]) == 2, source
        assert text in one_line_error(capfd), source
        assert not (tmp_path / out).exists()
    assert export_cli.main([str(SHIPPED), str(tmp_path / "p.onnx"), "--seed-index", "1"]) == 2
    assert "not of an exported .npz" in one_line_error(capfd)


def test_missing_onnx_package_is_one_line(tmp_path, monkeypatch, capfd):
    onnx_file = tmp_path / "p.onnx"
    onnx_policy.save(random_policy("tanh", hidden=(8,)), onnx_file)
    monkeypatch.setitem(sys.modules, "onnx", None)  # `import onnx` now raises ImportError
    monkeypatch.setitem(sys.modules, "onnxruntime", None)
    capfd.readouterr()
    assert export_cli.main([str(tmp_path / "no_run"), str(tmp_path / "out.onnx")]) == 2
    assert "needs the onnx package" in one_line_error(capfd)
    assert eval_cli.main([str(onnx_file)]) == 2
    assert "pip install 'quadjax[onnx]'" in one_line_error(capfd)
    assert export_cli.main(["--describe", str(onnx_file)]) == 2
    one_line_error(capfd)
    assert not (tmp_path / "out.onnx").exists()


# ------------------------------------------------------------------------------- conversion


def test_a_conversion_past_the_tolerance_exits_1_and_writes_nothing(tmp_path, monkeypatch, capfd):
    """The check after writing: onnxruntime's actions further than ``CHECK_TOLERANCE`` from the
    numpy policy's (made so here by a tolerance below any gap) leave no file, temporary or not."""
    monkeypatch.setattr(export_cli, "CHECK_TOLERANCE", -1.0)
    capfd.readouterr()
    assert export_cli.main([str(SHIPPED), str(tmp_path / "p.onnx")]) == 1
    line = one_line_error(capfd)
    assert "onnxruntime and numpy actions differ by" in line and "p.onnx not written" in line
    assert list(tmp_path.iterdir()) == []


def test_a_shipped_npz_converts_to_an_onnx_that_drives_the_course_alike(tmp_path, capsys):
    """``export POLICY.npz OUT.onnx``: the same policy (a joystick one, 70 inputs with the command
    last), the same contract and training provenance, the same course in plain MuJoCo."""
    onnx_file = tmp_path / "joystick.onnx"
    assert export_cli.main([str(SHIPPED), str(onnx_file)]) == 0
    assert (
        "70 -> 200 -> 100 -> 12, tanh; max |onnxruntime - numpy| action" in capsys.readouterr().out
    )
    npz, got = export_cli.read_contract(SHIPPED), export_cli.read_contract(onnx_file)
    assert got["format"].startswith("ONNX, opset 17")
    assert {k: got[k] for k in SECTIONS if k != "provenance"} == {
        k: npz[k] for k in SECTIONS if k != "provenance"}  # fmt: skip
    assert got["observation"]["fields"][-1] | {"units": None, "source": None} == {
        "name": "command", "slice": [67, 70], "size": 3, "units": None, "source": None}  # fmt: skip
    assert got["provenance"]["training"] == npz["provenance"]["training"]
    export = got["provenance"]["export"]
    assert export["converted_from"] == str(SHIPPED)
    assert export["versions"]["onnx"] == onnx.__version__
    # Walk 1 s, step left, turn in place: the two files drive plain MuJoCo alike.
    schedule = tmp_path / "short.json"
    schedule.write_text("[[1, 0.8, 0, 0], [1, 0, 0.3, 0], [1, 0, 0, 0.8]]")
    results = {}
    for path in (SHIPPED, onnx_file):
        out = tmp_path / f"{path.suffix[1:]}.json"
        argv = [str(path), "--command-schedule", str(schedule), "--episodes", "1", "--json",
                str(out)]  # fmt: skip
        assert eval_cli.main(argv) == 0
        results[path.suffix] = json.loads(out.read_text())
    a, b = results[".onnx"], results[".npz"]
    assert a["summary"]["falls"] == b["summary"]["falls"] == 0
    assert a["summary"]["distance_m"] > 0.3  # it walked
    for key in ("rms_vx", "rms_vy", "rms_wz"):
        assert a["tracking"]["summary"][key] == pytest.approx(
            b["tracking"]["summary"][key], rel=1e-3, abs=1e-4), key  # fmt: skip


# ------------------------------------------------------------------------------- the run


@pytest.fixture(scope="module")
def exported(spot_smoke_run, tmp_path_factory):
    """``policy.onnx`` and ``policy.npz`` of the smoke run, through the export CLI."""
    out = tmp_path_factory.mktemp("exported")
    for name in ("policy.onnx", "policy.npz"):
        assert export_cli.main([str(spot_smoke_run), str(out / name)]) == 0
    return out


def record_episode(env, policy, seed: int) -> tuple[np.ndarray, np.ndarray, list[dict]]:
    """``(obs [T, 48], actions [T, 12], per-step {reward, terminated, qpos})`` of one episode of
    at most ``EPISODE_STEPS``; ``obs[t]`` is what ``actions[t]`` answered."""
    env.episode_steps = EPISODE_STEPS
    obs, _ = env.reset(seed=seed)
    observations, actions, steps = [], [], []
    while True:
        action = policy(obs)
        observations.append(obs)
        actions.append(action)
        obs, reward, terminated, truncated, _ = env.step(action)
        steps.append({"reward": reward, "terminated": terminated, "qpos": env.data.qpos.copy()})
        if terminated or truncated:
            return np.stack(observations), np.stack(actions), steps


@pytest.fixture(scope="module")
def episodes(exported):
    """The same seeded plain-MuJoCo episode driven by onnxruntime and by the numpy policy."""
    from quadjax.deploy.gym_env import SpotGymEnv

    onnx_bundle, npz_bundle = load(exported / "policy.onnx"), load(exported / "policy.npz")
    env = SpotGymEnv(npz_bundle.config.env)
    try:
        return {name: record_episode(env, bundle.policy, seed=3)
                for name, bundle in (("onnx", onnx_bundle), ("numpy", npz_bundle))}  # fmt: skip
    finally:
        env.close()


@pytest.mark.slow
def test_onnx_equals_the_jax_policy_on_recorded_observations(spot_smoke_run, exported, episodes,
                                                             tmp_path):  # fmt: skip
    obs = np.concatenate([episodes["onnx"][0], episodes["numpy"][0]])
    assert len(obs) >= 1000, len(obs)
    obs = obs[:1000]
    _, jax_policy, _ = checkpoint.load_policy(spot_smoke_run)
    want = np.asarray(jax_policy(obs))
    got = onnx_policy.OnnxPolicy(exported / "policy.onnx")(obs)
    assert np.max(np.abs(got - want)) <= 1e-5
    # The smoke run's actions are small (its last layer starts at 0.01 scale) but move with the
    # observations by far more than the tolerance.
    assert np.ptp(want, axis=0).max() > 1e-3
    # The same checkpoint with its last layer x 100: actions across [-1, 1], some clipped.
    config, meta, _, params, norm = checkpoint.load_params(spot_smoke_run)
    actor = jax.tree.map(np.array, params.actor)
    last = max(actor["params"], key=lambda k: int(k.split("_")[1]))
    actor["params"][last]["kernel"] *= 100.0
    networks = make_networks(int(meta["obs_dim"]), int(meta["action_dim"]), config.ppo)
    loud = make_policy(networks, params.replace(actor=actor), norm, deterministic=True)
    want = np.asarray(jax.jit(lambda o: loud(o)[0])(obs))
    numpy_loud = from_flax(actor, norm.mean, norm.var, config.ppo.activation)
    onnx_policy.save(numpy_loud, tmp_path / "loud.onnx")
    got = onnx_policy.OnnxPolicy(tmp_path / "loud.onnx")(obs)
    assert np.max(np.abs(got - want)) <= 1e-5
    assert np.abs(want).max() == 1.0 and np.std(want) > 0.1


@pytest.mark.slow
def test_onnx_drives_plain_mujoco_as_the_numpy_policy_does(episodes):
    (o_obs, o_act, o_steps), (n_obs, n_act, n_steps) = episodes["onnx"], episodes["numpy"]
    assert len(o_steps) == len(n_steps) == EPISODE_STEPS  # neither fell, both ran 10 s
    assert [s["terminated"] for s in o_steps] == [s["terminated"] for s in n_steps]
    # Step for step: the same observation in, the same action out (float32 rounding of two
    # matrix-multiply orders apart), the same state and reward after.
    assert np.max(np.abs(o_act - n_act)) <= 1e-5
    assert np.max(np.abs(o_obs - n_obs)) <= 1e-3
    qpos = np.stack([s["qpos"] for s in o_steps]) - np.stack([s["qpos"] for s in n_steps])
    assert np.max(np.abs(qpos)) <= 1e-5
    np.testing.assert_allclose([s["reward"] for s in o_steps], [s["reward"] for s in n_steps],
                               atol=1e-5)  # fmt: skip
    assert np.ptp(o_act, axis=0).max() > 1e-3  # the actions change along the episode


@pytest.mark.slow
def test_contract_in_metadata_and_describe(exported, spot_smoke_run, capsys):
    model = onnx.load_model(str(exported / "policy.onnx"))
    props = {p.key: json.loads(p.value) for p in model.metadata_props}
    assert tuple(props) == SECTIONS
    obs, act, ctl = props["observation"], props["action"], props["control"]
    assert obs["size"] == 48 and obs["fields"][0] == {
        "name": "joint_pos", "slice": [0, 12], "size": 12, "units": "rad",
        "source": "leg joint angles `qpos`, joint order"}  # fmt: skip
    assert obs["fields"][-1]["slice"] == [46, 48] and obs["fields"][-1]["units"] == "m/s"
    assert act["mode"] == "residual" and act["scale"] == 0.3 and len(act["home_rad"]) == 12
    assert act["joint_order"][:3] == ["fl_hx", "fl_hy", "fl_kn"]
    assert ctl == {"ctrl_dt_s": 0.02, "rate_hz": 50.0, "sim_dt_s": 0.004, "n_substeps": 5}
    assert props["run"]["iteration"] == 2 and props["config"]["task"] == "spot"
    assert props["policy"]["layers"] == [48, 32, 32, 12]
    training = json.loads((spot_smoke_run / "provenance.json").read_text())
    assert props["provenance"]["training"] == training
    assert props["provenance"]["export"]["versions"]["onnx"] == onnx.__version__
    # --describe reads the same contract from either format.
    described = {}
    for name in ("policy.onnx", "policy.npz"):
        capsys.readouterr()
        assert export_cli.main(["--describe", str(exported / name), "--json"]) == 0
        described[name] = json.loads(capsys.readouterr().out)
        assert export_cli.main(["--describe", str(exported / name)]) == 0
        text = capsys.readouterr().out
        assert "46:48  linvel_xy" in text and "one action every 0.02 s (50 Hz)" in text
        assert "target_rad = clip(home_rad + 0.3 * action, low_rad, high_rad)" in text
    a, b = described["policy.onnx"], described["policy.npz"]
    assert a["format"].startswith("ONNX, opset 17") and b["format"].startswith("numpy")
    assert {k: a[k] for k in SECTIONS if k != "provenance"} == {
        k: b[k] for k in SECTIONS if k != "provenance"}  # fmt: skip
    assert {k: a[k] for k in SECTIONS} == props


@pytest.mark.slow
def test_model_whose_input_size_is_not_the_envs_exits_2(exported, tmp_path, capfd):
    meta = onnx_policy.model_metadata(onnx.load_model(str(exported / "policy.onnx")))
    wide = random_policy("tanh", hidden=(8,))
    wide = NumpyPolicy((np.zeros((50, 8), np.float32), *wide.kernels[1:]), wide.biases, "tanh",
                       np.zeros(50, np.float32), np.ones(50, np.float32))  # fmt: skip
    onnx_policy.save(wide, tmp_path / "wide.onnx", meta)  # the run's contract, a 50-input graph
    with pytest.raises(LoadError, match="maps 50 obs -> 12 actions"):
        load(tmp_path / "wide.onnx")
    capfd.readouterr()
    assert eval_cli.main([str(tmp_path / "wide.onnx")]) == 2
    assert "observes 48" in one_line_error(capfd)


@pytest.mark.slow
def test_eval_cli_runs_the_onnx_file(exported, tmp_path):
    results = {}
    for name in ("policy.onnx", "policy.npz"):
        out = tmp_path / f"{name}.json"
        args = [str(exported / name), "--episodes", "1", "--seconds", "1", "--json", str(out)]
        assert eval_cli.main(args) == 0
        results[name] = json.loads(out.read_text())
    (a,), (b,) = results["policy.onnx"]["episodes"], results["policy.npz"]["episodes"]
    assert results["policy.onnx"]["iteration"] == 2 and a["steps"] == b["steps"] == 50
    for key in ("reward_mean", "cog_dev_in", "distance_m", "torque_mean_nm"):
        assert a[key] == pytest.approx(b[key], rel=1e-4, abs=1e-6), key


@pytest.mark.slow
def test_deploy_md_commands_and_onnxruntime_snippet_are_true(exported, monkeypatch, capsys):
    text = (ROOT / "docs" / "deploy.md").read_text()
    block = text.split("## Commands", 1)[1].split("```bash\n", 1)[1].split("```", 1)[0]
    commands = [shlex.split(line.split("#")[0]) for line in block.splitlines()
                if line.startswith("python -m quadjax.")]  # fmt: skip
    assert sum("--describe" in c for c in commands) == 2 and len(commands) > 15
    monkeypatch.chdir(exported)  # policy.onnx and policy.npz, as the commands name them
    for _, _, module, *args in commands:
        cli = export_cli if module == "quadjax.export" else eval_cli
        cli.build_parser().parse_args(args)  # an unknown flag exits 2
        if "--describe" in args:
            assert export_cli.main(args) == 0
    table = text.split("| `quadjax.export` flag |", 1)[1].split("\n\n", 1)[0]
    options = export_cli.build_parser()._option_string_actions
    documented = set(re.findall(r"^\| `(--[a-z-]+)", table, re.M))
    assert documented == {o for o in options if o.startswith("--") and o != "--help"}
    snippet = text.split("Loading it in onnxruntime", 1)[1].split("```python\n", 1)[1]
    scope: dict = {}
    exec(snippet.split("```", 1)[0], scope)  # the documented few lines, as written
    assert scope["action"].shape == (1, 12) and scope["targets"].shape == (12,)
    policy = onnx_policy.OnnxPolicy("policy.onnx")
    np.testing.assert_array_equal(scope["action"], policy(scope["obs"]))
    home = np.asarray(scope["act"]["home_rad"])
    np.testing.assert_allclose(scope["targets"], home + 0.3 * scope["action"][0], atol=1e-6)
