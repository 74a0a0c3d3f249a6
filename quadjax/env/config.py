"""Frozen configuration of the Spot environment: episodes, actions, reward, domain randomization.

One dataclass per concern, composed into ``EnvConfig``. Derived values (substep count, reward weight
table) are properties, never stored.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

CogPenalty = Literal["exp", "quadratic"]
TorqueTerm = Literal["normalized", "literal"]
ActionMode = Literal["residual", "paper"]
ResetMode = Literal["fresh", "cached"]


@dataclasses.dataclass(frozen=True)
class RewardConfig:
    """The paper's reward, R = 0.72·exp(−ΔCoG) + 0.25·v − 0.11·τ (Escudero-Villa et al. 2025)."""

    cog_weight: float = 0.72
    """Weight of the centre-of-gravity term."""
    velocity_weight: float = 0.25
    """Weight of the forward-velocity term (m/s)."""
    torque_weight: float = 0.11
    """Weight of the joint-torque penalty (subtracted)."""
    cog_penalty: CogPenalty = "exp"
    """``exp``: exp(−ΔCoG) (the paper); ``quadratic``: 1 − ΔCoG² (the ablation), ΔCoG in inches."""
    torque_term: TorqueTerm = "normalized"
    """``normalized``: Σ|τ| / Σ τ_max ∈ [0, 1]; ``literal``: Σ|τ| in N·m (the paper's words)."""

    def __post_init__(self) -> None:
        if self.cog_penalty not in ("exp", "quadratic"):
            raise ValueError(f"cog_penalty must be 'exp' or 'quadratic', got {self.cog_penalty!r}")
        if self.torque_term not in ("normalized", "literal"):
            raise ValueError(f"torque_term must be 'normalized' or 'literal': {self.torque_term!r}")

    @property
    def weights(self) -> dict[str, float]:
        """Signed weight of every term: reward = Σ weights[k] · term[k]."""
        return {
            "cog": self.cog_weight,
            "velocity": self.velocity_weight,
            "torque": -self.torque_weight,
        }


@dataclasses.dataclass(frozen=True)
class RandomizeConfig:
    """Domain randomization of Table 2, drawn per environment at every reset."""

    enabled: bool = True
    """Off: nominal physics and no sensor noise (evaluation)."""
    joint_friction_range: float = 0.15
    """Joint friction-loss scale ~ U[1 − r, 1 + r] per joint."""
    link_mass_std: float = 0.05
    """Link mass (and inertia) scale ~ N(1, σ²) per body, clipped to 1 ± ``link_mass_clip``."""
    link_mass_clip: float = 0.10
    """Half-width of the clipping interval of the mass scale."""
    ground_friction_range: tuple[float, float] = (0.4, 1.2)
    """Sliding friction μ of floor and feet ~ log-uniform on [low, high]."""
    gyro_noise_std: float = 0.05
    """Gaussian noise added to the observed gyro, rad/s."""

    def __post_init__(self) -> None:
        low, high = self.ground_friction_range
        if not 0 < low <= high:
            raise ValueError(f"ground_friction_range must satisfy 0 < low <= high, got {low, high}")
        if not 0 <= self.joint_friction_range < 1:
            raise ValueError("joint_friction_range must lie in [0, 1)")
        if not 0 <= self.link_mass_clip < 1 or self.link_mass_std < 0:
            raise ValueError("link_mass_clip must lie in [0, 1) and link_mass_std be >= 0")


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """Everything the Spot environment needs besides the model file."""

    ctrl_dt: float = 0.02
    """Control period, s (50 Hz)."""
    sim_dt: float = 0.004
    """Physics timestep, s; overrides the MJCF option."""
    episode_length: int = 1000
    """Steps per episode before truncation (20 s at 50 Hz)."""
    action_mode: ActionMode = "residual"
    """``residual``: target = home + action_scale · a; ``paper``: target = π · a. Both clipped to
    the joint ranges, a clipped to [−1, 1]."""
    action_scale: float = 0.3
    """Residual action scale, rad per unit action."""
    min_base_height: float = 0.20
    """Fall when the base origin is below this height, m (home: 0.42 m)."""
    max_tilt: float = math.radians(50.0)
    """Fall when the angle between base z and world z exceeds this, rad."""
    reset_joint_noise: float = 0.05
    """Reset joint angles ~ home + U[−n, n], rad (clipped to the joint range)."""
    reset_vel_noise: float = 0.05
    """Reset generalized velocities ~ U[−n, n] (m/s for the base, rad/s otherwise)."""
    reset_mode: ResetMode = "fresh"
    """``fresh``: an ended episode restarts from a start drawn and forwarded inside that ``step``
    (n + 1 forward passes per step); ``cached``: from the start each env holds, drawn ahead by
    ``SpotEnv.refresh_start`` (the trainer calls it once per rollout), n forward passes per step."""
    reward: RewardConfig = dataclasses.field(default_factory=RewardConfig)
    randomize: RandomizeConfig = dataclasses.field(default_factory=RandomizeConfig)

    def __post_init__(self) -> None:
        if self.action_mode not in ("residual", "paper"):
            raise ValueError(f"action_mode must be 'residual' or 'paper', got {self.action_mode!r}")
        if self.reset_mode not in ("fresh", "cached"):
            raise ValueError(f"reset_mode must be 'fresh' or 'cached', got {self.reset_mode!r}")
        if not (self.ctrl_dt > 0 and self.sim_dt > 0):
            raise ValueError(f"ctrl_dt and sim_dt must be > 0, got {self.ctrl_dt}, {self.sim_dt}")
        if self.episode_length < 1:
            raise ValueError(f"episode_length must be >= 1, got {self.episode_length}")
        ratio = self.ctrl_dt / self.sim_dt
        if ratio < 1 or abs(ratio - round(ratio)) > 1e-6:
            raise ValueError(f"ctrl_dt {self.ctrl_dt} is not a multiple of sim_dt {self.sim_dt}")

    @property
    def n_substeps(self) -> int:
        """Physics steps per control step."""
        return round(self.ctrl_dt / self.sim_dt)
