"""The training experiments: which evaluation tasks each needs, and the result file each writes.

Each experiment is a pair of pure-ish functions over a ``Context`` (the scale, the trained runs and
their curves): ``<name>_tasks(ctx) -> [task]`` and ``<name>_report(ctx, results) -> dict``. Task
ids are shared, so a checkpoint that two experiments evaluate is evaluated once. Result files:

- ``optimizers.json``: Table 3 (reward variance σ, convergence step, Adam vs SGD) and Figure 3;
- ``training_metrics.json``: Table 4 (reward, CoG deviation, policy loss, KL at the milestones,
  training and plain-MuJoCo) and Figure 4, claims 1, 2, 9, 10;
- ``ablation.json``: exponential vs quadratic CoG penalty.

``deployment.py`` adds the fourth, ``deployment.json``, in the same form; both build them from the
blocks of ``context.py``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from quadjax.experiments import analysis as an
from quadjax.experiments.context import (
    Context,
    checkpoint_eval,
    checkpoint_tasks,
    curve_block,
    curve_stats,
    per_seed,
    run_block,
    seed_difference,
)

PAPER = {
    "table3": {
        "adam": {"sigma": 0.13, "convergence_steps": 400_000},
        "sgd": {"sigma": 0.41, "convergence_steps": "> 800000"},
        "adam_lr3e-3": {"sigma": "–", "convergence_steps": "– (Table 1's rate; no Table 3 row)"},
        "sigma_reduction": 0.68,
        "unexplained_figure": 0.48,
    },
    "table4": {
        "cog_dev_in": {"200000": 2.0, "1000000": 0.25},
        "cog_reduction": 0.875,
        "final_policy_loss": -6.2e-4,
        "final_kl": 0.13,
        "torque_variance_reduction": 0.32,
    },
    "transfer_rate": 0.92,
}
"""The paper's numbers (docs/paper.md quotes each with its section or table)."""

DEFINITIONS = {
    "reward_mean": "r̄_k: mean per-step reward over iteration k's rollout (all envs of one seed)",
    "trailing_mean": "s_k = mean of r̄_j over the W iterations ending at k (fewer at the start)",
    "final_level": "s_f = mean of r̄ over the last 10 % of iterations",
    "reward_sigma": "per seed: sample std (ddof 1) of r̄_k over iterations with t_k > 0.8 · t_N; "
    "σ = mean over seeds ± 95 % t-interval",
    "convergence_step": "per seed: first t_k with |s_j − s_f| ≤ 0.05 · |s_f − s_1| for all j ≥ k; "
    "none ('> total') if the last s_j is outside; median over seeds",
    "milestone_value": "mean of the metric over the W iterations ending at the first iteration "
    "with t_k ≥ milestone",
    "cog_dev_in": "mean |whole-body COM height − standing COM height|, inches, over every control "
    "step (training: over the iteration's rollout; eval: deterministic plain-MuJoCo "
    "episodes, nominal physics)",
    "cog_osc_in": "peak-to-peak whole-body COM height, inches, over t ∈ (2 s, end] of each eval "
    "episode that did not fall, mean over those episodes",
    "torque_var_nm2": "variance over t ∈ (2 s, end] of the per-step mean |actuator force| of the "
    "12 joints, (N·m)², per eval episode that did not fall, mean over those episodes",
    "transfer_rate": "fraction of plain-MuJoCo episodes with Table 2 physics (re-drawn per "
    "episode) and gyro noise that reach the time limit without a fall",
    "ci95": "half-width t(0.975, S − 1) · sd / √S over the S seeds",
}

TABLE4_METRICS = ("reward_mean", "cog_dev_in", "policy_loss", "kl")


def with_provenance(ctx: Context, body: dict[str, Any]) -> dict[str, Any]:
    """``body`` with the provenance and the metric definitions in front."""
    return {"provenance": ctx.provenance, "definitions": DEFINITIONS, **body}


# ------------------------------------------------------------------------------------ OPTIMIZERS


def _optimizer_runs(ctx: Context) -> tuple[str, ...]:
    """Adam and SGD, and Adam at Table 1's lr 3e-3 when it was asked for (claim 13)."""
    return ("adam", "sgd", *(("adam_lr3e-3",) if "adam_lr3e-3" in ctx.status else ()))


def optimizers_tasks(ctx: Context) -> list[dict[str, Any]]:
    return [t for name in _optimizer_runs(ctx) for t in checkpoint_tasks(ctx, name, None)]


def optimizers_report(ctx: Context, results) -> dict[str, Any]:
    """Table 3 and Figure 3: Adam (lr 3e-4) vs SGD (lr 0.01); with ``adam_lr3e-3``, Table 1's rate
    as a third row."""
    table, curves_out = {}, {}
    for name in _optimizer_runs(ctx):
        curves = ctx.curves(name)
        if curves is None:
            table[name] = {"available": False}
            continue
        table[name] = {
            **curve_stats(curves, ctx.scale.window),
            "final_eval": checkpoint_eval(ctx, name, None, results),
        }
        curves_out[name] = curve_block(curves)
    comparison: dict[str, Any] = {}
    if all("reward_sigma" in table.get(n, {}) for n in ("adam", "sgd")):
        sa, ss = (table[n]["reward_sigma"] for n in ("adam", "sgd"))
        red = an.reduction(ss["mean"], sa["mean"])
        ci = an.bootstrap_ci([ss["values"], sa["values"]], an.mean_ratio_reduction)
        comparison = {
            "sigma_reduction": red,
            "sigma_reduction_ci95": ci,
            "variance_reduction": None if red is None else 1.0 - (1.0 - red) ** 2,
            "convergence_ratio": _ratio(
                table["adam"]["convergence_step"]["median"],
                table["sgd"]["convergence_step"]["median"],
            ),
        }
    return with_provenance(
        ctx,
        {
            "runs": {n: run_block(ctx, n) for n in _optimizer_runs(ctx) if n in ctx.status},
            "window_iterations": ctx.scale.window,
            "table3": table,
            "comparison": comparison,
            "paper": PAPER["table3"],
            "curves": curves_out,
        },
    )


def _ratio(a: float | None, b: float | None) -> float | None:
    return None if a is None or b is None or b == 0 else a / b


# ------------------------------------------------------------------------------------ TABLE 4


def metrics_tasks(ctx: Context) -> list[dict[str, Any]]:
    return [t for m in ctx.scale.milestone_steps for t in checkpoint_tasks(ctx, "adam", m)]


def metrics_report(ctx: Context, results) -> dict[str, Any]:
    """Table 4 and Figure 4 (Adam runs): training metrics and plain-MuJoCo CoG at the milestones."""
    curves = ctx.curves("adam")
    if curves is None:
        return with_provenance(ctx, {"available": False})
    w, rows = ctx.scale.window, []
    for m in ctx.scale.milestone_steps:
        i = an.milestone_index(curves.steps, m)
        row: dict[str, Any] = {
            "milestone": m,
            "env_steps": None if i is None else int(curves.steps[i]),
        }
        for metric in TABLE4_METRICS:
            values = per_seed(curves, metric, lambda t, v, m=m: an.value_at(t, v, m, w))
            row[metric] = an.estimate(values).as_dict()
        row["eval"] = checkpoint_eval(ctx, "adam", m, results)
        rows.append(row)
    first, last = rows[0]["eval"], rows[-1]["eval"]

    def paired_reduction(key: str) -> dict[str, Any]:
        """1 − mean(last) / mean(first) over the seeds evaluated at both, with a paired CI."""
        if not (first.get("available") and last.get("available")):
            return {"value": None, "ci95": None, "seeds": 0}
        before, after = first[key]["values"], last[key]["values"]
        pairs = [
            (b, a) for b, a in zip(before, after, strict=True) if b is not None and a is not None
        ]
        if not pairs:
            return {"value": None, "ci95": None, "seeds": 0}
        b, a = (np.asarray(col) for col in zip(*pairs, strict=True))
        ci = an.bootstrap_ci([before, after], an.mean_ratio_reduction, paired=True)
        return {"value": float(an.mean_ratio_reduction(b, a)), "ci95": ci, "seeds": len(pairs)}

    claims = {
        "cog_oscillation_reduction": paired_reduction("cog_osc_in"),
        "cog_deviation_reduction": paired_reduction("cog_dev_in"),
        "torque_variance_reduction": paired_reduction("torque_var_nm2"),
        "cog_dev_in_first_last": [first.get("cog_dev_in"), last.get("cog_dev_in")],
        "final_policy_loss": rows[-1]["policy_loss"],
        "final_kl": rows[-1]["kl"],
    }
    return with_provenance(
        ctx,
        {
            "runs": {"adam": run_block(ctx, "adam")},
            "window_iterations": w,
            "table4": rows,
            "claims": claims,
            "paper": PAPER["table4"],
            "curves": {"adam": curve_block(curves)},
        },
    )


# ------------------------------------------------------------------------------------ ABLATION


def ablation_tasks(ctx: Context) -> list[dict[str, Any]]:
    return [t for name in ("adam", "quadratic") for t in checkpoint_tasks(ctx, name, None)]


ABLATION_METRICS = ("cog_dev_in", "forward_velocity", "termination_rate", "episode_length",
                    "reward_mean")  # fmt: skip
ABLATION_EVAL = ("cog_dev_in", "cog_osc_in", "forward_velocity", "survival_rate", "torque_var_nm2")


def ablation_report(ctx: Context, results) -> dict[str, Any]:
    """Exponential (the paper) vs quadratic CoG penalty, same everything else."""
    table, curves_out = {}, {}
    for name, penalty in (("adam", "exp"), ("quadratic", "quadratic")):
        curves = ctx.curves(name)
        if curves is None:
            table[penalty] = {"available": False}
            continue
        final = {
            metric: an.estimate(per_seed(curves, metric, lambda t, v: an.final_level(v))).as_dict()
            for metric in ABLATION_METRICS
        }
        stats = curve_stats(curves, ctx.scale.window)
        table[penalty] = {
            "run": name,
            "training_final": final,
            "reward_sigma": stats["reward_sigma"],
            "convergence_step": stats["convergence_step"],
            "final_eval": checkpoint_eval(ctx, name, None, results),
        }
        curves_out[penalty] = curve_block(curves, ABLATION_METRICS)
    comparison = {}
    if all(table[p].get("run") for p in ("exp", "quadratic")):
        pairs = {f"training.{m}": lambda t, m=m: t["training_final"][m] for m in ABLATION_METRICS}
        pairs |= {f"eval.{m}": lambda t, m=m: t["final_eval"].get(m) for m in ABLATION_EVAL}
        for key, get in pairs.items():
            found = seed_difference(get(table["exp"]), get(table["quadratic"]))
            if found is not None:
                comparison[key] = found
    return with_provenance(
        ctx,
        {
            "runs": {n: run_block(ctx, n) for n in ("adam", "quadratic") if n in ctx.status},
            "note": "the reward's value means different things under the two penalties; compare "
            "CoG, velocity, falls and the plain-MuJoCo eval",
            "table": table,
            "comparison": comparison,
            "comparison_note": "quadratic − exp, mean over seeds, with a bootstrap 95 % interval "
            "(the seeds resampled independently in each run)",
            "curves": curves_out,
        },
    )
