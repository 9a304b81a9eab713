#!/usr/bin/env bash
# v0: the exact commands behind results/v0/*.json and the leaderboard rows `ref-ALGO-100k-sK`: evaluate one
# algo's reference policies of one seed (trained by baselines/v0/reference.sh) on the suites and submit
# each result. Usage: bash baselines/v0/reference_results.sh ALGO SEED [SUITE...]
#   ALGO: g-sac-1 | g-sac-2 | g-sac-3 | m-sac | td3 | ppo; SUITE defaults to nominal and trajectory,
#   plus robustness for g-sac-2 / m-sac and cross-morphology for the g-sac algos (paper protocol).
# A suite whose results file exists is not evaluated again, and one already on its board (same
# submission name) is not submitted again, so re-running after a new seed lands is safe.
set -euo pipefail
cd "$(dirname "$0")/../.."
TBENCH=${TBENCH:-.venv/bin/tbench}
STEPS=${STEPS:-100000}
WORKERS=${WORKERS:-}  # eval worker processes (empty: tbench eval's default); results do not depend on it
[ $# -ge 2 ] || { echo "usage: $0 ALGO SEED [SUITE...]" >&2; exit 2; }
algo=$1 seed=$2; shift 2
runs=baselines/v0/runs
name="ref-$algo-$((STEPS / 1000))k-s$seed"
suites=("$@")
if [ ${#suites[@]} -eq 0 ]; then
  suites=(nominal trajectory)
  case $algo in g-sac-2|m-sac) suites+=(robustness) ;; esac
  case $algo in g-sac-*) suites+=(cross-morphology) ;; esac
fi

board_of() { echo "leaderboards/v0/${1//-/_}.csv"; }

for suite in "${suites[@]}"; do
  out=results/v0/$suite-$algo-3bar-s$seed.json
  if [ "$suite" = cross-morphology ]; then  # the 3-bar tracking policy alone, on 3, 4 and 5 bars
    policies=("$runs/$algo-tracking-3bar-s$seed/policy.pt")
  else
    policies=()
    for task in tracking turn-ccw turn-cw; do
      policies+=(--policy "$task=$runs/$algo-$task-3bar-s$seed/policy.pt")
    done
  fi
  if [ -f "$out" ]; then
    echo "have:      $out"
  else
    echo "evaluate:  $out"; "$TBENCH" eval ${WORKERS:+--workers "$WORKERS"} "${policies[@]}" --suite "$suite-v0" --out "$out"
  fi
  if grep -q "^$name," "$(board_of "$suite")" 2>/dev/null; then
    echo "on board:  $name ($suite)"
  else
    "$TBENCH" submit "$out" --name "$name" --train-steps "$STEPS" --seed "$seed"
  fi
done
