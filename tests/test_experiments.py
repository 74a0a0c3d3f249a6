"""The experiments' statistics against hand-worked numbers, the plan's commands, the runner's
per-seed rows and the curve reader. Pure Python / numpy: no JAX computation, no training."""

import gzip
import itertools
import json
import math

import numpy as np
import pytest

from quadjax.experiments import analysis as an
from quadjax.experiments import context, evaluation, notebook, plan, reports, runs
from quadjax.metrics_log import clean, iteration_rows, read_rows

# ---------------------------------------------------------------------------------------- ANALYSIS


def test_trailing_mean_and_final_level():
    np.testing.assert_allclose(an.trailing_mean([1, 2, 3, 4], 2), [1, 1.5, 2.5, 3.5])
    np.testing.assert_allclose(an.trailing_mean([1, 2, 3, 4], 10), [1, 1.5, 2, 2.5])
    assert an.final_level([0] * 9 + [10]) == 10.0  # last 10 % of 10 = 1 value
    assert an.final_level([0] * 18 + [4, 6]) == 5.0  # last 2 of 20
    assert an.final_level([3]) == 3.0


def test_reward_sigma_takes_the_last_fifth_of_steps():
    steps = np.arange(1, 11) * 100
    values = np.array([9, 9, 9, 9, 9, 9, 9, 9, 1.0, 3.0])
    # t > 800: steps 900 and 1000 -> values 1 and 3, sample std sqrt(2)
    assert an.reward_sigma(steps, values) == pytest.approx(math.sqrt(2.0))
    assert an.reward_sigma(steps[:1], values[:1]) is None


def test_convergence_step_is_the_start_of_the_final_band():
    steps = np.arange(1, 31) * 10
    values = np.array([*range(10), *[10] * 20], np.float64)
    # window 1: s = values; s_f = 10; band 0.05 * |10 - 0| = 0.5; first value 10 is index 10
    assert an.convergence_step(steps, values, window=1) == 110
    # index 9 (value 9) is outside the band, so the window-2 mean 9.5 at index 10 is the first in
    assert an.convergence_step(steps, values, window=2) == 110
    assert an.convergence_step(steps, values, window=3) == 120  # (8+9+10)/3 = 9 out, 9.67 in
    dropping = np.array([0] * 5 + [10] * 22 + [0, 0, 20], np.float64)  # ends outside its band
    assert an.convergence_step(steps, dropping, window=1) is None
    assert an.convergence_step(steps, np.full(30, 2.0), window=1) == 10  # flat: in from the start
    diverged = np.array([*range(10), *[10] * 19, np.nan])  # the runner's row of a NaN stop
    assert an.convergence_step(steps, diverged, window=1) is None
    assert an.reward_sigma(steps, diverged) is None


def test_value_at_a_milestone():
    steps = np.array([100, 200, 300, 400])
    values = np.array([1.0, 2.0, 4.0, 8.0])
    assert an.milestone_index(steps, 250) == 2
    assert an.value_at(steps, values, 250, window=2) == 3.0  # mean of 2 and 4
    assert an.value_at(steps, values, 100, window=10) == 1.0
    assert an.value_at(steps, values, 401) is None


def test_estimate_uses_the_student_t_interval():
    e = an.estimate([1.0, 2.0, 3.0, None])
    # t(0.975, 2) = 4.302653; sd = 1; n = 3
    assert e.mean == 2.0 and e.n == 3 and e.ci95 == pytest.approx(4.302653 / math.sqrt(3), 1e-6)
    assert e.values == (1.0, 2.0, 3.0, None)
    assert an.estimate([5.0]).ci95 is None and an.estimate([]).mean is None


def test_median_counts_never_converged_as_infinite():
    assert an.median_or_none([100, None, 300]) == 300.0
    assert an.median_or_none([100, 200, None, None]) is None  # median inf: no number
    assert an.median_or_none([None, 5, 7]) == 7.0


def test_bootstrap_intervals():
    assert an.bootstrap_ci([[2, 2, 2], [1, 1, 1]], an.mean_ratio_reduction) == (0.5, 0.5)
    low, high = an.bootstrap_ci([[1.0, 2.0, 3.0, 4.0], [1.0, 1.5, 1.0, 2.0]],
                                an.mean_ratio_reduction)  # fmt: skip
    assert low < 1 - 1.375 / 2.5 < high
    # paired: the seed missing in one group is dropped from both, every draw keeps pairs together
    paired = an.bootstrap_ci([[2.0, 4.0, None], [1.0, 2.0, 3.0]], an.mean_ratio_reduction, True)
    assert paired == pytest.approx((0.5, 0.5))
    assert an.bootstrap_ci([[1.0], [2.0, 3.0]], an.mean_ratio_reduction) is None
    assert an.reduction(2.0, 0.25) == pytest.approx(0.875) and an.reduction(0, 1) is None


# ---------------------------------------------------------------------------------------- ROWS


def test_runner_rows_carry_every_seed():
    metrics = {"reward_mean": np.array([[1.0, 2.0, 6.0]]), "episode_return": np.ones((1, 3)),
               "kl": np.array([[0.1, 0.2, 0.3]]), "finite": np.ones((1, 3))}  # fmt: skip
    (row,) = iteration_rows(metrics)
    assert row["reward_mean"] == 3.0 and row["per_seed"]["kl"] == pytest.approx([0.1, 0.2, 0.3])
    assert row["reward_mean_std"] == pytest.approx(np.std([1, 2, 6]))
    (single,) = iteration_rows({k: v[:, :1] for k, v in metrics.items()})
    assert "per_seed" not in single
    assert clean({"a": [1.0, float("nan")], "b": float("inf")}) == {"a": [1.0, None], "b": None}


def test_curves_from_rows(tmp_path):
    rows = [
        {"iteration": i, "env_steps": 64 * i, "reward_mean": 1.0,
         "per_seed": {"reward_mean": [i, 2 * i], "kl": [None, 0.5]}}
        for i in (1, 2, 3)
    ]  # fmt: skip
    path = tmp_path / "metrics.jsonl.gz"
    with gzip.open(path, "wt") as f:
        f.write("".join(json.dumps(r) + "\n" for r in rows) + '{"cut')
    curves = runs.curves_from_rows(read_rows(path))
    assert curves.seeds == 2 and curves.steps.tolist() == [64, 128, 192]
    np.testing.assert_array_equal(curves["reward_mean"], [[1, 2, 3], [2, 4, 6]])
    assert np.isnan(curves["kl"][0]).all() and curves["kl"][1].tolist() == [0.5] * 3
    single = runs.curves_from_rows([{k: v for k, v in r.items() if k != "per_seed"} for r in rows])
    assert single.seeds == 1 and single["reward_mean"].tolist() == [[1.0, 1.0, 1.0]]


# ---------------------------------------------------------------------------------------- PLAN


def test_full_scale_is_the_paper_protocol():
    full = plan.SCALES["full"]
    adam = full.config(plan.RUNS["adam"])
    assert adam.ppo.num_envs == 25 and adam.ppo.total_steps == 1_000_000
    assert adam.ppo.optimizer == "adam" and adam.ppo.learning_rate == 3e-4
    assert adam.loop.num_seeds == 5 and adam.env.randomize.enabled
    assert full.milestone_steps == (200_000, 400_000, 600_000, 800_000, 1_000_000)
    # 3200 steps per iteration, 313 iterations: a checkpoint at 63, 126, 189, 252 and the end
    assert full.checkpoint_every() == 63 and 63 * 3200 >= 200_000 > 62 * 3200
    sgd = full.config(plan.RUNS["sgd"])
    assert (sgd.ppo.optimizer, sgd.ppo.learning_rate) == ("sgd", 0.01)
    assert full.config(plan.RUNS["quadratic"]).env.reward.cog_penalty == "quadratic"
    assert not full.config(plan.RUNS["nodr"]).env.randomize.enabled
    assert full.config(plan.RUNS["adam_lr3e-3"]).ppo.learning_rate == 3e-3
    assert plan.runs_for(("optimizers", "ablation")) == ("adam", "sgd", "quadratic")


def test_checkpoint_at_picks_the_first_at_or_after_a_milestone(tmp_path):
    for it in (10, 2, 4):  # "10" sorts before "2" as text
        (tmp_path / "checkpoints" / str(it) / "meta").mkdir(parents=True)
    (tmp_path / "checkpoints" / "8").mkdir()  # uncommitted (no meta): ignored
    assert list(runs.checkpoints(tmp_path)) == [2, 4, 10]
    assert runs.checkpoint_at(tmp_path, 64, 129)[0] == 256
    assert runs.checkpoint_at(tmp_path, 64, 128)[0] == 128
    assert runs.checkpoint_at(tmp_path, 64, 257)[0] == 640
    assert runs.checkpoint_at(tmp_path, 64, 641) is None


def test_tasks_are_balanced_longest_first():
    tasks = [evaluation.eval_task(str(i), "x", 0, episodes=e, seconds=1.0)
             for i, e in enumerate([8, 1, 4, 4, 2, 1])]  # fmt: skip
    shares = evaluation.assign(tasks, 2)
    loads = sorted(sum(evaluation.cost(t) for t in s) for s in shares)
    assert loads == [500.0, 500.0]  # 8+2 and 4+4+1+1 episodes of 50 steps
    assert len(evaluation.assign(tasks[:1], 4)) == 1


def test_result_json_keeps_number_lists_on_one_line():
    body = {"a": {"values": [1.0, None], "curves": [[1, 2], [3, 4]]}, "rows": [{"x": 1}], "e": {}}
    text = context.to_json(body)
    assert json.loads(text) == body
    assert '"values": [1.0, null]' in text and '"curves": [[1, 2], [3, 4]]' in text
    with pytest.raises(ValueError):
        context.to_json({"x": float("nan")})


def _metrics_only_run(runs_dir, name, level, metrics=("reward_mean",), seeds=5, iterations=20):
    """A run dir with only ``metrics.jsonl``: each metric ``level`` + seed / 100, every step."""
    rows = [{"iteration": i, "env_steps": 3200 * i, "per_seed": {
                 m: [level + s / 100 for s in range(seeds)] for m in metrics}}
            for i in range(1, iterations + 1)]  # fmt: skip
    (runs_dir / "runs" / name).mkdir(parents=True)
    text = "".join(json.dumps(r) + "\n" for r in rows)
    (runs_dir / "runs" / name / "metrics.jsonl").write_text(text)


def test_optimizers_report_adds_table_1_rate_only_when_asked_for(tmp_path):
    full = plan.SCALES["full"]
    for name, level in (("adam", 0.9), ("sgd", 0.2), ("adam_lr3e-3", 0.5)):
        _metrics_only_run(tmp_path, name, level)

    def report(names):
        status = {n: runs.RunStatus(n, f"runs/{n}", "cmd", "stopped", True) for n in names}
        ctx = context.Context(full, tmp_path / "runs", tmp_path / "out", status, {})
        return reports.optimizers_tasks(ctx), reports.optimizers_report(ctx, {})

    tasks, two = report(("adam", "sgd"))
    assert set(two["table3"]) == {"adam", "sgd"} and not tasks  # no checkpoints: nothing to eval
    _, three = report(("adam", "sgd", "adam_lr3e-3"))
    assert list(three["table3"]) == ["adam", "sgd", "adam_lr3e-3"]
    assert three["runs"]["adam_lr3e-3"]["config"]["ppo"]["learning_rate"] == 3e-3
    assert three["table3"]["adam_lr3e-3"]["final_reward"]["mean"] == pytest.approx(0.52)
    assert three["table3"]["adam_lr3e-3"]["final_eval"] == {"available": False}
    assert three["comparison"] == two["comparison"]  # Adam vs SGD, as before
    assert "adam_lr3e-3" in three["paper"]


def test_ablation_report_gives_quadratic_minus_exp_with_an_interval(tmp_path):
    full = plan.SCALES["full"]
    _metrics_only_run(tmp_path, "adam", 0.4, metrics=reports.ABLATION_METRICS)
    _metrics_only_run(tmp_path, "quadratic", 0.3, metrics=reports.ABLATION_METRICS)
    names = ("adam", "quadratic")
    status = {n: runs.RunStatus(n, f"runs/{n}", "cmd", "stopped", True) for n in names}
    ctx = context.Context(full, tmp_path / "runs", tmp_path / "out", status, {})
    report = reports.ablation_report(ctx, {})
    cog = report["comparison"]["training.cog_dev_in"]
    assert cog["difference"] == pytest.approx(-0.1)  # quadratic − exp
    low, high = cog["ci95"]
    assert low < -0.1 < high and high - low < 0.05  # the seeds' spread (0.04) is shared
    assert not any(k.startswith("eval.") for k in report["comparison"])  # nothing evaluated


def test_best_seed_skips_diverged_seeds():
    from quadjax.experiments.deployment import best_seed

    values = {"reward_mean": np.array([[0.1, 0.2], [0.5, np.nan], [0.3, 0.4]])}
    seed, finals = best_seed(runs.Curves(np.array([64, 128]), values, 3))
    assert seed == 2 and finals[0] == pytest.approx(0.2) and math.isnan(finals[1])


def test_notebook_formatting():
    assert notebook.fmt({"mean": 0.1234, "ci95": 0.01}) == "0.123 ± 0.010"
    assert notebook.fmt({"mean": None}) == "–" and notebook.fmt(1_000_000) == "1,000,000"
    assert notebook.pct(0.875, (0.8, 0.9)) == "87.5 % [80.0, 90.0]"
    mean, low, high = notebook.band([[1.0, 2.0], [3.0, None]])
    assert mean.tolist() == [2.0, 2.0] and low[1] == high[1] == 2.0
    assert high[0] - mean[0] == pytest.approx(12.706205, 1e-6)  # t(0.975, 1) · √2 / √2


# ---------------------------------------------------------------------------------------- RUNNER


def _fake_run(run_dir, config, summary=None, checkpoint=False):
    from quadjax.config import save_json

    run_dir.mkdir(parents=True)
    save_json(config, run_dir / "config.json")
    if summary is not None:
        (run_dir / "summary.json").write_text(json.dumps(summary))
    if checkpoint:
        (run_dir / "checkpoints" / "2" / "meta").mkdir(parents=True)


class _FakeProc:
    """Stands in for a training child: finishes at once, or runs until terminated."""

    launched: list = []

    def __init__(self, argv, hang=False, **kwargs):
        self.argv, self.hang, self.returncode = argv, hang, None
        _FakeProc.launched.append(self)

    def poll(self):
        if not self.hang and self.returncode is None:
            self.returncode = 0
        return self.returncode

    def terminate(self):
        self.returncode = -15


def test_runner_reuses_resumes_or_restarts(tmp_path, monkeypatch):
    tiny = plan.SCALES["tiny"]
    want = {n: tiny.config(plan.RUNS[n], tmp_path) for n in ("adam", "sgd", "quadratic", "nodr")}
    done = {"status": "ok", "iteration": want["adam"].ppo.num_iterations}
    _fake_run(tmp_path / "adam", want["adam"], done)
    _fake_run(tmp_path / "sgd", want["sgd"], {"status": "non-finite", "iteration": 3})
    _fake_run(tmp_path / "quadratic", want["quadratic"], None, checkpoint=True)
    _fake_run(tmp_path / "nodr", want["adam"], done)  # another config: not this run
    assert [runs.inspect(tmp_path / n, want[n]) for n in want] == [
        "complete", "diverged", "stopped", "missing"]  # fmt: skip

    report = runs.train_runs(tiny, list(want), tmp_path, jobs=2, train=False, log=lambda m: None)
    assert [s.outcome for s in report.values()] == ["complete", "diverged", "stopped", "missing"]
    assert _FakeProc.launched == []

    monkeypatch.setattr(runs.subprocess, "Popen", _FakeProc)
    monkeypatch.setattr(runs.time, "sleep", lambda s: None)
    report = runs.train_runs(tiny, list(want), tmp_path, jobs=2, log=lambda m: None)
    argvs = {p.argv[p.argv.index("--run-dir") + 1]: p.argv for p in _FakeProc.launched}
    assert set(argvs) == {str(tmp_path / "quadratic"), str(tmp_path / "nodr")}
    assert "--resume" in argvs[str(tmp_path / "quadratic")]
    assert "--overwrite" in argvs[str(tmp_path / "nodr")]
    assert report["adam"].reused and report["quadratic"].returncode == 0


def test_runner_stops_children_at_the_deadline(tmp_path, monkeypatch):
    tiny = plan.SCALES["tiny"]
    _FakeProc.launched = []
    monkeypatch.setattr(runs.subprocess, "Popen", lambda argv, **kw: _FakeProc(argv, hang=True))
    monkeypatch.setattr(runs.time, "sleep", lambda s: None)
    clock = itertools.count()  # one second per reading: the deadline passes after one launch
    monkeypatch.setattr(runs.time, "monotonic", lambda: float(next(clock)))
    report = runs.train_runs(tiny, ["adam", "sgd"], tmp_path, jobs=1, deadline_s=1.5,
                             log=lambda m: None)  # fmt: skip
    assert [p.returncode for p in _FakeProc.launched] == [-15]  # the one started was stopped
    assert report["adam"].outcome == "missing" and report["sgd"].outcome == "missing"
    assert report["adam"].returncode == -15 and report["sgd"].returncode is None
