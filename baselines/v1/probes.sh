#!/usr/bin/env bash
# The v1 learnability probes (issue 19, deliver 5): one seed each, 100k env steps, G-SAC-2 and M-SAC
# on TurnCCW-v1 and TurnCW-v1, and G-SAC-2 on the alive=False variant. Probes for choosing the v1
# budget, not the reference grid. Re-running skips finished runs (runs/v1/NAME/policy.pt), resumes
# killed ones from their checkpoint and starts the rest; each finished run's config, curve and
# policy are copied to baselines/v1/runs/NAME/, then scored on the nominal suite's turning cells.
# An optional argument is a shell pattern on run names: `bash baselines/v1/probes.sh 'm-sac-*'`.
set -euo pipefail
cd "$(dirname "$0")/../.."
TBENCH=${TBENCH:-.venv/bin/tbench}
STEPS=${STEPS:-100000}
THREADS=${THREADS:-1}  # torch threads of every run this invocation trains or resumes
ONLY=${1:-*}

# shellcheck source=../train.sh
source baselines/train.sh

run() {  # run NAME TASK ARGS...: train (baselines/train.sh), then score on the task's nominal turning cell
  local name=$1 task=$2; shift 2
  local out=results/nominal-$task-only-$name.json
  # shellcheck disable=SC2053  # $ONLY is a pattern on purpose
  [[ $name == $ONLY ]] || return 0
  train_run "$name" --task "$task" "$@"
  if [ -f "$out" ]; then
    echo "have:      $out"
  else
    echo "evaluate:  $out"
    "$TBENCH" eval --policy "$task=baselines/v1/runs/$name/policy.pt" --suite nominal --task "$task" --out "$out"
  fi
}

for task in turn-ccw turn-cw; do
  run "m-sac-$task-3bar-s0" "$task" --algo m-sac --seed 0
  run "g-sac-2-$task-3bar-s0" "$task" --algo g-sac --layers 2 --seed 0
done
run "g-sac-2-turn-ccw-noalive-3bar-s0" turn-ccw --algo g-sac --layers 2 --seed 0 --task-option alive=false
run "g-sac-2-turn-cw-noalive-3bar-s0" turn-cw --algo g-sac --layers 2 --seed 0 --task-option alive=false
