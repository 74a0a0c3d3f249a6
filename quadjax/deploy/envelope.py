"""The robustness envelope: how far each perturbation may go before the robot stops walking.

For each axis (motor strength, payload on the base, uniform link-mass scale, action latency, ground
friction) the cells run from nominal outwards; each cell is ``episodes`` deterministic episodes of
``seconds`` with that one perturbation and nominal everything else. An axis's **margin** is the
last value of the run of cells, from nominal on, in which at least ``threshold`` of the episodes
survive (the whole 20 s, no fall). The search stops on an axis after ``stop_after`` cells in a row
fell short, so every axis costs at most its cells times the episode budget; the nominal cell,
the same robot on every axis, runs once.

==================  =====================================================  =====================
axis                applied (plain MuJoCo, ``SpotGymEnv``)                 cells (nominal first)
==================  =====================================================  =====================
motor_strength      kp, kd and force limits × S (``motor_strength``)       1.0 → 0.6
payload_kg          a box on the base (``fixed_params(payload_kg=…)``)     0 → 20 kg
mass_scale          every link's mass and inertia × s (``fixed_params``)   1.0 → 1.4
latency_steps       actions applied N control steps late                   0 → 3 (60 ms)
ground_friction     sliding μ of floor and feet (``fixed_params``)         1.0 → 0.2
==================  =====================================================  =====================
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any

from quadjax.deploy import evaluate as ev
from quadjax.deploy.gym_env import SpotGymEnv, fixed_params


@dataclasses.dataclass(frozen=True)
class Axis:
    """One perturbation and its cells, nominal first, then ever harder."""

    name: str
    values: tuple[float, ...]
    unit: str
    label: str


AXES: dict[str, Axis] = {
    a.name: a
    for a in (
        Axis("motor_strength", (1.0, 0.9, 0.8, 0.75, 0.7, 0.65, 0.6), "x", "motor strength"),
        Axis("payload_kg", (0.0, 5.0, 10.0, 14.0, 17.0, 20.0), "kg", "payload on the base"),
        Axis("mass_scale", (1.0, 1.1, 1.2, 1.3, 1.4), "x", "link-mass scale"),
        Axis("latency_steps", (0, 1, 2, 3), "steps", "action latency"),
        Axis("ground_friction", (1.0, 0.6, 0.45, 0.35, 0.3, 0.25, 0.2), "mu", "ground friction"),
    )
}
THRESHOLD = 0.9
"""Share of surviving episodes a cell needs to count as inside the envelope."""


def margin(values: Sequence[float], survival: Sequence[float | None], threshold: float) -> Any:
    """The last of ``values`` (nominal first) up to which every cell's survival ≥ ``threshold``;
    None if the nominal cell already falls short. ``survival`` may be shorter (cells not run) or
    hold None (not run)."""
    last = None
    for value, rate in zip(values, survival, strict=False):
        if rate is None or rate < threshold:
            break
        last = value
    return last


CellFn = Callable[[str, float], dict[str, Any]]
"""``(axis name, value) → summary`` of one cell's episodes (``evaluate.summarize`` keys)."""


def search(
    run_cell: CellFn,
    axes: Sequence[Axis],
    threshold: float = THRESHOLD,
    stop_after: int = 2,
    on_cell: Callable[[str, dict[str, Any]], None] | None = None,
    share_nominal: bool = True,
) -> dict[str, dict[str, Any]]:
    """Every axis's cells in order until ``stop_after`` in a row fall short of ``threshold``.
    With ``share_nominal`` the first (nominal) cell runs once and serves every axis.

    Returns ``{axis: {"values", "unit", "cells": [{"value", **summary}], "margin"}}``.
    """
    out, nominal = {}, None
    for axis in axes:
        cells, short = [], 0
        for i, value in enumerate(axis.values):
            if i == 0 and share_nominal:  # every axis's first cell is the same nominal robot
                nominal = nominal if nominal is not None else run_cell(axis.name, value)
                summary = nominal
            else:
                summary = run_cell(axis.name, value)
            row = {"value": value, **summary}
            cells.append(row)
            if on_cell:
                on_cell(axis.name, row)
            short = short + 1 if row["survival_rate"] < threshold else 0
            if short >= stop_after:
                break
        rates = [c["survival_rate"] for c in cells]
        out[axis.name] = {"values": list(axis.values), "unit": axis.unit, "cells": cells,
                          "margin": margin(axis.values, rates, threshold)}  # fmt: skip
    return out


def cell_runner(
    env: SpotGymEnv, policy: ev.Policy, episodes: int, seconds: float, seed: int = 0
) -> CellFn:
    """A ``CellFn`` that runs ``episodes`` episodes (seeds ``seed …``) of ``env`` with one axis
    set and the others nominal; the env is left as it was."""

    def run(axis: str, value: float) -> dict[str, Any]:
        saved = env.motor_strength, env.latency_steps
        kwargs: dict[str, Any] = {}
        try:
            if axis == "motor_strength":
                env.motor_strength = float(value)
            elif axis == "latency_steps":
                env.latency_steps = int(value)
            elif axis == "payload_kg":
                kwargs["payload_kg"] = float(value)
            elif axis == "mass_scale":
                kwargs["mass_scale"] = float(value)
            elif axis == "ground_friction":
                kwargs["ground_friction"] = float(value)
            else:
                raise ValueError(f"unknown envelope axis {axis!r}; choose from {', '.join(AXES)}")
            options = {"params": fixed_params(env.targets, **kwargs)}
            return ev.summarize(ev.evaluate(env, policy, episodes, seconds, seed, options))
        finally:
            env.motor_strength, env.latency_steps = saved

    return run
