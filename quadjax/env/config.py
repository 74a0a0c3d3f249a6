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
VelocityKernel = Literal["cap", "peak", "exp"]
ObsExtra = Literal["projected_gravity", "last_action", "foot_contacts", "earlier_actions"]
OBS_EXTRAS: tuple[str, ...] = ("projected_gravity", "last_action", "foot_contacts",
                               "earlier_actions")  # fmt: skip
"""Optional observation fields, appended after the paper's 48 in this order."""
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

    # Shaping beyond the paper (docs/paper.md, deviations); the defaults leave the paper's reward.
    cog_aim_in: float = 0.0
    """Where the CoG term aims, inches from the standing COM height (− = lower): the term takes
    |COM height − standing height − aim| for ΔCoG; 0 is the paper's. The ΔCoG logged and
    evaluated stays measured from the standing height (docs/joystick.md "Aiming the CoG term
    lower": trained policies have stood ≈ 0.1″ above the height the term aimed at)."""
    velocity_target: float = 0.0
    """0: the velocity term is v itself (the paper); > 0: a target speed, m/s, shaped by
    ``velocity_kernel``."""
    velocity_kernel: VelocityKernel = "cap"
    """With a target v*: ``cap``: min(v, v*); ``peak``: v* − |v − v*| (as the cap below v*, and
    overshooting pays less by as much); ``exp``: v* · exp(−(v − v*)² / (v*/2)²) (smooth, but
    nearly flat at standstill)."""
    heading_weight: float = 0.0
    """Penalty weight on the heading error 1 − cos(yaw) ∈ [0, 2] (≈ yaw²/2 when small; yaw of the
    base about world z from the x axis, the direction it faces at reset)."""
    heading_angle_weight: float = 0.0
    """Penalty weight on |yaw|, rad: linear, so a steady 3° off course costs 0.05 a step per unit
    weight where 1 − cos(yaw) costs 0.001 (docs/gait.md "The nominal robot is at the edge of
    what training saw": the lateral drift left over by the linear lateral term)."""
    lateral_velocity_weight: float = 0.0
    """Penalty weight on the squared world-y base velocity, (m/s)²."""
    lateral_speed_weight: float = 0.0
    """Penalty weight on |world-y base velocity|, m/s: linear, so a slow sideways creep costs
    as much per m/s as a fast one (the squared term is flat near 0; docs/gait.md "The nominal
    robot is at the edge of what training saw": a crab gait at 0.2 m/s)."""
    vertical_velocity_weight: float = 0.0
    """Penalty weight on the squared vertical base velocity, (m/s)² (bouncing)."""
    orientation_weight: float = 0.0
    """Penalty weight on roll and pitch: |g_xy|² of the gravity direction in the base frame."""
    action_rate_weight: float = 0.0
    """Penalty weight on Σ (a_t − a_{t−1})² over the 12 actions (a in [−1, 1])."""
    termination_penalty: float = 0.0
    """Subtracted once on the step that ends in a fall."""
    torque_headroom_weight: float = 0.0
    """Penalty weight on torque beyond ``torque_headroom_fraction`` of each joint's limit:
    Σ_j (max(0, |τ_j| / τ_max,j − f) / (1 − f))² over the 12 joints (each joint's share in [0, 1];
    τ_max,j is the episode's limit, motor strength included)."""
    torque_headroom_fraction: float = 0.8
    """f of the torque-headroom penalty: the share of each joint's limit that costs nothing."""

    def __post_init__(self) -> None:
        if self.cog_penalty not in ("exp", "quadratic"):
            raise ValueError(f"cog_penalty must be 'exp' or 'quadratic', got {self.cog_penalty!r}")
        if self.torque_term not in ("normalized", "literal"):
            raise ValueError(f"torque_term must be 'normalized' or 'literal': {self.torque_term!r}")
        if self.velocity_kernel not in ("cap", "peak", "exp"):
            raise ValueError(f"velocity_kernel must be cap, peak or exp: {self.velocity_kernel!r}")
        if self.velocity_target < 0:
            raise ValueError(f"velocity_target must be >= 0 (0: off), got {self.velocity_target}")
        for name in SHAPING_WEIGHTS:
            if getattr(self, name) < 0:
                raise ValueError(f"{name} is a penalty weight and must be >= 0")
        if not abs(self.cog_aim_in) <= 1.0:
            raise ValueError(f"cog_aim_in must lie in [-1, 1] inches, got {self.cog_aim_in}")
        if not 0 <= self.torque_headroom_fraction < 1:
            raise ValueError("torque_headroom_fraction must lie in [0, 1)")

    @property
    def weights(self) -> dict[str, float]:
        """Signed weight of every term: reward = Σ weights[k] · term[k]."""
        return {
            "cog": self.cog_weight,
            "velocity": self.velocity_weight,
            "torque": -self.torque_weight,
        }

    @property
    def shaping_weights(self) -> dict[str, float]:
        """Signed weights of the enabled shaping penalties (term name → −weight), maybe empty."""
        pairs = ((term, getattr(self, name)) for name, term in SHAPING_WEIGHTS.items())
        return {term: -weight for term, weight in pairs if weight}


SHAPING_WEIGHTS: dict[str, str] = {
    "heading_weight": "heading",
    "heading_angle_weight": "heading_angle",
    "lateral_velocity_weight": "lateral_velocity",
    "lateral_speed_weight": "lateral_speed",
    "vertical_velocity_weight": "vertical_velocity",
    "orientation_weight": "orientation",
    "action_rate_weight": "action_rate",
    "termination_penalty": "termination",
    "torque_headroom_weight": "torque_headroom",
}
"""``RewardConfig`` weight field → shaping term name (logged as ``reward/<term>``)."""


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

    # Margins beyond Table 2 (docs/gait.md "Margins"); the defaults draw nothing.
    motor_strength_range: tuple[float, float] = (1.0, 1.0)
    """Actuator strength S ~ U[low, high] per episode: kp, kd and the force limits × S (as
    ``python -m quadjax.eval --motor-strength``). (1, 1): off."""
    payload_mass_range: tuple[float, float] = (0.0, 0.0)
    """Payload on the base ~ U[low, high] kg per episode, a uniform box of ``PAYLOAD_BOX_M``
    added to the base's mass, COM and inertia. (0, 0): off."""
    payload_com_offset: float = 0.0
    """The payload's centre ~ the base COM + U[−d, d]³ m per episode (with a payload drawn)."""
    margin_share: float = 1.0
    """Share of the episodes that draw the motor strength and the payload above; the others get
    the nominal robot (strength 1, no payload), so that it is not at the edge of what training
    sees (docs/gait.md "The nominal robot is at the edge of what training saw"). 1: all."""
    payload_share: float = 1.0
    """Share of the episodes with margins that carry the payload; the others carry none (0 kg),
    drawn apart from the strength, so that every episode keeps the strength range while the
    unloaded robot, the one the targets are measured on, is a share of training (the payload moves
    the nominal robot's stance most: docs/gait.md). 1: all."""

    standing_height_ground: bool = False
    """The reward's standing COM height (ΔCoG's reference) also follows the episode's ground: the
    home pose's settled height on that friction, which MuJoCo's pyramidal friction cones make
    μ-dependent (at rest the feet sink 1.6 mm at μ 1 and 0.2 mm at μ 0.35), scaled by the robot's
    total mass (``randomize.ground_rest_table``; docs/joystick.md "The standing height on other
    ground"; trained with it, the ``joystick-gpu`` policies stood taller on every ground: the
    policy does not observe μ). False: the nominal ground's height, whatever the friction (the
    paper, every preset)."""

    def __post_init__(self) -> None:
        low, high = self.ground_friction_range
        if not 0 < low <= high:
            raise ValueError(f"ground_friction_range must satisfy 0 < low <= high, got {low, high}")
        low, high = self.motor_strength_range
        if not 0 < low <= high:
            raise ValueError(f"motor_strength_range must satisfy 0 < low <= high, got {low, high}")
        low, high = self.payload_mass_range
        if not 0 <= low <= high:
            raise ValueError(f"payload_mass_range must satisfy 0 <= low <= high, got {low, high}")
        if self.payload_com_offset < 0:
            raise ValueError("payload_com_offset must be >= 0")
        if not 0 <= self.margin_share <= 1:
            raise ValueError(f"margin_share must lie in [0, 1], got {self.margin_share}")
        if not 0 <= self.payload_share <= 1:
            raise ValueError(f"payload_share must lie in [0, 1], got {self.payload_share}")
        if not 0 <= self.joint_friction_range < 1:
            raise ValueError("joint_friction_range must lie in [0, 1)")
        if not 0 <= self.link_mass_clip < 1 or self.link_mass_std < 0:
            raise ValueError("link_mass_clip must lie in [0, 1) and link_mass_std be >= 0")

    @property
    def motor_strength_on(self) -> bool:
        """Whether episodes draw an actuator strength."""
        return self.enabled and tuple(self.motor_strength_range) != (1.0, 1.0)

    @property
    def payload_on(self) -> bool:
        """Whether episodes draw a payload."""
        return self.enabled and self.payload_mass_range[1] > 0

    def table2(self) -> RandomizeConfig:
        """This config with the margins beyond Table 2 off (the evaluation's ``--randomize``)."""
        return dataclasses.replace(
            self, motor_strength_range=(1.0, 1.0), payload_mass_range=(0.0, 0.0),
            payload_com_offset=0.0, margin_share=1.0, payload_share=1.0,
        )  # fmt: skip


PAYLOAD_BOX_M: tuple[float, float, float] = (0.5, 0.3, 0.15)
"""Size of the payload box (x, y, z), m: its own inertia is m (b² + c²) / 12 about each axis."""


@dataclasses.dataclass(frozen=True)
class CommandConfig:
    """Velocity commands (the joystick task, docs/joystick.md): a command (v_x, v_y, ω_z) in the
    base's heading frame, drawn at every reset and every ``resample_s``, in the observation and
    tracked by two reward terms. Off by default (the paper's task)."""

    enabled: bool = False
    """On: the env draws commands, appends them to the observation [3] and pays for tracking."""
    vx_range: tuple[float, float] = (-0.6, 1.5)
    """Forward velocity command ~ U[low, high], m/s, heading frame."""
    vy_range: tuple[float, float] = (-0.5, 0.5)
    """Lateral velocity command ~ U[low, high], m/s, heading frame (+ = left)."""
    wz_range: tuple[float, float] = (-1.0, 1.0)
    """Yaw-rate command ~ U[low, high], rad/s (+ = turn left)."""
    zero_share: float = 0.15
    """Share of the draws that are the zero command (stand still)."""
    turn_share: float = 0.0
    """Share of the draws that are a turn in place: (0, 0, ω_z), ω_z ~ U(``wz_range``). Beside
    ``zero_share`` (the two add up to at most 1); 0: none beyond the uniform draws (whose
    ‖v_xy‖ is rarely near 0). Decided by the same uniform number as the zero command, so at 0
    the draws are those of before the option."""
    axis_share: float = 0.0
    """Share of the draws that move along one axis only: v_x, v_y or ω_z, chosen uniformly, drawn
    from its range, the other two 0 (so slow commands on one axis, rare among the uniform draws
    of all three, come as often as fast ones). Beside ``zero_share`` and ``turn_share`` (the three
    add up to at most 1), decided by the same uniform number after them; 0: none, the draws those
    of before the option."""
    resample_s: float = 5.0
    """A new command every this many seconds of an episode (0: one command per episode)."""
    linear_weight: float = 1.0
    """Weight of the linear tracking term exp(−‖v_cmd,xy − v_xy‖² / σ_lin)."""
    angular_weight: float = 0.5
    """Weight of the yaw-rate tracking term exp(−(ω_cmd − ω_z)² / σ_ang)."""
    linear_sigma: float = 0.25
    """σ_lin of the linear tracking term, (m/s)²."""
    angular_sigma: float = 0.25
    """σ_ang of the yaw-rate tracking term, (rad/s)²."""
    progress_weight: float = 0.0
    """Weight of the progress term min(v_xy·ĉ_xy, ‖c_xy‖) + min(ω_z·sgn c_ω, |c_ω|) (m/s and
    rad/s): the velocity along the command, capped at the commanded speed. Linear where the
    tracking terms are flat (far from the command), so a policy that stands still is paid for
    its first steps the right way (0: off, the tracking terms alone)."""
    standing_weight: float = 0.0
    """Weight of the standing penalty ‖v_xy‖ + |ω_z| (m/s and rad/s) on the steps whose command is
    zero: the drift while told to stand, linear where the tracking kernels are flat (0: off)."""
    pose_weight: float = 0.0
    """Weight of the standing-pose penalty Σ_j |q_j − q_home,j| (rad) on the steps whose command
    is zero: stand on the home pose rather than step in place (0: off)."""
    still_weight: float = 0.0
    """Weight of the stand-still penalty Σ_j |q̇_j| (rad/s) on the steps whose command is zero:
    stop the legs, in whatever pose they stop (0: off)."""

    def __post_init__(self) -> None:
        for name in ("vx_range", "vy_range", "wz_range"):
            low, high = getattr(self, name)
            if not low <= high:
                raise ValueError(f"command {name} must satisfy low <= high, got {low, high}")
        if not 0 <= self.zero_share <= 1:
            raise ValueError(f"command zero_share must lie in [0, 1], got {self.zero_share}")
        if not 0 <= self.turn_share <= 1 - self.zero_share:
            raise ValueError(
                f"command turn_share must lie in [0, 1 - zero_share], got {self.turn_share}"
            )
        if not 0 <= self.axis_share <= 1 - self.zero_share - self.turn_share:
            raise ValueError(
                f"command axis_share must lie in [0, 1 - zero_share - turn_share], "
                f"got {self.axis_share}"
            )
        if self.resample_s < 0:
            raise ValueError(f"command resample_s must be >= 0 (0: never), got {self.resample_s}")
        weights = (self.linear_weight, self.angular_weight, self.progress_weight,
                   self.standing_weight, self.pose_weight, self.still_weight)  # fmt: skip
        if min(weights) < 0:
            raise ValueError(
                "command linear_, angular_, progress_, standing_, pose_, still_weight must be >= 0"
            )
        if self.linear_sigma <= 0 or self.angular_sigma <= 0:
            raise ValueError("command linear_sigma and angular_sigma must be > 0")

    @property
    def weights(self) -> dict[str, float]:
        """Signed weights of the tracking terms (logged as ``reward/<term>``)."""
        return {
            "tracking_lin_vel": self.linear_weight,
            "tracking_ang_vel": self.angular_weight,
            "tracking_progress": self.progress_weight,
            "tracking_standing": -self.standing_weight,
            "tracking_pose": -self.pose_weight,
            "tracking_still": -self.still_weight,
        }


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
    obs_extras: tuple[ObsExtra, ...] = ()
    """Observation fields beyond the paper's 48 (any of ``projected_gravity`` [3], ``last_action``
    [12], ``foot_contacts`` [4], ``earlier_actions`` [24]: the two actions before the last);
    appended in the fixed order of ``OBS_EXTRAS``."""
    action_latency_max: int = 0
    """Action latency in training: each episode draws L ~ U{0, …, max} and the PD targets of step
    t come from the action of step t − L (0: none, the paper)."""
    push_velocity: float = 0.0
    """Pushes in training: every ``push_interval_s`` the base gets a horizontal velocity kick of
    magnitude ~ U[0, push_velocity] m/s in a uniformly random direction (0: none)."""
    push_interval_s: float = 4.0
    """Time between training pushes, s."""
    reward: RewardConfig = dataclasses.field(default_factory=RewardConfig)
    randomize: RandomizeConfig = dataclasses.field(default_factory=RandomizeConfig)
    command: CommandConfig = dataclasses.field(default_factory=CommandConfig)

    def __post_init__(self) -> None:
        if self.command.enabled and self.reset_mode != "fresh":
            raise ValueError("velocity commands need reset_mode='fresh'")
        if self.action_mode not in ("residual", "paper"):
            raise ValueError(f"action_mode must be 'residual' or 'paper', got {self.action_mode!r}")
        if self.reset_mode not in ("fresh", "cached"):
            raise ValueError(f"reset_mode must be 'fresh' or 'cached', got {self.reset_mode!r}")
        unknown = [e for e in self.obs_extras if e not in OBS_EXTRAS]
        if unknown or len(set(self.obs_extras)) != len(self.obs_extras):
            raise ValueError(f"obs_extras must be distinct names from {OBS_EXTRAS}, got "
                             f"{self.obs_extras}")  # fmt: skip
        if self.action_latency_max < 0 or self.push_velocity < 0 or self.push_interval_s <= 0:
            raise ValueError(
                "need action_latency_max >= 0, push_velocity >= 0 and push_interval_s > 0"
            )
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

    @property
    def ordered_obs_extras(self) -> tuple[str, ...]:
        """``obs_extras`` in observation order."""
        return tuple(e for e in OBS_EXTRAS if e in self.obs_extras)

    @property
    def command_resample_steps(self) -> int:
        """Control steps between command draws within an episode (0: never)."""
        if not self.command.resample_s:
            return 0
        return max(1, round(self.command.resample_s / self.ctrl_dt))

    @property
    def push_interval_steps(self) -> int:
        """Control steps between training pushes."""
        return max(1, round(self.push_interval_s / self.ctrl_dt))
