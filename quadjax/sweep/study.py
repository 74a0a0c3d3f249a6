"""The Optuna study: storage, sampler, pruner, and the loops that run trials against it.

A worker runs trials until the study holds ``target`` finished (complete or pruned) trials, so the
same command resumes an interrupted study, and N workers sharing one storage together reach the
target (each checks the shared count after every trial, so they may overshoot it by up to N − 1).
Failed trials do not count.
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import math
import os
import pathlib
import socket
import sys
import time
import warnings
from collections.abc import Iterator
from typing import Any

import optuna
import sqlalchemy.exc
from optuna.trial import TrialState

from quadjax.config import ConfigError, RunConfig, first_line, from_dict, merge, nest, to_dict
from quadjax.sweep.space import STRUCTURAL, ObjectiveConfig, suggest
from quadjax.sweep.trials import TrialResult, run_group, structure_of

FINISHED = (TrialState.COMPLETE, TrialState.PRUNED)
HEARTBEAT_S = 60
"""Default seconds between a running trial's heartbeats (``--heartbeat``); a trial silent for 3 of
them (a killed worker) is marked failed by the next worker that starts a trial, and retried once
with the same values."""
SCHEMA_RETRIES = 5
"""Attempts to open a server database whose schema another worker is creating (sqlite files are
opened under a file lock instead, see ``open_storage``)."""


class StudyError(ValueError):
    """The storage cannot be opened, or the study there does not match this sweep."""


@dataclasses.dataclass(frozen=True)
class Sweep:
    """One worker's view of the sweep (everything the loops need).

    Attributes:
      config: base config of every trial (searched fields are overwritten per trial).
      distributions: Optuna distribution per searched name.
      objective: evaluation and score weights.
      target: finished trials the study should hold.
      trials_per_program: trials evaluated at once in one vmapped program.
    """

    config: RunConfig
    distributions: dict[str, Any]
    objective: ObjectiveConfig
    target: int
    trials_per_program: int = 1


def redact(url: str) -> str:
    """``url`` without its password (for logs and summaries)."""
    from sqlalchemy.engine import make_url

    try:
        return make_url(url).render_as_string(hide_password=True)
    except Exception:  # not a URL sqlalchemy can parse: the open will say so
        return url


def _schema_lock(url: str) -> contextlib.AbstractContextManager[Any]:
    """An exclusive lock on ``<file>.lock`` beside a sqlite database file, else a no-op.

    Optuna creates its schema with ``CREATE TABLE`` statements that are not atomic across
    processes: two workers opening one fresh database at once can both see no tables, and the
    second fails with "table ... already exists" (or a duplicate ``alembic_version`` row). Taking
    the lock around the open makes the first worker create the schema and the others find it.
    """
    from sqlalchemy.engine import make_url

    try:
        parsed = make_url(url)
    except Exception:
        return contextlib.nullcontext()
    db = parsed.database
    if not parsed.drivername.startswith("sqlite") or not db or db == ":memory:":
        return contextlib.nullcontext()

    @contextlib.contextmanager
    def locked() -> Iterator[None]:
        with open(f"{pathlib.Path(db).absolute()}.lock", "a") as handle:
            fcntl.flock(handle, fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(handle, fcntl.LOCK_UN)

    return locked()


def _schema_race(err: Exception) -> bool:
    """Whether ``err`` is what a worker sees when another one created the schema meanwhile: a
    duplicate row (``alembic_version``, PostgreSQL's type catalogue) or an existing table (an
    ``OperationalError`` from SQLite, a ``ProgrammingError`` from PostgreSQL)."""
    if isinstance(err, sqlalchemy.exc.IntegrityError):
        return True
    existing = (sqlalchemy.exc.OperationalError, sqlalchemy.exc.ProgrammingError)
    return isinstance(err, existing) and "already exists" in str(err)


def open_storage(
    url: str, heartbeat: bool = True, heartbeat_s: int = HEARTBEAT_S
) -> optuna.storages.RDBStorage:
    """An RDB storage, with heartbeats every ``heartbeat_s`` for ``study.optimize`` workers (the
    ask / tell loop cannot send them); ``StudyError`` if it cannot be reached or created.

    Any number of workers may open one fresh storage at the same time: a sqlite file is opened
    under a file lock, and a server database is retried while another worker creates its schema.
    """
    engine_kwargs: dict[str, Any] = {"pool_pre_ping": True}
    if url.startswith("sqlite"):  # several local processes: wait for the file lock
        engine_kwargs["connect_args"] = {"timeout": 60}
    try:
        with warnings.catch_warnings():  # heartbeats are "experimental" since Optuna 2.8
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            retry = optuna.storages.RetryHeartbeatStaleTrialCallback(max_retry=1)
            beats = dict(heartbeat_interval=heartbeat_s, grace_period=3 * heartbeat_s,
                         heartbeat_stale_trial_callback=retry)  # fmt: skip
            for attempt in range(SCHEMA_RETRIES):
                try:
                    with _schema_lock(url):
                        return optuna.storages.RDBStorage(
                            url, engine_kwargs=engine_kwargs, **(beats if heartbeat else {})
                        )
                except Exception as err:
                    if not _schema_race(err) or attempt == SCHEMA_RETRIES - 1:
                        raise
                    time.sleep(0.5 * (attempt + 1))
    except Exception as err:
        raise StudyError(f"cannot open storage {redact(url)}: {first_line(err)}") from None


def _first_difference(a: Any, b: Any, where: str = "") -> str | None:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            diff = _first_difference(a.get(k), b.get(k), f"{where}.{k}" if where else k)
            if diff:
                return diff
        return None
    return None if a == b else f"{where} ({b!r} in the study, {a!r} here)"


def open_study(
    storage: optuna.storages.BaseStorage, name: str, sweep: Sweep,
    sampler: optuna.samplers.BaseSampler, pruner: optuna.pruners.BasePruner,
    train_total_steps: int,
) -> optuna.Study:  # fmt: skip
    """Create or join the study ``name``; ``StudyError`` if it was made for another sweep."""
    try:
        study = optuna.create_study(
            storage=storage,
            sampler=sampler,
            pruner=pruner,
            study_name=name,
            direction="maximize",
            load_if_exists=True,
        )
    except Exception as err:  # e.g. an existing study of the other direction
        raise StudyError(f"cannot open study {name!r}: {err}") from None
    identity = {
        "base_config": to_dict(sweep.config),
        "objective": dataclasses.asdict(sweep.objective),
        "distributions": {k: optuna.distributions.distribution_to_json(d)
                          for k, d in sweep.distributions.items()},
    }  # fmt: skip
    stored = dict(study.user_attrs)
    if "base_config" in stored:  # as this code reads it: fields removed since are dropped
        try:
            stored["base_config"] = to_dict(from_dict(stored["base_config"]))
        except ConfigError as err:
            raise StudyError(f"study {name!r} has a base config this code cannot read: {err}; "
                             "use another --study-name") from None  # fmt: skip
    for key, value in identity.items():
        if key not in stored:
            study.set_user_attr(key, value)
        elif (diff := _first_difference(value, stored[key])) is not None:
            raise StudyError(f"study {name!r} was made with a different {key}: {diff}; "
                             "use another --study-name")  # fmt: skip
    if "train_total_steps" not in stored:
        study.set_user_attr("train_total_steps", train_total_steps)
    return study


def finished_count(study: optuna.Study) -> int:
    """Trials of the study that are complete or pruned."""
    return len(study.get_trials(deepcopy=False, states=FINISHED))


def trial_config(base: RunConfig, params: dict[str, Any]) -> RunConfig:
    """``base`` with the searched values in ``params`` (``ppo.<name>`` each)."""
    return merge(base, nest({f"ppo.{k}": v for k, v in params.items()}))


def _worker() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def _record(trial: optuna.Trial, result: TrialResult, wall_s: float) -> float | None:
    """Store a result's attributes on ``trial``; its score, or None if it must not complete."""
    trial.set_user_attr("iterations", result.iterations)
    trial.set_user_attr("wall_s", round(wall_s, 2))
    for name, value in result.figures.items():
        trial.set_user_attr(name, value if math.isfinite(value) else None)
    score = result.figures.get("score")
    if result.status != "complete" or score is None or not math.isfinite(score):
        trial.set_user_attr("stopped", "non_finite" if result.status != "pruned" else "pruned")
        return None
    return score


def _log(number: int, params: dict[str, Any], result: TrialResult, wall_s: float) -> None:
    value = result.figures.get("score")
    outcome = f"score {value:.4f}" if result.status == "complete" else result.status
    shown = " ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}"
                     for k, v in params.items())  # fmt: skip
    print(f"trial {number}: {outcome} after {result.iterations} it, {wall_s:.1f} s  [{shown}]",
          file=sys.stderr, flush=True)  # fmt: skip


def run_sequential(study: optuna.Study, sweep: Sweep) -> int:
    """One trial per program through ``study.optimize`` (heartbeats, retry of crashed trials);
    returns the trials this worker ran."""
    ran = 0

    def objective(trial: optuna.Trial) -> float:
        nonlocal ran
        ran += 1
        trial.set_user_attr("worker", _worker())  # from the start, so a crashed trial shows it
        params = suggest(trial, sweep.distributions)
        t0 = time.perf_counter()

        def report(_lane: int, step: int, value: float) -> bool:
            trial.report(value, step)
            return trial.should_prune()

        result = run_group([trial_config(sweep.config, params)], sweep.objective, report)[0]
        wall = time.perf_counter() - t0
        _log(trial.number, params, result, wall)
        score = _record(trial, result, wall)
        if score is None:
            raise optuna.TrialPruned()
        return score

    remaining = sweep.target - finished_count(study)
    if remaining > 0:
        stop = optuna.study.MaxTrialsCallback(sweep.target, states=FINISHED)
        study.optimize(objective, n_trials=remaining, callbacks=[stop])
    return ran


def run_batched(study: optuna.Study, sweep: Sweep) -> int:
    """``trials_per_program`` trials at a time through ask / tell, one vmapped program per
    structure. Each batch's later trials are asked with the first one's structural values
    enqueued, so they usually share its program. No heartbeats: a killed worker's trials stay
    RUNNING (they do not count towards the target). Returns the trials this worker ran."""
    ran = 0
    while (remaining := sweep.target - finished_count(study)) > 0:
        asked: list[tuple[optuna.Trial, dict[str, Any]]] = []
        for i in range(min(sweep.trials_per_program, remaining)):
            if i:
                study.enqueue_trial({k: asked[0][1][k] for k in STRUCTURAL})
            trial = study.ask()
            trial.set_user_attr("worker", _worker())
            asked.append((trial, suggest(trial, sweep.distributions)))
        ran += len(asked)
        told: set[int] = set()
        try:
            groups: dict[RunConfig, list[tuple[optuna.Trial, dict[str, Any]]]] = {}
            for trial, params in asked:
                config = trial_config(sweep.config, params)
                groups.setdefault(structure_of(config), []).append((trial, params))
            for members in groups.values():
                t0 = time.perf_counter()

                def report(lane: int, step: int, value: float, members=members) -> bool:
                    members[lane][0].report(value, step)
                    return members[lane][0].should_prune()

                configs = [trial_config(sweep.config, p) for _, p in members]
                results = run_group(configs, sweep.objective, report)
                wall = time.perf_counter() - t0
                for (trial, params), result in zip(members, results, strict=True):
                    _log(trial.number, params, result, wall)
                    score = _record(trial, result, wall)
                    if score is None:
                        study.tell(trial, state=TrialState.PRUNED)
                    else:
                        study.tell(trial, score)
                    told.add(trial.number)
        finally:  # an exception mid-batch: the rest fail rather than hang as RUNNING
            for trial, _ in asked:
                if trial.number not in told:
                    study.tell(trial, state=TrialState.FAIL)
    return ran
