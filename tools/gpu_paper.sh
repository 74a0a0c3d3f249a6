#!/usr/bin/env bash
# The paper preset's five configurations on one GPU, in one command (docs/paper.md section 6).
#
#   tools/gpu_paper.sh OUT_DIR [--tiny]
#
# Trains adam, sgd, quadratic, nodr and adam_lr3e-3 (5 vmapped seeds each, the same seeds as on
# the CPU) all at once on the one GPU, through the experiments runner
# (python -m quadjax.experiments train --scale full), under a deadline (GPU_PAPER_DEADLINE_S, 480 s)
# at which unfinished runs checkpoint and stop (exit 1 then, as the runner's). Then packs each
# started run: its log, and its run dir where it got that far (config, summary, metrics,
# provenance and every checkpoint's policy; no trainer state: the pack evaluates, it does not
# resume); a run stopped before it wrote its run dir ships its log alone, which says how far it got. OUT_DIR gets 8 files, none in subfolders:
# card.txt, paper.log, summary.json and paper_<run>.tgz for each run. Evaluate on the CPU: unpack
# them into a runs directory, then
#   python -m quadjax.experiments all --no-train --scale full --extra-runs nodr adam_lr3e-3 \
#     --runs-dir DIR --out RESULTS
# GPU_PAPER_RUNS sets the runs directory (/tmp/quadjax_paper), GPU_PAPER_JOBS the runs at once
# (all). --tiny trains the tiny scale's runs instead (minutes on a CPU; tests/test_gpu_run.py
# stops them early to check the plumbing).
set -uo pipefail
out=${1:?usage: tools/gpu_paper.sh OUT_DIR [--tiny]}
tiny=${2:-}
t0=$(date +%s)
. "$(dirname "$0")/gpu_setup.sh" "$out"  # absolute out, repo root, wheels, card.txt
deadline=${GPU_PAPER_DEADLINE_S:-480}
scale=full
[ "$tiny" = "--tiny" ] && scale=tiny

runs=${GPU_PAPER_RUNS:-/tmp/quadjax_paper}
rm -rf "$runs"
timeout $(( deadline + 120 )) python3 -m quadjax.experiments train --scale "$scale" \
  --extra-runs nodr adam_lr3e-3 --runs-dir "$runs" --train-deadline-s "$deadline" \
  --cache-dir "$runs.cache" ${GPU_PAPER_JOBS:+--jobs "$GPU_PAPER_JOBS"} > "$out/paper.log" 2>&1
rc=$?
cat "$out/paper.log"
packed=()
for name in adam sgd quadratic nodr adam_lr3e-3; do
  members=()
  [ -d "$runs/$name" ] && members+=("$name")
  [ -f "$runs/$name.log" ] && members+=("$name.log")
  ((${#members[@]})) || continue  # never started
  tar czf "$out/paper_$name.tgz" --exclude=state --exclude='events.out*' -C "$runs" \
    "${members[@]}" && packed+=("\"$name\"")
done
printf '{"commit": "%s", "card": "%s", "scale": "%s", "rc": %d, "wall_s": %d, "deadline_s": %d, "packed": [%s]}\n' \
  "$QUADJAX_COMMIT" "$(sed -n 3p "$out/card.txt" | tr -d '"')" "$scale" "$rc" \
  $(( $(date +%s) - t0 )) "$deadline" "$(IFS=,; echo "${packed[*]}")" > "$out/summary.json"
cat "$out/summary.json"
exit "$rc"
