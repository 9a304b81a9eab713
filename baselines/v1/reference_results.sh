#!/usr/bin/env bash
# v1: the exact commands behind results/v1/*.json and the v1 leaderboard rows `ref-ALGO-300k-sK`:
# evaluate one algo's grid policies of one seed (trained by baselines/v1/reference.sh, copied to
# baselines/v1/runs/) on a suite and submit the result.
# Usage: bash baselines/v1/reference_results.sh ALGO SEED [SUITE...]
#   ALGO: g-sac-1 | g-sac-2 | g-sac-3 | m-sac | td3 | ppo; SUITE defaults to nominal.
#   nominal, trajectory and robustness play the three primitives' policies (--policy TASK=FILE);
#   cross-morphology plays the 3-bar tracking policy alone on 3, 4 and 5 bars.
# A run that has not finished is reported and skipped; a results file that exists is not evaluated
# again, and a submission already on its board (same name) is not submitted again, so re-running
# after a new run lands is safe.
set -euo pipefail
cd "$(dirname "$0")/../.."
TBENCH=${TBENCH:-.venv/bin/tbench}
STEPS=${STEPS:-300000}
WORKERS=${WORKERS:-0}  # eval worker processes; results do not depend on it
[ $# -ge 2 ] || { echo "usage: $0 ALGO SEED [SUITE...]" >&2; exit 2; }
algo=$1 seed=$2; shift 2
runs=baselines/v1/runs
name="ref-$algo-$((STEPS / 1000))k-s$seed"
suites=("$@")
[ ${#suites[@]} -gt 0 ] || suites=(nominal)

board_of() { echo "leaderboards/${1//-/_}.csv"; }

mkdir -p results/v1
for suite in "${suites[@]}"; do
  out=results/v1/$suite-$algo-3bar-s$seed-$((STEPS / 1000))k.json
  tasks=(tracking turn-ccw turn-cw)
  [ "$suite" = cross-morphology ] && tasks=(tracking)
  policies=() missing=()
  for task in "${tasks[@]}"; do
    policy=$runs/$algo-$task-3bar-s$seed-$((STEPS / 1000))k/policy.pt
    [ -f "$policy" ] || missing+=("$policy")
    if [ "$suite" = cross-morphology ]; then policies+=("$policy"); else policies+=(--policy "$task=$policy"); fi
  done
  if [ ${#missing[@]} -gt 0 ]; then echo "not yet:   $out (needs ${missing[*]})"; continue; fi
  if [ -f "$out" ]; then
    echo "have:      $out"
  else
    echo "evaluate:  $out"; "$TBENCH" eval --workers "$WORKERS" "${policies[@]}" --suite "$suite" --out "$out"
  fi
  if grep -q "^$name," "$(board_of "$suite")" 2>/dev/null; then
    echo "on board:  $name ($suite)"
  else
    "$TBENCH" submit "$out" --name "$name" --train-steps "$STEPS" --seed "$seed"
  fi
done
