"""The dead band about the zero command: from a stand, the speed at which each direction moves off.

    python tools/joystick_band.py RESULT [RESULT ...]

A RESULT is the JSON of ``python -m quadjax.eval POLICY --command-schedule ladder --json FILE``
(or of any schedule whose moving segments each command one axis, from a stand), gzipped or not.
For each of the six directions (±v_x, ±v_y, ±ω_z) the segments' **shortfall** is read as
``tools/joystick_targets.py`` reads it on ``starts``: the mean of v_cmd − v on the commanded axis
over the settled samples, as a share of the command (0 on the command, 1 standing through it),
the largest over the episodes. A direction **moves off** at the smallest speed of the schedule
from which it follows every faster one with a shortfall of at most ``START_SHORTFALL`` (0.5);
``> S`` where even the fastest, S, is not followed. Printed as Markdown, one row per RESULT, then
the worst of each column; ``--shortfalls`` adds each direction's shortfall per speed.

Exit code 0; 2 with one line for a file without per-episode segments.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from joystick_targets import START_SHORTFALL, TargetsError, load, segment_shortfalls

DIRECTIONS = ("+v_x", "−v_x", "+v_y", "−v_y", "+ω_z", "−ω_z")


def shortfalls(result: dict) -> dict[int, dict[float, float]]:
    """Per direction (an index of ``DIRECTIONS``), the shortfall at each commanded speed: the
    largest over the episodes of the reached one-axis segments."""
    out: dict[int, dict[float, float]] = {}
    for command, axis, share in segment_shortfalls(result["tracking"]["episodes"]):
        if sum(1 for c in command if c) != 1:
            continue  # a command on two axes moves no one direction
        by_speed = out.setdefault(2 * axis + (command[axis] < 0), {})
        speed = abs(command[axis])
        by_speed[speed] = max(by_speed.get(speed, -float("inf")), share)
    return out


def moves_off(by_speed: dict[float, float]) -> float | None:
    """The smallest speed from which every faster one is followed (shortfall ≤ 0.5); None when
    even the fastest is not."""
    speeds = sorted(by_speed)
    for i, speed in enumerate(speeds):
        if all(by_speed[s] <= START_SHORTFALL for s in speeds[i:]):
            return speed
    return None


def _band(by_speed: dict[float, float]) -> tuple[float, float]:
    """Orders a column's rows by how wide their band is: the speed they move off at, a row that
    does not (``inf``) above all, and of those the one whose fastest command is the slowest."""
    speed = moves_off(by_speed)
    return (float("inf"), -max(by_speed)) if speed is None else (speed, 0.0)


def _cell(by_speed: dict[float, float] | None) -> str:
    if not by_speed:
        return "–"
    speed = moves_off(by_speed)
    return f"{speed:g}" if speed is not None else f"> {max(by_speed):g}"


def read(path: Path) -> dict:
    result = load(path)
    if "episodes" not in result.get("tracking", {}):
        raise TargetsError(f"{path}: no per-episode segments (not a joystick schedule result?)")
    return result


def report(paths: Sequence[Path], detail: bool = False) -> str:
    """The Markdown table: per file, the speed each direction moves off at; then the worst."""
    rows = [(path, shortfalls(read(path))) for path in paths]
    columns = range(len(DIRECTIONS))
    lines = ["| result | " + " | ".join(DIRECTIONS) + " |", "|---" * (len(DIRECTIONS) + 1) + "|"]
    for path, table in rows:
        lines.append(f"| {path} | " + " | ".join(_cell(table.get(d)) for d in columns) + " |")
    worst = [max((t[d] for _, t in rows if t.get(d)), key=_band, default=None) for d in columns]
    lines.append("| **worst** | " + " | ".join(_cell(w) for w in worst) + " |")
    if detail:
        lines += ["", "| result | direction | shortfall by speed |", "|---|---|---|"]
        for path, table in rows:
            for d in sorted(table):
                pairs = ", ".join(f"{s:g}: {v:.2f}" for s, v in sorted(table[d].items()))
                lines.append(f"| {path} | {DIRECTIONS[d]} | {pairs} |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("results", nargs="+", type=Path, metavar="RESULT")
    parser.add_argument("--shortfalls", action="store_true", help="each speed's shortfall too")
    args = parser.parse_args(argv)
    try:
        table = report(args.results, args.shortfalls)
    except (TargetsError, OSError, KeyError, json.JSONDecodeError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
