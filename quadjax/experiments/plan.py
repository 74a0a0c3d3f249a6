"""What the experiments train and evaluate: scales, training configurations, evaluation sizes.

A *scale* fixes the trainer preset and every evaluation size; a *run* is one training configuration
(one ``python -m quadjax.train`` command with ``--num-seeds`` seeds vmapped in one program). Each
experiment names the runs it reads. Nothing here imports JAX.
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
from pathlib import Path

from quadjax import config as run_config
from quadjax import platform


@dataclasses.dataclass(frozen=True)
class Scale:
    """Sizes of one reproduction: training preset and flags, seeds, and evaluation budgets."""

    name: str
    preset: str
    """Trainer preset (``quadjax.presets.PRESETS``)."""
    train_flags: tuple[str, ...]
    """Extra ``quadjax.train`` flags applied to every run of this scale."""
    num_seeds: int
    """Seeds vmapped in each run's one program."""
    window: int
    """Smoothing window W of the curve statistics, iterations (``analysis.WINDOW`` at full)."""
    milestones: tuple[float, ...] = (0.2, 0.4, 0.6, 0.8, 1.0)
    """Table 4 rows as fractions of ``total_steps`` (200 K … 1 M steps at full scale)."""
    checkpoint_episodes: int = 4
    """Deterministic plain-MuJoCo episodes per seed and checkpoint (Table 4, claims 1–2)."""
    episode_s: float = 20.0
    """Length of every evaluation episode, s (an episode also ends at a fall)."""
    deploy_episodes: int = 10
    """Nominal-physics episodes of the best policy (the eval table)."""
    transfer_episodes: int = 100
    """Table 2-randomized episodes of the best policies (the transfer rate)."""
    seed_transfer_episodes: int = 20
    """Table 2-randomized episodes of every seed's final policy (the transfer rate over seeds)."""
    sweep_friction: tuple[float, ...] = (0.3, 0.6, 1.0, 1.5)
    sweep_mass: tuple[float, ...] = (0.8, 1.0, 1.25)
    sweep_push_n: tuple[float, ...] = (0.0, 50.0, 100.0, 200.0)
    sweep_episodes: int = 2
    """Episodes per robustness-sweep cell."""
    frame_time_s: float = 3.0
    """Episode time of the rendered video frame, s."""
    frame_size: tuple[int, int] = (640, 480)
    extra_runs: tuple[str, ...] = ()
    """Runs trained by default besides those the experiments need."""
    cpu_xla_flags: tuple[str, ...] = ()
    """``XLA_FLAGS`` added for the children on a CPU-only machine."""

    def child_env(self, cpu: bool, cache_dir: str | None = None) -> dict[str, str]:
        """Environment variables the training and evaluation children get on top of ours."""
        env = {"JAX_COMPILATION_CACHE_DIR": cache_dir} if cache_dir else {}
        if cpu and self.cpu_xla_flags:
            env["XLA_FLAGS"] = " ".join([os.environ.get("XLA_FLAGS", ""), *self.cpu_xla_flags])
        return {k: v.strip() for k, v in env.items()}

    @property
    def milestone_steps(self) -> tuple[int, ...]:
        """Table 4 milestones in env steps per seed."""
        total = self.config(RUNS["adam"]).ppo.total_steps
        return tuple(round(f * total) for f in self.milestones)

    def config(self, run: RunSpec, runs_dir: Path | str = "runs") -> run_config.RunConfig:
        """The resolved ``RunConfig`` that ``train_argv(run)`` trains (pure Python, no JAX)."""
        return run_config.resolve(run_config.parse_args(self.train_args(run, runs_dir)))

    def checkpoint_every(self) -> int:
        """Iterations between checkpoints: one at or just after each milestone."""
        base = run_config.resolve(
            run_config.parse_args(["--preset", self.preset, *self.train_flags])
        )
        return max(1, math.ceil(min(self.milestones) * base.ppo.num_iterations))

    def train_args(self, run: RunSpec, runs_dir: Path | str = "runs") -> list[str]:
        """``quadjax.train`` arguments of ``run`` at this scale."""
        return [
            "--preset",
            self.preset,
            *self.train_flags,
            *run.flags,
            "--num-seeds",
            str(self.num_seeds),
            "--checkpoint-every",
            str(self.checkpoint_every()),
            "--max-checkpoints",
            str(len(self.milestones) + 1),
            "--run-dir",
            str(Path(runs_dir) / run.name),
        ]

    def train_argv(self, run: RunSpec, runs_dir: Path | str = "runs") -> list[str]:
        """The full command line (``sys.executable -m quadjax.train …``)."""
        return [sys.executable, "-m", "quadjax.train", *self.train_args(run, runs_dir)]


@dataclasses.dataclass(frozen=True)
class RunSpec:
    """One training configuration."""

    name: str
    flags: tuple[str, ...]
    """``quadjax.train`` flags on top of the scale's preset."""
    label: str
    """Human-readable name for tables and figures."""


RUNS: dict[str, RunSpec] = {
    run.name: run
    for run in (
        RunSpec("adam", (), "Adam, lr 3e-4"),
        RunSpec("sgd", ("--optimizer", "sgd", "--learning-rate", "0.01"), "SGD, lr 0.01"),
        RunSpec(
            "quadratic", ("--env.reward.cog-penalty", "quadratic"), "Adam, quadratic CoG penalty"
        ),
        RunSpec("nodr", ("--no-env.randomize.enabled",), "Adam, no domain randomization"),
        RunSpec("adam_lr3e-3", ("--learning-rate", "0.003"), "Adam, lr 3e-3 (Table 1)"),
    )
}
"""Every training configuration; ``adam_lr3e-3`` (claim 13) runs only when asked for."""

EXPERIMENTS: dict[str, tuple[str, ...]] = {
    "optimizers": ("adam", "sgd"),
    "metrics": ("adam",),
    "ablation": ("adam", "quadratic"),
    "deployment": ("adam",),
}
"""The runs each experiment needs. The deployment experiment also reads ``nodr`` (the same
configuration trained without domain randomization) when it is trained: by default at tiny scale,
with ``--extra-runs nodr`` at full scale (a fourth run does not fit the one-command GPU budget)."""

SCALES: dict[str, Scale] = {
    "full": Scale(name="full", preset="paper", train_flags=(), num_seeds=5, window=10),
    "tiny": Scale(
        name="tiny",
        preset="smoke",
        train_flags=("--total-steps", "640", "--log-every", "5"),
        num_seeds=3,
        window=2,
        checkpoint_episodes=1,
        episode_s=3.0,
        deploy_episodes=2,
        transfer_episodes=3,
        seed_transfer_episodes=1,
        sweep_friction=(0.6, 1.0),
        sweep_mass=(1.0,),
        sweep_push_n=(0.0, 100.0),
        sweep_episodes=1,
        frame_time_s=0.4,
        frame_size=(160, 120),
        extra_runs=("nodr",),
        # Compilation dominates seconds of training; unoptimized code runs fast enough for 10
        # iterations.
        cpu_xla_flags=platform.FAST_COMPILE_XLA_FLAGS,
    ),
}
"""``full``: the paper preset (25 envs, 1 M steps, Adam 3e-4), 5 seeds, the evaluation protocol of
docs/paper.md 4.7. ``tiny``: seconds of training on a CPU (the smoke preset, 10 iterations of 64
steps, 3 seeds) through the same code, for CI."""


def runs_for(experiments: tuple[str, ...], extra: tuple[str, ...] = ()) -> tuple[str, ...]:
    """The runs the given experiments need (in ``RUNS`` order), plus ``extra``."""
    wanted = {name for e in experiments for name in EXPERIMENTS[e]} | set(extra)
    return tuple(name for name in RUNS if name in wanted)
