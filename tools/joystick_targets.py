"""The joystick targets against a preset's result files: per seed, the worst seed and its margin.

    python tools/joystick_targets.py FOLDER [FOLDER ...] [--bounds gpu|cpu] [--margin 0.1]

A FOLDER holds the course evaluations of one run's seeds, as ``tools/joystick_eval.sh`` writes
them and docs/results/joystick_*/ keep them (``python -m quadjax.eval RUN --seed-index S
--command-schedule course ... --json``); several folders pool their seeds (a run's seeds 0-2 and
another call's 3-5). Each condition present is read: the nominal course (``course_seed*.json``),
Table 2 physics (``course_table2_seed*.json``), the four corners of the walker envelope
(``envelope/*_seed*.json``) and the three marginal ones over 20 courses
(``envelope20/*_seed*.json``) and the ``starts`` schedule from a stand (``starts_seed*.json``,
nominal physics); each may be gzipped (``.json.gz``: docs/results keeps its
20-course files so). Printed as Markdown: per condition, one row per seed and the worst
of them, with what it misses (in bold) or ``met`` and the smallest share spare, (bound − worst) /
bound.

Bounds (docs/joystick.md "Where the presets stand"): ``cpu`` RMS v_x 0.20 m/s, v_y 0.15 m/s,
ω_z 0.25 rad/s, drift while standing 0.10 m, mean ΔCoG 0.3″, 0 falls; ``gpu`` halves the errors
(0.10, 0.075, 0.125, 0.05 m, 0.15″). Every condition needs 0 falls but Table 2, which needs ≥ 95 %
survival on each seed. The torque headroom is printed beside them (the eval's gait figures): the
worst joint's p99 |τ| as a share of its limit, and the share of steps its worst joint spends at
the limit, which the nominal course holds to the walker's target (≤ 1 % on every joint,
docs/gait.md); the other conditions show it without a bound. On the ``starts`` schedule every
command begins from a stand; beside the bounds above, each moving segment's shortfall (the mean
of v_cmd − v on the commanded axis over the command, 1 for a robot that stands through it) is
held to at most ``START_SHORTFALL`` (either bounds) on every episode of every seed: a dead band
about the zero command, which the pooled RMS of a long schedule can hide, fails it.

Exit code 0 when every worst seed meets every bound with at least ``--margin`` to spare (default
0: met), 1 when one does not, 2 with one line for a folder without result files.
"""

from __future__ import annotations

import argparse
import gzip
import json
import re
import sys
from collections import Counter
from collections.abc import Iterator, Sequence
from pathlib import Path

ERRORS = ("rms_vx", "rms_vy", "rms_wz", "stand_drift_m", "cog_dev_in")
BOUNDS = {
    "cpu": {"rms_vx": 0.20, "rms_vy": 0.15, "rms_wz": 0.25, "stand_drift_m": 0.10,
            "cog_dev_in": 0.3},
    "gpu": {"rms_vx": 0.10, "rms_vy": 0.075, "rms_wz": 0.125, "stand_drift_m": 0.05,
            "cog_dev_in": 0.15},
}  # fmt: skip
CONDITIONS = (
    ("nominal", "course_seed*.json"),
    ("Table 2", "course_table2_seed*.json"),
    ("motor strength 0.75", "envelope/strength075_seed*.json"),
    ("14 kg payload", "envelope/payload14_seed*.json"),
    ("latency 40 ms", "envelope/latency2_seed*.json"),
    ("ground friction 0.35", "envelope/friction035_seed*.json"),
    ("14 kg payload, 20 courses", "envelope20/payload14_seed*.json"),
    ("latency 40 ms, 20 courses", "envelope20/latency2_seed*.json"),
    ("ground friction 0.35, 20 courses", "envelope20/friction035_seed*.json"),
    ("starts from a stand", "starts_seed*.json"),
)
STARTS, STARTS_FILES = CONDITIONS[-1]
START_SHORTFALL = 0.5  # at most half of a command not followed, on its axis (the starts schedule)
_AXES = ("bias_vx", "bias_vy", "bias_wz")  # the eval's joystick.BIAS_KEYS (no quadjax import here)
TABLE2_SURVIVAL = 0.95
TORQUE = ("torque_p99_max", "torque_sat_max")  # the eval's gait summary, shares of the limit
SATURATION = 0.01  # at most this share of steps at the limit on every joint, nominal
_SEED = re.compile(r"_seed(\d+)\.json(\.gz)?$")


class TargetsError(ValueError):
    """A folder without result files or a bad argument (exit 2)."""


def load(path: Path) -> dict:
    """A result file's JSON, gzipped (``.gz``) or not."""
    text = gzip.decompress(path.read_bytes()) if path.suffix == ".gz" else path.read_text()
    return json.loads(text)


def read_condition(folders: Sequence[Path], pattern: str) -> list[tuple[str, dict]]:
    """``(label, tracking summary)`` per result file of ``pattern`` in ``folders`` (label: the
    seed index, prefixed by the folder's name where several folders are given)."""
    out = []
    for folder in folders:
        paths = [*folder.glob(pattern), *folder.glob(f"{pattern}.gz")]
        seeds = sorted((int(_SEED.search(p.name)[1]), p) for p in paths)
        count = Counter(seed for seed, _ in seeds)
        if twice := sorted(str(p) for seed, p in seeds if count[seed] > 1):
            raise TargetsError(f"one seed in two files: {', '.join(twice)}")
        for seed, path in seeds:
            result = load(path)
            summary = {**result["tracking"]["summary"],
                       **{key: result.get("summary", {}).get(key) for key in TORQUE}}  # fmt: skip
            keys = (*ERRORS, "falls", "episodes", *TORQUE)
            if gaps := [key for key in keys if summary.get(key) is None]:
                raise TargetsError(f"{path}: no {', '.join(gaps)} (not a built-in course result?)")
            if pattern == STARTS_FILES:
                if "episodes" not in result["tracking"]:
                    raise TargetsError(f"{path}: no per-episode segments (not a starts result?)")
                summary["start_shortfall"] = start_shortfall(result["tracking"]["episodes"])
            out.append((f"{folder.name}/{seed}" if len(folders) > 1 else seed, summary))
    return out


def segment_shortfalls(episodes: Sequence[dict]) -> Iterator[tuple[Sequence[float], int, float]]:
    """``(command, axis, shortfall)`` for each reached moving segment of the episodes: the share
    of the command not followed, mean(v_cmd − v) / v_cmd on the command's largest axis (the
    segment's ``bias_*``); 0 on the command, 1 standing through it."""
    for episode in episodes:
        for segment in episode["segments"]:
            command = segment["command"]
            axis = max(range(3), key=lambda i: abs(command[i]))
            if command[axis] and segment["reached"] and segment[_AXES[axis]] is not None:
                yield command, axis, segment[_AXES[axis]] / command[axis]


def start_shortfall(episodes: Sequence[dict]) -> float | None:
    """The largest shortfall over the episodes' moving segments; None without any."""
    return max((share for _, _, share in segment_shortfalls(episodes)), default=None)


def judge(
    rows: list[tuple[str, dict]], bounds: dict[str, float], condition: str, margin: float
) -> tuple[dict, list[str]]:
    """The worst seed's figures and what they miss: ``"KEY V > B"`` past a bound, ``"KEY V: x %
    spare"`` within ``margin`` of it, ``"falls N"`` / ``"survival S"``; empty when all is met."""
    worst = {key: max(s[key] for _, s in rows) for key in (*ERRORS, *TORQUE)}
    worst["falls"] = sum(s["falls"] for _, s in rows)
    worst["episodes"] = sum(s["episodes"] for _, s in rows)
    worst["survival"] = min(1 - s["falls"] / s["episodes"] for _, s in rows)
    missed = []
    for key in ERRORS:
        value, bound = worst[key], bounds[key]
        missed.append(_against(f"{key} {value:.4f}", value, bound, f"{bound:g}", margin))
    if condition == "Table 2":
        if worst["survival"] < TABLE2_SURVIVAL:
            missed.append(f"survival {worst['survival']:.0%}")
    elif worst["falls"]:
        missed.append(f"falls {worst['falls']}")
    if condition == STARTS:
        worst["start_shortfall"] = max(s["start_shortfall"] or 0.0 for _, s in rows)
        value = worst["start_shortfall"]
        text = f"start_shortfall {value:.2f}"
        missed.append(_against(text, value, START_SHORTFALL, f"{START_SHORTFALL:g}", margin))
    if condition == "nominal":
        share, bound = worst["torque_sat_max"], SATURATION
        text = f"at the torque limit {share:.1%} of steps"
        missed.append(_against(text, share, bound, f"{bound:.0%}", margin))
    return worst, [miss for miss in missed if miss]


def _against(figure: str, value: float, bound: float, bound_text: str, margin: float) -> str:
    """``"FIGURE > BOUND"`` past the bound, ``"FIGURE: x % spare"`` within ``margin`` of it, else
    empty."""
    if value > bound:
        return f"{figure} > {bound_text}"
    if value > bound * (1 - margin):
        return f"{figure}: {(bound - value) / bound:.0%} spare"
    return ""


def _shortfall_note(summary: dict) -> str:
    share = summary["start_shortfall"]
    return "shortfall –" if share is None else f"shortfall {share:.2f}"


def _cells(summary: dict) -> str:
    errors = " | ".join(f"{summary[key]:.3f}" for key in ERRORS)
    torque = f"{summary['torque_p99_max']:.2f} | {summary['torque_sat_max']:.1%}"
    return f"{summary['falls']} / {summary['episodes']} | {errors} | {torque}"


def report(
    folders: Sequence[Path], bounds_name: str = "gpu", margin: float = 0.0
) -> tuple[str, bool]:
    """The Markdown table and whether every worst seed meets every bound with ``margin``."""
    if missing := [str(f) for f in folders if not any(f.glob("course*_seed*.json*"))]:
        raise TargetsError(f"no course result files (course*_seed*.json) in {', '.join(missing)}")
    bounds = BOUNDS[bounds_name]
    header = " | ".join(("falls", "RMS v_x m/s", "RMS v_y m/s", "RMS ω_z rad/s", "drift m",
                         "mean ΔCoG ″", "p99 \\|τ\\| / limit", "at limit"))  # fmt: skip
    lines = [f"| condition | seed | {header} | verdict |", "|---" * 11 + "|"]
    ok = True
    for condition, pattern in CONDITIONS:
        rows = read_condition(folders, pattern)
        if not rows:
            continue
        for label, summary in rows:
            note = _shortfall_note(summary) if condition == STARTS else ""
            lines.append(f"| {condition} | {label} | {_cells(summary)} | {note} |")
        worst, missed = judge(rows, bounds, condition, margin)
        ok &= not missed
        spare = min((bounds[k] - worst[k]) / bounds[k] for k in ERRORS)
        if condition == STARTS:
            spare = min(spare, 1 - worst["start_shortfall"] / START_SHORTFALL)
        verdict = f"**{'; '.join(missed)}**" if missed else f"met ({spare:.0%} spare)"
        lines.append(f"| {condition} | **worst** | {_cells(worst)} | {verdict} |")
    bound_cells = " | ".join(f"≤ {bounds[k]:g}" for k in ERRORS)
    lines.append(f"| bound ({bounds_name}) | | 0 (Table 2: ≥ 95 % survival) | {bound_cells} | – "
                 f"| ≤ {SATURATION:.0%} (nominal) "
                 f"| starts: shortfall ≤ {START_SHORTFALL:g} |")  # fmt: skip
    return "\n".join(lines), ok


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("folders", nargs="+", type=Path, metavar="FOLDER")
    parser.add_argument("--bounds", choices=sorted(BOUNDS), default="gpu")
    parser.add_argument(
        "--margin", type=float, default=0.0, help="share of each bound to keep spare (default 0)"
    )
    args = parser.parse_args(argv)
    try:
        if not 0 <= args.margin < 1:
            raise TargetsError(f"--margin {args.margin}: must lie in [0, 1)")
        table, ok = report(args.folders, args.bounds, args.margin)
    except (TargetsError, OSError, KeyError, json.JSONDecodeError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(table)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
