#!/usr/bin/env bash
# The course evaluations that docs/joystick.md's tables and tools/joystick_targets.py read, for the
# given seeds of one run, in plain MuJoCo (one process at a time; run two of these, each on its own
# seeds, to use two cores):
#   tools/joystick_eval.sh RUN OUT SEED [SEED ...]
# writes into OUT, per seed S: course_seedS.json (nominal, 2 courses), course_table2_seedS.json
# (Table 2 physics, 20), envelope/{strength075,payload14,latency2,friction035}_seedS.json (the
# walker envelope's corners, 4 each) and envelope20/{payload14,latency2,friction035}_seedS.json
# (20 each), starts_seedS.json (the `starts` schedule, every command from a stand, nominal, 2)
# and ladder_seedS.json (the `ladder` schedule, the dead band's width, nominal, 2), each with its
# PNG and log. Then: python tools/joystick_targets.py OUT and python tools/joystick_band.py
# OUT/ladder_seed*.json.
# QUADJAX_EVAL_QUICK=1 runs one course per condition (a check of the plumbing, not a result);
# JOYSTICK_EVAL_ARGS adds flags to every evaluation (e.g. --ground-reference).
set -euo pipefail
run=${1:?usage: tools/joystick_eval.sh RUN OUT SEED [SEED ...]}
out=${2:?usage: tools/joystick_eval.sh RUN OUT SEED [SEED ...]}
shift 2
(($#)) || { echo "usage: tools/joystick_eval.sh RUN OUT SEED [SEED ...]" >&2; exit 2; }
py=${PYTHON:-python3}
quick=${QUADJAX_EVAL_QUICK:-0}
n() { if [ "$quick" = 1 ]; then echo 1; else echo "$1"; fi; }
mkdir -p "$out/envelope" "$out/envelope20"
ev() {  # ev FILE EPISODES [ARGS...], for seed $s, on the schedule $schedule (default course)
  local file=$1 episodes=$2; shift 2
  "$py" -m quadjax.eval "$run" --seed-index "$s" --command-schedule "${schedule:-course}" \
    --episodes "$(n "$episodes")" "$@" ${JOYSTICK_EVAL_ARGS:-} --json "$out/$file" > "$out/${file%.json}.log" 2>&1 \
    || { echo "error: $file failed (log: $out/${file%.json}.log)" >&2; exit 1; }
}
for s in "$@"; do
  ev "course_seed$s.json" 2
  ev "course_table2_seed$s.json" 20 --randomize
  ev "envelope/strength075_seed$s.json" 4 --motor-strength 0.75
  ev "envelope/payload14_seed$s.json" 4 --payload 14
  ev "envelope/latency2_seed$s.json" 4 --latency-steps 2
  ev "envelope/friction035_seed$s.json" 4 --friction 0.35
  ev "envelope20/payload14_seed$s.json" 20 --payload 14
  ev "envelope20/latency2_seed$s.json" 20 --latency-steps 2
  ev "envelope20/friction035_seed$s.json" 20 --friction 0.35
  schedule=starts ev "starts_seed$s.json" 2
  schedule=ladder ev "ladder_seed$s.json" 2
  echo "seed $s: done ($out)"
done
