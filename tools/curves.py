"""Learning curves of training runs: per-seed CSV and a comparison plot, from ``metrics.jsonl``.

    python tools/curves.py csv RUN OUT.csv [--keys K1,K2,...]
    python tools/curves.py plot OUT.png --keys K1[,K2...] [--window 25] LABEL=RUN [LABEL=RUN ...]
    python tools/curves.py table --keys K1[,K2...] [--window 25] [--at STEPS,...] LABEL=RUN ...

RUN is a run directory (its ``metrics.jsonl``), a ``metrics.jsonl``, an archived
``metrics.jsonl.gz`` or a ``curve.csv`` of docs/results/*/ (a steps column ``env_steps`` or
``env_steps_per_seed``, per-seed columns ``KEY_sS`` or ``KEY_seedS``, or plain ``KEY`` for one
seed). A run of K vmapped seeds has K values per iteration; a run of one seed its row's own.

- ``csv`` writes one row per iteration: ``iteration``, ``env_steps_per_seed`` and, for each key,
  one column per seed (``KEY_s0``, ``KEY_s1``, ...), four decimals, empty where a row lacks it.
  Default keys: those of ``DEFAULT_KEYS`` the run has.
- ``plot`` draws each key against env steps per seed (one panel per key, one line per run and
  seed), smoothed by a trailing mean over ``--window`` iterations.
- ``table`` prints, as Markdown, each key's trailing mean per run and seed at each of ``--at``
  (env steps per seed; the last iteration at or before it, once per run where two marks pick the
  same one), default the run's last iteration.

Exit code 2 with one line for a path without metrics, an unknown key or a bad argument.
"""

from __future__ import annotations

import argparse
import csv
import re
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from quadjax.experiments.analysis import trailing_mean
from quadjax.experiments.runs import Curves, curves_from_rows
from quadjax.metrics_log import read_rows

DEFAULT_KEYS = (
    "forward_velocity",
    "tracking_lin_vel_error",
    "tracking_ang_vel_error",
    "cog_dev_in",
    "episode_return",
    "reward_mean",
    "action_std",
    "kl",
    "clip_frac",
)
"""Keys ``csv`` writes when none are named (those the run logs)."""


class CurveError(Exception):
    """A bad input, reported as one line and exit code 2."""


def metrics_path(run: Path) -> Path:
    """The metrics file of ``run``: a directory's ``metrics.jsonl``, or ``run`` itself."""
    if run.is_dir():
        for name in ("metrics.jsonl", "metrics.jsonl.gz"):
            if (run / name).is_file():
                return run / name
        raise CurveError(f"{run}: no metrics.jsonl in this directory")
    if not run.is_file():
        raise CurveError(f"{run}: no such file or directory")
    return run


_SEED_COLUMN = re.compile(r"^(?P<key>.+?)_(?:s|seed)(?P<seed>\d+)$")


def curves_from_csv(path: Path) -> Curves:
    """Per-seed curves of a ``curve.csv`` (the formats of the module docstring)."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise CurveError(f"{path}: no rows")
    step_col = next((c for c in ("env_steps_per_seed", "env_steps") if c in rows[0]), None)
    if step_col is None:
        raise CurveError(f"{path}: no env_steps or env_steps_per_seed column")
    columns: dict[str, dict[int, str]] = {}
    for col in rows[0]:
        if col in ("iteration", step_col):
            continue
        m = _SEED_COLUMN.match(col)
        key, seed = (m["key"], int(m["seed"])) if m else (col, 0)
        columns.setdefault(key, {})[seed] = col
    seeds = max(len(c) for c in columns.values()) if columns else 1

    def number(text: str | None) -> float:
        try:
            return float(text) if text not in (None, "") else np.nan
        except ValueError:
            return np.nan

    values = {}
    for key, by_seed in columns.items():
        if len(by_seed) != seeds:
            continue  # a single-seed column beside per-seed ones (wall_s, sps): not a curve
        values[key] = np.array([[number(r[by_seed[s]]) for r in rows] for s in sorted(by_seed)])
    steps = np.array([int(float(r[step_col])) for r in rows], np.int64)
    return Curves(steps, values, seeds)


def load(run: Path) -> Curves:
    """Per-seed curves of ``run`` (``CurveError`` when it has no rows)."""
    path = metrics_path(run)
    if path.suffix == ".csv":
        return curves_from_csv(path)
    rows = read_rows(path)
    if not rows:
        raise CurveError(f"{path}: no metrics rows")
    return curves_from_rows(rows)


def check_keys(curves: Curves, keys: Sequence[str], where: str) -> None:
    missing = [k for k in keys if k not in curves.values]
    if missing:
        have = ", ".join(sorted(curves.values))
        raise CurveError(f"{where}: no metric {', '.join(missing)} (it has: {have})")


def write_csv(curves: Curves, keys: Sequence[str], out: Path) -> None:
    """One row per iteration: iteration, env steps per seed, ``KEY_sS`` per key and seed."""
    header = ["iteration", "env_steps_per_seed"]
    header += [f"{k}_s{s}" for k in keys for s in range(curves.seeds)]
    with open(out, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(header)
        for j, steps in enumerate(curves.steps):
            row: list[object] = [j + 1, int(steps)]
            for k in keys:
                for s in range(curves.seeds):
                    v = curves[k][s, j]
                    row.append("" if np.isnan(v) else f"{v:.4f}")
            writer.writerow(row)


def smoothed(curves: Curves, key: str, window: int) -> np.ndarray:
    """``[S, n]``: each seed's trailing mean of ``key`` over ``window`` iterations."""
    return np.stack([trailing_mean(v, window) for v in curves[key]])


def plot(runs: dict[str, Curves], keys: Sequence[str], window: int, out: Path) -> None:
    """One panel per key, one line per run and seed, against env steps per seed (millions)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from quadjax.figures import save_png

    fig, axes = plt.subplots(len(keys), 1, figsize=(8, 3.2 * len(keys)), sharex=True, squeeze=False)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    styles = ("-", "--", ":", "-.")
    for ax, key in zip(axes[:, 0], keys, strict=True):
        for i, (label, curves) in enumerate(runs.items()):
            values = smoothed(curves, key, window)
            for s in range(curves.seeds):
                name = label if curves.seeds == 1 else f"{label} s{s}"
                ax.plot(curves.steps / 1e6, values[s], styles[s % len(styles)],
                        color=colors[i % len(colors)], label=name, linewidth=1.2)  # fmt: skip
        ax.set_ylabel(key)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, ncol=2)
    axes[0, 0].set_title(f"trailing mean over {window} iterations")
    axes[-1, 0].set_xlabel("env steps per seed (M)")
    fig.tight_layout()
    save_png(fig, out, dpi=100)
    plt.close(fig)


def table(runs: dict[str, Curves], keys: Sequence[str], window: int, at: Sequence[int]) -> str:
    """Markdown: per run, seed and step, each key's trailing mean at that step."""
    lines = ["| run | seed | env steps | " + " | ".join(keys) + " |"]
    lines.append("|---|---|---|" + "---|" * len(keys))
    for label, curves in runs.items():
        marks = at or [int(curves.steps[-1])]
        picks = sorted({int(np.searchsorted(curves.steps, m, side="right")) - 1 for m in marks})
        means = {k: smoothed(curves, k, window) for k in keys}
        for s in range(curves.seeds):
            for j in picks:
                if j < 0:
                    continue
                cells = [f"{means[k][s, j]:.3f}" for k in keys]
                row = f"| {label} | {s} | {int(curves.steps[j]):,} | " + " | ".join(cells)
                lines.append(row + " |")
    return "\n".join(lines)


def _labelled(items: Sequence[str]) -> dict[str, Curves]:
    runs = {}
    for item in items:
        label, sep, path = item.partition("=")
        if not sep or not label or not path:
            raise CurveError(f"{item!r}: expected LABEL=RUN")
        if label in runs:
            raise CurveError(f"label {label!r} given twice")
        runs[label] = load(Path(path))
    return runs


def _keys(text: str | None) -> list[str]:
    return [k for k in (text or "").split(",") if k]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p_csv = sub.add_parser("csv", help="per-seed CSV of one run")
    p_csv.add_argument("run", type=Path)
    p_csv.add_argument("out", type=Path)
    p_csv.add_argument("--keys", help="comma-separated metric names (default: DEFAULT_KEYS)")
    for name in ("plot", "table"):
        p = sub.add_parser(name, help=f"{name} of several runs, LABEL=RUN each")
        if name == "plot":
            p.add_argument("out", type=Path)
        p.add_argument("--keys", required=True, help="comma-separated metric names")
        p.add_argument("--window", type=int, default=25, help="trailing-mean window (iterations)")
        if name == "table":
            p.add_argument("--at", default="", help="comma-separated env steps per seed")
        p.add_argument("runs", nargs="+", metavar="LABEL=RUN")
    args = parser.parse_args(argv)
    try:
        if args.command == "csv":
            curves = load(args.run)
            keys = _keys(args.keys) or [k for k in DEFAULT_KEYS if k in curves.values]
            check_keys(curves, keys, str(args.run))
            write_csv(curves, keys, args.out)
            print(f"wrote {args.out} ({len(curves.steps)} iterations, {curves.seeds} seeds)")
            return 0
        if args.window < 1:
            raise CurveError(f"--window {args.window}: must be at least 1")
        keys = _keys(args.keys)
        runs = _labelled(args.runs)
        for label, curves in runs.items():
            check_keys(curves, keys, label)
        if args.command == "plot":
            plot(runs, keys, args.window, args.out)
            print(f"wrote {args.out}")
        else:
            try:
                at = [int(float(x)) for x in _keys(args.at)]
            except ValueError:
                raise CurveError(f"--at {args.at!r}: expected env-step counts") from None
            print(table(runs, keys, args.window, at))
        return 0
    except CurveError as err:
        print(f"curves: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
