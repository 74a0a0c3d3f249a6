"""The tables ``python -m quadjax.eval`` prints: the per-episode table with its row of means, the
sweep's rows (and, through ``header`` and ``row``, the joystick segments' of deploy/joystick.py),
and the phrase naming the robustness options in effect (the JSON holds every metric, these the
main ones)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from quadjax.deploy import evaluate as ev

if TYPE_CHECKING:
    from quadjax.deploy.load import PolicyBundle

# (key, header, format): the column width is the header's. Both tables stay within 130 characters;
# cog_std_in, distance_m, com_vz_rms, foot_slip, torque_mean_nm and return are in the JSON only.
GAIT_COLUMNS = (
    ("cog_dev_in", "cog_dev_in", ".3f"), ("cog_osc_in", "cog_osc_in", ".3f"),
    ("cog_osc_stride_in", "stride_in", ".3f"), ("forward_velocity", "fwd_vel_m/s", ".3f"),
    ("ground_speed", "speed_m/s", ".3f"), ("heading_drift_deg", "heading_deg", "+.1f"),
    ("lateral_drift_m", "lateral_m", "+.2f"),
)  # fmt: skip
EPISODE_COLUMNS = (
    ("episode", "episode", "d"), ("seed", " seed", "d"), ("steps", "steps", "d"),
    ("fell", " fell", ""), *GAIT_COLUMNS, ("reward_mean", "reward_mean", ".4f"),
)  # fmt: skip
SWEEP_COLUMNS = (
    ("ground_friction", "friction", ".2f"), ("mass_scale", "mass_scale", ".2f"),
    ("push_force_n", "push_N", ".0f"), ("latency_steps", "latency", "d"),
    ("survival_rate", "survival", ".2f"), *GAIT_COLUMNS,
)  # fmt: skip


def cell(value: Any, spec: str) -> str:
    """``value`` formatted by ``spec``: "-" for None, a list as signed 2-decimal numbers, yes/no."""
    if value is None:
        return "-"
    if isinstance(value, list):
        return " ".join(f"{v:+.2f}" for v in value)
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int | float) and spec:
        return format(value, spec)
    return str(value)


def header(columns) -> str:
    return "  ".join(head for _, head, _ in columns)


def row(values: dict[str, Any], columns) -> str:
    return "  ".join(cell(values.get(k), spec).rjust(len(h)) for k, h, spec in columns)


def conditions(settings: dict[str, Any]) -> str:
    """The robustness options in effect, as a phrase (empty when none)."""
    out = []
    if settings["latency_steps"]:
        ms = 1000 * settings["latency_steps"] * settings["ctrl_dt"]
        out.append(f"latency {settings['latency_steps']} step(s) ({ms:g} ms)")
    if settings["motor_strength"] != 1.0:
        out.append(f"motor strength x{settings['motor_strength']:g}")
    if settings.get("payload_kg"):
        out.append(f"payload {settings['payload_kg']:g} kg")
    if settings["obs_noise"]:
        out.append(f"obs noise sigma {settings['obs_noise']}")
    if settings["push"]:
        push = settings["push"]
        fixed = push["direction"] == "fixed"
        heading = f"{push['angle_deg']:g} deg" if fixed else push["direction"]
        out.append(f"pushes {push['force_n']:g} N ({heading})")
    return "".join(f", {c}" for c in out)


def print_table(bundle: PolicyBundle, settings: dict[str, Any], episodes, summary) -> None:
    """The per-episode table with a final row of means (and falls / episodes)."""
    trained = ""
    if bundle.iteration is not None:
        trained = f" (iteration {bundle.iteration}, {bundle.env_steps:,} env steps)"
    physics = "Table 2 randomization" if settings["randomize"] else "nominal physics"
    print(f"{bundle.source}{trained}")
    noise = settings.get("action_noise") or 0.0
    acting = f"action noise sigma {noise:g}" if noise else "deterministic actions"
    print(f"plain MuJoCo, {physics}{conditions(settings)}, {settings['seconds']:g} s episodes, "
          f"{acting}")  # fmt: skip
    print(header(EPISODE_COLUMNS))
    for i, e in enumerate(episodes):
        print(row({"episode": i, **e}, EPISODE_COLUMNS))
    falls = f"{summary['falls']}/{len(episodes)}"
    steps = round(summary["steps"] / len(episodes))
    mean = {**summary, "episode": "mean", "seed": None, "fell": falls, "steps": steps}
    print(row(mean, EPISODE_COLUMNS))
    if summary.get("torque_sat") is not None:
        print(f"torque: {summary['torque_sat_max']:.1%} of steps at >= {ev.SAT_FRACTION:.0%} of "
              f"the limit on the worst joint ({summary['torque_sat_joint']}); p99 |tau|/limit "
              f"{summary['torque_p99_max']:.2f} on the worst joint")  # fmt: skip
    if any(e.get("cog_osc_in") is None for e in (*episodes, summary)):
        print(f"-: no value; cog_osc_in counts only the steps after the {settings['settle_s']:g} s "
              "settle (an episode that ended sooner has none), its mean only episodes that did "
              "not fall")  # fmt: skip
