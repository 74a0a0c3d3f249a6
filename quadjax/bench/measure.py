"""Timing primitives: the shared batch geometry, raw env stepping, the trainer, memory, compiles.

Rates are env-steps per second of wall time over whole jitted calls after one untimed warm-up
call. Raw stepping syncs once at the end (the ceiling); the trainer fetches each call's metrics
to the host, as ``quadjax.train`` does, so its rate is what a training run sees.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from quadjax import presets
from quadjax.ppo.config import PPOConfig
from quadjax.ppo.train import make_train

# ---------------------------------------------------------------------------------------- GEOMETRY


@dataclasses.dataclass(frozen=True)
class Geometry:
    """The batch geometry every section shares."""

    num_envs: int
    """Parallel environments B (per seed)."""
    unroll_length: int
    """Environment steps per env and iteration T."""
    num_minibatches: int
    """Gradient steps per epoch M (a minibatch holds B * T / M transitions)."""
    num_epochs: int
    """Passes over each rollout K."""
    iterations: int
    """Timed jitted calls per measurement (after one untimed warm-up call)."""
    iterations_per_call: int = 1
    """Training iterations fused into one jitted call (the trainer's knob, also Brax's)."""

    def ppo(self, base: PPOConfig | None = None) -> PPOConfig:
        """``base`` (default: the ``gpu`` preset's PPO config) with this geometry.

        Raises ``ValueError`` if M does not divide B * T or a count is below 1.
        """
        if self.num_minibatches < 1 or (self.num_envs * self.unroll_length) % self.num_minibatches:
            raise ValueError(
                f"num_minibatches {self.num_minibatches} does not divide num_envs * "
                f"unroll_length = {self.num_envs * self.unroll_length}"
            )
        if self.iterations < 1:
            raise ValueError(f"iterations must be >= 1, got {self.iterations}")
        ppo = dataclasses.replace(
            base or presets.gpu().ppo,
            num_envs=self.num_envs,
            unroll_length=self.unroll_length,
            minibatch_size=self.num_envs * self.unroll_length // self.num_minibatches,
            num_epochs=self.num_epochs,
            iterations_per_call=self.iterations_per_call,
        )
        ppo.validate()
        return ppo


def default_geometry(platform: str) -> Geometry:
    """The ``gpu`` preset's geometry on an accelerator; a tiny batch on the CPU."""
    if platform == "cpu":
        return Geometry(num_envs=16, unroll_length=8, num_minibatches=4, num_epochs=2, iterations=3)
    return Geometry(num_envs=4096, unroll_length=20, num_minibatches=32, num_epochs=4, iterations=5)


# ---------------------------------------------------------------------------------------- PIECES


class _CompileCounter:
    """Counts this process's XLA compilations, so that a timed window can show it saw none."""

    def __init__(self) -> None:
        self.count, self._listening = 0, False

    def __call__(self) -> int:
        if not self._listening:
            jax.monitoring.register_event_duration_secs_listener(self._on_event)
            self._listening = True
        return self.count

    def _on_event(self, event: str, duration: float, **kwargs: Any) -> None:
        self.count += "backend_compile" in event


compiles = _CompileCounter()
"""``compiles()``: backend compilations so far (the listener is registered on first use)."""

copy_tree = jax.jit(lambda tree: jax.tree.map(jnp.copy, tree))
"""A fresh on-device copy of a pytree (the original may be donated later)."""


def log(msg: str) -> None:
    """Progress line on stderr."""
    print(f"bench: {msg}", file=sys.stderr, flush=True)


def program_bytes(compiled: Any) -> int | None:
    """Device memory one compiled program needs: arguments + outputs + temporaries − aliased."""
    try:
        m = compiled.memory_analysis()
        total = m.argument_size_in_bytes + m.output_size_in_bytes + m.temp_size_in_bytes
        return int(total - m.alias_size_in_bytes)
    except Exception:  # not every backend reports it
        return None


def device_memory() -> dict[str, int] | None:
    """``peak_bytes_in_use`` (since process start) and ``bytes_in_use``, where reported."""
    stats = jax.devices()[0].memory_stats()
    if not stats:
        return None
    return {k: int(stats[k]) for k in ("peak_bytes_in_use", "bytes_in_use") if k in stats}


def count_f64(compiled: Any) -> int | None:
    """Number of float64 values in the optimized HLO (0 unless x64 crept in)."""
    try:
        return compiled.as_text().count("f64[")
    except Exception:
        return None


# ---------------------------------------------------------------------------------------- RAW


def make_raw_rollout(env: Any, num_envs: int, unroll_length: int, auto_reset: bool = True):
    """``run(env_state [B], key) -> env_state``: T batched env steps with uniform random actions.

    ``auto_reset=False`` steps with ``env.transition`` (no reset), which measures what the
    auto-reset costs.
    """
    step = jax.vmap(env.step if auto_reset else env.transition)

    def run(env_state: Any, key: jax.Array) -> Any:
        def one(state, k):
            action = jax.random.uniform(k, (num_envs, env.action_size), minval=-1.0, maxval=1.0)
            return step(state, action), None

        return jax.lax.scan(one, env_state, jax.random.split(key, unroll_length))[0]

    return run


def lower_raw(
    env: Any, env_state: Any, geo: Geometry, donate: bool = True, auto_reset: bool = True
) -> Any:
    """The raw rollout, jitted and lowered for ``env_state`` (arrays or shapes)."""
    run = make_raw_rollout(env, geo.num_envs, geo.unroll_length, auto_reset)
    fn = jax.jit(run, donate_argnums=0) if donate else jax.jit(run)
    return fn.lower(env_state, jax.random.PRNGKey(0))


class Timer:
    """A compiled program with its live state: each call times one window of jitted calls.

    The first call runs one untimed warm-up call first. ``kind`` is ``"raw"`` (T env steps per
    call, one sync at the end of the window) or ``"trainer"`` (one training call, its metrics
    fetched to the host each time, as the runner does).
    """

    def __init__(self, kind: str, compiled: Any, state: Any, calls: int, steps_per_call: int):
        self.kind, self.compiled, self.state = kind, compiled, state
        self.calls, self.steps_per_call = calls, steps_per_call
        self.metrics: dict = {}
        self._key = jax.random.PRNGKey(1)
        self._warm = False

    def _call(self) -> None:
        if self.kind == "raw":
            self._key, key = jax.random.split(self._key)
            self.state = self.compiled(self.state, key)
        else:
            self.state, metrics = self.compiled(self.state)
            self.metrics = jax.device_get(metrics)

    def __call__(self) -> tuple[float, int]:
        """``(env-steps/s, compilations)`` over ``calls`` calls."""
        if not self._warm:
            self._call()
            jax.block_until_ready(self.state)
            self._warm = True
        before, t0 = compiles(), time.perf_counter()
        for _ in range(self.calls):
            self._call()
        jax.block_until_ready(self.state)
        seconds = time.perf_counter() - t0
        return self.calls * self.steps_per_call / seconds, compiles() - before


def interleave(timers: dict[str, Timer], rounds: int) -> dict[str, dict[str, Any]]:
    """Time every timer once per round, in turn, so that load drifts hit all of them alike.

    Returns per name ``{"rates": [per round], "median": ..., "timed_compiles": total}``.
    """
    rates: dict[str, list[float]] = {name: [] for name in timers}
    counts = dict.fromkeys(timers, 0)
    for _ in range(rounds):
        for name, timer in timers.items():
            rate, n = timer()
            rates[name].append(rate)
            counts[name] += n
    return {name: {"rates": r, "median": float(np.median(r)), "timed_compiles": counts[name]}
            for name, r in rates.items()}  # fmt: skip


def raw_timer(compiled: Any, env_state: Any, geo: Geometry) -> Timer:
    """Timer of the raw rollout (``iterations × iterations_per_call`` calls per window)."""
    calls = geo.iterations * geo.iterations_per_call
    return Timer("raw", compiled, env_state, calls, geo.num_envs * geo.unroll_length)


def trainer_timer(compiled: Any, state: Any, ppo: PPOConfig, geo: Geometry) -> Timer:
    """Timer of the trainer's jitted iteration (``iterations`` calls per window)."""
    return Timer("trainer", compiled, state, geo.iterations, ppo.steps_per_call)


def time_trainer(compiled: Any, state: Any, calls: int) -> tuple[Any, float, int]:
    """``(state, seconds, compilations)`` of ``calls`` calls, fetching each call's metrics."""
    before, t0 = compiles(), time.perf_counter()
    for _ in range(calls):
        state, metrics = compiled(state)
        jax.device_get(metrics)
    return state, time.perf_counter() - t0, compiles() - before


# ---------------------------------------------------------------------------------------- PROGRAMS


def _same_shapes(tree: Any, shapes: Any) -> bool:
    """Same structure, shapes and dtypes."""
    spec = lambda t: jax.tree.map(lambda x: (x.shape, x.dtype), t)
    try:
        return jax.tree.structure(tree) == jax.tree.structure(shapes) and spec(tree) == spec(shapes)
    except ValueError:
        return False


def compile_raw_and_trainer(
    env: Any,
    geo: Geometry,
    ppo: PPOConfig | None = None,
    donate: bool = True,
    auto_reset: bool = True,
    raw: bool = True,
    trainer: bool = True,
    init_state: Any = None,
) -> tuple[dict[str, Any], dict[str, Timer], Any]:
    """Compile the raw rollout and / or the trainer iteration at ``geo``, one after the other.

    The raw rollout starts from (a copy of) the trainer's initial env state, so the reset is
    compiled once. ``init_state`` (a ``TrainState``, copied, not consumed) replaces the trainer's
    ``init`` when its shapes match. Returns ``(figures, timers, a copy of the initial state)``;
    the figures hold init and compile times, program sizes and the float64 count.
    """
    ppo = ppo or geo.ppo()
    out: dict[str, Any] = {}
    timers: dict[str, Timer] = {}
    t = make_train(env, ppo)
    key = jax.random.PRNGKey(0)
    t0 = time.perf_counter()
    if init_state is not None and _same_shapes(init_state, jax.eval_shape(t.init, key)):
        state = copy_tree(init_state)
    else:
        state = jax.block_until_ready(t.init(key))
    out["trainer_init_s"] = time.perf_counter() - t0
    initial = copy_tree(state)
    if raw:
        env_state = copy_tree(state.env_state)
        t0 = time.perf_counter()
        compiled = lower_raw(env, env_state, geo, donate, auto_reset).compile()
        out["raw_compile_s"] = time.perf_counter() - t0
        out["raw_program_bytes"] = program_bytes(compiled)
        timers["raw"] = raw_timer(compiled, env_state, geo)
    if trainer:
        fn = t.iteration if donate else jax.jit(t.iteration_fn)
        t0 = time.perf_counter()
        compiled = fn.lower(state).compile()
        out["trainer_compile_s"] = time.perf_counter() - t0
        out["trainer_program_bytes"] = program_bytes(compiled)
        out["trainer_f64_values"] = count_f64(compiled)
        timers["trainer"] = trainer_timer(compiled, state, ppo, geo)
    return out, timers, initial


def rates_into(out: dict[str, Any], timed: dict[str, dict[str, Any]], prefix: str = "") -> None:
    """Write ``interleave`` results as ``{prefix}{name}_env_steps_per_s`` (median) and friends."""
    for name, r in timed.items():
        out[f"{prefix}{name}_env_steps_per_s"] = r["median"]
        out[f"{prefix}{name}_rounds"] = r["rates"]
        out[f"{prefix}{name}_timed_compiles"] = r["timed_compiles"]


def trainer_finite(timer: Timer) -> bool:
    """Whether the trainer's last metrics say losses and parameters stayed finite."""
    return bool(np.min(timer.metrics["finite"]) == 1.0)
