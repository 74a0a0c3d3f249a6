"""The deployment contract of an exported policy: what a robot stack needs besides the weights.

``contract(policy)`` assembles it from a ``NumpyPolicy``'s metadata (what ``quadjax.deploy.load``
stores: the run's config, observation layout, joint names, action mapping, provenance) and the
code's observation tables (units, sources). ONNX exports carry it in ``metadata_props``, one key
per section with a JSON value; for a ``.npz`` it is rebuilt from ``metadata_json``. Sections:

===============  =================================================================================
key              value
===============  =================================================================================
contract         version of this layout (``CONTRACT_VERSION``)
policy           input / output names, dtype, layer sizes, activation, normalizer eps and clip
observation      size, fields in order (name, ``[start, stop)``, size, units, source), extras,
                 joint order
action           size, range [−1, 1], mode, scale, the target formula, home and joint ranges (rad),
                 joint order
control          ``ctrl_dt_s`` (the control period), ``rate_hz``, ``sim_dt_s``, ``n_substeps``
run              task, iteration, env steps, seed index, the checkpoint it came from
config           the run's full ``RunConfig`` (``quadjax.config.to_dict``)
provenance       ``training`` (the run's ``provenance.json``) and ``export`` (package versions, the
                 lock's hash, date) where the exporter recorded them
===============  =================================================================================

``describe(contract)`` renders it as text (``python -m quadjax.export --describe FILE``).
"""

from __future__ import annotations

import json
from typing import Any

from quadjax.deploy.numpy_policy import NumpyPolicy

CONTRACT_VERSION = 1
"""Version of the contract's layout; bumped on any incompatible change."""
SECTIONS = ("contract", "policy", "observation", "action", "control", "run", "config",
            "provenance")  # fmt: skip
"""The contract's keys, in the order ``describe`` prints them."""

_TARGETS = {
    "residual": "target_rad = clip(home_rad + {scale:g} * action, low_rad, high_rad)",
    "paper": "target_rad = clip(pi * action, low_rad, high_rad)",
}


def _field_tables() -> dict[str, tuple[str, str]]:
    """Observation field name → (units, source), from ``quadjax.env.obs`` (imported here: it
    brings JAX, which ``describe`` of an ONNX file does not need)."""
    from quadjax.env import obs as obs_lib

    return {f.name: (f.units, f.source) for f in (*obs_lib.OBS_LAYOUT, *obs_lib.EXTRA_LAYOUT,
                                                      obs_lib.COMMAND_FIELD)}  # fmt: skip


def contract(policy: NumpyPolicy, input_name: str = "obs", output_name: str = "action") -> dict:
    """The contract of ``policy`` (its ``metadata`` as ``quadjax.deploy.load`` builds it).

    ``KeyError`` / ``TypeError`` if the metadata lacks the config, layout or action mapping.
    """
    meta = policy.metadata
    config = meta["config"]
    env = config["env"]
    mapping = meta["action_mapping"]
    joints = list(meta["joint_names"])
    tables = _field_tables()
    fields, start = [], 0
    for name, size in meta["obs_layout"]:
        units, source = tables.get(name, (None, None))
        fields.append({"name": name, "slice": [start, start + size], "size": size,
                       "units": units, "source": source})  # fmt: skip
        start += size
    extras = list(env.get("obs_extras", ()))
    ctrl_dt, sim_dt = float(mapping["ctrl_dt"]), float(mapping["sim_dt"])
    return {
        "contract": CONTRACT_VERSION,
        "policy": {
            "input": {"name": input_name, "dtype": "float32", "shape": ["batch", policy.obs_dim]},
            "output": {
                "name": output_name,
                "dtype": "float32",
                "shape": ["batch", policy.action_dim],
            },
            "layers": [policy.obs_dim, *(int(w.shape[1]) for w in policy.kernels)],
            "activation": policy.activation,
            "normalizer": {
                "eps": policy.norm_eps,
                "clip": policy.norm_clip,
                "formula": "clip((obs - mean) / sqrt(var + eps), -clip, clip)",
            },
            "action_clip": [-1.0, 1.0],
        },
        "observation": {
            "size": start,
            "dtype": "float32",
            "fields": fields,
            "extras": extras,
            "joint_order": joints,
        },
        "action": {
            "size": policy.action_dim,
            "range": [-1.0, 1.0],
            "mode": mapping["mode"],
            "scale": mapping["scale"],
            "targets": _TARGETS.get(mapping["mode"], "").format(scale=mapping["scale"]),
            "units": "rad (joint position targets of position servos)",
            "home_rad": mapping["home_ctrl"],
            "joint_ranges_rad": mapping["joint_ranges"],
            "joint_order": joints,
        },
        "control": {
            "ctrl_dt_s": ctrl_dt,
            "rate_hz": 1.0 / ctrl_dt,
            "sim_dt_s": sim_dt,
            "n_substeps": round(ctrl_dt / sim_dt),
        },
        "run": {
            "task": config.get("task"),
            "iteration": meta.get("iteration"),
            "env_steps": meta.get("env_steps"),
            "seed_index": meta.get("seed_index"),
            "source": meta.get("source"),
        },
        "config": config,
        "provenance": meta.get("provenance"),
    }


# -------------------------------------------------------------------------------- DESCRIBE


def _flatten(tree: Any, prefix: str = "") -> list[tuple[str, Any]]:
    if isinstance(tree, dict):
        return [kv for k, v in tree.items() for kv in _flatten(v, f"{prefix}{k}.")]
    return [(prefix[:-1], tree)]


def describe(c: dict[str, Any]) -> str:
    """The contract as text: policy, run, control, observation and action tables, provenance and
    the run's config (one ``key = value`` line per field)."""
    pol, obs, act, ctl, run = (c.get(k) or {} for k in ("policy", "observation", "action",
                                                         "control", "run"))  # fmt: skip
    lines = [f"contract version {c.get('contract')}"]
    if pol:
        norm = pol.get("normalizer", {})
        lines.append(
            f"policy: {pol['input']['name']} float32 [batch, {obs.get('size')}] "
            f"-> {pol['output']['name']} float32 [batch, {act.get('size')}] in [-1, 1]"
        )
        lines.append(f"  network {' -> '.join(map(str, pol.get('layers', [])))}, "
                     f"{pol.get('activation')} hidden layers, linear output, clipped")  # fmt: skip
        lines.append(f"  normalizer {norm.get('formula')}, eps {norm.get('eps'):g}, "
                     f"clip {norm.get('clip'):g}; mean and var are in the file")  # fmt: skip
    if run:
        steps = run.get("env_steps")
        lines.append(f"run: task {run.get('task')}, iteration {run.get('iteration')}, "
                     f"{'?' if steps is None else f'{steps:,}'} env steps per seed, seed index "
                     f"{run.get('seed_index')}, from {run.get('source')}")  # fmt: skip
    if ctl:
        lines.append(f"control: one action every {ctl['ctrl_dt_s']:g} s ({ctl['rate_hz']:g} Hz); "
                     f"physics {ctl['n_substeps']} x {ctl['sim_dt_s']:g} s per action")  # fmt: skip
    if obs:
        extras = ", ".join(obs.get("extras") or []) or "none"
        lines.append(f"observation: float32 [{obs['size']}], raw (the policy normalizes); "
                     f"extras: {extras}")  # fmt: skip
        fields = obs.get("fields", [])
        w = max([14, *(len(f["name"]) for f in fields)])
        lines.append(f"  {'slice':>7}  {'field':<{w}} {'units':<6} source")
        for f in fields:
            span, units = f"{f['slice'][0]}:{f['slice'][1]}", f["units"] or "?"
            lines.append(f"  {span:>7}  {f['name']:<{w}} {units:<6} {f['source'] or ''}")
        lines.append(f"  joint order: {', '.join(obs.get('joint_order', []))}")
    if act:
        lines.append(f"action: float32 [{act['size']}] in [-1, 1], mode {act['mode']}: "
                     f"{act['targets']}")  # fmt: skip
        lines.append(f"  {'#':>2}  {'joint':<6} {'home_rad':>9} {'low_rad':>9} {'high_rad':>9}")
        rows = zip(act["joint_order"], act["home_rad"], act["joint_ranges_rad"], strict=True)
        for i, (name, home, (low, high)) in enumerate(rows):
            lines.append(f"  {i:>2}  {name:<6} {home:>+9.4f} {low:>+9.4f} {high:>+9.4f}")
    prov = c.get("provenance") or {}
    for part in ("training", "export"):
        record = prov.get(part)
        if record:
            versions = record.get("versions", {})
            lock = record.get("lock") or {}
            when = f" on {record['date']}" if record.get("date") else ""
            pkgs = ", ".join(f"{k} {v}" for k, v in versions.items() if v)
            lines.append(f"provenance ({part}{when}): {pkgs}; lock {lock.get('file')} "
                         f"sha256 {str(lock.get('sha256'))[:12]}")  # fmt: skip
    if not prov:
        lines.append("provenance: not recorded")
    config = c.get("config") or {}
    lines.append(f"config ({len(_flatten(config))} fields):")
    lines.extend(f"  {k} = {json.dumps(v)}" for k, v in _flatten(config))
    return "\n".join(lines)
