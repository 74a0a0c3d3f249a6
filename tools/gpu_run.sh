#!/usr/bin/env bash
# All of a session's GPU work in one command (docs/benchmarks.md "The one GPU command").
#
#   tools/gpu_run.sh OUT_DIR [--tiny]        (or: make gpu-run OUT=OUT_DIR)
#
# On the offline CUDA host it installs the carried wheels and prints the card (tools/gpu_setup.sh),
# then runs, each step under its own deadline so a slow step cannot eat the rest:
#   a. the bench at 4096 envs with Brax PPO in the same process and the cached-reset lever;
#   b. a gpu-preset training run (GPU_SEEDS vmapped seeds, default 3), and beside it on the same
#      card the margins ablation: the cpu preset with each tools/margin_variants/*.json (GPU_SEEDS
#      vmapped seeds each, all at once; docs/gait.md "Margins"), stopped at the step's deadline;
#      every run packed with the logs into one file (the ablation runs as checkpoints, evaluated
#      as RUN_DIR@SEED_INDEX; the gpu run also as one exported .npz per seed), and the
#      joystick-gpu preset (GPU_SEEDS seeds) beside them, packed as ablation/joystick_gpu;
#   c. the scaling rows (1 K ... 32 K envs) and the paper preset's 1- and 5-seed rows, if time is left.
# OUT_DIR gets at most 8 files, none in subfolders: card.txt, bench.json, bench.log, train.log,
# gpu_run.tgz, scaling.json, scaling.log, summary.json (every step: rc, wall, deadline).
# --tiny shrinks every step to seconds of work (CPU test: tests/test_gpu_run.py); GPU_RUN_SKIP
# (e.g. "bench ablation joystick scaling") leaves steps out, GPU_RUN_VARIANTS names the
# ablation's variants (default: all), GPU_RUN_BUDGET_S sets the whole deadline (540 s),
# GPU_RUN_DEADLINES and GPU_RUN_SCALING (below) the steps' deadlines and the scaling rows,
# GPU_RUN_RESERVE_S the seconds of the budget kept after the trainings beside the gpu run, for
# their logs and the pack (default 25; ≈ 9 s measured for three joystick-gpu seeds);
# GPU_RUN_TRAIN_ARGS and GPU_RUN_JOYSTICK_ARGS (e.g. "--std-max-final 0.1") are appended to the
# gpu and the joystick-gpu trainings' arguments (a candidate measured before it is a preset).
set -uo pipefail
out=${1:?usage: tools/gpu_run.sh OUT_DIR [--tiny]}
tiny=${2:-}
t0=$(date +%s)
. "$(dirname "$0")/gpu_setup.sh" "$out"  # absolute out, repo root, wheels, card.txt
budget=${GPU_RUN_BUDGET_S:-540}
steps=()

# step NAME DEADLINE_S LOG COMMAND...: runs under `timeout`, records rc and wall in summary.json.
step() {
  local name=$1 limit=$2 log=$3; shift 3
  local left=$(( budget - ($(date +%s) - t0) ))
  (( limit > left )) && limit=$left
  if [[ " ${GPU_RUN_SKIP:-} " == *" $name "* ]]; then
    steps+=("\"$name\": {\"skipped\": \"GPU_RUN_SKIP\"}"); return
  fi
  if (( limit < 20 )); then steps+=("\"$name\": {\"skipped\": \"out of time\"}"); return; fi
  local s=$(date +%s)
  timeout "$limit" "$@" >> "$log" 2>&1
  local rc=$?
  steps+=("\"$name\": {\"rc\": $rc, \"wall_s\": $(( $(date +%s) - s )), \"deadline_s\": $limit}")
  echo "== $name rc=$rc wall=$(( $(date +%s) - s )) s (deadline $limit s)"
}

if [ "$tiny" = "--tiny" ]; then
  bench_args=(--num-envs 8 --unroll-length 4 --num-minibatches 2 --num-epochs 1 --iterations 1
              --rounds 1 --skip-brax)
  train_args=(--preset smoke)
  ablation_preset=smoke
  joystick_preset=smoke
  scaling_args=(--num-envs 8 --unroll-length 4 --num-minibatches 2 --num-epochs 1 --iterations 1
                --rounds 1 --skip-brax --scaling "${GPU_RUN_SCALING:-8,16}")
  seeds=${GPU_SEEDS:-2}; a=120; b=240; c=240; budget=${GPU_RUN_BUDGET_S:-900}
else
  bench_args=(--num-envs 4096 --compare env.reset_mode=cached)
  train_args=(--preset gpu)
  ablation_preset=cpu
  joystick_preset=joystick-gpu
  scaling_args=(--skip-brax --scaling "${GPU_RUN_SCALING:-1024,4096,8192,16384,32768}"
                --paper-seeds 1,5 --paper-iterations 30)
  seeds=${GPU_SEEDS:-3}; a=150; b=270; c=540
fi
# GPU_RUN_DEADLINES="BENCH TRAIN SCALING" (seconds) replaces the three steps' deadlines, and
# GPU_RUN_SCALING (e.g. 1024,8192, above) the scaling step's num_envs, for a second, narrower call.
[ -n "${GPU_RUN_DEADLINES:-}" ] && read -r a b c <<< "$GPU_RUN_DEADLINES"
read -ra extra_train <<< "${GPU_RUN_TRAIN_ARGS:-}"
read -ra extra_joystick <<< "${GPU_RUN_JOYSTICK_ARGS:-}"
train_args+=("${extra_train[@]}")

step bench "$a" "$out/bench.log" python3 -m quadjax.bench "${bench_args[@]}" \
  --json "$out/bench.json" --deadline-s $(( a - 30 ))

run=/tmp/quadjax_gpu_run
rm -rf "$run"
mkdir -p "$run/ablation"
variants=()
left=$(( budget - ($(date +%s) - t0) ))
reserve=${GPU_RUN_RESERVE_S:-25}
abl_limit=$(( b < left - reserve ? b : left - reserve ))  # the deadline of every run beside the gpu run
# beside NAME TRAIN_ARGS...: one training in the background until abl_limit, packed as ablation/NAME.
beside() {
  local name=$1; shift
  variants+=("$name")
  XLA_PYTHON_CLIENT_PREALLOCATE=false timeout -s TERM "$abl_limit" python3 -m quadjax.train \
    "$@" --num-seeds "$seeds" --run-dir "$run/ablation/$name" --overwrite \
    > "$run/ablation/$name.log" 2>&1 &
}
if [[ " ${GPU_RUN_SKIP:-} " != *" ablation "* ]]; then
  for name in ${GPU_RUN_VARIANTS:-$(basename -s .json tools/margin_variants/*.json)}; do
    beside "$name" --preset "${ablation_preset}" --config "tools/margin_variants/$name.json"
  done
fi
if [[ " ${GPU_RUN_SKIP:-} " != *" joystick "* ]]; then
  beside joystick_gpu --preset "${joystick_preset}" "${extra_joystick[@]}"  # docs/joystick.md, beside the ablation
fi
XLA_PYTHON_CLIENT_MEM_FRACTION=0.6 step train "$b" "$out/train_full.log" python3 -m quadjax.train \
  "${train_args[@]}" --num-seeds "$seeds" --run-dir "$run/gpu" --overwrite
wait  # the ablation runs (each stops at its deadline with a checkpoint)
if ((${#variants[@]})); then
  steps+=("\"ablation\": {\"variants\": \"${variants[*]}\", \"deadline_s\": $abl_limit}")
else
  steps+=("\"ablation\": {\"skipped\": \"GPU_RUN_SKIP\"}")
fi
if [ -f "$out/train_full.log" ]; then  # absent when the train step is skipped
  tr '\r' '\n' < "$out/train_full.log" | grep -v "step/s" | tail -n 300 > "$out/train.log"
  rm -f "$out/train_full.log"
fi
for name in "${variants[@]}"; do
  { echo "== ablation $name"; tr '\r' '\n' < "$run/ablation/$name.log" | grep -v "step/s" | tail -n 20; } \
    >> "$out/train.log"
done
# The ablation runs go back as checkpoints (the CPU evaluates RUN_DIR@SEED_INDEX); the gpu run also
# as one exported .npz per seed.
for ((i = 0; i < seeds; i++)); do
  [ -d "$run/gpu" ] || break
  python3 -m quadjax.export "$run/gpu" "$run/gpu/policy_seed$i.npz" --seed-index "$i" \
    >> "$out/train.log" 2>&1
done
tar czf "$out/gpu_run.tgz" --exclude=state --exclude='events.out*' -C /tmp "$(basename "$run")" \
  2>/dev/null || echo "no run to pack" >> "$out/train.log"

left=$(( budget - ($(date +%s) - t0) ))
step scaling "$c" "$out/scaling.log" python3 -m quadjax.bench "${scaling_args[@]}" \
  --json "$out/scaling.json" --deadline-s $(( left - 40 > 10 ? left - 40 : 10 ))

joined=$(IFS=,; echo "${steps[*]}")
printf '{"commit": "%s", "card": "%s", "tiny": %s, "wall_s": %d, "steps": {%s}}\n' \
  "$QUADJAX_COMMIT" "$(sed -n 3p "$out/card.txt" | tr -d '"')" \
  "$([ "$tiny" = "--tiny" ] && echo true || echo false)" $(( $(date +%s) - t0 )) "$joined" \
  > "$out/summary.json"
cat "$out/summary.json"
