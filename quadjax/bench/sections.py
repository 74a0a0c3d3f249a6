"""Optional sections: scaling table, the ``paper`` preset's wall time, lever comparisons."""

from __future__ import annotations

import concurrent.futures
import dataclasses
import time
from typing import Any

import jax
import numpy as np

from quadjax import config as run_config
from quadjax import presets
from quadjax.bench.measure import (
    Geometry,
    Timer,
    compile_raw_and_trainer,
    copy_tree,
    device_memory,
    interleave,
    log,
    lower_raw,
    program_bytes,
    raw_timer,
    time_trainer,
    trainer_timer,
)
from quadjax.env import SpotEnv
from quadjax.ppo.config import PPOConfig
from quadjax.ppo.train import make_train

# ---------------------------------------------------------------------------------------- SCALING


def precompile(lowered: dict[str, Any], workers: int) -> dict[str, Any]:
    """Compile lowered programs on a thread pool (XLA compiles without holding the GIL)."""
    with concurrent.futures.ThreadPoolExecutor(max(1, workers)) as pool:
        futures = {name: pool.submit(low.compile) for name, low in lowered.items()}
        return {name: f.result() for name, f in futures.items()}


def bench_scaling(
    env: Any,
    geo: Geometry,
    sizes: list[int],
    workers: int,
    known: dict[int, dict[str, Any]],
    deadline: float | None = None,
    skipped: list[str] | None = None,
) -> list[dict[str, Any]]:
    """Raw and trainer env-steps/s and memory at each ``num_envs`` (T, M, K fixed).

    All programs are lowered one by one, then compiled in parallel (so no compile times here);
    then each size runs alone. Sizes in ``known`` reuse those figures; sizes that would start
    after ``deadline`` (a ``perf_counter`` time) are appended to ``skipped``.
    """
    key = jax.random.PRNGKey(0)
    lowered, plans = {}, {}
    for n in sizes:
        if n in known:
            continue
        g = dataclasses.replace(geo, num_envs=n)
        t = make_train(env, g.ppo())
        shapes = jax.eval_shape(t.init, key)
        plans[n] = (g, t)
        lowered[f"init{n}"] = t.init.lower(key)
        lowered[f"raw{n}"] = lower_raw(env, shapes.env_state, g)
        lowered[f"trainer{n}"] = t.iteration.lower(shapes)
    t0 = time.perf_counter()
    compiled = precompile(lowered, workers)
    log(f"scaling: compiled {len(lowered)} programs in {time.perf_counter() - t0:.1f} s")
    rows = []
    for n in sizes:
        if n in known:
            rows.append({"num_envs": n, **known[n]})
            continue
        programs = [compiled.pop(f"{name}{n}") for name in ("init", "raw", "trainer")]
        if deadline is not None and time.perf_counter() > deadline:
            (skipped if skipped is not None else []).append(f"scaling {n}")
            continue
        init, raw, trainer = programs
        g, t = plans[n]
        state = jax.block_until_ready(init(key))
        timers = {"raw": raw_timer(raw, copy_tree(state.env_state), g),
                  "trainer": trainer_timer(trainer, state, t.config, g)}  # fmt: skip
        timed = interleave(timers, rounds=1)
        raw_sps, sps = timed["raw"]["median"], timed["trainer"]["median"]
        rows.append({
            "num_envs": n, "raw_env_steps_per_s": raw_sps, "trainer_env_steps_per_s": sps,
            "trainer_over_raw": sps / raw_sps, "raw_program_bytes": program_bytes(raw),
            "trainer_program_bytes": program_bytes(trainer), "device_memory": device_memory(),
            "timed_compiles": timed["raw"]["timed_compiles"] + timed["trainer"]["timed_compiles"],
        })  # fmt: skip
        del state, init, raw, trainer, programs, timers
        log(f"scaling {n:6d} envs: raw {raw_sps:12,.0f}, trainer {sps:12,.0f} env-steps/s")
    return rows


# ---------------------------------------------------------------------------------------- PAPER


def bench_paper(env: Any, num_seeds: int, max_iterations: int | None = None) -> dict[str, Any]:
    """Wall time of the ``paper`` preset with ``num_seeds`` vmapped seeds, compile included.

    With ``max_iterations`` below the preset's count the run stops there and ``projected_wall_s``
    scales the measured run time to all iterations (they all have the same shapes and work).
    """
    ppo = presets.paper().ppo
    t0 = time.perf_counter()
    t = make_train(env, ppo, num_seeds=num_seeds)
    state = jax.block_until_ready(t.init(jax.random.PRNGKey(0)))
    init_s = time.perf_counter() - t0
    t1 = time.perf_counter()
    compiled = t.iteration.lower(state).compile()
    compile_s = time.perf_counter() - t1
    calls = ppo.num_calls if max_iterations is None else max(1, min(ppo.num_calls, max_iterations))
    state, run_s, n_compiles = time_trainer(compiled, state, calls)
    wall_s = time.perf_counter() - t0
    return {
        "num_seeds": num_seeds,
        "num_envs": ppo.num_envs,
        "unroll_length": ppo.unroll_length,
        "total_steps_per_seed": ppo.num_iterations * ppo.batch_size,
        "iterations_run": calls * ppo.iterations_per_call,
        "iterations_total": ppo.num_iterations,
        "init_s": init_s,
        "compile_s": compile_s,
        "run_s": run_s,
        "wall_s": wall_s,
        "projected_wall_s": init_s + compile_s + run_s * ppo.num_calls / calls,
        "env_steps_per_s": calls * ppo.steps_per_call * num_seeds / run_s,
        "timed_compiles": n_compiles,
    }


# ---------------------------------------------------------------------------------------- LEVERS


@dataclasses.dataclass(frozen=True)
class Variant:
    """One lever setting for ``--compare`` (``NAME=VALUE[,NAME=VALUE...]``)."""

    spec: str
    """The setting as given."""
    ppo: PPOConfig
    """The PPO config with the ``ppo.*`` changes applied (geometry fields included)."""
    env_changes: dict[str, Any]
    """``env.*`` fields of ``EnvConfig`` (dotted paths for nested ones)."""
    opt_changes: dict[str, str]
    """``opt.*`` MJX solver options (``iterations``, ``ls_iterations``, ...)."""
    donate: bool = True
    """False: jit the trainer iteration and the raw rollout without buffer donation."""
    auto_reset: bool = True
    """False: raw stepping with ``env.transition`` (no reset; the trainer is then skipped)."""


def parse_variant(spec: str, geo: Geometry) -> Variant:
    """Parse a ``--compare`` setting; ``ValueError`` (``ConfigError``) on anything unknown."""
    ppo, env, opt, flags = {}, {}, {}, {}
    for item in spec.split(","):
        name, sep, value = item.partition("=")
        if not sep:
            raise run_config.ConfigError(f"--compare {spec!r}: expected NAME=VALUE, got {item!r}")
        section, _, field = name.partition(".")
        if name in ("donate", "auto_reset"):
            flags[name] = _bool(value, name)
        elif section in ("ppo", "env", "opt") and field:
            {"ppo": ppo, "env": env, "opt": opt}[section][field] = value
        else:
            raise run_config.ConfigError(f"--compare: unknown lever {name!r}")
    ppo_config = run_config.merge(geo.ppo(), run_config.nest(ppo), "ppo")
    try:
        ppo_config.validate()
    except ValueError as err:
        raise run_config.ConfigError(f"--compare {spec!r}: {err}") from None
    return Variant(spec, ppo_config, env, opt, **flags)


def _bool(value: str, name: str) -> bool:
    if value.lower() not in ("true", "false", "1", "0"):
        raise run_config.ConfigError(f"--compare: {name} must be true or false, got {value!r}")
    return value.lower() in ("true", "1")


def variant_env(env: SpotEnv, variant: Variant) -> SpotEnv:
    """``env`` itself, or a new env with the ``env.*`` fields and ``opt.*`` solver options."""
    if not variant.env_changes and not variant.opt_changes:
        return env
    new = SpotEnv(run_config.merge(env.config, run_config.nest(variant.env_changes), "env"))
    if variant.opt_changes:
        opt = new.model.opt
        fields = {f.name for f in dataclasses.fields(opt)}
        changes = {}
        for name, value in variant.opt_changes.items():
            if name not in fields:
                raise run_config.ConfigError(f"--compare: unknown MJX solver option opt.{name}")
            current = getattr(opt, name)
            changes[name] = type(current)(int(value) if isinstance(current, int) else value)
        new.model = new.model.replace(opt=opt.replace(**changes))
    return new


def bench_variant(
    env: SpotEnv,
    geo: Geometry,
    variant: Variant,
    baseline: dict[str, Timer],
    init_state: Any,
    rounds: int,
) -> dict[str, Any]:
    """One lever setting at the baseline geometry, timed in turn with the baseline's own timers.

    Raw stepping is timed only when the lever can change it (env, solver, donation, reset); the
    trainer only when the env keeps its auto-resetting contract. ``*_vs_baseline`` is the median
    over rounds of the variant's rate over the baseline's rate in the same round.
    """
    venv = variant_env(env, variant)
    ppo = variant.ppo
    g = dataclasses.replace(
        geo,
        num_envs=ppo.num_envs,
        unroll_length=ppo.unroll_length,
        num_minibatches=ppo.num_minibatches,
        num_epochs=ppo.num_epochs,
        iterations_per_call=ppo.iterations_per_call,
    )
    out, timers, _ = compile_raw_and_trainer(
        venv,
        g,
        ppo,
        donate=variant.donate,
        auto_reset=variant.auto_reset,
        raw=venv is not env or not variant.donate or not variant.auto_reset,
        trainer=variant.auto_reset,
        init_state=init_state if venv is env else None,
    )
    pairs = {name: (baseline[name], timer) for name, timer in timers.items()}
    both = {f"{p}{name}": t for name, (b, v) in pairs.items() for p, t in (("", b), ("v_", v))}
    timed = interleave(both, rounds)
    row = {"spec": variant.spec, **out}
    for name in pairs:
        base_r, var_r = timed[name]["rates"], timed[f"v_{name}"]["rates"]
        row[f"{name}_env_steps_per_s"] = timed[f"v_{name}"]["median"]
        row[f"{name}_timed_compiles"] = timed[f"v_{name}"]["timed_compiles"]
        per_round = [v / b for v, b in zip(var_r, base_r, strict=True)]
        row[f"{name}_vs_baseline"] = float(np.median(per_round))
        row[f"{name}_vs_baseline_rounds"] = per_round
    return row
