"""What every training experiment reads (``Context``: the scale, the trained runs and their
curves) and the blocks its result file is made of: a run's provenance (``run_block``), its curves
(``curve_block``, ``curve_stats``), the plain-MuJoCo evaluation of its checkpoints
(``checkpoint_tasks``, ``checkpoint_eval``, ``seed_estimates``, ``seed_difference``) and the JSON
layout (``to_json``). ``reports.py`` and ``deployment.py`` build the result files from them.
"""

from __future__ import annotations

import dataclasses
import functools
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from quadjax.config import to_dict
from quadjax.experiments import analysis as an
from quadjax.experiments import evaluation as tasks_lib
from quadjax.experiments.plan import RUNS, Scale
from quadjax.experiments.runs import Curves, RunStatus, checkpoint_at, checkpoints
from quadjax.experiments.runs import curves_from_rows as _curves_from_rows
from quadjax.metrics_log import read_rows

CURVE_METRICS = (
    "reward_mean",
    "episode_return",
    "cog_dev_in",
    "forward_velocity",
    "policy_loss",
    "kl",
    "termination_rate",
    "episode_length",
)


@dataclasses.dataclass(frozen=True)
class Context:
    """What every experiment reads: the scale, the run dirs and their training status."""

    scale: Scale
    runs_dir: Path
    out: Path
    status: dict[str, RunStatus]
    provenance: dict[str, Any]

    def run_dir(self, name: str) -> Path:
        return self.runs_dir / name

    @functools.cached_property
    def _curves(self) -> dict[str, Curves | None]:
        out = {}
        for name in self.status:
            path = self.run_dir(name) / "metrics.jsonl"
            out[name] = _curves_from_rows(read_rows(path)) if path.is_file() else None
        return out

    def curves(self, name: str) -> Curves | None:
        """Per-seed curves of run ``name`` (None if it never wrote a row)."""
        return self._curves.get(name)

    def batch_size(self, name: str) -> int:
        return self.scale.config(RUNS[name], self.runs_dir).ppo.batch_size

    def final_checkpoint(self, name: str) -> tuple[int, Path] | None:
        """``(env_steps, path)`` of the run's newest checkpoint."""
        found = checkpoints(self.run_dir(name))
        if not found:
            return None
        iteration = max(found)
        return iteration * self.batch_size(name), found[iteration]


# ------------------------------------------------------------------------------------ HELPERS


def _round(x: Any) -> Any:
    if isinstance(x, float):
        return float(f"{x:.6g}") if np.isfinite(x) else None
    if isinstance(x, list):
        return [_round(v) for v in x]
    return x


def curve_block(curves: Curves, names=CURVE_METRICS) -> dict[str, Any]:
    """Per-seed curves for figures: ``steps`` and ``{metric: [S][n]}`` (6 significant digits)."""
    return {
        "steps": curves.steps.tolist(),
        **{n: _round(curves[n].tolist()) for n in names if n in curves.values},
    }


def run_block(ctx: Context, name: str) -> dict[str, Any]:
    """Provenance of one run: its command, status and resolved config."""
    st = ctx.status[name]
    curves = ctx.curves(name)
    config = ctx.scale.config(RUNS[name], ctx.runs_dir)
    return {
        "label": RUNS[name].label,
        "command": st.command,
        "complete": st.complete,
        "outcome": st.outcome,
        "reused": st.reused,
        "train_wall_s": st.train_wall_s,
        "seeds": ctx.scale.num_seeds,
        "iterations_done": 0 if curves is None else len(curves.steps),
        "env_steps_done": 0 if curves is None else int(curves.steps[-1]),
        "timing": _timing(ctx.run_dir(name)),
        "config": to_dict(config),
    }


def _timing(run_dir: Path) -> dict[str, Any]:
    """Wall, init and compile seconds of a run (its ``summary.json``) and its mean rate."""
    try:
        summary = json.loads((run_dir / "summary.json").read_text())
    except (OSError, ValueError):
        return {}
    final = summary.get("final") or {}
    return {"wall_s": summary.get("wall_s"), "init_s": summary.get("init_s"),
            "compile_s": summary.get("compile_s"), "last_sps": final.get("sps")}  # fmt: skip


def per_seed(curves: Curves, metric: str, fn) -> list[Any]:
    """``fn(steps, values)`` for every seed's curve of ``metric``."""
    return [fn(curves.steps, curves[metric][s]) for s in range(curves.seeds)]


def curve_stats(curves: Curves, window: int) -> dict[str, Any]:
    """σ, convergence, final level and rise of ``reward_mean``, per seed and over seeds."""
    sigma = per_seed(curves, "reward_mean", an.reward_sigma)
    conv = per_seed(curves, "reward_mean", lambda t, v: an.convergence_step(t, v, window))
    final = per_seed(curves, "reward_mean", lambda t, v: an.final_level(v))
    rise = per_seed(
        curves, "reward_mean", lambda t, v: an.final_level(v) - an.trailing_mean(v, window)[0]
    )
    return {
        "reward_sigma": an.estimate(sigma).as_dict(),
        "final_reward": an.estimate(final).as_dict(),
        "final_reward_std_across_seeds": float(np.std(final, ddof=1)) if len(final) > 1 else None,
        "reward_rise": an.estimate(rise).as_dict(),
        "convergence_step": {
            "median": an.median_or_none(conv),
            "values": conv,
            "converged": sum(c is not None for c in conv),
            "total_steps": int(curves.steps[-1]),
        },
    }


def _ckpt_id(name: str, env_steps: int, seed: int) -> str:
    return f"ckpt/{name}/{env_steps}/{seed}"


def checkpoint_tasks(ctx: Context, name: str, milestone: int | None) -> list[dict[str, Any]]:
    """Eval tasks of every seed at the checkpoint of ``milestone`` (None: the newest)."""
    found = (
        ctx.final_checkpoint(name)
        if milestone is None
        else checkpoint_at(ctx.run_dir(name), ctx.batch_size(name), milestone)
    )
    if found is None:
        return []
    steps, path = found
    s = ctx.scale
    return [
        tasks_lib.eval_task(_ckpt_id(name, steps, k), path, k, s.checkpoint_episodes, s.episode_s)
        for k in range(s.num_seeds)
    ]


def seed_estimates(summaries: list[dict | None], keys: Sequence[str]) -> dict[str, Any]:
    """``key -> Estimate.as_dict()`` over the seeds' eval summaries (None: a seed without one)."""
    return {
        key: an.estimate([None if s is None else s.get(key) for s in summaries]).as_dict()
        for key in keys
    }


def seed_difference(a: dict[str, Any] | None, b: dict[str, Any] | None) -> dict[str, Any] | None:
    """``b − a`` of two seed estimates (``Estimate.as_dict``) with a bootstrap 95 % interval, the
    seeds of each resampled independently; None if either has no value."""
    if not (a and b) or a["mean"] is None or b["mean"] is None:
        return None
    return {
        "difference": b["mean"] - a["mean"],
        "ci95": an.bootstrap_ci([a["values"], b["values"]], an.mean_difference),
    }


def checkpoint_eval(ctx: Context, name: str, milestone: int | None, results) -> dict[str, Any]:
    """Seed statistics of the plain-MuJoCo eval at one checkpoint (see ``checkpoint_tasks``)."""
    found = (
        ctx.final_checkpoint(name)
        if milestone is None
        else checkpoint_at(ctx.run_dir(name), ctx.batch_size(name), milestone)
    )
    if found is None:
        return {"available": False}
    steps = found[0]
    summaries, errors = [], []
    for k in range(ctx.scale.num_seeds):
        item = results.get(_ckpt_id(name, steps, k), {"error": "not run"})
        summaries.append(item.get("result", {}).get("summary"))
        if "error" in item:
            errors.append(item["error"].strip().splitlines()[-1])
    done = [s for s in summaries if s is not None]
    keys = ("cog_dev_in", "cog_osc_in", "cog_std_in", "forward_velocity", "survival_rate",
            "reward_mean", "distance_m", "torque_var_nm2")  # fmt: skip
    return {
        "available": True,
        "env_steps": steps,
        "episodes_per_seed": ctx.scale.checkpoint_episodes,
        "seconds": ctx.scale.episode_s,
        **seed_estimates(summaries, keys),
        "falls": int(sum(s["falls"] for s in done)),
        "episodes": int(sum(s["episodes"] for s in done)),
        "errors": errors,
    }


def to_json(value: Any, indent: int = 0) -> str:
    """Indented JSON whose lists of numbers (curves, per-seed values) stay on one line."""
    pad = " " * (indent + 1)
    if isinstance(value, dict) and value:
        items = [
            f"{pad}{json.dumps(str(k), ensure_ascii=False)}: {to_json(v, indent + 1)}"
            for k, v in value.items()
        ]
        return "{\n" + ",\n".join(items) + "\n" + " " * indent + "}"
    if isinstance(value, list) and any(isinstance(v, dict) for v in value):
        items = [pad + to_json(v, indent + 1) for v in value]
        return "[\n" + ",\n".join(items) + "\n" + " " * indent + "]"
    return json.dumps(value, allow_nan=False, ensure_ascii=False)
