"""Run config: presets, JSON round-trip, the generated CLI."""

import dataclasses
import json
from pathlib import Path

import pytest

from quadjax import config as cfg
from quadjax.ppo.config import PPOConfig
from quadjax.presets import PRESETS, preset


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_presets_validate_and_round_trip_json(name, tmp_path):
    config = preset(name)
    config.validate()
    cfg.save_json(config, tmp_path / "c.json")
    assert cfg.load_json(tmp_path / "c.json") == config


def test_paper_preset_is_the_papers_protocol():
    p = preset("paper").ppo
    assert (p.num_envs, p.total_steps, p.minibatch_size, p.optimizer) == (25, 1_000_000, 64, "adam")
    assert (p.learning_rate, p.gamma, p.gae_lambda, p.clip_eps, p.entropy_coef) == (
        3e-4, 0.985, 0.95, 0.2, 0.01)  # fmt: skip
    assert p.actor_hidden == (200, 100) and p.critic_hidden == (200, 100)
    g = preset("gpu").ppo
    assert (g.num_envs, g.unroll_length, g.num_minibatches, g.num_epochs) == (4096, 20, 32, 4)
    c, j = preset("cpu").ppo, preset("joystick").ppo  # the gpu shape at 256 envs; 64 × 64
    assert (c.num_envs, c.unroll_length, c.num_minibatches, c.max_grad_norm) == (256, 20, 32, 1.0)
    assert (j.num_envs, j.unroll_length, j.num_minibatches, j.max_grad_norm) == (64, 64, 4, None)
    # σ's bound falls to 0.1 in cpu, joystick, gpu and joystick-gpu (docs/gait.md "Exploration
    # noise" and "The gpu preset", docs/joystick.md).
    jg = preset("joystick-gpu").ppo
    assert (c.std_max, c.std_max_final, j.std_max_final, g.std_max_final) == (0.4, 0.1, 0.1, 0.1)
    assert (jg.num_envs, jg.std_max_final, jg.total_steps) == (4096, 0.1, 49_152_000)
    # the learning rate falls to 0 only in joystick-gpu (docs/joystick.md "The linear learning-rate
    # schedule"); the paper's and every other preset's stays constant.
    assert jg.lr_schedule == "linear" and p.lr_schedule == c.lr_schedule == "constant"
    assert j.lr_schedule == g.lr_schedule == "constant"
    assert j.total_steps == 2_519_040


def test_gpu_ablation_variants_resolve_over_the_cpu_preset():
    """Each tools/margin_variants/*.json (the GPU run's margins ablation) is a valid --config over
    the cpu preset, and sets what it says."""
    variants = sorted((Path(__file__).parents[1] / "tools" / "margin_variants").glob("*.json"))
    resolved = {}
    for path in variants:
        c = cfg.resolve(cfg.parse_args(["--preset", "cpu", "--config", str(path)]))
        env = json.loads(path.read_text())["env"]
        assert c.env.action_latency_max == env["action_latency_max"], path.name
        assert c.env.randomize.motor_strength_range == tuple(
            env["randomize"]["motor_strength_range"]), path.name  # fmt: skip
        resolved[path.stem] = c
    assert {"margins", "walker", "margins_payload_half"} <= set(resolved)
    assert resolved["margins_payload_half"].env.randomize.payload_share == 0.5
    assert resolved["margins"].env.randomize.payload_share == 1.0


def test_flags_override_preset_and_file(tmp_path):
    (tmp_path / "c.json").write_text(json.dumps({"ppo": {"num_epochs": 3, "gamma": 0.9}}))
    inv = cfg.parse_args(["--preset", "paper", "--config", str(tmp_path / "c.json"),
                          "--gamma", "0.99", "--actor-hidden", "64", "32", "--max-grad-norm",
                          "none", "--optimizer", "sgd", "--no-normalize-observations",
                          "--env.randomize.enabled", "--env.reward.cog-weight", "0.5",
                          "--seed", "3", "--num-seeds", "2"])  # fmt: skip
    c = cfg.resolve(inv)
    assert c.ppo.num_epochs == 3 and c.ppo.gamma == 0.99 and c.ppo.actor_hidden == (64, 32)
    assert c.ppo.max_grad_norm is None and c.ppo.optimizer == "sgd"
    assert not c.ppo.normalize_observations and c.env.randomize.enabled
    assert c.env.reward.cog_weight == 0.5 and c.loop.seed == 3 and c.loop.num_seeds == 2
    assert c.ppo.num_envs == 25  # untouched preset value


def test_help_comes_from_field_docstrings():
    text = cfg.build_parser().format_help()
    for leaf in cfg.leaves():
        assert "--" + ".".join(leaf.path).replace("_", "-") in text
    assert cfg.field_docs(PPOConfig)["minibatch_size"].startswith("Transitions per gradient step")
    assert "Transitions per gradient step" in text
    assert all(cfg.field_docs(PPOConfig).get(f.name) for f in dataclasses.fields(PPOConfig))


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["--preset", "nope"], "unknown preset"),
        (["--minibatch-size", "7"], "does not divide"),
        (["--optimizer", "rmsprop"], "not one of"),
        (["--num-envs", "many"], "cannot read"),
        (["--num-seeds", "0"], "num_seeds"),
    ],
)
def test_invalid_values_raise_config_error(argv, match):
    with pytest.raises(cfg.ConfigError, match=match):
        cfg.resolve(cfg.parse_args(argv))


def test_unknown_json_field_is_rejected():
    with pytest.raises(cfg.ConfigError, match="unknown field"):
        cfg.from_dict({"ppo": {"learning_rat": 1.0}})
