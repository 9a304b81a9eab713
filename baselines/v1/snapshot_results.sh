#!/usr/bin/env bash
# What the budget buys: score a finished v1 grid run's snapshots (100k, 200k, ...) and its final
# policy on the nominal suite's cells of the run's own task. The exact commands behind
# results/nominal-TASK-only-RUN-at-STEPk.json (results/README.md, "v1 reference grid").
# Usage: bash baselines/v1/snapshot_results.sh RUN...   (RUN: a name in baselines/v1/runs/)
# A results file that exists is kept if it names the committed policy file (one scored early from
# runs/v1/ while the run trained is scored again); WORKERS=N sets tbench eval's worker processes.
# SEED=N (default 0, the grid's) plays the cells from base seed N instead, new starts for the same
# policies, into ...-at-STEPk-seedN.json: whether a difference between snapshots is the policy's or
# the suite's fixed starts' (budget_stats.py pools the seeds).
set -euo pipefail
cd "$(dirname "$0")/../.."
TBENCH=${TBENCH:-.venv/bin/tbench}
WORKERS=${WORKERS:-0}
SEED=${SEED:-0}
[[ $SEED =~ ^[0-9]+$ ]] || { echo "SEED: expected a non-negative integer, got '$SEED'" >&2; exit 2; }
SEED=$((10#$SEED))  # 01 is 1
suffix=; [ "$SEED" = 0 ] || suffix=-seed$SEED
[ $# -ge 1 ] || { echo "usage: $0 RUN..." >&2; exit 2; }
field() {  # field FILE KEY...: the value at KEY/KEY/... of a JSON file
  .venv/bin/python -c "import functools, json, sys
print(functools.reduce(lambda d, k: d[k], sys.argv[2:], json.load(open(sys.argv[1]))))" "$@"
}
for name in "$@"; do
  run=baselines/v1/runs/$name
  [ -f "$run/policy.pt" ] || { echo "not yet:   $name"; continue; }
  task=$(field "$run/config.json" task)
  steps=$(field "$run/config.json" steps)
  for policy in "$run"/snapshots/policy-*.pt "$run/policy.pt"; do
    [ -f "$policy" ] || continue
    at=$(basename "$policy" .pt); at=${at#policy-}; [ "$at" = policy ] && at=$steps
    out=results/nominal-$task-only-$name-at-$((at / 1000))k$suffix.json
    again=()
    if [ -f "$out" ]; then
      scored=$(field "$out" policy path)
      if [ "$scored" = "$policy" ]; then echo "have:      $out"; continue; fi
      # scored early from the training folder (runs/v1/, not committed): score the committed copy
      echo "again:     $out (it names $scored)"; again=(--overwrite)
    else
      echo "evaluate:  $out"
    fi
    "$TBENCH" eval "$policy" --suite nominal --task "$task" --workers "$WORKERS" --seed "$SEED" --out "$out" \
      "${again[@]}"
  done
done
