"""What a sweep leaves in its directory: ``best_config.json``, ``trials.csv``, ``trials.md``,
``history.png`` (optimization history and parameter importances) and ``summary.json``.

Every file is written to a temporary name and renamed, so workers finishing at the same time never
leave a torn file; the last one to finish writes the final state of the study.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from pathlib import Path
from typing import Any

import optuna
from optuna.trial import FrozenTrial, TrialState

from quadjax.config import RunConfig, from_dict, merge, to_dict
from quadjax.sweep.space import FIGURES, PARAMS
from quadjax.sweep.study import trial_config

COLUMNS = ("number", "state", "value", *PARAMS, *FIGURES[1:], "iterations", "wall_s", "worker")


def _write(path: Path, text: str | bytes) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_bytes(text.encode() if isinstance(text, str) else text)
    tmp.replace(path)


def trial_row(trial: FrozenTrial) -> dict[str, Any]:
    """One table row: number, state, score, parameters, eval figures, bookkeeping."""
    row: dict[str, Any] = {
        "number": trial.number,
        "state": trial.state.name.lower(),
        "value": trial.value if trial.state == TrialState.COMPLETE else None,
    }
    row.update({k: trial.params.get(k) for k in PARAMS})
    row.update({k: trial.user_attrs.get(k) for k in (*FIGURES[1:], "iterations", "wall_s",
                                                      "worker")})  # fmt: skip
    return row


def _cell(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def tables(trials: list[FrozenTrial]) -> tuple[str, str]:
    """``(csv, markdown)`` of every trial, by trial number."""
    rows = [trial_row(t) for t in sorted(trials, key=lambda t: t.number)]
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    writer.writeheader()
    writer.writerows({k: "" if v is None else v for k, v in r.items()} for r in rows)
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    lines += ["| " + " | ".join(_cell(r[c]) for c in COLUMNS) + " |" for r in rows]
    return buf.getvalue(), "\n".join(lines) + "\n"


def best_config(study: optuna.Study, base: RunConfig, run_dir: str) -> RunConfig:
    """The best trial's config for ``python -m quadjax.train --config``: the sweep's base config
    with the best values, trained for the base preset's full ``total_steps`` (not the trials'
    shorter budget), into ``run_dir``."""
    total = int(study.user_attrs.get("train_total_steps", base.ppo.total_steps))
    config = trial_config(base, study.best_trial.params)
    return merge(config, {"ppo": {"total_steps": total}, "loop": {"run_dir": run_dir}})


def plot(study: optuna.Study, trials: list[FrozenTrial], path: Path) -> None:
    """Score per complete trial with the best so far, and the parameter importances."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from quadjax.figures import png_bytes

    fig, (hist, imp) = plt.subplots(1, 2, figsize=(12, 4.5))
    done = sorted((t for t in trials if t.state == TrialState.COMPLETE), key=lambda t: t.number)
    numbers, values = [t.number for t in done], [t.value for t in done]
    best = [max(values[: i + 1]) for i in range(len(values))]
    pruned = [t.number for t in trials if t.state == TrialState.PRUNED]
    hist.plot(numbers, values, "o", label="complete")
    hist.step(numbers, best, where="post", color="C3", label="best so far")
    for x in pruned:
        hist.axvline(x, color="0.85", lw=0.8, zorder=0)
    hist.set(title=f"score per trial ({len(pruned)} pruned: grey lines)", xlabel="trial",
             ylabel="score")  # fmt: skip
    hist.grid(alpha=0.3)
    hist.legend(loc="lower right")
    try:
        importances = optuna.importance.get_param_importances(study) if len(done) >= 2 else {}
    except (RuntimeError, ValueError):  # e.g. every complete trial has the same score
        importances = {}
    if importances:
        names = list(importances)[::-1]
        imp.barh(names, [importances[n] for n in names])
        imp.set(title="parameter importance (PED-ANOVA)", xlabel="importance")
    else:
        imp.text(0.5, 0.5, "importances need >= 2 complete trials\nwith different scores",
                 ha="center", va="center")  # fmt: skip
        imp.set_axis_off()
    fig.tight_layout()
    data = png_bytes(fig, dpi=100)
    plt.close(fig)
    _write(path, data)


def _finite(x: Any) -> Any:
    return None if isinstance(x, float) and not math.isfinite(x) else x


def write(study: optuna.Study, sweep_dir: Path, extra: dict[str, Any]) -> dict[str, Any]:
    """Write every file of the module docstring; returns the summary."""
    sweep_dir.mkdir(parents=True, exist_ok=True)
    trials = study.get_trials(deepcopy=False)
    csv_text, md_text = tables(trials)
    _write(sweep_dir / "trials.csv", csv_text)
    _write(sweep_dir / "trials.md", md_text)
    plot(study, trials, sweep_dir / "history.png")
    counts = {s.name.lower(): sum(t.state == s for t in trials) for s in TrialState}
    summary: dict[str, Any] = {"study": study.study_name, "trials": counts, **extra}
    if counts["complete"]:
        best = study.best_trial
        base = from_dict(study.user_attrs["base_config"])
        config = best_config(study, base, f"runs/{study.study_name}-best")
        _write(sweep_dir / "best_config.json", json.dumps(to_dict(config), indent=2) + "\n")
        summary["best"] = {"number": best.number, "score": best.value, "params": best.params,
                           **{k: _finite(best.user_attrs.get(k)) for k in FIGURES[1:]}}  # fmt: skip
    _write(sweep_dir / "summary.json", json.dumps(summary, indent=2) + "\n")
    return summary
