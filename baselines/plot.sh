# Sourced by baselines/v*/figures.sh: `plot NAME.png KIND INPUT...` draws $FIGURES/NAME.png with
# `tbench plot KIND INPUT...`, or says "not yet" when an input has not landed. An argument written
# --OPTION=VALUE is passed to `tbench plot` as it is (not an input).
# `landed PATH...` prints the paths that exist (a figure drawn from whatever has landed so far).
plot() {
  local out=$FIGURES/$1 kind=$2; shift 2
  local input
  if [ $# -eq 0 ]; then echo "not yet:   $out (no input has landed)"; return 0; fi
  for input in "$@"; do
    case $input in --*=*) continue ;; esac
    if [ ! -e "$input" ]; then echo "not yet:   $out ($input)"; return 0; fi
  done
  echo "plot:      $out"; "$TBENCH" plot "$kind" "$@" --out "$out" --overwrite > /dev/null
}

landed() {
  local path
  for path in "$@"; do if [ -e "$path" ]; then echo "$path"; fi; done
}
