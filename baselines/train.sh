# Sourced by baselines/v1/*.sh: `train_run NAME ARGS...` trains runs/v1/NAME with `tbench train ARGS
# --steps $STEPS --threads $THREADS` unless it has finished (runs/v1/NAME/policy.pt, or the committed
# copy baselines/v1/runs/NAME/policy.pt on a fresh clone: skipped) or was killed (checkpoint: resumed
# with --resume), then copies config.json, curve.csv, policy.pt and any
# snapshots to baselines/v1/runs/NAME/ (the committed copy). Runs whose NAME does not match the
# shell pattern $ONLY are skipped, not deleted. $RESUME_ARGS go to every --resume (a new --steps).
# A run with no local checkpoint but a committed pack (baselines/v1/packed/NAME, written by
# baselines/v1/pack.sh on an earlier machine) is unpacked first and resumed; once it finishes, its
# pack is removed and its carry history (carried.json) is kept with the committed copy.
# Each run is held (flock on runs/v1/.NAME.lock) while a lane works on it: a second lane that reaches
# it says "busy:" and goes on to its next run, so lanes may share a pattern and split its runs.
train_run() {
  local name=$1 lock
  # shellcheck disable=SC2053  # $ONLY is a pattern on purpose
  [[ $name == $ONLY ]] || return 0
  mkdir -p runs/v1
  exec {lock}>"runs/v1/.$name.lock"
  if flock -n "$lock"; then
    _train_run "$@"
  else
    echo "busy:      $name (another lane has it)"
  fi
  exec {lock}>&-
}

_train_run() {  # train_run's work, under the run's lock
  local name=$1; shift
  local dir=runs/v1/$name keep=baselines/v1/runs/$name pack=baselines/v1/packed/$name
  if [ ! -f "$dir/policy.pt" ] && [ ! -f "$dir/checkpoint/state.pt" ] && [ -f "$pack/packed.json" ]; then
    rm -rf "$dir"; echo "unpack:    $name"; "$TBENCH" checkpoint unpack "$pack" "$dir"
  fi
  if [ -f "$dir/policy.pt" ]; then
    echo "done:      $name"
  elif [ -f "$keep/policy.pt" ]; then
    echo "done:      $name (committed)"; return 0
  elif [ -f "$dir/checkpoint/state.pt" ]; then
    # shellcheck disable=SC2086  # RESUME_ARGS are words on purpose
    echo "resume:    $name"; "$TBENCH" train --resume "$dir" --threads "$THREADS" ${RESUME_ARGS:-}
  else
    rm -rf "$dir"; echo "start:     $name"
    "$TBENCH" train "$@" --steps "$STEPS" --threads "$THREADS" --out "$dir"
  fi
  mkdir -p "$keep"
  cp "$dir/config.json" "$dir/curve.csv" "$dir/policy.pt" "$keep/"
  if [ -f "$dir/policy.onnx" ]; then cp "$dir/policy.onnx" "$keep/"; fi
  if [ -f "$dir/carried.json" ]; then cp "$dir/carried.json" "$keep/"; fi
  rm -rf "$pack"
  if [ -d "$dir/snapshots" ]; then mkdir -p "$keep/snapshots"; cp "$dir"/snapshots/*.pt "$keep/snapshots/"; fi
}
