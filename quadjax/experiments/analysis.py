"""Pure statistics of training curves: the paper's metrics, defined (docs/paper.md 4.7).

A *curve* is one seed's per-iteration values of one metric, ``values: [n]`` at env steps
``steps: [n]`` (per seed, increasing). Every function here is plain numpy over such arrays; seeds
are a leading axis ``[S, n]`` where stated. ``None`` marks a quantity that does not exist (no data,
a run that never converged, a confidence interval of one seed).

Definitions (r̄_k = ``reward_mean`` of iteration k, the mean per-step reward over its rollout and all
envs of one seed; t_k its env step; N the number of iterations; W the smoothing window):

- trailing mean s_k = mean(r̄_j for max(1, k − W + 1) ≤ j ≤ k);
- *final level* s_f = mean of r̄ over the last ``max(1, round(0.1 N))`` iterations;
- *reward variance σ* of a seed = sample standard deviation (ddof 1) of r̄_k over the iterations
  with t_k > 0.8 · t_N (the last fifth of training);
- *convergence step* of a seed = the first t_k such that |s_j − s_f| ≤ 0.05 · |s_f − s_1| for
  every j ≥ k (within 5 % of the curve's rise of its final level from then on); ``None`` if the
  last s_j is outside that band ("> total");
- *value at a milestone m* = mean of the metric over the W iterations that end at the first
  iteration with t_k ≥ m (the trailing mean s at the milestone);
- over seeds: mean ± the half-width of the 95 % Student-t interval, t(0.975, S − 1) · sd / √S.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence

import numpy as np

WINDOW = 10
"""Smoothing window W, iterations (32 000 env steps in the ``paper`` preset)."""
FINAL_FRACTION = 0.1
"""Share of the last iterations that defines the final level s_f."""
SIGMA_FRACTION = 0.2
"""Share of the last env steps over which the reward variance σ is taken."""
BAND = 0.05
"""Convergence band, a fraction of the curve's rise |s_f − s_1|."""


def trailing_mean(values: np.ndarray, window: int = WINDOW) -> np.ndarray:
    """``[n] -> [n]``: s_k, the mean of the last ``window`` values up to k (fewer at the start)."""
    values = np.asarray(values, np.float64)
    csum = np.concatenate([[0.0], np.cumsum(values)])
    k = np.arange(1, len(values) + 1)
    lo = np.maximum(0, k - window)
    return (csum[k] - csum[lo]) / (k - lo)


def final_level(values: np.ndarray, fraction: float = FINAL_FRACTION) -> float:
    """s_f: the mean of the last ``max(1, round(fraction · n))`` values of ``[n]``."""
    values = np.asarray(values, np.float64)
    count = max(1, round(fraction * len(values)))
    return float(np.mean(values[-count:]))


def reward_sigma(
    steps: np.ndarray, values: np.ndarray, fraction: float = SIGMA_FRACTION
) -> float | None:
    """σ of one seed: sample std of the values with t_k > (1 − fraction) · t_N; None if fewer
    than 2 or any is non-finite (a diverged run)."""
    steps, values = np.asarray(steps), np.asarray(values, np.float64)
    tail = values[steps > (1.0 - fraction) * steps[-1]]
    if len(tail) < 2 or not np.all(np.isfinite(tail)):
        return None
    return float(np.std(tail, ddof=1))


def convergence_step(
    steps: np.ndarray, values: np.ndarray, window: int = WINDOW, band: float = BAND
) -> int | None:
    """First env step from which the trailing mean stays within ``band`` of the rise of s_f."""
    steps = np.asarray(steps)
    smooth = trailing_mean(values, window)
    level = final_level(values)
    if not np.all(np.isfinite(smooth)):  # a diverged run (non-finite rows) never converged
        return None
    tolerance = band * abs(level - smooth[0])
    outside = np.abs(smooth - level) > tolerance
    if outside[-1]:
        return None
    last_out = np.flatnonzero(outside)
    first_in = 0 if len(last_out) == 0 else int(last_out[-1]) + 1
    return int(steps[first_in])


def milestone_index(steps: np.ndarray, milestone: float) -> int | None:
    """Index of the first iteration with t_k ≥ ``milestone``; None if training stopped before."""
    hits = np.flatnonzero(np.asarray(steps) >= milestone)
    return int(hits[0]) if len(hits) else None


def value_at(
    steps: np.ndarray, values: np.ndarray, milestone: float, window: int = WINDOW
) -> float | None:
    """The trailing mean of ``values`` at the first iteration with t_k ≥ ``milestone``."""
    i = milestone_index(steps, milestone)
    if i is None:
        return None
    window_values = np.asarray(values, np.float64)[max(0, i - window + 1) : i + 1]
    window_values = window_values[np.isfinite(window_values)]
    return float(np.mean(window_values)) if len(window_values) else None


# ------------------------------------------------------------------------------------ SEEDS


@dataclasses.dataclass(frozen=True)
class Estimate:
    """A mean over seeds with its 95 % confidence half-width (None for fewer than 2 values)."""

    mean: float | None
    ci95: float | None
    n: int
    values: tuple[float | None, ...]
    """The per-seed values (None where a seed has none)."""

    def as_dict(self) -> dict[str, object]:
        """JSON form: ``{"mean", "ci95", "n", "values"}``."""
        return {"mean": self.mean, "ci95": self.ci95, "n": self.n, "values": list(self.values)}


def t_quantile_975(dof: int) -> float:
    """The 0.975 quantile of Student's t with ``dof`` degrees of freedom."""
    from scipy import stats

    return float(stats.t.ppf(0.975, dof))


def estimate(values: Sequence[float | None]) -> Estimate:
    """Mean ± t(0.975, n − 1) · sd(ddof 1) / √n over the finite values."""
    kept = [float(v) for v in values if v is not None and math.isfinite(v)]
    n = len(kept)
    mean = float(np.mean(kept)) if n else None
    ci = None
    if n >= 2:
        ci = t_quantile_975(n - 1) * float(np.std(kept, ddof=1)) / math.sqrt(n)
    return Estimate(mean, ci, n, tuple(None if v is None else float(v) for v in values))


def median_or_none(values: Sequence[int | None]) -> float | None:
    """Median over seeds where None ("never converged") counts as +∞; None if that is the median."""
    if not values:
        return None
    ranked = np.sort([math.inf if v is None else float(v) for v in values])
    median = float(np.median(ranked))
    return median if math.isfinite(median) else None


def bootstrap_ci(
    groups: Sequence[Sequence[float | None]],
    statistic: Callable[..., float],
    paired: bool = False,
    resamples: int = 10_000,
    seed: int = 0,
) -> tuple[float, float] | None:
    """95 % percentile interval of ``statistic(*groups)`` under resampling of the seeds.

    ``statistic`` takes one array per group, ``[resamples, n_group]``, and reduces the last axis.

    Independent groups are resampled separately (values that are None dropped); ``paired`` groups
    (one value per seed in each, e.g. the same seeds at two checkpoints) share one draw of seed
    indices, and a seed missing in any group is dropped from all. None with fewer than 2 seeds.
    """
    if paired:
        rows = [r for r in zip(*groups, strict=True) if all(v is not None for v in r)]
        arrays = [np.asarray(col, np.float64) for col in zip(*rows, strict=True)] if rows else []
        if len(rows) < 2:
            return None
    else:
        arrays = [np.asarray([v for v in g if v is not None], np.float64) for g in groups]
        if any(len(a) < 2 for a in arrays):
            return None
    rng = np.random.default_rng(seed)
    if paired:
        idx = rng.integers(0, len(arrays[0]), (resamples, len(arrays[0])))
        samples = [a[idx] for a in arrays]
    else:
        samples = [a[rng.integers(0, len(a), (resamples, len(a)))] for a in arrays]
    with np.errstate(divide="ignore", invalid="ignore"):
        draws = np.asarray(statistic(*samples), np.float64)
    draws = draws[np.isfinite(draws)]
    if not len(draws):
        return None
    low, high = np.percentile(draws, [2.5, 97.5])
    return float(low), float(high)


def mean_ratio_reduction(before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """1 − mean(after) / mean(before) over the last axis: "X % lower" over seeds."""
    return 1.0 - np.mean(after, axis=-1) / np.mean(before, axis=-1)


def mean_difference(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """mean(b) − mean(a) over the last axis."""
    return np.mean(b, axis=-1) - np.mean(a, axis=-1)


def reduction(before: float | None, after: float | None) -> float | None:
    """1 − after / before (the paper's "% lower"), None when undefined."""
    if before is None or after is None or before == 0:
        return None
    return 1.0 - after / before
