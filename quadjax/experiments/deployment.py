"""The deployment experiment: the best policies in plain MuJoCo (``deployment.json``).

The best policy of a run is its seed with the highest final level s_f of ``reward_mean``
(docs/paper.md 4.7), at the newest checkpoint. For the paper's configuration (``adam``) and the same
one trained without domain randomization (``nodr``): the eval table (nominal physics), the transfer
rate (Table 2 physics re-drawn per episode) and the robustness sweep; for ``adam`` also one
episode's CoG trace and one rendered frame. Every seed's final policy also runs the same
randomized episodes, so the two configurations' transfer rates compare over seeds, not only
between their best seeds.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from quadjax.experiments import analysis as an
from quadjax.experiments import evaluation as tasks_lib
from quadjax.experiments.context import Context, run_block, seed_difference, seed_estimates
from quadjax.experiments.plan import RUNS
from quadjax.experiments.reports import PAPER, with_provenance
from quadjax.experiments.runs import Curves

TRANSFER_CHUNK = 25
"""Randomized episodes per evaluation task (the transfer episodes are split over workers)."""


def best_seed(curves: Curves) -> tuple[int, list[float]]:
    """The seed with the highest final level s_f of ``reward_mean``, and every seed's s_f."""
    finals = [an.final_level(curves["reward_mean"][s]) for s in range(curves.seeds)]
    finite = np.where(np.isfinite(finals), finals, -np.inf)
    return int(np.argmax(finite)), finals


def _best(ctx: Context, name: str) -> tuple[int, Path] | None:
    curves, found = ctx.curves(name), ctx.final_checkpoint(name)
    if curves is None or found is None:
        return None
    return best_seed(curves)[0], found[1]


def _transfer_chunks(ctx: Context, name: str, seed_index: int, path: Path) -> list[dict]:
    s, chunk, out = ctx.scale, TRANSFER_CHUNK, []
    for start in range(0, s.transfer_episodes, chunk):
        n = min(chunk, s.transfer_episodes - start)
        out.append(
            tasks_lib.eval_task(
                f"transfer/{name}/{start}",
                path,
                seed_index,
                n,
                s.episode_s,
                seed=10_000 + start,
                randomize=True,
            )
        )
    return out


def _sweep_tasks(ctx: Context, name: str, seed_index: int, path: Path) -> list[dict]:
    s = ctx.scale
    return [
        tasks_lib.sweep_task(
            f"sweep/{name}/{f}",
            path,
            seed_index,
            {"ground_friction": [f], "mass_scale": s.sweep_mass, "push_force_n": s.sweep_push_n},
            s.sweep_episodes,
            s.episode_s,
            seed=20_000,
        )
        for f in s.sweep_friction
    ]


def _seed_transfer_tasks(ctx: Context, name: str) -> list[dict]:
    """Every seed's final policy on the same ``seed_transfer_episodes`` randomized episodes."""
    found = ctx.final_checkpoint(name) if ctx.curves(name) is not None else None
    if found is None:
        return []
    s = ctx.scale
    return [
        tasks_lib.eval_task(
            f"seed_transfer/{name}/{k}",
            found[1],
            k,
            s.seed_transfer_episodes,
            s.episode_s,
            seed=30_000,
            randomize=True,
        )
        for k in range(s.num_seeds)
    ]


def _seed_transfer(ctx: Context, name: str, results) -> dict[str, Any]:
    """Per-seed transfer rate and velocity of ``_seed_transfer_tasks``, over seeds."""
    summaries = [
        results.get(f"seed_transfer/{name}/{k}", {}).get("result", {}).get("summary")
        for k in range(ctx.scale.num_seeds)
    ]
    stats = seed_estimates(summaries, ("survival_rate", "forward_velocity", "cog_osc_in"))
    return {
        "episodes_per_seed": ctx.scale.seed_transfer_episodes,
        "transfer_rate": stats["survival_rate"],
        "forward_velocity": stats["forward_velocity"],
        "cog_osc_in": stats["cog_osc_in"],
    }


FRAME_PNG = "deployment_frame.png"


def deployment_tasks(ctx: Context) -> list[dict[str, Any]]:
    s, out = ctx.scale, []
    best = _best(ctx, "adam")
    if best is not None:
        k, path = best
        out += [
            tasks_lib.eval_task("deploy/adam", path, k, s.deploy_episodes, s.episode_s),
            tasks_lib.trace_task("trace/adam", path, k, s.episode_s),
            tasks_lib.frame_task(
                "frame/adam", path, k, ctx.out / FRAME_PNG, s.frame_time_s, s.frame_size
            ),
        ]
        out += _transfer_chunks(ctx, "adam", k, path) + _sweep_tasks(ctx, "adam", k, path)
    best = _best(ctx, "nodr") if "nodr" in ctx.status else None
    if best is not None:
        k, path = best
        out.append(tasks_lib.eval_task("deploy/nodr", path, k, s.deploy_episodes, s.episode_s))
        out += _transfer_chunks(ctx, "nodr", k, path) + _sweep_tasks(ctx, "nodr", k, path)
    for name in ("adam", "nodr"):
        if name in ctx.status:
            out += _seed_transfer_tasks(ctx, name)
    return out


def _policy_block(ctx: Context, name: str, results) -> dict[str, Any]:
    from quadjax.deploy.evaluate import summarize

    if name not in ctx.status:
        return {"available": False, "why": f"no {name} run (--extra-runs {name})"}
    curves, best = ctx.curves(name), _best(ctx, name)
    if curves is None or best is None:
        return {"available": False}
    k, path = best
    deploy = results.get(f"deploy/{name}", {"error": "not run"})
    transfer_items = [v for key, v in results.items() if key.startswith(f"transfer/{name}/")]
    episodes = [e for v in transfer_items for e in v.get("result", {}).get("episodes", [])]
    cells = [
        c
        for f in ctx.scale.sweep_friction
        for c in results.get(f"sweep/{name}/{f}", {}).get("result", {}).get("cells", [])
    ]
    errors = [
        v["error"].strip().splitlines()[-1]
        for v in [
            deploy,
            *transfer_items,
            *(results.get(f"sweep/{name}/{f}", {}) for f in ctx.scale.sweep_friction),
        ]
        if "error" in v
    ]
    transfer = summarize(episodes) if episodes else None
    return {
        "available": True,
        "run": name,
        "label": RUNS[name].label,
        "seed_index": k,
        "checkpoint": str(path),
        "selection": "highest final level s_f of reward_mean among the run's seeds",
        "final_reward_by_seed": best_seed(curves)[1],
        "eval": deploy.get("result"),
        "randomized": {
            "summary": transfer,
            "episodes": len(episodes),
            "transfer_rate": None if transfer is None else transfer["survival_rate"],
        },
        "sweep": cells,
        "errors": errors,
    }


def deployment_report(ctx: Context, results) -> dict[str, Any]:
    """The best policies in plain MuJoCo: with (``dr``) and without (``nodr``) training-time DR."""
    trace = results.get("trace/adam", {})
    frame = results.get("frame/adam", {})
    s = ctx.scale
    by_seed = {n: _seed_transfer(ctx, n, results) for n in ("adam", "nodr") if n in ctx.status}
    rates = [by_seed.get(n, {}).get("transfer_rate") for n in ("nodr", "adam")]
    found = seed_difference(*rates)
    if found is not None:
        by_seed["dr_minus_nodr"] = found
    frame_out = (
        {"png": FRAME_PNG, **{k: v for k, v in frame["result"].items() if k != "png"}}
        if "result" in frame
        else {"error": frame.get("error", "not run")}
    )
    return with_provenance(
        ctx,
        {
            "runs": {n: run_block(ctx, n) for n in ("adam", "nodr") if n in ctx.status},
            "settings": {
                "episode_s": s.episode_s,
                "deploy_episodes": s.deploy_episodes,
                "transfer_episodes": s.transfer_episodes,
                "seed_transfer_episodes": s.seed_transfer_episodes,
                "sweep_episodes": s.sweep_episodes,
                "sweep_grid": {
                    "ground_friction": s.sweep_friction,
                    "mass_scale": s.sweep_mass,
                    "push_force_n": s.sweep_push_n,
                },
            },
            "dr": _policy_block(ctx, "adam", results),
            "nodr": _policy_block(ctx, "nodr", results),
            "transfer_by_seed": by_seed,
            "trace": trace.get("result", {"error": trace.get("error", "not run")}),
            "frame": frame_out,
            "paper": {"transfer_rate": PAPER["transfer_rate"]},
        },
    )
