"""Driving a joystick policy by hand in the MuJoCo viewer: keys → command, a pure mapping.

=================  =====================================================
key                command
=================  =====================================================
↑ / ↓              v_x + / − ``STEP[0]`` (0.1 m/s): forward, back
← / →              v_y + / − ``STEP[1]`` (0.1 m/s): step left, right
Q / E              ω_z + / − ``STEP[2]`` (0.2 rad/s): turn left, right
space              stop: (0, 0, 0)
=================  =====================================================

Each press moves one component by its step, clipped to the run's trained range
(``CommandConfig``). Key codes are GLFW's, as the viewer's ``key_callback`` passes them.
``apply_key`` is pure, and ``Teleop`` hands its command to ``joystick.drive`` through the same
``source(t)`` path as a schedule, so both are tested without a display.
"""

from __future__ import annotations

import numpy as np

from quadjax.env.config import CommandConfig

KEY_UP, KEY_DOWN, KEY_LEFT, KEY_RIGHT, KEY_SPACE = 265, 264, 263, 262, 32
KEY_Q, KEY_E = ord("Q"), ord("E")
STEP = (0.1, 0.1, 0.2)
"""Change per key press of v_x (m/s), v_y (m/s), ω_z (rad/s)."""
KEYS: dict[int, tuple[int, int]] = {
    KEY_UP: (0, +1), KEY_DOWN: (0, -1), KEY_LEFT: (1, +1), KEY_RIGHT: (1, -1),
    KEY_Q: (2, +1), KEY_E: (2, -1),
}  # fmt: skip
"""Key code → (command component, sign)."""
HELP = "arrows: v_x / v_y   Q / E: turn left / right   space: stop"


def apply_key(command: np.ndarray, keycode: int, config: CommandConfig) -> np.ndarray:
    """The [3] command after one press of ``keycode`` (unknown keys leave it as it is)."""
    command = np.asarray(command, np.float32).copy()
    if keycode == KEY_SPACE:
        return np.zeros(3, np.float32)
    if keycode not in KEYS:
        return command
    axis, sign = KEYS[keycode]
    low, high = (config.vx_range, config.vy_range, config.wz_range)[axis]
    value = round(float(command[axis]) + sign * STEP[axis], 6)  # no drift from repeated steps
    command[axis] = np.clip(value, low, high)
    return command


def label(command: np.ndarray) -> str:
    """The on-screen line of ``command``."""
    vx, vy, wz = (float(v) for v in command)
    return f"v_x {vx:+.2f} m/s   v_y {vy:+.2f} m/s   w_z {wz:+.2f} rad/s"


class Teleop:
    """The command the keys have set; ``key_callback`` for the viewer, ``source`` for ``drive``."""

    def __init__(self, config: CommandConfig):
        self.config = config
        self.command = np.zeros(3, np.float32)

    def key_callback(self, keycode: int) -> None:
        self.command = apply_key(self.command, keycode, self.config)

    def source(self, t: float) -> tuple[int, np.ndarray]:
        """``joystick.drive``'s command source: one open-ended segment, the keys' command."""
        return 0, self.command.copy()
