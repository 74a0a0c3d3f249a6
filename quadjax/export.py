"""``python -m quadjax.export CHECKPOINT OUT``: the deterministic policy as one deployable file.

OUT's extension picks the format. ``.npz``: the actor weights, the observation normalizer and the
run's metadata as numpy arrays, read without JAX by ``quadjax.deploy.numpy_policy.NumpyPolicy``.
``.onnx``: one float32 ONNX graph from the raw observation to the clipped action (normalizer, MLP,
clip; dynamic batch; ``quadjax.deploy.onnx_policy``), for onnxruntime or any ONNX runtime on a
robot, with the deployment contract (observation layout, action mapping, control period, run
config, provenance; ``quadjax.deploy.contract``) in its metadata. ``python -m quadjax.eval OUT``
evaluates either. Before writing, the exported policy (for ``.onnx``: the written file, run by
onnxruntime) is checked against the checkpoint's JAX policy on random observations.

``python -m quadjax.export POLICY.npz OUT.onnx`` converts an exported ``.npz`` (the policies that
docs/results ships, say) to the same policy as one ONNX graph, with the ``.npz``'s contract and
training provenance; the check then runs against the ``.npz``'s numpy policy, there being no
checkpoint to compare with.

``python -m quadjax.export --describe FILE [--json]`` prints the contract of an exported ``.npz``
or ``.onnx`` (``--json``: as one JSON object).

Exit codes: 0 written (or described); 2 a missing, corrupt or incompatible checkpoint or file, an
unknown extension, an output path that is a directory, lies in a missing directory or cannot be
written, an exported file to convert to anything but ``.onnx``, or ``onnx`` / ``onnxruntime``
not installed (one line on stderr, nothing written); 1 the check failed (or onnxruntime could
not run the graph it wrote).
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import importlib.metadata
import json
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import numpy as np

from quadjax import __version__, checkpoint, provenance
from quadjax.deploy import contract as contract_lib
from quadjax.deploy import onnx_policy
from quadjax.deploy.load import (
    POLICY_SUFFIXES,
    LoadError,
    PolicyBundle,
    load,
    policy_from_checkpoint,
)
from quadjax.deploy.numpy_policy import NumpyPolicy, PolicyFileError

CHECK_TOLERANCE = 1e-5
"""Largest allowed |exported action − JAX action| on the self-check observations."""


def check_observations(policy: NumpyPolicy, n: int = 256) -> np.ndarray:
    """``[n, obs_dim]`` float32 observations drawn around the normalizer's statistics (mean ± 3
    std, so the clipping and the tanh saturation are exercised too); seeded, the same every call."""
    rng = np.random.default_rng(0)
    std = np.sqrt(policy.obs_var + policy.norm_eps)
    noise = rng.standard_normal((n, policy.obs_dim))
    return (policy.obs_mean + 3.0 * std * noise).astype(np.float32)


def jax_actions(path: Path | str, obs: np.ndarray, seed_index: int = 0) -> np.ndarray:
    """``[n, action_dim]`` actions of the checkpoint's JAX policy on ``obs [n, obs_dim]``, its
    matmuls in full float32: a GPU's default precision (TF32 on H100/H200) is ~1e-4 off the
    float32 arithmetic every exported file runs, more than ``CHECK_TOLERANCE``."""
    _, jax_policy, _ = checkpoint.load_policy(path, seed_index)
    with jax.default_matmul_precision("highest"):
        return np.asarray(jax_policy(obs))


def max_action_gap(
    policy: NumpyPolicy, path: Path | str, seed_index: int = 0, n: int = 256
) -> float:
    """Largest |numpy − JAX| action over ``check_observations(policy, n)``."""
    obs = check_observations(policy, n)
    return float(np.max(np.abs(policy(obs) - jax_actions(path, obs, seed_index))))


def output_problem(out: str) -> str | None:
    """Why ``out`` cannot take the exported file (checked before anything is read), or None."""
    path = Path(out)
    if out.endswith(("/", "\\")) or path.is_dir():
        return f"{out} names a directory; name the file to write, e.g. {path / 'policy.npz'}"
    if path.suffix not in POLICY_SUFFIXES:
        return (f"unknown output format {path.suffix or '(no extension)'!r} of {out}; "
                f"name a {' or '.join(POLICY_SUFFIXES)} file")  # fmt: skip
    if not path.parent.is_dir():
        return f"directory {path.parent} does not exist; create it first or choose another OUT"
    return None


def export_provenance(bundle: PolicyBundle, onnx: bool) -> dict[str, Any]:
    """``{"training": the run's provenance.json or None, "export": versions, lock, date}``."""
    run_file = Path(bundle.source).parent.parent / "provenance.json"
    try:
        training = json.loads(run_file.read_text())
    except (OSError, ValueError):
        training = None
    return {"training": training, "export": export_record(onnx)}


def export_record(onnx: bool) -> dict[str, Any]:
    """This export's provenance: package versions (with ``onnx`` and ``onnxruntime`` for an ONNX
    file), the lock, the date."""
    record = provenance.record()
    record["versions"]["quadjax"] = __version__
    for name in ("onnx", "onnxruntime") if onnx else ():
        try:
            record["versions"][name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            record["versions"][name] = None
    record["date"] = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
    return record


def write_onnx(policy: NumpyPolicy, out: Path, obs: np.ndarray, want: np.ndarray) -> float:
    """Write ``policy`` with its contract to ``out`` and return the largest |onnxruntime − want|
    action on ``obs``, run from the file itself; ``out`` is only written (atomically, by rename)
    when that gap is within ``CHECK_TOLERANCE``."""
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    try:
        onnx_policy.save(policy, tmp, contract_lib.contract(policy))
        gap = float(np.max(np.abs(onnx_policy.OnnxPolicy(tmp)(obs) - want)))
        if gap <= CHECK_TOLERANCE:
            os.replace(tmp, out)
        return gap
    finally:
        tmp.unlink(missing_ok=True)


# -------------------------------------------------------------------------------- DESCRIBE


def read_contract(path: Path | str) -> dict[str, Any]:
    """``{"file", "format", **contract}`` of an exported ``.npz`` or ``.onnx`` (``format`` also
    names the ONNX opset and IR version); ``LoadError`` (one line) otherwise."""
    path = Path(path)
    if path.suffix not in POLICY_SUFFIXES:
        raise LoadError(f"{path}: unknown policy file extension {path.suffix or '(none)'!r}; "
                        f"--describe reads {' or '.join(POLICY_SUFFIXES)} files")  # fmt: skip
    try:
        if path.suffix == ".onnx":
            model = onnx_policy.read_model(path)
            found = onnx_policy.model_metadata(model)
            opset = next(o.version for o in model.opset_import if o.domain in ("", "ai.onnx"))
            kind = (f"ONNX, opset {opset}, IR version {model.ir_version}, produced by "
                    f"{model.producer_name} {model.producer_version}")  # fmt: skip
        else:
            policy = NumpyPolicy.load(path)
            kind = "numpy .npz (quadjax.deploy.numpy_policy)"
            found = contract_lib.contract(policy)
    except (PolicyFileError, onnx_policy.OnnxUnavailableError) as err:
        raise LoadError(str(err)) from None
    except (KeyError, TypeError, ValueError) as err:
        raise LoadError(f"{path} holds no quadjax deployment contract ({err!r})") from None
    if "contract" not in found:
        raise LoadError(f"{path} holds no quadjax deployment contract in its metadata")
    return {"file": str(path), "format": kind, **found}


def describe_main(path: str, as_json: bool) -> int:
    """``--describe``: print the contract of ``path``; the exit code."""
    try:
        found = read_contract(path)
    except LoadError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    try:
        text = json.dumps(found, indent=2) if as_json else contract_lib.describe(found)
    except (KeyError, TypeError, ValueError) as err:
        print(f"error: {path}: malformed deployment contract ({err!r})", file=sys.stderr)
        return 2
    print(text if as_json else f"{found['file']}: {found['format']}\n{text}")
    return 0


# ------------------------------------------------------------------------------------- CLI


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2 (as argparse, without the usage dump)
        self.exit(2, f"error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="python -m quadjax.export", description=__doc__.split("\n\n")[0])
    p.add_argument(
        "checkpoint",
        nargs="?",
        help="run dir, checkpoint step dir, or an exported .npz to convert to .onnx",
    )
    p.add_argument("out", nargs="?", help="output file: .npz (numpy) or .onnx (ONNX)")
    p.add_argument("--seed-index", type=int, default=0, help="agent of a --num-seeds run")
    p.add_argument("--describe", metavar="FILE",
                   help="print the contract of an exported .npz or .onnx, then exit")  # fmt: skip
    p.add_argument("--json", action="store_true", help="with --describe: as JSON")
    return p


def main(argv: list[str] | None = None) -> int:
    """CLI entry point; returns the process exit code."""
    args = build_parser().parse_args(argv)
    usage = None
    if args.describe is not None and args.checkpoint is not None:
        usage = "--describe FILE takes no CHECKPOINT or OUT"
    elif args.describe is None and args.out is None:
        usage = "give CHECKPOINT and OUT (or --describe FILE)"
    if usage:
        print(f"error: {usage}", file=sys.stderr)
        return 2
    if args.describe is not None:
        return describe_main(args.describe, args.json)
    out = Path(args.out)
    problem = output_problem(args.out)
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    if Path(args.checkpoint).suffix in POLICY_SUFFIXES:
        return convert_main(Path(args.checkpoint), out, args.seed_index)
    onnx = out.suffix == ".onnx"
    try:
        if onnx:  # before the checkpoint is read
            _require_onnx()
        bundle = policy_from_checkpoint(args.checkpoint, args.seed_index)
    except (LoadError, onnx_policy.OnnxUnavailableError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    meta = {**bundle.policy.metadata, "provenance": export_provenance(bundle, onnx)}
    policy = dataclasses.replace(bundle.policy, metadata=meta)
    obs = check_observations(policy)
    want = jax_actions(bundle.source, obs, args.seed_index)
    gap = float(np.max(np.abs(policy(obs) - want)))
    if onnx and gap <= CHECK_TOLERANCE:
        return _write_checked(policy, out, lambda: write_onnx(policy, out, obs, want),
                              "onnxruntime", "JAX")  # fmt: skip
    return _write_checked(policy, out, lambda: _save_within(policy, out, gap), "numpy", "JAX")


def _require_onnx() -> None:
    """``OnnxUnavailableError`` unless both ``onnx`` (to build) and ``onnxruntime`` (to check the
    written graph) import."""
    onnx_policy.require("onnx", "ONNX export")
    onnx_policy.require("onnxruntime", "ONNX export")


def _save_within(policy: NumpyPolicy, out: Path, gap: float) -> float:
    """Save ``policy`` as ``out`` (``.npz``) if ``gap`` is within ``CHECK_TOLERANCE``; ``gap``."""
    if gap <= CHECK_TOLERANCE:
        policy.save(out)
    return gap


def _write_checked(
    policy: NumpyPolicy, out: Path, write: Callable[[], float], what: str, against: str
) -> int:
    """Run ``write()`` (it writes ``out`` only within ``CHECK_TOLERANCE`` and returns the largest
    |``what`` − ``against``| action), report the file or why not; the exit code."""
    try:
        gap = write()
    except OSError as err:
        print(f"error: cannot write {out} ({err.strerror})", file=sys.stderr)
        return 2
    except PolicyFileError as err:  # onnxruntime could not run the graph just written
        print(f"error: {err}; {out} not written", file=sys.stderr)
        return 1
    if not gap <= CHECK_TOLERANCE:
        print(f"error: {what} and {against} actions differ by {gap:.2e} > "
              f"{CHECK_TOLERANCE:g}; {out} not written", file=sys.stderr)  # fmt: skip
        return 1
    layers = " -> ".join(str(w.shape[0]) for w in policy.kernels)
    kind = f"ONNX opset {onnx_policy.OPSET}" if out.suffix == ".onnx" else "numpy"
    print(f"wrote {out} ({kind}; {layers} -> {policy.action_dim}, {policy.activation}; "
          f"max |{what} - {against}| action {gap:.1e})")  # fmt: skip
    return 0


def convert_main(source: Path, out: Path, seed_index: int) -> int:
    """``POLICY.npz OUT.onnx``: the exported policy as one ONNX graph; the exit code."""
    problem = None
    if source.suffix == ".onnx":
        problem = (f"{source} is an ONNX file already; export from the run's checkpoint, or "
                   f"convert its .npz")  # fmt: skip
    elif out.suffix != ".onnx":
        problem = f"{source} is an exported .npz already; name an .onnx OUT to convert it"
    elif seed_index != 0:
        problem = "--seed-index picks an agent of a run's checkpoint, not of an exported .npz"
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    try:
        _require_onnx()
        bundle = load(source)
        contract_lib.contract(bundle.policy)
    except (LoadError, onnx_policy.OnnxUnavailableError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except (KeyError, TypeError) as err:
        print(f"error: {source} holds no quadjax deployment contract ({err!r})", file=sys.stderr)
        return 2
    before = bundle.policy.metadata.get("provenance") or {}
    record = {**export_record(onnx=True), "converted_from": str(source)}
    meta = {**bundle.policy.metadata,
            "provenance": {"training": before.get("training"), "export": record}}  # fmt: skip
    policy = dataclasses.replace(bundle.policy, metadata=meta)
    obs = check_observations(policy)
    return _write_checked(policy, out, lambda: write_onnx(policy, out, obs, bundle.policy(obs)),
                          "onnxruntime", "numpy")  # fmt: skip


if __name__ == "__main__":
    sys.exit(main())
