#!/usr/bin/env bash
# v0 (the paper's printed rewards, physics v0): the exact commands behind the v0 reference runs, in
# the order they were run (results/v0/README.md; made up to commit aa48be3, before v1 landed). Re-running this script
# skips finished runs (runs/NAME/policy.pt exists), resumes killed ones from their checkpoint and
# starts the rest; each finished run's config, curve and policy are copied to baselines/v0/runs/NAME/.
# Budget: 100k env steps per run (see results/v0/README.md for why), seed 0 first; one 1M-step probe.
# Evaluating and submitting the finished policies: baselines/v0/reference_results.sh ALGO SEED.
# An optional argument is a shell pattern on run names: `bash baselines/v0/reference.sh 'm-sac-*'` runs only
# those (the rest are skipped, not deleted).
set -euo pipefail
cd "$(dirname "$0")/../.."
TBENCH=${TBENCH:-.venv/bin/tbench}
STEPS=${STEPS:-100000}
THREADS=${THREADS:-2}  # torch threads of every run this invocation trains or resumes
ONLY=${1:-*}

run() {  # run NAME ARGS...
  local name=$1; shift
  local dir=runs/v0/$name
  # shellcheck disable=SC2053  # $ONLY is a pattern on purpose
  [[ $name == $ONLY ]] || return 0
  if [ -f "$dir/policy.pt" ]; then
    echo "done:    $name"
  elif [ -f "$dir/checkpoint/state.pt" ]; then
    echo "resume:  $name"; "$TBENCH" train --resume "$dir" --threads "$THREADS"
  else
    rm -rf "$dir"; echo "start:   $name"; "$TBENCH" train "$@" --version 0 --steps "$STEPS" --threads "$THREADS" --out "$dir"
  fi
  mkdir -p "baselines/v0/runs/$name"
  cp "$dir/config.json" "$dir/curve.csv" "$dir/policy.pt" "baselines/v0/runs/$name/"
}

for seed in 0 1 2; do
  for task in tracking turn-ccw turn-cw; do
    run "m-sac-$task-3bar-s$seed" --algo m-sac --task "$task" --seed "$seed"
    run "g-sac-2-$task-3bar-s$seed" --algo g-sac --layers 2 --task "$task" --seed "$seed"
  done
done
for seed in 0 1 2; do
  for task in tracking turn-ccw turn-cw; do
    run "td3-$task-3bar-s$seed" --algo td3 --task "$task" --seed "$seed"
    run "ppo-$task-3bar-s$seed" --algo ppo --task "$task" --seed "$seed"
  done
done
for seed in 0 1 2; do  # depth ablation (G-SAC-2 is in the grid above)
  for layers in 1 3; do
    run "g-sac-$layers-tracking-3bar-s$seed" --algo g-sac --layers "$layers" --task tracking --seed "$seed"
  done
done
# Budget probe: does G-SAC-2 learn turning given 10x the budget? (100k learns tracking only; see
# results/v0/README.md.) Run it on its own core beside the grid: bash baselines/v0/reference.sh '*-1m'
STEPS=1000000 run "g-sac-2-turn-ccw-3bar-s0-1m" --algo g-sac --layers 2 --task turn-ccw --seed 0
# Reward-scale probe: turning with the yaw term in degrees (the plugin baselines/turn_probe.py), 100k
# steps; scored on the real turning tasks (results/v0/README.md, "Turning at 100k"): bash baselines/v0/reference.sh '*-deg-*'
# Four algorithms, to tell the reward's part from the policy class's.
for seed in 0 1 2; do
  for task in turn-ccw-deg turn-cw-deg; do
    TBENCH_PLUGINS=baselines/v0/turn_probe.py run "g-sac-2-$task-3bar-s$seed" --algo g-sac --layers 2 --task "$task" --seed "$seed"
    TBENCH_PLUGINS=baselines/v0/turn_probe.py run "m-sac-$task-3bar-s$seed" --algo m-sac --task "$task" --seed "$seed"
    TBENCH_PLUGINS=baselines/v0/turn_probe.py run "td3-$task-3bar-s$seed" --algo td3 --task "$task" --seed "$seed"
    TBENCH_PLUGINS=baselines/v0/turn_probe.py run "ppo-$task-3bar-s$seed" --algo ppo --task "$task" --seed "$seed"
  done
done
