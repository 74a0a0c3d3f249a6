"""``python -m quadjax.export CHECKPOINT OUT.npz``: the deterministic policy as a numpy file.

The file holds the actor weights, the observation normalizer, the run's config (JSON), the
observation layout and the action mapping; ``quadjax.deploy.numpy_policy.NumpyPolicy.load`` reads
it without JAX, and ``python -m quadjax.eval OUT.npz`` evaluates it. Before writing, the numpy
policy is checked against the checkpoint's JAX policy on random observations. Exit codes: 0
written; 2 a missing, corrupt or incompatible checkpoint, or an output path that is a directory,
lies in a missing directory or cannot be written (one line on stderr, nothing written); 1 the
check failed.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from quadjax import checkpoint
from quadjax.deploy.load import LoadError, policy_from_checkpoint
from quadjax.deploy.numpy_policy import NumpyPolicy

CHECK_TOLERANCE = 1e-5
"""Largest allowed |numpy action − JAX action| on the self-check observations."""


def max_action_gap(
    policy: NumpyPolicy, path: Path | str, seed_index: int = 0, n: int = 256
) -> float:
    """Largest |numpy − JAX| action over ``n`` observations drawn around the normalizer's
    statistics (mean ± 3 std, so the clipping and the tanh saturation are exercised too)."""
    _, jax_policy, _ = checkpoint.load_policy(path, seed_index)
    rng = np.random.default_rng(0)
    std = np.sqrt(policy.obs_var + policy.norm_eps)
    noise = rng.standard_normal((n, policy.obs_dim))
    obs = (policy.obs_mean + 3.0 * std * noise).astype(np.float32)
    return float(np.max(np.abs(policy(obs) - np.asarray(jax_policy(obs)))))


def output_problem(out: str) -> str | None:
    """Why ``out`` cannot take the exported file (checked before anything is read), or None."""
    path = Path(out)
    if out.endswith(("/", "\\")) or path.is_dir():
        return f"{out} names a directory; name the file to write, e.g. {path / 'policy.npz'}"
    if not path.parent.is_dir():
        return f"directory {path.parent} does not exist; create it first or choose another OUT"
    return None


def main(argv: list[str] | None = None) -> int:
    """CLI entry point; returns the process exit code."""
    parser = argparse.ArgumentParser(prog="python -m quadjax.export", description=__doc__)
    parser.add_argument("checkpoint", help="run dir or checkpoint step dir")
    parser.add_argument("out", help="output .npz file")
    parser.add_argument("--seed-index", type=int, default=0, help="agent of a --num-seeds run")
    args = parser.parse_args(argv)
    out = Path(args.out)
    problem = output_problem(args.out)
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    try:
        bundle = policy_from_checkpoint(args.checkpoint, args.seed_index)
    except LoadError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    gap = max_action_gap(bundle.policy, bundle.source, args.seed_index)
    if not gap <= CHECK_TOLERANCE:
        print(f"error: numpy and JAX actions differ by {gap:.2e} > {CHECK_TOLERANCE:g}",
              file=sys.stderr)  # fmt: skip
        return 1
    try:
        bundle.policy.save(out)
    except OSError as err:
        print(f"error: cannot write {out} ({err.strerror})", file=sys.stderr)
        return 2
    layers = " -> ".join(str(w.shape[0]) for w in bundle.policy.kernels)
    print(f"wrote {out} ({layers} -> {bundle.policy.action_dim}, {bundle.config.ppo.activation}; "
          f"max |numpy - JAX| action {gap:.1e})")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
