"""Gait report of trained policies in plain MuJoCo: the walker issue's conditions, one table.

    python tools/gait_report.py --out OUT_DIR NAME=CHECKPOINT[@SEED_INDEX] ...

CHECKPOINT is anything ``python -m quadjax.eval`` takes (run dir, step dir, exported ``.npz``).
For every policy it runs, with deterministic actions and 20 s episodes:

- ``nominal``: 10 episodes, seeds 0-9, nominal physics;
- ``randomized``: 20 episodes with the Table 2 physics (``--randomize``);
- ``latency``: 10 episodes with one control step (20 ms) of action latency;
- ``pushes``: 20 episodes of Table 2 physics plus 100 N pushes from random directions.

It writes ``OUT_DIR/gait.json`` (every summary), ``OUT_DIR/gait.md`` (the table) and, for the
first seed of each name, ``trajectory.png`` (top-down base path, nominal seed 0) and
``cog_trace.png`` (whole-body COM height against time).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import sys
from pathlib import Path

import numpy as np

import quadjax  # noqa: F401  (the XLA:CPU guard, before any JAX computation)
from quadjax.deploy import evaluate as ev
from quadjax.deploy.gym_env import PushConfig, SpotGymEnv
from quadjax.deploy.load import load
from quadjax.env.reward import INCH

SECONDS = 20.0
CONDITIONS = {
    "nominal": {"episodes": 10},
    "randomized": {"episodes": 20, "randomize": True},
    "latency": {"episodes": 10, "latency_steps": 1},
    "pushes": {
        "episodes": 20,
        "randomize": True,
        "push": PushConfig(force_n=100.0, direction="random"),
    },
}
COLUMNS = (
    ("survival_rate", "survival", ".2f"),
    ("forward_velocity", "v_x m/s", ".2f"),
    ("ground_speed", "ground m/s", ".2f"),
    ("heading_drift_abs_deg", "abs heading deg", ".1f"),
    ("lateral_drift_abs_m", "abs lateral m", ".2f"),
    ("lateral_drift_max_m", "max lateral m", ".2f"),
    ("cog_dev_in", "mean dCoG in", ".3f"),
    ("cog_osc_in", "CoG ptp in", ".3f"),
    ("cog_osc_stride_in", "stride ptp in", ".3f"),
    ("com_vz_rms", "COM v_z rms", ".3f"),
)


def _spec(text: str) -> tuple[str, str, int]:
    name, _, path = text.partition("=")
    path, _, seed = path.partition("@")
    if not name or not path:
        raise SystemExit(f"error: expected NAME=CHECKPOINT[@SEED_INDEX], got {text!r}")
    return name, path, int(seed or 0)


def run_conditions(bundle, conditions=CONDITIONS) -> dict[str, dict]:
    out = {}
    for cond, opts in conditions.items():
        opts = dict(opts)
        episodes = opts.pop("episodes")
        steps = round(SECONDS / bundle.config.env.ctrl_dt)
        env = SpotGymEnv(bundle.config.env, episode_steps=steps, **opts)
        with contextlib.redirect_stdout(io.StringIO()):
            eps = ev.evaluate(env, bundle.policy, episodes, SECONDS, seed=0)
        env.close()
        summary = ev.summarize(eps)
        for key in ("lateral_drift_m", "heading_drift_deg"):  # the worst episode beside the mean
            summary[key.replace("_m", "_max_m").replace("_deg", "_max_deg")] = max(
                abs(e[key]) for e in eps
            )
        out[cond] = ev.clean_json(summary)
    return out


def trace(bundle) -> dict[str, np.ndarray]:
    """Base xy and COM height of nominal seed 0 (the table's first episode)."""
    env = SpotGymEnv(bundle.config.env, episode_steps=round(SECONDS / bundle.config.env.ctrl_dt))
    obs, info = env.reset(seed=0)
    xy, com, t = [info["base_pos_m"][:2]], [info["com_height_m"]], [0.0]
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(bundle.policy(obs))
        xy.append(info["base_pos_m"][:2])
        com.append(info["com_height_m"])
        t.append(info["time_s"])
        done = terminated or truncated
    env.close()
    return {"xy": np.array(xy), "com_in": np.array(com) / INCH, "t": np.array(t)}


def markdown(results: dict[str, dict[str, dict]]) -> str:
    lines = []
    for cond in CONDITIONS:
        lines.append(f"\n**{cond}**\n")
        lines.append("| policy | " + " | ".join(head for _, head, _ in COLUMNS) + " |")
        lines.append("|---" * (len(COLUMNS) + 1) + "|")
        for name, conds in results.items():
            s = conds[cond]
            cells = [("-" if s.get(k) is None else format(s[k], f)) for k, _, f in COLUMNS]
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot(traces: dict[str, dict], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 5))
    for name, tr in traces.items():
        ax.plot(tr["xy"][:, 0], tr["xy"][:, 1], label=name)
    ax.set(xlabel="world x, m", ylabel="world y, m", title="base path, 20 s, nominal physics")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "trajectory.png", dpi=110)
    fig, ax = plt.subplots(figsize=(8, 3.5))
    for name, tr in traces.items():
        ax.plot(tr["t"], tr["com_in"], label=name, lw=0.8)
    ax.set(xlabel="time, s", ylabel="COM height, in", title="whole-body COM height")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "cog_trace.png", dpi=110)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python tools/gait_report.py", description=__doc__)
    parser.add_argument("--out", required=True, help="output directory")
    parser.add_argument("--conditions", default=",".join(CONDITIONS),
                        help="comma-separated subset of " + ",".join(CONDITIONS))  # fmt: skip
    parser.add_argument("policies", nargs="+", help="NAME=CHECKPOINT[@SEED_INDEX]")
    args = parser.parse_args(argv)
    conditions = {c: CONDITIONS[c] for c in args.conditions.split(",")}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results, traces = {}, {}
    for text in args.policies:
        name, path, seed_index = _spec(text)
        bundle = load(path, seed_index)
        label = f"{name}@{seed_index}"
        results[label] = run_conditions(bundle, conditions)
        print(label, json.dumps({c: {k: results[label][c].get(k) for k, _, _ in COLUMNS}
                                 for c in conditions}), flush=True)  # fmt: skip
        if name not in {n.split("@")[0] for n in traces}:
            traces[label] = trace(bundle)
    (out / "gait.json").write_text(json.dumps(results, indent=1) + "\n")
    md = markdown({k: {c: v.get(c, {}) for c in CONDITIONS} for k, v in results.items()})
    (out / "gait.md").write_text(md)
    print(md)
    plot(traces, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
