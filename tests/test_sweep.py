"""The Optuna sweep on CPU with tiny point-mass trials: study files, resume, two workers on one
SQLite study, pruning, vmapped trials, the score, and exit code 2 on bad input.

Every sweep here holds minibatch size and optimizer fixed, so all trials share one compiled
program (the memo in ``quadjax.sweep.trials.programs`` keeps it across in-process invocations).
"""

import dataclasses
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optuna
import pytest
from flax import struct
from optuna.trial import TrialState

from quadjax import train
from quadjax.config import Invocation, resolve, to_dict
from quadjax.ppo import normalize as obs_norm
from quadjax.ppo.config import PPOConfig
from quadjax.ppo.networks import make_networks
from quadjax.ppo.toy_env import PointMass
from quadjax.ppo.train import make_train
from quadjax.sweep import space, trials
from quadjax.sweep.cli import base_config, build_parser, main
from quadjax.sweep.study import StudyError, Sweep, open_storage, open_study

ROOT = Path(__file__).resolve().parents[1]
PPO = {"num_envs": 16, "unroll_length": 16, "total_steps": 20 * 256, "num_epochs": 2,
       "actor_hidden": [32, 32], "critic_hidden": [32, 32], "iterations_per_call": 5}  # fmt: skip
TOY = {"task": "point_mass", "ppo": PPO}
EVAL = ["--eval-envs", "8", "--eval-steps", "50", "--settle-steps", "10"]
FIXED = ["--fix", "minibatch_size=64", "--fix", "optimizer=adam"]


@pytest.fixture(scope="module")
def toy_args(tmp_path_factory):
    path = tmp_path_factory.mktemp("cfg") / "toy.json"
    path.write_text(json.dumps(TOY))
    return ["--preset", "smoke", "--config", str(path), *EVAL, *FIXED,
            "--prune-startup-trials", "3"]  # fmt: skip


def load(sweep_dir, name="quadjax-smoke"):
    return optuna.load_study(study_name=name, storage=f"sqlite:///{sweep_dir}/study.db")


def states(study):
    return [t.state for t in sorted(study.trials, key=lambda t: t.number)]


@pytest.fixture(scope="module")
def three(toy_args, tmp_path_factory):
    sweep_dir = tmp_path_factory.mktemp("three")
    assert main([*toy_args, "--trials", "3", "--seed", "0", "--sweep-dir", str(sweep_dir)]) == 0
    return sweep_dir


# ---------------------------------------------------------------------------------------- SCORE


def test_summarize_hand_numbers():
    objective = space.ObjectiveConfig(cog_weight=0.1, consistency_weight=0.5)
    episodes = {"return_per_step": np.array([[0.6, 0.8]]), "cog_osc_in": np.array([[1.0, 3.0]]),
                "cog_dev_in": np.array([[0.5, 1.5]]), "forward_velocity": np.array([[0.2, 0.4]]),
                "fell": np.array([[0.0, 1.0]])}  # fmt: skip
    got = space.summarize(episodes, objective)
    assert got["return_per_step"] == pytest.approx(0.7)
    assert got["return_std"] == pytest.approx(0.1)
    assert got["cog_osc_in"] == pytest.approx(2.0)
    assert got["fall_rate"] == pytest.approx(0.5)
    assert got["score"] == pytest.approx(0.7 - 0.5 * 0.1 - 0.1 * 2.0)


@struct.dataclass
class _CountState:
    obs: jax.Array
    reward: jax.Array
    terminated: jax.Array
    metrics: dict
    t: jax.Array


class _FallAtThree:
    """Reward t and cog_dev_in t / 2 at step t; falls at step 3 (then auto-resets to t = 0)."""

    observation_size, action_size = 1, 1

    def reset(self, key):
        zero = jnp.zeros(())
        return _CountState(jnp.zeros(1), zero, zero, {"cog_dev_in": zero,
                           "forward_velocity": zero}, zero)  # fmt: skip

    def step(self, state, action):
        t = state.t + 1.0
        fell = (t == 3.0).astype(jnp.float32)
        metrics = {"cog_dev_in": t / 2, "forward_velocity": jnp.ones(())}
        return _CountState(jnp.zeros(1), t, fell, metrics, jnp.where(fell > 0, 0.0, t))


def test_evaluation_masks_after_the_first_fall():
    networks = make_networks(1, 1, PPOConfig(actor_hidden=(4,), critic_hidden=(4,)))
    params, norm = networks.init(jax.random.PRNGKey(0)), obs_norm.init(1)
    objective = space.ObjectiveConfig(eval_envs=2, eval_steps=6, settle_steps=1)
    out = trials.evaluate_policy(_FallAtThree(), networks, params, norm, jax.random.PRNGKey(1),
                                 objective)  # fmt: skip
    # Alive steps 1, 2, 3 (the fall included); after it the auto-reset episode is not counted.
    np.testing.assert_allclose(out["return_per_step"], [(1 + 2 + 3) / 6] * 2)
    np.testing.assert_allclose(out["cog_osc_in"], [0.25] * 2)  # std of (1.0, 1.5): steps 2, 3
    np.testing.assert_allclose(out["cog_dev_in"], [1.0] * 2)
    np.testing.assert_allclose(out["fell"], [1.0] * 2)
    short = space.ObjectiveConfig(eval_envs=1, eval_steps=2, settle_steps=0)
    out = trials.evaluate_policy(_FallAtThree(), networks, params, norm, jax.random.PRNGKey(1),
                                 short)  # fmt: skip
    np.testing.assert_allclose(out["fell"], [0.0])
    np.testing.assert_allclose(out["return_per_step"], [1.5])


# ---------------------------------------------------------------------------------------- PROGRAMS


def _toy_config(toy_args, **ppo):
    config, _ = base_config(build_parser().parse_args(toy_args))
    params = {"minibatch_size": 64, "optimizer": "adam", "learning_rate": 2e-3, "gamma": 0.97,
              "gae_lambda": 0.92, "clip_eps": 0.25, "entropy_coef": 1e-3, **ppo}  # fmt: skip
    return dataclasses.replace(config, ppo=dataclasses.replace(config.ppo, **params))


def _objective(toy_args):
    args = build_parser().parse_args(toy_args)
    return space.ObjectiveConfig(eval_envs=args.eval_envs, eval_steps=args.eval_steps,
                                 settle_steps=args.settle_steps)  # fmt: skip


def test_traced_hyperparameters_match_the_trainer(toy_args):
    config = _toy_config(toy_args)
    progs = trials.programs(trials.structure_of(config), _objective(toy_args))
    hp = {n: jnp.asarray([getattr(config.ppo, n)], jnp.float32) for n in space.TRACED}
    state = progs.init(hp, jax.random.PRNGKey(config.loop.seed))
    reference = make_train(PointMass(config.point_mass), config.ppo, num_seeds=1)
    ref_state = reference.init(jax.random.PRNGKey(config.loop.seed))
    for _ in range(2):
        state, metrics = progs.iteration(hp, state)
        ref_state, ref = reference.iteration(ref_state)
        for name in ("reward_mean", "kl", "value_loss", "entropy", "learning_rate"):
            np.testing.assert_allclose(metrics[name][0], ref[name], rtol=2e-4, atol=1e-6)


def test_vmapped_trials_match_sequential_ones(toy_args, tmp_path):
    objective = _objective(toy_args)
    a, b = _toy_config(toy_args), _toy_config(toy_args, learning_rate=5e-4, gamma=0.99)
    never = lambda *_: False
    together = trials.run_group([a, b], objective, never)
    alone = [trials.run_group([c], objective, never)[0] for c in (a, b)]
    for x, y in zip(together, alone, strict=True):
        assert x.status == y.status == "complete" and x.iterations == y.iterations == 20
        for name in space.FIGURES:
            assert x.figures[name] == pytest.approx(y.figures[name], rel=1e-3, abs=1e-4), name
    assert together[0].figures["score"] != pytest.approx(together[1].figures["score"])
    # The batched worker loop, on the same compiled program.
    assert main([*toy_args, "--trials", "2", "--trials-per-program", "2",
                 "--sweep-dir", str(tmp_path)]) == 0  # fmt: skip
    assert states(load(tmp_path)) == [TrialState.COMPLETE] * 2


# ---------------------------------------------------------------------------------------- STUDY


def test_three_trials_write_every_file_and_train_accepts_best_config(three, tmp_path):
    for name in ("study.db", "best_config.json", "trials.csv", "trials.md", "history.png",
                 "summary.json"):  # fmt: skip
        assert (three / name).is_file(), name
    study = load(three)
    assert states(study) == [TrialState.COMPLETE] * 3
    summary = json.loads((three / "summary.json").read_text())
    assert summary["trials"]["complete"] == 3 and summary["worker_trials"] == 3
    assert summary["best"]["number"] == study.best_trial.number
    assert len((three / "trials.csv").read_text().splitlines()) == 4
    best = str(three / "best_config.json")
    argv = ["--config", best, "--run-dir", str(tmp_path / "run")]
    config, resume = train.prepare(train.parse_args(argv))
    assert not resume and config.task == "point_mass"
    for name, value in study.best_trial.params.items():
        assert getattr(config.ppo, name) == value, name
    assert config.ppo.total_steps == TOY["ppo"]["total_steps"]
    assert config == resolve(Invocation("cpu", best, False, False,
                                        {"loop.run_dir": str(tmp_path / "run")}))  # fmt: skip


def test_second_invocation_resumes_the_study(three, toy_args, capsys):
    first = {t.number: t.value for t in load(three).trials}
    assert main([*toy_args, "--trials", "5", "--sweep-dir", str(three)]) == 0
    study = load(three)
    assert len(study.trials) == 5
    assert all(s in (TrialState.COMPLETE, TrialState.PRUNED) for s in states(study))
    assert {t.number: t.value for t in study.trials if t.number < 3} == first
    capsys.readouterr()
    assert main([*toy_args, "--trials", "5", "--sweep-dir", str(three)]) == 0
    assert json.loads(capsys.readouterr().out.splitlines()[-1])["worker_trials"] == 0
    assert len(load(three).trials) == 5


def test_median_pruner_stops_a_bad_region(toy_args, tmp_path):
    good = [*toy_args, "--sweep-dir", str(tmp_path), "--seed", "0", "--fix", "learning_rate=3e-3"]
    assert main([*good, "--trials", "3"]) == 0
    bad = [*toy_args, "--sweep-dir", str(tmp_path), "--seed", "1", "--fix", "learning_rate=1e-5"]
    assert main([*bad, "--trials", "5"]) == 0
    study = load(tmp_path)
    assert states(study) == [TrialState.COMPLETE] * 3 + [TrialState.PRUNED] * 2
    for t in study.trials[3:]:
        assert t.params["learning_rate"] == pytest.approx(1e-5)
        assert 5 <= t.user_attrs["iterations"] < 20
    assert "pruned" in (tmp_path / "trials.md").read_text()


def test_two_workers_share_one_sqlite_study(toy_args, tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    procs = [subprocess.Popen([sys.executable, "-m", "quadjax.sweep", *toy_args, "--trials", "6",
                               "--sweep-dir", str(tmp_path), "--seed", str(seed)], cwd=ROOT,
                              env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for seed in (1, 2)]  # fmt: skip
    outs = [p.communicate(timeout=280) for p in procs]
    for p, (_, err) in zip(procs, outs, strict=True):
        assert p.returncode == 0, err[-2000:]
    study = load(tmp_path)
    numbers = sorted(t.number for t in study.trials)
    assert 6 <= len(numbers) <= 7 and numbers == list(range(len(numbers)))
    assert all(s in (TrialState.COMPLETE, TrialState.PRUNED) for s in states(study))
    ran = [json.loads(out.splitlines()[-1])["worker_trials"] for out, _ in outs]
    assert sum(ran) == len(numbers) and min(ran) >= 1
    workers = [t.user_attrs["worker"] for t in study.trials]
    assert len(set(workers)) == 2
    assert sorted(ran) == sorted(workers.count(w) for w in set(workers))


OPENER = """
import pathlib, sys, time
from quadjax.sweep.study import open_storage
here, rounds = pathlib.Path(sys.argv[1]), int(sys.argv[2])
for r in range(rounds):
    (here / f"ready-{r}-{sys.argv[3]}").touch()
    while not (here / f"go-{r}").exists():
        time.sleep(0.002)
    open_storage(f"sqlite:///{here}/study-{r}.db", heartbeat=False)
"""


def test_workers_opening_one_fresh_sqlite_file_at_once_all_succeed(tmp_path):
    # Optuna's schema creation is not atomic across processes: unguarded, one of several workers
    # started together on a fresh file fails with "table studies already exists".
    workers, rounds = 4, 4
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    procs = [subprocess.Popen([sys.executable, "-c", OPENER, str(tmp_path), str(rounds), str(i)],
                              cwd=ROOT, env=env, stderr=subprocess.PIPE, text=True)
             for i in range(workers)]  # fmt: skip
    for r in range(rounds):
        deadline = time.monotonic() + 120
        while len(list(tmp_path.glob(f"ready-{r}-*"))) < workers:
            assert time.monotonic() < deadline and all(p.poll() is None for p in procs), [
                p.stderr.read()[-2000:] for p in procs if p.poll() is not None
            ]
            time.sleep(0.01)
        (tmp_path / f"go-{r}").touch()
    errs = [p.communicate(timeout=120)[1] for p in procs]
    for p, err in zip(procs, errs, strict=True):
        assert p.returncode == 0, err[-2000:]
    for r in range(rounds):
        assert optuna.get_all_study_summaries(f"sqlite:///{tmp_path}/study-{r}.db") == []


# ---------------------------------------------------------------------------------------- ERRORS


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--fix", "momentum=0.9"], "unknown search parameter 'momentum'"),
        (["--fix", "learning_rate=1.0"], "outside"),
        (["--set", "ppo.no_such_field=1"], "unknown field 'no_such_field'"),
        (["--preset", "nope"], "unknown preset"),
        (["--storage", "postgresql://sweep@127.0.0.1:9/none"], "cannot open storage"),
        (["--storage", "sqlite:////no/such/dir/study.db"], "cannot open storage"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(toy_args, tmp_path, capsys, extra, message):
    assert main([*toy_args, "--sweep-dir", str(tmp_path), *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and message in err and len(err.splitlines()) == 1
    assert not list(tmp_path.glob("*.json"))


def test_a_study_made_with_the_old_launch_fields_is_joined(toy_args, tmp_path):
    # Base configs stored before --coordinator etc. left LoopConfig carry loop.coordinator_address,
    # loop.num_processes and loop.process_id; the study is still the same sweep.
    config, total = base_config(build_parser().parse_args(toy_args))
    sweep = Sweep(config, space.SearchSpace().distributions(config.ppo.batch_size),
                  _objective(toy_args), 3)  # fmt: skip
    storage = open_storage(f"sqlite:///{tmp_path}/study.db", heartbeat=False)
    old = optuna.create_study(storage=storage, study_name="old", direction="maximize")
    stored = to_dict(config)
    stored["loop"].update(coordinator_address="", num_processes=0, process_id=-1)
    old.set_user_attr("base_config", stored)
    sampler, pruner = optuna.samplers.RandomSampler(), optuna.pruners.NopPruner()
    assert open_study(storage, "old", sweep, sampler, pruner, total).study_name == "old"
    stored["ppo"]["num_epochs"] = 7
    old.set_user_attr("base_config", stored)
    with pytest.raises(StudyError, match="different base_config: ppo.num_epochs"):
        open_study(storage, "old", sweep, sampler, pruner, total)


def test_joining_a_study_of_another_sweep_is_refused(three, toy_args, capsys):
    changed = [*toy_args, "--sweep-dir", str(three), "--set", "ppo.num_epochs=3"]
    assert main(changed) == 2
    err = capsys.readouterr().err.strip()
    assert "different base_config: ppo.num_epochs" in err and len(err.splitlines()) == 1
    with pytest.raises(SystemExit) as exc:
        main(["--no-such-flag"])
    assert exc.value.code == 2
