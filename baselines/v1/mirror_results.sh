#!/usr/bin/env bash
# The exact commands behind results/v1/nominal-mirror-ALGO-3bar-sK-300k.json (results/README.md):
# a grid seed's three 3-bar primitives, unchanged, on the nominal suite played on the mirror image
# of the 3-bar prism (`tbench generate --mirror`: the same robot with the other handedness).
# Usage: bash baselines/v1/mirror_results.sh ALGO SEED   (ALGO: g-sac-2 | m-sac | td3 | ppo)
# A results file that exists is kept; the mirror model is generated into runs/mirror/ if absent
# (its keyframes can differ in their last digits across machines, so results agree statistically).
set -euo pipefail
cd "$(dirname "$0")/../.."
TBENCH=${TBENCH:-.venv/bin/tbench}
WORKERS=${WORKERS:-0}
[ $# -eq 2 ] || { echo "usage: $0 ALGO SEED" >&2; exit 2; }
algo=$1 seed=$2
out=results/v1/nominal-mirror-$algo-3bar-s$seed-300k.json
policies=()
for task in tracking turn-ccw turn-cw; do
  policy=baselines/v1/runs/$algo-$task-3bar-s$seed-300k/policy.pt
  [ -f "$policy" ] || { echo "not yet:   $out (needs $policy)"; exit 0; }
  policies+=(--policy "$task=$policy")
done
if [ -f "$out" ]; then echo "have:      $out"; exit 0; fi
[ -f runs/mirror/prism3.xml ] || "$TBENCH" generate --bars 3 --mirror --no-preview --out runs/mirror
echo "evaluate:  $out"
"$TBENCH" eval --workers "$WORKERS" "${policies[@]}" --suite nominal --morphology runs/mirror/prism3.xml --out "$out"
