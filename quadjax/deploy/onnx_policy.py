"""The deterministic policy as one ONNX graph, and an onnxruntime runner for it.

``build_model`` turns a ``NumpyPolicy`` into a graph from the raw observation to the action, the
same computation in float32 (``OPSET``, built with ``onnx.helper``)::

    obs [batch, obs_dim] → Sub(mean) → Div(std) → Clip(±norm_clip)          the normalizer
      → (MatMul → Add → activation) per hidden layer → MatMul → Add          the actor MLP
      → Clip(−1, 1) → action [batch, action_dim]

with ``std = sqrt(var + eps)`` precomputed in float32 exactly as ``NumpyPolicy.normalize`` does.
The batch dimension is symbolic (``batch``), so one observation is ``obs[None]``. The deployment
contract (``quadjax.deploy.contract``) rides in the model's ``metadata_props``: one key per section,
each value JSON.

Neither ``onnx`` nor ``onnxruntime`` is imported until a function here needs it, and this module
imports no JAX; without the packages those functions raise ``OnnxUnavailableError`` with one line
saying what to install (``pip install 'quadjax[onnx]'``).
"""

from __future__ import annotations

import importlib
import json
from pathlib import Path
from typing import Any

import numpy as np

from quadjax.deploy.numpy_policy import NumpyPolicy, PolicyFileError

OPSET = 17
"""ONNX operator set of the exported graph (default domain); onnxruntime ≥ 1.13 runs it."""
INPUT_NAME = "obs"
"""The graph input: ``float32 [batch, obs_dim]`` raw observations."""
OUTPUT_NAME = "action"
"""The graph output: ``float32 [batch, action_dim]`` actions in [−1, 1]."""
BATCH = "batch"
"""Name of the symbolic batch dimension of input and output."""

_ACTIVATION_OPS = {"tanh": ("Tanh", {}), "relu": ("Relu", {}), "elu": ("Elu", {"alpha": 1.0})}


class OnnxUnavailableError(ImportError):
    """``onnx`` or ``onnxruntime`` is not installed; the message says what to install."""


def require(module: str, purpose: str) -> Any:
    """Import ``module`` (``onnx`` or ``onnxruntime``) or raise ``OnnxUnavailableError``."""
    try:
        return importlib.import_module(module)
    except ImportError:
        raise OnnxUnavailableError(
            f"{purpose} needs the {module} package, which is not installed: "
            "pip install 'quadjax[onnx]' (or make setup, whose lock has it)"
        ) from None


# ------------------------------------------------------------------------------------ BUILD


def build_model(policy: NumpyPolicy, metadata: dict[str, Any] | None = None) -> Any:
    """The ``onnx.ModelProto`` of ``policy``; ``metadata`` (JSON-able values, e.g. the contract's
    sections) goes into ``metadata_props``, each value JSON-encoded. Checked by
    ``onnx.checker.check_model`` with full shape inference."""
    onnx = require("onnx", "ONNX export")
    helper, tensor = onnx.helper, onnx.TensorProto
    f32 = np.float32
    std = np.sqrt(policy.obs_var + f32(policy.norm_eps)).astype(f32)
    clip = policy.norm_clip
    consts = {
        "obs_mean": policy.obs_mean.astype(f32),
        "obs_std": std,
        "norm_low": np.asarray(-clip, f32),
        "norm_high": np.asarray(clip, f32),
        "action_low": np.asarray(-1.0, f32),
        "action_high": np.asarray(1.0, f32),
    }
    nodes = [
        helper.make_node("Sub", [INPUT_NAME, "obs_mean"], ["obs_centered"], name="normalize_sub"),
        helper.make_node("Div", ["obs_centered", "obs_std"], ["obs_scaled"], name="normalize_div"),
        helper.make_node(
            "Clip", ["obs_scaled", "norm_low", "norm_high"], ["h0"], name="normalize_clip"
        ),
    ]
    op, attrs = _ACTIVATION_OPS[policy.activation]
    last = len(policy.kernels) - 1
    x = "h0"
    for i, (w, b) in enumerate(zip(policy.kernels, policy.biases, strict=True)):
        consts[f"kernel_{i}"], consts[f"bias_{i}"] = w.astype(f32), b.astype(f32)
        nodes.append(helper.make_node("MatMul", [x, f"kernel_{i}"], [f"matmul_{i}"],
                                      name=f"dense_{i}_matmul"))  # fmt: skip
        out = "action_mean" if i == last else f"linear_{i}"
        nodes.append(helper.make_node("Add", [f"matmul_{i}", f"bias_{i}"], [out],
                                      name=f"dense_{i}_add"))  # fmt: skip
        if i < last:
            x = f"h{i + 1}"
            nodes.append(helper.make_node(op, [out], [x], name=f"dense_{i}_{policy.activation}",
                                          **attrs))  # fmt: skip
    nodes.append(helper.make_node("Clip", ["action_mean", "action_low", "action_high"],
                                  [OUTPUT_NAME], name="action_clip"))  # fmt: skip
    initializers = [onnx.numpy_helper.from_array(v, name) for name, v in consts.items()]
    graph = helper.make_graph(
        nodes,
        "quadjax_policy",
        [helper.make_tensor_value_info(INPUT_NAME, tensor.FLOAT, [BATCH, policy.obs_dim])],
        [helper.make_tensor_value_info(OUTPUT_NAME, tensor.FLOAT, [BATCH, policy.action_dim])],
        initializer=initializers,
        doc_string="raw observation -> normalizer -> actor MLP -> clip(-1, 1)",
    )
    opset = helper.make_opsetid("", OPSET)
    model = helper.make_model(
        graph,
        opset_imports=[opset],
        ir_version=helper.find_min_ir_version_for([opset]),  # what older runtimes accept too
        producer_name="quadjax",
        producer_version=_quadjax_version(),
        doc_string="quadjax deterministic Spot policy; its contract is in metadata_props",
    )
    helper.set_model_props(model, {k: json.dumps(v) for k, v in (metadata or {}).items()})
    onnx.checker.check_model(model, full_check=True)
    return model


def _quadjax_version() -> str:
    from quadjax import __version__

    return __version__


def save(policy: NumpyPolicy, path: Path | str, metadata: dict[str, Any] | None = None) -> None:
    """Write ``build_model(policy, metadata)`` to ``path`` (one self-contained ``.onnx`` file)."""
    onnx = require("onnx", "ONNX export")
    onnx.save_model(build_model(policy, metadata), str(path))


# ------------------------------------------------------------------------------------- READ


def read_model(path: Path | str) -> Any:
    """The checked ``onnx.ModelProto`` at ``path``; ``PolicyFileError`` (one line) when the file is
    missing, not ONNX, or not a policy graph (one float32 ``[batch, n]`` input and output)."""
    onnx = require("onnx", "Reading an ONNX policy")
    from google.protobuf.message import DecodeError

    path = Path(path)
    try:
        model = onnx.load_model(str(path))
        onnx.checker.check_model(model)
    except FileNotFoundError:
        raise PolicyFileError(f"no such policy file: {path}") from None
    except (OSError, DecodeError, ValueError, onnx.checker.ValidationError) as err:
        reason = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise PolicyFileError(f"{path} is not an ONNX model ({reason})") from None
    graph = model.graph
    if len(graph.input) != 1 or len(graph.output) != 1:
        raise PolicyFileError(f"{path}: a policy graph has one input and one output, this one "
                              f"{len(graph.input)} and {len(graph.output)}")  # fmt: skip
    for value in (graph.input[0], graph.output[0]):
        _feature_size(value, path)
    return model


def _feature_size(value: Any, path: Path) -> int:
    """``n`` of a ``float32 [batch, n]`` graph input or output; else ``PolicyFileError``."""
    kind = value.type.tensor_type
    dims = [d.dim_value if d.HasField("dim_value") else None for d in kind.shape.dim]
    if kind.elem_type != 1 or len(dims) != 2 or dims[1] is None:  # 1: TensorProto.FLOAT
        raise PolicyFileError(f"{path}: {value.name!r} is not a float32 [batch, n] tensor")
    return int(dims[1])


def model_metadata(model: Any) -> dict[str, Any]:
    """``metadata_props`` as a dict, JSON values decoded (a value that is not JSON stays text)."""
    out: dict[str, Any] = {}
    for prop in model.metadata_props:
        try:
            out[prop.key] = json.loads(prop.value)
        except ValueError:
            out[prop.key] = prop.value
    return out


class OnnxPolicy:
    """An exported ``.onnx`` policy run by onnxruntime on the CPU: ``policy(obs) -> action``.

    Attributes:
      path: the file it was read from.
      obs_dim, action_dim: the graph's input and output sizes.
      metadata: its ``metadata_props``, JSON-decoded (the contract's sections).
      opset: the default-domain operator set it declares.
    """

    def __init__(self, path: Path | str, threads: int = 1):
        """Read and check ``path`` (``read_model``) and open an onnxruntime session with
        ``threads`` intra-op threads (1: deterministic, and leaves the other cores free)."""
        ort = require("onnxruntime", "Running an ONNX policy")
        model = read_model(path)
        self.path = str(path)
        self.obs_dim = _feature_size(model.graph.input[0], Path(path))
        self.action_dim = _feature_size(model.graph.output[0], Path(path))
        self.metadata = model_metadata(model)
        self.opset = next((o.version for o in model.opset_import if o.domain in ("", "ai.onnx")),
                          None)  # fmt: skip
        self._input, self._output = model.graph.input[0].name, model.graph.output[0].name
        options = ort.SessionOptions()
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
        options.log_severity_level = 3  # errors only: stderr stays one line on bad input
        try:
            self._session = ort.InferenceSession(
                model.SerializeToString(), options, providers=["CPUExecutionProvider"]
            )
        except Exception as err:  # onnxruntime raises its own exception types
            reason = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            raise PolicyFileError(f"onnxruntime cannot run {path}: {reason}") from None

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """``[..., obs_dim]`` raw observation → ``[..., action_dim]`` float32 action in [−1, 1]."""
        obs = np.asarray(obs, np.float32)
        if obs.shape[-1:] != (self.obs_dim,):
            raise ValueError(f"expected observations [..., {self.obs_dim}], got {obs.shape}")
        batch = np.ascontiguousarray(obs.reshape(-1, self.obs_dim))
        (action,) = self._session.run([self._output], {self._input: batch})
        return action.reshape(*obs.shape[:-1], self.action_dim)
