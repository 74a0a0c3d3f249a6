"""quadjax: teach a 12-DoF Spot to walk with PPO in batched MJX, end to end in JAX."""

from quadjax import platform as _platform

# The only import-time effects in the package, and deliberately so: they must precede JAX's CPU
# client and mujoco.mjx for tests, CPU training and notebooks alike. See quadjax/platform.py.
_platform.check_mujoco_pair()
_platform.apply_cpu_thread_fix()
_platform.quiet_missing_warp()

__version__ = "0.1.0"
