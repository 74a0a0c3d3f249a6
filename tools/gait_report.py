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
``cog_trace.png`` (whole-body COM height against time). The tables include the torque headroom
(``torque_sat_max``: the worst joint's share of steps at >= 98 % of its limit; ``torque_p99_max``).

``--envelope`` adds, per policy, the envelope of ``quadjax/deploy/envelope.py`` (10 episodes per
cell unless ``--envelope-episodes``): ``envelope.json``, ``envelope.md`` (each axis's margin) and
``envelope.png`` (survival and v_x against each axis, one line per policy). ``--jobs N`` evaluates N
policies at a time in separate processes. ``--combine DIR ...`` evaluates nothing and joins the
JSON of earlier output directories into one set of tables and one envelope plot.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import json
import multiprocessing
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

import quadjax  # noqa: F401  (the XLA:CPU guard, before any JAX computation)
from quadjax.deploy import envelope as envlib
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
    ("torque_sat_max", "sat worst joint", ".3f"),
    ("torque_p99_max", "p99 tau/limit", ".2f"),
)


def _spec(text: str) -> tuple[str, str, int]:
    name, _, path = text.partition("=")
    path, _, seed = path.partition("@")
    if not name or not path:
        raise SystemExit(f"error: expected NAME=CHECKPOINT[@SEED_INDEX], got {text!r}")
    return name, path, int(seed or 0)


def _episode_steps(bundle) -> int:
    """Control steps of one ``SECONDS`` episode of the bundle's env."""
    return round(SECONDS / bundle.config.env.ctrl_dt)


def run_conditions(bundle, conditions=CONDITIONS) -> dict[str, dict]:
    out = {}
    for cond, opts in conditions.items():
        opts = dict(opts)
        episodes = opts.pop("episodes")
        env = SpotGymEnv(bundle.config.env, episode_steps=_episode_steps(bundle), **opts)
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
    env = SpotGymEnv(bundle.config.env, episode_steps=_episode_steps(bundle))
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

    from quadjax.figures import save_png

    fig, ax = plt.subplots(figsize=(7, 5))
    for name, tr in traces.items():
        ax.plot(tr["xy"][:, 0], tr["xy"][:, 1], label=name)
    ax.set(xlabel="world x, m", ylabel="world y, m", title="base path, 20 s, nominal physics")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend()
    fig.tight_layout()
    save_png(fig, out / "trajectory.png", dpi=110)
    fig, ax = plt.subplots(figsize=(8, 3.5))
    for name, tr in traces.items():
        ax.plot(tr["t"], tr["com_in"], label=name, lw=0.8)
    ax.set(xlabel="time, s", ylabel="COM height, in", title="whole-body COM height")
    ax.legend()
    fig.tight_layout()
    save_png(fig, out / "cog_trace.png", dpi=110)


def _policy_report(text: str, conditions: tuple[str, ...], envelope: dict | None) -> dict:
    """One policy's conditions, trace and envelope (a worker process's whole job)."""
    name, path, seed_index = _spec(text)
    bundle = load(path, seed_index)
    out = {"label": f"{name}@{seed_index}", "name": name,
           "gait": run_conditions(bundle, {c: CONDITIONS[c] for c in conditions}),
           "trace": trace(bundle)}  # fmt: skip
    if envelope is not None:
        env = SpotGymEnv(bundle.config.env, episode_steps=_episode_steps(bundle))
        run_cell = envlib.cell_runner(env, bundle.policy, envelope["episodes"], SECONDS)
        axes = [envlib.AXES[a] for a in envelope["axes"]]
        out["envelope"] = ev.clean_json(envlib.search(run_cell, axes, envlib.THRESHOLD))
        env.close()
    return out


def envelope_markdown(envelopes: dict[str, dict], episodes: int) -> str:
    """Per policy, each axis's margin (the largest perturbation with >= 90 % survival) and the
    mean v_x there (a robot that stands survives too)."""
    axes = list(next(iter(envelopes.values())))
    head = [f"{envlib.AXES[a].label} ({envlib.AXES[a].unit})" for a in axes]
    lines = [f"\nlargest perturbation with >= {envlib.THRESHOLD:.0%} of {episodes} episodes "
             f"surviving {SECONDS:g} s, and the mean v_x there, m/s (-: not even nominal)\n",
             "| policy | " + " | ".join(head) + " |", "|---" * (len(axes) + 1) + "|"]  # fmt: skip

    def cell(axis: dict) -> str:
        if axis["margin"] is None:
            return "-"
        at = next(c for c in axis["cells"] if c["value"] == axis["margin"])
        return f"{axis['margin']:g} ({at['forward_velocity']:.2f})"

    for label, env in envelopes.items():
        lines.append(f"| {label} | " + " | ".join(cell(env[a]) for a in axes) + " |")
    return "\n".join(lines) + "\n"


def plot_envelope(envelopes: dict[str, dict], out: Path) -> None:
    """Survival (top) and mean v_x (bottom) against each axis, one line per policy
    (``envelope.png``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from quadjax.figures import save_png

    axes = list(next(iter(envelopes.values())))
    fig, grid = plt.subplots(2, len(axes), figsize=(3.2 * len(axes), 5.6), sharey="row",
                             squeeze=False)  # fmt: skip
    for col, name in enumerate(axes):
        top, bottom = grid[0, col], grid[1, col]
        for label, env in envelopes.items():
            cells = env[name]["cells"]
            x = [c["value"] for c in cells]
            top.plot(x, [c["survival_rate"] for c in cells], "o-", label=label, ms=3)
            bottom.plot(x, [c["forward_velocity"] for c in cells], "o-", label=label, ms=3)
        top.axhline(envlib.THRESHOLD, color="gray", lw=0.8, ls="--")
        axis = envlib.AXES[name]
        top.set(ylim=(-0.05, 1.05))
        bottom.set(xlabel=f"{axis.label}, {axis.unit}")
        if axis.values[-1] < axis.values[0]:
            top.invert_xaxis()  # harder to the right on every panel
            bottom.invert_xaxis()
    grid[0, 0].set_ylabel("survival (20 s)")
    grid[1, 0].set_ylabel("mean v_x, m/s")
    grid[0, -1].legend(fontsize=6)
    fig.tight_layout()
    save_png(fig, out / "envelope.png", dpi=110)


def combine(dirs: list[Path], out: Path) -> int:
    """The joint ``gait.json`` / ``gait.md`` and ``envelope.json`` / ``envelope.md`` /
    ``envelope.png`` of earlier report directories (same episodes per cell)."""
    out.mkdir(parents=True, exist_ok=True)
    results, envelopes, meta = {}, {}, None
    for d in dirs:
        results.update(json.loads((d / "gait.json").read_text()))
        if (d / "envelope.json").exists():
            env = json.loads((d / "envelope.json").read_text())
            if meta is not None and env["meta"] != meta:
                raise SystemExit(f"error: {d} has another envelope setting: {env['meta']}")
            meta = env["meta"]
            envelopes.update(env["policies"])
    (out / "gait.json").write_text(json.dumps(results, indent=1) + "\n")
    md = markdown({k: {c: v.get(c, {}) for c in CONDITIONS} for k, v in results.items()})
    (out / "gait.md").write_text(md)
    print(md)
    if envelopes:
        (out / "envelope.json").write_text(
            json.dumps({"meta": meta, "policies": envelopes}, indent=1) + "\n"
        )  # fmt: skip
        emd = envelope_markdown(envelopes, meta["episodes"])
        (out / "envelope.md").write_text(emd)
        print(emd)
        plot_envelope(envelopes, out)
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python tools/gait_report.py", description=__doc__)
    parser.add_argument("--out", required=True, help="output directory")
    parser.add_argument("--conditions", default=",".join(CONDITIONS),
                        help="comma-separated subset of " + ",".join(CONDITIONS))  # fmt: skip
    parser.add_argument("--envelope", action="store_true",
                        help="also the envelope (quadjax/deploy/envelope.py): envelope.json, "
                             "envelope.md, envelope.png")  # fmt: skip
    parser.add_argument("--envelope-axes", default=",".join(envlib.AXES),
                        help="comma-separated subset of " + ",".join(envlib.AXES))  # fmt: skip
    parser.add_argument("--envelope-episodes", type=int, default=10,
                        help="episodes per envelope cell")  # fmt: skip
    parser.add_argument("--jobs", type=int, default=1, help="policies evaluated in parallel")
    parser.add_argument("--combine", nargs="+", metavar="DIR", default=None,
                        help="evaluate nothing: join the gait.json and envelope.json of earlier "
                             "--out DIRs into --out's tables and envelope plot")  # fmt: skip
    parser.add_argument("policies", nargs="*", help="NAME=CHECKPOINT[@SEED_INDEX]")
    args = parser.parse_args(argv)
    if args.combine:
        return combine([Path(d) for d in args.combine], Path(args.out))
    if not args.policies:
        raise SystemExit("error: give NAME=CHECKPOINT[@SEED_INDEX] policies or --combine DIR ...")
    conditions = tuple(c for c in args.conditions.split(",") if c)
    axes = tuple(a for a in args.envelope_axes.split(",") if a)
    bad = [c for c in conditions if c not in CONDITIONS] + [a for a in axes if a not in envlib.AXES]
    if bad or args.jobs < 1 or args.envelope_episodes < 1:
        raise SystemExit(f"error: unknown condition or axis {bad}, or --jobs / --envelope-episodes "
                         "below 1")  # fmt: skip
    for text in args.policies:
        _spec(text)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    envelope = {"axes": axes, "episodes": args.envelope_episodes} if args.envelope else None
    jobs = [(text, conditions, envelope) for text in args.policies]
    if args.jobs == 1:
        reports = [_policy_report(*job) for job in jobs]
    else:  # one process per policy at a time; each imports quadjax (the XLA:CPU guard) first
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(args.jobs, mp_context=context) as pool:
            reports = list(pool.map(_policy_report, *zip(*jobs, strict=True)))
    results, traces, envelopes = {}, {}, {}
    for rep in reports:
        results[rep["label"]] = rep["gait"]
        print(rep["label"], json.dumps({c: {k: rep["gait"][c].get(k) for k, _, _ in COLUMNS}
                                        for c in conditions}), flush=True)  # fmt: skip
        if rep["name"] not in {n.split("@")[0] for n in traces}:
            traces[rep["label"]] = rep["trace"]
        if "envelope" in rep:
            envelopes[rep["label"]] = rep["envelope"]
    (out / "gait.json").write_text(json.dumps(results, indent=1) + "\n")
    md = markdown({k: {c: v.get(c, {}) for c in CONDITIONS} for k, v in results.items()})
    (out / "gait.md").write_text(md)
    print(md)
    plot(traces, out)
    if envelopes:
        meta = {
            "threshold": envlib.THRESHOLD,
            "episodes": args.envelope_episodes,
            "seconds": SECONDS,
            "axes": {a: dataclasses.asdict(envlib.AXES[a]) for a in axes},
        }
        (out / "envelope.json").write_text(
            json.dumps({"meta": meta, "policies": envelopes}, indent=1) + "\n"
        )  # fmt: skip
        emd = envelope_markdown(envelopes, args.envelope_episodes)
        (out / "envelope.md").write_text(emd)
        print(emd)
        plot_envelope(envelopes, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
