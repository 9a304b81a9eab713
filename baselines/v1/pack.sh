#!/usr/bin/env bash
# Pack every unfinished SAC run of runs/v1 into baselines/v1/packed/NAME (tbench checkpoint pack), so
# that the next machine continues it: baselines/v1/reference.sh unpacks a pack when it finds no local
# checkpoint. Safe while the runs train (each pack copies a consistent checkpoint). Run it before a
# session ends, then commit baselines/v1/packed/. Packing over an older pack keeps its action
# chunks and adds one (~22 bytes a step) plus the networks (~2.6 MB), so git grows only by what is
# new. MAX_STEPS skips runs longer than that (unpacking replays every step so far: ~450 steps/s on a
# Zen 1 EPYC, ~1,300 on a Zen 3). An optional argument is a shell pattern on run names.
set -euo pipefail
cd "$(dirname "$0")/../.."
TBENCH=${TBENCH:-.venv/bin/tbench}
ONLY=${1:-*}
MAX_STEPS=${MAX_STEPS:-1500000}
failed=0
for dir in runs/v1/*/; do
  name=$(basename "$dir")
  # shellcheck disable=SC2053  # $ONLY is a pattern on purpose
  [[ $name == $ONLY ]] || continue
  [ -f "$dir/checkpoint/state.pt" ] && [ ! -f "$dir/policy.pt" ] || continue
  read -r algo steps < <(${PYTHON:-.venv/bin/python} -c \
    'import json, sys; c = json.load(open(sys.argv[1])); print(c["algo"], c["steps"])' "$dir/config.json")
  case $algo in g-sac|m-sac) ;; *) echo "skip:      $name ($algo is not SAC)"; continue ;; esac
  if [ "$steps" -gt "$MAX_STEPS" ]; then echo "skip:      $name (over MAX_STEPS=$MAX_STEPS steps)"; continue; fi
  "$TBENCH" checkpoint pack "$dir" "baselines/v1/packed/$name" || { echo "FAILED:    $name"; failed=1; }
done
exit $failed  # one run that did not pack does not stop the others
