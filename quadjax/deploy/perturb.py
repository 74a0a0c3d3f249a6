"""Perturbations of deployment beyond Table 2: pushes, motor strength, observation noise, and the
training policy's action noise.

The first three are ``SpotGymEnv`` options (``push``, ``motor_strength``, ``obs_noise``); action
latency lives in ``quadjax.deploy.action_delay``; ``NoisyPolicy`` wraps the policy. Definitions
and units: ``docs/deploy.md``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Literal

import numpy as np

from quadjax.env.randomize import scale_motors

__all__ = ["NoisyPolicy", "ObsNoise", "PushConfig", "obs_noise_std", "parse_obs_noise",
           "scale_motors"]  # fmt: skip

PushDirection = Literal["alternate", "random", "fixed"]

ObsNoise = float | Mapping[str, float]
"""σ of Gaussian observation noise: one σ for every entry, or field name → σ (others noise-free),
in each field's own units."""


@dataclasses.dataclass(frozen=True)
class PushConfig:
    """Horizontal shoves: a world-frame force on the base for ``duration_s``, every ``interval_s``.

    ``direction``: ``alternate`` pushes along +y, −y, +y, … (lateral, the sweep's protocol);
    ``random`` draws each push's heading uniformly in [0, 2π) from the episode's seed; ``fixed``
    pushes along ``angle_deg`` every time. The impulse of one push is ``force_n · duration_s`` N·s
    (Spot weighs 31.6 kg: 20 N·s ≈ 0.63 m/s).
    """

    force_n: float = 100.0
    """Force magnitude, N (0: no pushes)."""
    duration_s: float = 0.2
    """Length of one push, s."""
    interval_s: float = 2.5
    """Time between push starts, s."""
    start_s: float = 2.5
    """Time of the first push after reset, s (after the eval's 2 s settle)."""
    direction: PushDirection = "alternate"
    """How each push's heading is chosen (see the class docstring)."""
    angle_deg: float = 90.0
    """Heading of ``fixed`` pushes in the world xy plane, degrees: 0 = +x (forward), 90 = +y."""

    def __post_init__(self) -> None:
        if self.direction not in ("alternate", "random", "fixed"):
            raise ValueError(f"push direction must be alternate, random or fixed: {self.direction}")
        if self.duration_s <= 0 or self.interval_s <= 0:
            raise ValueError("push duration_s and interval_s must be positive")

    def index_at(self, t: float) -> int | None:
        """Number k of the push acting at episode time ``t`` (s), or None between pushes."""
        if self.force_n == 0.0 or t < self.start_s:
            return None
        k, phase = divmod(t - self.start_s, self.interval_s)
        return int(k) if phase < self.duration_s else None

    def count(self, seconds: float) -> int:
        """Pushes that start before ``seconds`` (s) after reset."""
        if seconds <= self.start_s:
            return 0
        return math.ceil((seconds - self.start_s) / self.interval_s)

    def draw_angles(self, rng: np.random.Generator, seconds: float) -> np.ndarray:
        """[count(seconds)] headings, rad, for ``random`` pushes (empty otherwise)."""
        n = self.count(seconds) if self.direction == "random" else 0
        return rng.uniform(0.0, 2.0 * np.pi, n)

    def force_at(self, t: float, angles: np.ndarray | None = None) -> tuple[float, float]:
        """World ``(fx, fy)`` at episode time ``t`` (s), N; ``random`` reads ``angles[k]``."""
        k = self.index_at(t)
        if k is None:
            return 0.0, 0.0
        if self.direction == "alternate":
            return 0.0, (self.force_n if k % 2 == 0 else -self.force_n)
        if self.direction == "fixed":
            angle = math.radians(self.angle_deg)
        elif angles is None or k >= len(angles):
            raise ValueError(f"random push {k} at t = {t:g} s has no drawn heading")
        else:
            angle = float(angles[k])
        return self.force_n * math.cos(angle), self.force_n * math.sin(angle)


def obs_noise_std(spec: ObsNoise, slices: Mapping[str, slice], size: int) -> np.ndarray | None:
    """[size] float32 per-entry σ of ``spec`` over the observation layout ``slices``; None if 0."""
    std = np.zeros(size, np.float32)
    if isinstance(spec, Mapping):
        unknown = sorted(set(spec) - set(slices))
        if unknown:
            raise ValueError(f"obs noise: unknown fields {unknown}; fields: {', '.join(slices)}")
        for name, sigma in spec.items():
            std[slices[name]] = sigma
    else:
        std[:] = spec
    if np.any(std < 0):
        raise ValueError("obs noise σ must be >= 0")
    return std if np.any(std > 0) else None


def parse_obs_noise(text: str) -> ObsNoise:
    """``"0.01"`` → 0.01; ``"gyro=0.05,joint_vel=0.1"`` → {field: σ} (the CLI's syntax)."""
    if "=" not in text:
        return float(text)
    out = {}
    for part in text.split(","):
        name, _, value = part.partition("=")
        out[name.strip()] = float(value)
    return out


class NoisyPolicy:
    """The policy as it acts in training: clip(mean + σ·ε, −1, 1), ε ~ N(0, 1) per joint and step
    (``mean``: the policy's unclipped action mean; σ 0 is the deterministic policy). ``seed``
    seeds the noise once, so one command gives the same episodes."""

    def __init__(self, policy, sigma: float, seed: int = 0):
        if not hasattr(policy, "mean"):
            raise ValueError("action noise needs the policy's mean: give a checkpoint or an .npz "
                             "(an .onnx graph ends in the clip)")  # fmt: skip
        if not sigma >= 0:
            raise ValueError(f"action noise sigma must be >= 0, got {sigma}")
        self.policy, self.sigma = policy, float(sigma)
        self.rng = np.random.default_rng(seed)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        mean = self.policy.mean(obs)
        noisy = mean + self.sigma * self.rng.standard_normal(mean.shape)
        return np.clip(noisy, -1.0, 1.0).astype(np.float32)
