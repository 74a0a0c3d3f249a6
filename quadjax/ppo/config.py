"""PPO hyper-parameters: one frozen dataclass, defaults from the paper (Escudero-Villa et al. 2025).

Derived sizes (batch, minibatch count, iterations) are properties, computed from the fields and
never written back. ``validate()`` names the first inconsistency in a ``ValueError``.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal


@dataclasses.dataclass(frozen=True)
class PPOConfig:
    """PPO-clip with GAE.

    Learning rate: the paper gives 3e-4 in Table 3 (the training hyper-parameters) and 3e-3 in
    Table 1. We follow Table 3 (3e-4): it is the table that lists the full PPO setup, and 3e-3 is
    unusually high for PPO with Adam (on the toy point-mass task it collapses the policy late in
    training). 3e-3 remains one flag away (``--learning-rate 3e-3``).
    """

    num_envs: int = 25
    """Parallel environments per seed (the batch axis B of a rollout)."""
    unroll_length: int = 128
    """Environment steps per env in one rollout (the time axis T)."""
    total_steps: int = 1_000_000
    """Environment steps to train for, per seed (rounded up to whole iterations)."""
    num_epochs: int = 10
    """Passes over each rollout batch (K)."""
    minibatch_size: int = 64
    """Transitions per gradient step; must divide num_envs * unroll_length."""
    iterations_per_call: int = 1
    """Training iterations fused into one jitted call (fewer host round-trips)."""
    gamma: float = 0.985
    """Discount factor."""
    gae_lambda: float = 0.95
    """GAE lambda."""
    clip_eps: float = 0.2
    """PPO clipping range epsilon of the probability ratio."""
    entropy_coef: float = 0.01
    """Weight of the entropy bonus."""
    value_coef: float = 0.5
    """Weight of the value loss."""
    normalize_advantages: bool = True
    """Standardize advantages per minibatch."""
    reward_scale: float = 1.0
    """Rewards are multiplied by this before GAE."""
    optimizer: Literal["adam", "sgd"] = "adam"
    """Optimizer (the paper compares Adam and SGD)."""
    learning_rate: float = 3e-4
    """Initial learning rate (Table 3 of the paper; Table 1 says 3e-3)."""
    lr_schedule: Literal["constant", "linear"] = "constant"
    """Learning-rate schedule: constant, or linear decay to 0 over training."""
    sgd_momentum: float = 0.0
    """Momentum of SGD (ignored by Adam)."""
    max_grad_norm: float | None = None
    """Clip gradients to this global norm; none for no clipping (the paper does not clip)."""
    actor_hidden: tuple[int, ...] = (200, 100)
    """Hidden layer widths of the policy network (paper: 48-200-100-12)."""
    critic_hidden: tuple[int, ...] = (200, 100)
    """Hidden layer widths of the value network (paper: 48-200-100-1)."""
    activation: Literal["tanh", "relu", "elu"] = "tanh"
    """Hidden-layer activation."""
    init_log_std: float = 0.0
    """Initial log standard deviation of the Gaussian policy."""
    std_min: float = 0.0
    """With ``std_max`` > 0: the policy's σ is bounded, σ = std_min + (std_max − std_min) ·
    sigmoid(θ) per joint, θ learned (the entropy bonus cannot inflate σ past std_max)."""
    std_max: float = 0.0
    """Upper bound of σ (0: unbounded σ = exp(log_std), the paper's plain Gaussian)."""
    std_max_final: float = 0.0
    """With ``std_max`` > 0: the upper bound at the run's last iteration; the bound falls linearly
    from ``std_max`` at the first iteration to it (σ = std_min + (bound − std_min) · sigmoid(θ)), so
    the gait is learnt under the noise it is deployed without (0: the bound stays ``std_max``)."""
    normalize_observations: bool = True
    """Standardize observations with running mean / variance."""

    @property
    def batch_size(self) -> int:
        """Transitions per iteration and seed: num_envs * unroll_length."""
        return self.num_envs * self.unroll_length

    @property
    def num_minibatches(self) -> int:
        """Gradient steps per epoch (M)."""
        return self.batch_size // self.minibatch_size

    @property
    def steps_per_call(self) -> int:
        """Environment steps per seed in one jitted call."""
        return self.batch_size * self.iterations_per_call

    @property
    def num_calls(self) -> int:
        """Jitted calls needed to reach total_steps."""
        return max(1, math.ceil(self.total_steps / self.steps_per_call))

    @property
    def num_iterations(self) -> int:
        """Training iterations of the whole run (a multiple of iterations_per_call)."""
        return self.num_calls * self.iterations_per_call

    @property
    def num_updates(self) -> int:
        """Gradient steps of the whole run (the horizon of the linear schedule)."""
        return self.num_iterations * self.num_epochs * self.num_minibatches

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first inconsistent field."""
        positive = ("num_envs", "unroll_length", "total_steps", "num_epochs", "minibatch_size")
        for name in (*positive, "iterations_per_call"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.batch_size % self.minibatch_size:
            raise ValueError(
                f"minibatch_size {self.minibatch_size} does not divide num_envs * unroll_length "
                f"= {self.num_envs} * {self.unroll_length} = {self.batch_size}"
            )
        if not 0.0 < self.gamma <= 1.0 or not 0.0 <= self.gae_lambda <= 1.0:
            raise ValueError(
                f"need 0 < gamma <= 1 and 0 <= gae_lambda <= 1, got {self.gamma}, {self.gae_lambda}"
            )
        if self.clip_eps <= 0 or self.learning_rate <= 0:
            raise ValueError("clip_eps and learning_rate must be positive")
        if self.optimizer not in ("adam", "sgd"):
            raise ValueError(f"optimizer must be 'adam' or 'sgd', got {self.optimizer!r}")
        if self.lr_schedule not in ("constant", "linear"):
            raise ValueError(
                f"lr_schedule must be 'constant' or 'linear', got {self.lr_schedule!r}"
            )
        if self.activation not in ("tanh", "relu", "elu"):
            raise ValueError(f"unknown activation {self.activation!r}")
        if self.max_grad_norm is not None and self.max_grad_norm <= 0:
            raise ValueError("max_grad_norm must be positive or none")
        if self.std_max:
            low, high, init = self.std_min, self.std_max, math.exp(self.init_log_std)
            if not 0 <= low < init < high:
                raise ValueError(
                    f"bounded sigma needs 0 <= std_min < exp(init_log_std) < std_max, got "
                    f"{low} < {init:.4g} < {high}"
                )
        elif self.std_min or self.std_max_final:
            raise ValueError("std_min and std_max_final need std_max > 0 (bounded sigma)")
        if self.std_max_final and not self.std_min < self.std_max_final <= self.std_max:
            raise ValueError(
                f"std_max_final needs std_min < std_max_final <= std_max, got {self.std_min} < "
                f"{self.std_max_final} <= {self.std_max}"
            )
        if any(w < 1 for w in (*self.actor_hidden, *self.critic_hidden)):
            raise ValueError("hidden layer widths must be >= 1")
