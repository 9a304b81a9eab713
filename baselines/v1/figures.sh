#!/usr/bin/env bash
# The exact commands behind every figure in results/figures/ (v1; results/README.md), from the
# committed runs in baselines/v1/runs/. A figure whose inputs have not all landed yet is skipped
# with a line saying so; every other figure is redrawn (same inputs and matplotlib: same bytes).
# Usage: bash baselines/v1/figures.sh   (FIGURES=DIR writes them elsewhere, e.g. to compare)
set -euo pipefail
cd "$(dirname "$0")/../.."
TBENCH=${TBENCH:-.venv/bin/tbench}
FIGURES=${FIGURES:-results/figures}
runs=baselines/v1/runs

# shellcheck source=../plot.sh
source baselines/plot.sh

# The v1 learnability probes (100k steps, seed 0): turning curves of M-SAC and G-SAC-2, and G-SAC-2
# without the alive bonus and stop.
plot probes_turn_ccw.png curves $runs/{m-sac,g-sac-2}-turn-ccw-3bar-s0
plot probes_turn_cw.png curves $runs/{m-sac,g-sac-2}-turn-cw-3bar-s0
plot probes_turn_ccw_noalive.png curves $runs/g-sac-2-turn-ccw-noalive-3bar-s0
