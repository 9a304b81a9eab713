#!/usr/bin/env bash
# The v1 reference grid (issue 23): the exact `tbench train` commands, in the order they run.
# Budget: 300k env steps per run (results/README.md says why; PPO rounds up to 301,056), policy
# snapshots every 100k (RUN/snapshots/policy-STEP.pt) to show what the budget buys. Seeds 0-2 for
# every algorithm: at this budget the grid's G-SAC runs alone take days of this 2-core machine, so
# seeds were cut to 3 before the budget (the task's rule); seeds 3-4 of G-SAC-2 and M-SAC come last.
# Re-running skips finished runs (runs/v1/NAME/policy.pt), resumes killed ones from their checkpoint
# and starts the rest; each finished run is copied to baselines/v1/runs/NAME/ (baselines/train.sh).
# An optional argument is a shell pattern on run names, so two lanes can run side by side, e.g.
#   bash baselines/v1/reference.sh 'g-sac-2-*-s0-300k' & bash baselines/v1/reference.sh 'm-sac-*'
# Lanes may also share a pattern: a run one lane trains is "busy:" to the others (train.sh's lock).
set -euo pipefail
cd "$(dirname "$0")/../.."
TBENCH=${TBENCH:-.venv/bin/tbench}
THREADS=${THREADS:-1}  # torch threads per run: G-SAC-2 is no faster on 2 (tbench bench), so run lanes
ONLY=${1:-*}
BUDGET=300000
SNAPSHOTS=100000

# shellcheck source=../train.sh
source baselines/train.sh

cell() {  # cell ALGO TASK SEED [STEPS [SNAPSHOT_EVERY]]
  local algo=$1 task=$2 seed=$3 steps=${4:-$BUDGET} every=${5:-$SNAPSHOTS}
  local args=(--algo "$algo" --task "$task" --seed "$seed" --version 1 --snapshot-every "$every")
  case $algo in g-sac-*) args=(--algo g-sac --layers "${algo#g-sac-}" --task "$task" --seed "$seed" \
    --version 1 --snapshot-every "$every") ;; esac
  STEPS=$steps train_run "$algo-$task-3bar-s$seed-$((steps / 1000))k" "${args[@]}"
}

for seed in 0 1 2; do  # the paper's central comparison, then the library baselines
  for task in tracking turn-ccw turn-cw; do
    cell g-sac-2 "$task" "$seed"
    cell m-sac "$task" "$seed"
  done
  for task in tracking turn-ccw turn-cw; do
    cell td3 "$task" "$seed"
    cell ppo "$task" "$seed"
  done
done
for seed in 0 1 2; do  # depth ablation on tracking (G-SAC-2 is above)
  cell g-sac-1 tracking "$seed"
  cell g-sac-3 tracking "$seed"
done
extend() {  # extend ALGO TASK: the seed-0 run continued from its 300k checkpoint to 5x the budget
  local base=$1-$2-3bar-s0-300k name=$1-$2-3bar-s0-1500k
  # shellcheck disable=SC2053  # $ONLY is a pattern on purpose
  [[ $name == $ONLY ]] || return 0
  if [ ! -f "runs/v1/$name/config.json" ] && [ ! -f "baselines/v1/packed/$name/packed.json" ]; then
    if [ ! -f "runs/v1/$base/policy.pt" ] || [ ! -f "runs/v1/$base/checkpoint/state.pt" ]; then
      # The 300k checkpoint lives only on the machine that trained it; a resumed run equals one trained
      # straight through (tests/test_baselines.py), so elsewhere the 1.5M run starts from step 0.
      echo "from 0:    $name (no finished $base with its checkpoint on this machine)"
      cell "$1" "$2" 0 $((5 * BUDGET)) "$BUDGET"
      return 0
    fi
    mkdir -p "runs/v1/$name"
    cp -r "runs/v1/$base/config.json" "runs/v1/$base/curve.csv" "runs/v1/$base/checkpoint" "runs/v1/$name/"
  fi
  RESUME_ARGS="--steps $((5 * BUDGET)) --snapshot-every $BUDGET" train_run "$name"
}

for task in tracking turn-ccw turn-cw; do  # does the conclusion change with 5x the budget?
  extend g-sac-2 "$task"
  extend m-sac "$task"
done
for seed in 3 4; do  # the remaining seeds of the central comparison
  for task in tracking turn-ccw turn-cw; do
    cell g-sac-2 "$task" "$seed"
    cell m-sac "$task" "$seed"
  done
done
