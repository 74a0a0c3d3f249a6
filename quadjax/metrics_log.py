"""A training run's metrics: the rows of ``metrics.jsonl`` (one per iteration, seed means and
``per_seed`` values; ``iteration_rows``, ``read_rows``, ``clean``) and the four-panel
``metrics.png`` (``plot_metrics``) that ``quadjax.train`` writes.
"""

from __future__ import annotations

import gzip
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

PLOT = (("reward_mean", "reward per step"), ("cog_dev_in", "CoG deviation (in)"),
        ("policy_loss", "policy loss"), ("kl", "approx. KL"))  # fmt: skip
"""The figure's panels: (metric, title)."""
SEED_SPREAD = ("reward_mean", "episode_return")
"""Metrics whose across-seed std a row also holds (``<name>_std``)."""


def clean(x: Any) -> Any:
    """``x`` (a number, or dicts and lists of them) with every non-finite number as None (JSON
    null)."""
    if isinstance(x, dict):
        return {k: clean(v) for k, v in x.items()}
    if isinstance(x, list):
        return [clean(v) for v in x]
    return x if math.isfinite(x) else None


def read_rows(path: Path, max_iteration: int | None = None) -> list[dict[str, Any]]:
    """The rows of a run's ``metrics.jsonl`` (or a packed ``metrics.jsonl.gz``) up to
    ``max_iteration`` (all: None; none if the file is missing), skipping a line cut by a killed
    process."""
    rows = []
    if not path.exists():
        return rows
    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "rt") as f:
        for line in f:
            try:
                row = json.loads(line)
            except json.JSONDecodeError:  # a line cut by a killed process
                continue
            if max_iteration is None or row["iteration"] <= max_iteration:
                rows.append(row)
    return rows


def plot_metrics(rows: list[dict[str, Any]], path: Path) -> None:
    """The four-panel figure: reward, CoG deviation, policy loss, KL vs env steps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from quadjax.figures import save_png

    fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
    steps = [r["env_steps"] for r in rows]
    for ax, (name, label) in zip(axes.flat, PLOT, strict=True):
        ax.plot(steps, [np.nan if r.get(name) is None else r[name] for r in rows])
        ax.set_title(label)
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("env steps (per seed)")
    fig.tight_layout()
    save_png(fig, path, dpi=100)
    plt.close(fig)


def iteration_rows(metrics: dict[str, np.ndarray]) -> list[dict[str, Any]]:
    """Per-iteration rows from a call's metrics ``[n, K]``: seed means (+ std of a few), and for
    K > 1 ``per_seed``: every metric's K values."""
    n = next(iter(metrics.values())).shape[0]
    rows = []
    for i in range(n):
        row: dict[str, Any] = {k: float(np.mean(v[i])) for k, v in metrics.items()}
        if next(iter(metrics.values())).shape[1] > 1:
            row.update({f"{k}_std": float(np.std(metrics[k][i])) for k in SEED_SPREAD})
            row["per_seed"] = {k: [float(x) for x in v[i]] for k, v in metrics.items()}
        row["finite"] = float(np.min(metrics["finite"][i]))
        rows.append(row)
    return rows
