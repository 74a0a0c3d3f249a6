"""Write the five experiment notebooks (outputs empty): ``python experiments/build_notebooks.py``.

The notebooks are generated so that their code stays in one reviewed place; edit this file, rerun
it, then ``ruff format experiments``. Each notebook has a papermill ``parameters`` cell (``scale``,
``results_dir``), imports only quadjax (plus numpy / matplotlib / IPython display), and reads the
result files of ``python -m quadjax.experiments`` (docs/paper.md).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import nbformat

HERE = Path(__file__).resolve().parent

PARAMETERS = """\
scale = "full"  # "full": the committed results; "tiny": CPU-sized, run here if results_dir is ""
results_dir = ""  # a directory written by `python -m quadjax.experiments` ("" = default)
"""

SETUP = """\
import matplotlib.pyplot as plt
import numpy as np
from IPython.display import Markdown, display

from quadjax.experiments import notebook as nb

results = nb.results_dir(scale, results_dir)
data = nb.load(results, "{file}")
display(Markdown(nb.describe(data)))
"""

NOTEBOOKS: dict[str, list[tuple[str, str]]] = {}

# ------------------------------------------------------------------------------------------- 01

NOTEBOOKS["01_reward_shape"] = [
    (
        "md",
        """\
# Figure 1 — the reward's shape against CoG displacement

R = 0.72 · exp(−ΔCoG) + 0.25 · v − 0.11 · τ (Escudero-Villa et al. 2025, §2.2; ΔCoG in inches, v in
m/s, τ = Σ|τ| / Σ τ_max; docs/paper.md 3.3–3.4). Pure reward functions of `quadjax.env.reward`, the
code the MJX env and the plain-MuJoCo evaluation both call; no training.""",
    ),
    ("params", PARAMETERS),
    (
        "code",
        """\
import jax
import matplotlib.pyplot as plt
import numpy as np
from IPython.display import Markdown, display

from quadjax.env import reward
from quadjax.env.config import RewardConfig
from quadjax.experiments import notebook as nb
from quadjax.model import spot

config = RewardConfig()
weights = config.weights
index = spot.SpotIndex.from_model(spot.load_model())
limits = np.asarray(index.torque_limits, np.float32)
nominal = 0.4181  # standing whole-body COM height, m (docs/model.md)
home_tau = 0.124  # normalized torque term at the home pose (docs/env.md)
dev = np.linspace(0.0, 3.0, 301, dtype=np.float32)  # ΔCoG, inches""",
    ),
    (
        "code",
        """\
def term(penalty):
    return np.asarray(reward.cog_term(dev, penalty))


def slope(penalty):
    return np.asarray(jax.vmap(jax.grad(lambda d: reward.cog_term(d, penalty)))(dev))


w = weights["cog"]
exp_t, quad_t = w * term("exp"), w * term("quadratic")
exp_s, quad_s = w * slope("exp"), w * slope("quadratic")
printed = w * np.exp(dev)  # e^(+ΔCoG) as the copy prints it
at = [0.0, 0.25, 0.5, 1.0, 2.0]
rows = [
    [f"{d:g}", nb.fmt(float(np.interp(d, dev, exp_t))), nb.fmt(float(np.interp(d, dev, exp_s))),
     nb.fmt(float(np.interp(d, dev, quad_t))), nb.fmt(float(np.interp(d, dev, quad_s))),
     nb.fmt(float(w * np.exp(-d * reward.INCH))), nb.fmt(float(w * np.exp(d)))]
    for d in at
]
display(Markdown(nb.markdown_table(
    ["ΔCoG (in)", "0.72·e^(−Δ)", "slope /in", "0.72·(1 − Δ²)", "slope /in", "Δ in metres",
     "0.72·e^(+Δ)"], rows)))""",
    ),
    (
        "md",
        """\
Around 0.5″ the exponential term has lost 39 % of its value and falls at 0.44 per inch (the
velocity term pays 0.25 per m/s): shaving 0.5″ of CoG travel is worth about as much as 0.9 m/s of
speed. The quadratic ablation is flatter near 0 (slope 0 at Δ = 0, −0.72 /in at 0.5″) and becomes a
penalty past 1″; the exponential stays positive, so staying alive is always rewarded. With ΔCoG in
metres the term is a nearly constant 0.72 bonus (column 6), and e^(+Δ) rewards deviation.""",
    ),
    (
        "code",
        """\
def total(dev_in, velocity, cfg):
    height = nominal + dev_in * reward.INCH
    torque = np.full((len(dev_in), 12), home_tau, np.float32) * limits  # Σ|τ|/Στ_max = home_tau
    r, _ = reward.compute_reward(height, nominal, np.full(len(dev_in), velocity, np.float32),
                                 torque, limits, cfg)
    return np.asarray(r)


fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
ax = axes[0]
ax.plot(dev, exp_t, label="0.72·exp(−ΔCoG) (ours)")
ax.plot(dev, quad_t, label="0.72·(1 − ΔCoG²) (ablation)")
ax.plot(dev, printed, "--", color="grey", label="0.72·exp(+ΔCoG) (as printed)")
k = int(np.argmin(np.abs(dev - 0.5)))
ax.plot(dev, exp_t[k] + exp_s[k] * (dev - dev[k]), ":", color="C0", lw=1)
ax.axvline(0.5, color="k", lw=0.6)
ax.set(xlabel="ΔCoG (in)", ylabel="weighted CoG term", ylim=(-1.0, 1.6), title="CoG term")
ax.legend(fontsize=8)
ax = axes[1]
for v in (0.0, 0.5, 1.0, 1.6):
    ax.plot(dev, total(dev, v, config), label=f"v = {v} m/s")
ax.axvline(0.5, color="k", lw=0.6)
ax.set(xlabel="ΔCoG (in)", ylabel="R per step", title="total reward, τ at the home pose")
ax.legend(fontsize=8)
ax = axes[2]
for cw in (0.36, 0.72, 1.44):
    cfg = RewardConfig(cog_weight=cw)
    ax.plot(dev, total(dev, 0.5, cfg), label=f"cog weight {cw}")
ax.plot(dev, total(dev, 0.5, RewardConfig(torque_weight=0.0)), "--", label="no torque term")
ax.axvline(0.5, color="k", lw=0.6)
ax.set(xlabel="ΔCoG (in)", ylabel="R per step", title="weights (v = 0.5 m/s)")
ax.legend(fontsize=8)
fig.tight_layout()""",
    ),
    (
        "code",
        """\
r0, _ = reward.compute_reward(nominal, nominal, 0.0, np.zeros(12, np.float32), limits, config)
assert abs(float(r0) - 0.72) < 1e-6  # standing still, no torque: the whole CoG weight
assert abs(float(np.interp(0.5, dev, exp_t)) - 0.72 * np.exp(-0.5)) < 1e-3
assert abs(float(np.interp(0.5, dev, exp_s)) + 0.72 * np.exp(-0.5)) < 1e-3
assert abs(float(np.interp(1.0, dev, quad_t))) < 1e-3  # the quadratic term crosses 0 at 1 inch
print(f"R at ΔCoG = 0, v = 0, τ = 0: {float(r0):.3f}")""",
    ),
]

# ------------------------------------------------------------------------------------------- 02

NOTEBOOKS["02_optimizers"] = [
    (
        "md",
        """\
# Table 3 and Figure 3 — Adam (lr 3e-4) vs SGD (lr 0.01)

The `paper` preset (25 envs, 1 M steps per seed), seeds vmapped in one program per optimizer, same
seeds for both. Definitions (docs/paper.md 4.7) are printed below; ± is the 95 % t-interval over
seeds.""",
    ),
    ("params", PARAMETERS),
    ("code", SETUP.format(file="optimizers.json")),
    (
        "code",
        """\
for key in ("reward_mean", "trailing_mean", "final_level", "reward_sigma", "convergence_step"):
    print(f"{key}: {data['definitions'][key]}")
print(f"W = {data['window_iterations']} iterations")""",
    ),
    (
        "code",
        """\
t3, paper, cmp = data["table3"], data["paper"], data["comparison"]
names = [n for n in ("adam", "sgd", "adam_lr3e-3") if t3.get(n, {}).get("reward_sigma")]
rows = []
for name in names:  # adam_lr3e-3: Table 1's rate, when trained (--extra-runs adam_lr3e-3)
    t, run = t3[name], data["runs"][name]
    conv = t["convergence_step"]
    rows.append([
        run["label"], nb.fmt(t["reward_sigma"]), paper[name]["sigma"],
        f"{nb.fmt(conv['median'])} ({conv['converged']}/{run['seeds']} converged)",
        paper[name]["convergence_steps"], nb.fmt(t["final_reward"]), nb.fmt(t["reward_rise"]),
        nb.fmt(t["final_eval"].get("cog_dev_in")), nb.fmt(t["final_eval"].get("survival_rate")),
    ])
display(Markdown(nb.markdown_table(
    ["run", "σ (ours)", "σ (paper)", "convergence step (median)", "paper", "final r̄", "rise",
     "eval CoG dev (in)", "eval survival"], rows)))
reduction = nb.pct(cmp.get("sigma_reduction"), cmp.get("sigma_reduction_ci95"))
display(Markdown(
    f"1 − σ_Adam / σ_SGD = **{reduction}**"
    f" (paper: 68 %; bootstrap 95 % interval over seeds); as a variance ratio: "
    f"{nb.pct(cmp.get('variance_reduction'))}; convergence step Adam / SGD: "
    f"{nb.fmt(cmp.get('convergence_ratio'))} (paper: < 0.5)."))""",
    ),
    (
        "code",
        """\
fig, axes = plt.subplots(1, 2, figsize=(13, 4.2))
for name, color in zip(names, ("C0", "C3", "C2")[: len(names)], strict=True):
    curves = data["curves"][name]
    label = data["runs"][name]["label"]
    nb.plot_band(axes[0], curves["steps"], curves["reward_mean"], label, color)
    nb.plot_band(axes[1], curves["steps"], curves["episode_return"], label, color)
    median = t3[name]["convergence_step"]["median"]
    if median is not None:
        axes[0].axvline(median, color=color, ls="--", lw=1)
axes[0].set(xlabel="env steps per seed", ylabel="r̄ (mean reward per step)",
            title="reward; dashed: median convergence step")
axes[1].set(xlabel="env steps per seed", ylabel="episode return", title="episode return")
for ax in axes:
    ax.legend()
    ax.grid(alpha=0.3)
fig.tight_layout()""",
    ),
    (
        "code",
        """\
assert names[:2] == ["adam", "sgd"]
for name in names:
    assert len(t3[name]["reward_sigma"]["values"]) == data["runs"][name]["seeds"]
    assert len(data["curves"][name]["reward_mean"]) == data["runs"][name]["seeds"]""",
    ),
]

# ------------------------------------------------------------------------------------------- 03

NOTEBOOKS["03_training_metrics"] = [
    (
        "md",
        """\
# Table 4 and Figure 4 — the four training metrics at 200 K … 1 M steps

Adam runs of the `paper` preset. Training columns: the mean over the W iterations ending at the
milestone (`metrics.jsonl`); eval columns: deterministic plain-MuJoCo episodes from the checkpoint
at or just after the milestone, nominal physics. ± is the 95 % t-interval over seeds.""",
    ),
    ("params", PARAMETERS),
    ("code", SETUP.format(file="training_metrics.json")),
    (
        "code",
        """\
rows = []
for row in data["table4"]:
    ev = row["eval"]
    rows.append([
        nb.fmt(row["milestone"]), nb.fmt(row["reward_mean"]), nb.fmt(row["cog_dev_in"]),
        nb.fmt(ev.get("cog_dev_in")), nb.fmt(ev.get("cog_osc_in")),
        f"{ev.get('falls', '–')}/{ev.get('episodes', '–')}", nb.fmt(row["policy_loss"]),
        nb.fmt(row["kl"]),
    ])
display(Markdown(nb.markdown_table(
    ["steps", "reward r̄", "CoG dev, training (in)", "CoG dev, eval (in)", "CoG osc, eval (in)",
     "falls", "policy loss", "KL"], rows)))
claims, paper = data["claims"], data["paper"]
osc, dev = claims["cog_oscillation_reduction"], claims["cog_deviation_reduction"]
display(Markdown(
    f"CoG oscillation, first → last milestone: **{nb.pct(osc['value'], osc['ci95'])}** lower "
    f"(paper: 87.5 %); CoG deviation: {nb.pct(dev['value'], dev['ci95'])} lower (paper: 2.0″ → "
    f"0.25″). Final policy loss {nb.fmt(claims['final_policy_loss'])} (paper −6.2e-4), "
    f"final KL {nb.fmt(claims['final_kl'])} (paper 0.13)."))
torque = claims.get("torque_variance_reduction") or {}
display(Markdown(
    f"Torque variance (plain MuJoCo, per-step mean |τ|, settled), first → last milestone: "
    f"{nb.pct(torque.get('value'), torque.get('ci95'))} lower (paper: 32 %)."))""",
    ),
    (
        "code",
        """\
curves = data["curves"]["adam"]
panels = (("reward_mean", "reward per step"), ("cog_dev_in", "CoG deviation (in)"),
          ("policy_loss", "policy loss"), ("kl", "KL"))
fig, axes = plt.subplots(2, 2, figsize=(12, 7), sharex=True)
for ax, (key, title) in zip(axes.flat, panels, strict=True):
    nb.plot_band(ax, curves["steps"], curves[key], "training (seeds, 95 % band)")
    for row in data["table4"]:
        ax.axvline(row["milestone"], color="k", lw=0.4, alpha=0.5)
    ax.set_title(title)
    ax.grid(alpha=0.3)
evals = [(r["eval"]["env_steps"], r["eval"]["cog_dev_in"]) for r in data["table4"]
         if r["eval"].get("available") and r["eval"]["cog_dev_in"]["mean"] is not None]
if evals:
    x = [e[0] for e in evals]
    axes[0, 1].errorbar(x, [e[1]["mean"] for e in evals],
                        yerr=[e[1]["ci95"] or 0.0 for e in evals], fmt="o", color="C3",
                        label="plain-MuJoCo eval")
axes[0, 1].legend(fontsize=8)
for ax in axes[1]:
    ax.set_xlabel("env steps per seed")
fig.tight_layout()""",
    ),
    (
        "code",
        """\
assert [r["milestone"] for r in data["table4"]] == sorted(r["milestone"] for r in data["table4"])
assert len(data["table4"]) == 5 and data["table4"][0]["reward_mean"]["n"] >= 1""",
    ),
]

# ------------------------------------------------------------------------------------------- 04

NOTEBOOKS["04_deployment"] = [
    (
        "md",
        """\
# Deployment — the best policy in plain MuJoCo

The best seed (highest final reward level) of the paper configuration (`dr`: trained with Table 2
domain randomization) and of the same configuration trained on nominal physics (`nodr`), run in
plain MuJoCo (the C engine) through `quadjax.deploy`: the eval table (nominal physics), a CoG
trace, one frame, the transfer rate (Table 2 physics re-drawn per episode) and the robustness sweep
(friction × mass × lateral pushes).""",
    ),
    ("params", PARAMETERS),
    ("code", SETUP.format(file="deployment.json")),
    (
        "code",
        """\
columns = ("seed", "steps", "fell", "cog_dev_in", "cog_osc_in", "forward_velocity", "distance_m",
           "reward_mean")
for key in ("dr", "nodr"):
    block = data[key]
    if not block.get("available") or not block.get("eval"):
        print(f"{key}: not available {block.get('errors', '')}")
        continue
    ev = block["eval"]
    rows = [[nb.fmt(e[c]) for c in columns] for e in ev["episodes"]]
    s = ev["summary"]
    rows.append(["mean", nb.fmt(s["steps"] / s["episodes"]), f"{s['falls']}/{s['episodes']}",
                 *(nb.fmt(s[c]) for c in columns[3:])])
    display(Markdown(f"**{block['label']}**, seed {block['seed_index']}, "
                     f"{nb.fmt(ev['env_steps'])} env steps, nominal physics"))
    display(Markdown(nb.markdown_table(columns, rows)))""",
    ),
    (
        "code",
        """\
rows = []
for key in ("dr", "nodr"):
    b = data[key]
    if not b.get("available"):
        continue
    nominal = (b.get("eval") or {}).get("summary") or {}
    rnd = b["randomized"]["summary"] or {}
    cells = b["sweep"]
    rows.append([b["label"], nb.fmt(nominal.get("survival_rate")),
                 f"{nb.fmt(b['randomized']['transfer_rate'])} ({b['randomized']['episodes']} ep.)",
                 nb.fmt(rnd.get("cog_osc_in")), nb.fmt(rnd.get("forward_velocity")),
                 nb.fmt(float(np.mean([c["survival_rate"] for c in cells])) if cells else None)])
display(Markdown(nb.markdown_table(
    ["policy", "survival, nominal", "transfer rate (Table 2 physics)", "CoG osc (in), randomized",
     "velocity (m/s), randomized", "mean survival, sweep"], rows)))
print(f"paper's sim-to-real figure: {data['paper']['transfer_rate']}")
by_seed = data.get("transfer_by_seed", {})
rows = [[data["runs"][name]["label"], nb.fmt(b["transfer_rate"]), nb.fmt(b["forward_velocity"]),
         nb.fmt(b["cog_osc_in"])] for name, b in by_seed.items() if name in data["runs"]]
if rows:
    n = next(iter(by_seed.values()))["episodes_per_seed"]
    display(Markdown(f"Every seed's final policy, {n} Table 2-randomized episodes each (the same "
                     "episodes for every policy); mean ± 95 % interval over seeds:"))
    display(Markdown(nb.markdown_table(
        ["policy", "transfer rate", "velocity (m/s)", "CoG osc (in)"], rows)))
if "dr_minus_nodr" in by_seed:
    d = by_seed["dr_minus_nodr"]
    print(f"transfer rate, with − without training-time randomization: {nb.fmt(d['difference'])}"
          f" (bootstrap 95 % interval [{nb.fmt(d['ci95'][0])}, {nb.fmt(d['ci95'][1])}])")""",
    ),
    (
        "code",
        """\
trace, frame = data["trace"], data["frame"]
fig, axes = plt.subplots(1, 3, figsize=(16, 4), gridspec_kw={"width_ratios": [2, 2, 1.3]})
if "time_s" in trace:
    t = np.asarray(trace["time_s"])
    dz = (np.asarray(trace["com_height_m"]) - trace["nominal_com_height_m"]) / 0.0254
    axes[0].plot(t, dz)
    axes[0].axhline(0, color="k", lw=0.5)
    axes[0].axvspan(0, 2.0, color="grey", alpha=0.15, label="settle (excluded from oscillation)")
    axes[0].set(xlabel="t (s)", ylabel="COM height − standing (in)",
                title=f"CoG trace{' (fell)' if trace['fell'] else ''}")
    axes[0].legend(fontsize=8)
    axes[1].plot(t, trace["forward_velocity"], label="forward velocity (m/s)")
    axes[1].plot(t, trace["reward"], label="reward per step")
    axes[1].set(xlabel="t (s)", title="velocity and reward")
    axes[1].legend(fontsize=8)
else:
    axes[0].text(0.5, 0.5, f"no trace: {trace.get('error')}", ha="center")
png = results / frame["png"] if "png" in frame else None
if png is not None and png.is_file():
    axes[2].imshow(plt.imread(png))
    axes[2].set_title(f"t = {frame['time_s']:.2f} s")
else:
    axes[2].text(0.5, 0.5, f"no frame:\\n{str(frame.get('error'))[:80]}", ha="center", wrap=True)
axes[2].axis("off")
fig.tight_layout()""",
    ),
    (
        "code",
        """\
grid = data["settings"]["sweep_grid"]
mass = 1.0 if 1.0 in grid["mass_scale"] else grid["mass_scale"][0]
fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
for ax, key in zip(axes, ("dr", "nodr"), strict=True):
    cells = data[key].get("sweep") or []
    table = np.full((len(grid["ground_friction"]), len(grid["push_force_n"])), np.nan)
    for c in cells:
        if c["mass_scale"] == mass:
            i = grid["ground_friction"].index(c["ground_friction"])
            table[i, grid["push_force_n"].index(c["push_force_n"])] = c["survival_rate"]
    ax.imshow(table, vmin=0, vmax=1, cmap="RdYlGn", aspect="auto")
    for (i, j), v in np.ndenumerate(table):
        ax.text(j, i, "–" if np.isnan(v) else f"{v:.2f}", ha="center", va="center")
    ax.set_xticks(range(len(grid["push_force_n"])), [f"{p:g}" for p in grid["push_force_n"]])
    ax.set_yticks(range(len(grid["ground_friction"])), [f"{f:g}" for f in grid["ground_friction"]])
    ax.set(xlabel="lateral push (N)", ylabel="ground friction μ",
           title=f"survival, {data[key].get('label', key)}, mass × {mass:g}")
fig.tight_layout()""",
    ),
    (
        "code",
        """\
assert data["dr"]["available"] and data["dr"]["eval"]["summary"]["episodes"] >= 1
assert len(data["dr"]["sweep"]) == int(np.prod([len(v) for v in grid.values()]))""",
    ),
]

# ------------------------------------------------------------------------------------------- 05

NOTEBOOKS["05_cog_penalty_ablation"] = [
    (
        "md",
        """\
# Ablation — exponential vs quadratic CoG penalty

Same preset, seeds and everything else; only the CoG term differs: 0.72 · exp(−ΔCoG) (the paper)
vs 0.72 · (1 − ΔCoG²). The two rewards are different functions, so their values are not compared;
CoG deviation, speed, falls and the plain-MuJoCo eval are. ± is the 95 % t-interval over seeds.""",
    ),
    ("params", PARAMETERS),
    ("code", SETUP.format(file="ablation.json")),
    (
        "code",
        """\
table = data["table"]
metrics = (("cog_dev_in", "CoG dev, training (in)"), ("forward_velocity", "velocity (m/s)"),
           ("termination_rate", "falls per step"), ("episode_length", "episode length"))
rows = []
for penalty in ("exp", "quadratic"):
    t = table[penalty]
    if not t.get("run"):
        continue
    ev = t["final_eval"]
    rows.append([penalty, *(nb.fmt(t["training_final"][k]) for k, _ in metrics),
                 nb.fmt(ev.get("cog_dev_in")), nb.fmt(ev.get("cog_osc_in")),
                 f"{ev.get('falls', '–')}/{ev.get('episodes', '–')}",
                 nb.fmt(ev.get("forward_velocity")),
                 nb.fmt(t["convergence_step"]["median"])])
display(Markdown(nb.markdown_table(
    ["penalty", *(h for _, h in metrics), "eval CoG dev (in)", "eval CoG osc (in)", "eval falls",
     "eval velocity (m/s)", "convergence step"], rows)))
print(data["note"])
comparison = data.get("comparison", {})
rows = [[key, nb.fmt(c["difference"]),
         "–" if c["ci95"] is None else f"[{nb.fmt(c['ci95'][0])}, {nb.fmt(c['ci95'][1])}]"]
        for key, c in comparison.items()]
if rows:
    display(Markdown(data["comparison_note"] + ":"))
    display(Markdown(nb.markdown_table(["metric", "quadratic − exp", "95 % interval"], rows)))""",
    ),
    (
        "code",
        """\
fig, axes = plt.subplots(1, 3, figsize=(16, 4))
for penalty, color in (("exp", "C0"), ("quadratic", "C2")):
    curves = data["curves"].get(penalty)
    if not curves:
        continue
    for ax, key in zip(axes, ("cog_dev_in", "forward_velocity", "termination_rate"), strict=True):
        nb.plot_band(ax, curves["steps"], curves[key], penalty, color)
        ax.set(xlabel="env steps per seed", title=key)
for ax in axes:
    ax.grid(alpha=0.3)
    ax.legend()
fig.tight_layout()""",
    ),
    (
        "code",
        """\
assert table["exp"]["run"] == "adam" and table["quadratic"]["run"] == "quadratic"
assert data["runs"]["quadratic"]["config"]["env"]["reward"]["cog_penalty"] == "quadratic\"""",
    ),
]


def build(name: str, cells: list[tuple[str, str]]) -> nbformat.NotebookNode:
    """One notebook from ``(kind, source)`` cells; ``params`` is the tagged papermill cell."""
    nb = nbformat.v4.new_notebook()
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3",
                                 "language": "python"}  # fmt: skip
    nb.metadata["language_info"] = {"name": "python"}
    for kind, source in cells:
        if kind == "md":
            nb.cells.append(nbformat.v4.new_markdown_cell(source))
        else:
            cell = nbformat.v4.new_code_cell(source)
            if kind == "params":
                cell.metadata["tags"] = ["parameters"]
            nb.cells.append(cell)
    for i, cell in enumerate(nb.cells):  # stable ids keep diffs small
        cell["id"] = f"{name[:2]}-{i:02d}"
    return nb


def main(out: Path = HERE) -> int:
    """Write every notebook into ``out``, then ``ruff format`` them (the house style)."""
    paths = []
    for name, cells in NOTEBOOKS.items():
        paths.append(out / f"{name}.ipynb")
        nbformat.write(build(name, cells), paths[-1])
    config = HERE.parent / "pyproject.toml"
    subprocess.run([sys.executable, "-m", "ruff", "format", "-q", "--config", str(config),
                    *map(str, paths)], check=True)  # fmt: skip
    print(f"wrote {len(NOTEBOOKS)} notebooks to {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1]) if len(sys.argv) > 1 else HERE))
