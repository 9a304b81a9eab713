#!/usr/bin/env bash
# The exact eval commands behind the probe results in results/v0/README.md ("The reward-scale probe",
# "Turning at 100k"); none of them is submitted to a leaderboard. Probe policies are trained by
# `bash baselines/v0/reference.sh '*-deg-*'` and `'*-1m'`; a results file that exists is not redone,
# and a policy that has not landed yet is skipped with a line saying so.
# Usage: bash baselines/v0/probe_results.sh
set -euo pipefail
cd "$(dirname "$0")/../.."
TBENCH=${TBENCH:-.venv/bin/tbench}
WORKERS=${WORKERS:-}  # eval worker processes (empty: tbench eval's default); results do not depend on it
runs=baselines/v0/runs

evaluate() {  # evaluate OUT EVAL-ARGS...: skip an existing file or a missing policy
  local out=$1; shift
  local arg
  for arg in "$@"; do
    if [[ $arg == *=*.pt && ! -f ${arg#*=} ]]; then echo "not yet:   ${arg#*=}"; return 0; fi
  done
  if [ -f "$out" ]; then echo "have:      $out"; return 0; fi
  echo "evaluate:  $out"; "$TBENCH" eval ${WORKERS:+--workers "$WORKERS"} "$@" --out "$out"
}

# Each yaw-in-degrees turning policy on the real turning task (the nominal suite's cells, 20 episodes).
for algo in g-sac-2 m-sac td3 ppo; do
  for dir in ccw cw; do
    for seed in 0 1 2; do
      name=$algo-turn-$dir-deg-3bar-s$seed
      evaluate "results/v0/nominal-turn-$dir-only-$name.json" \
        --policy "turn-$dir=$runs/$name/policy.pt" --suite nominal-v0 --task "turn-$dir"
    done
  done
done

# Trajectory composition with the probe's turning policies and the same seed's tracking policy
# (trained on the paper's reward): does the planner follow its paths once its turning primitives turn?
for algo in g-sac-2 m-sac td3 ppo; do
  for seed in 0 1 2; do
    evaluate "results/v0/trajectory-probe-$algo-3bar-s$seed.json" \
      --policy "tracking=$runs/$algo-tracking-3bar-s$seed/policy.pt" \
      --policy "turn-ccw=$runs/$algo-turn-ccw-deg-3bar-s$seed/policy.pt" \
      --policy "turn-cw=$runs/$algo-turn-cw-deg-3bar-s$seed/policy.pt" --suite trajectory-v0
  done
done

# The 1M-step budget probe (G-SAC-2, the paper's turn-ccw reward) on its nominal cell.
name=g-sac-2-turn-ccw-3bar-s0-1m
evaluate "results/v0/nominal-turn-ccw-only-$name.json" \
  --policy "turn-ccw=$runs/$name/policy.pt" --suite nominal-v0 --task turn-ccw
