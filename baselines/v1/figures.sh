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

# The v1 reference grid (300k env steps): learning curves per primitive, vs steps and wall-clock
# (paper Fig. 4; every seed landed so far, an algo's seeds pooled into their mean and min-max
# band), and the nominal suite's tracking dispersion and yaw rates of every algorithm's seed-0
# policies (Fig. 5).
for task in tracking turn-ccw turn-cw; do
  # shellcheck disable=SC2046  # word-split on purpose: one run directory per landed seed
  plot "grid_curves_${task//-/_}.png" curves $(landed $runs/{g-sac-2,m-sac,td3,ppo}-$task-3bar-s[0-9]-300k)
done
plot grid_nominal_s0.png nominal results/v1/nominal-{g-sac-2,m-sac,td3,ppo}-3bar-s0-300k.json
# The same over every landed seed, from the grid runs' own 300k files (tracking-only and turning-only:
# a primitive scored on its own cells; seeds as mean and min-max band, a single seed as its interval).
# shellcheck disable=SC2046  # word-split on purpose: one results file per landed run
plot grid_nominal_seeds.png nominal $(landed results/nominal-{tracking,turn-ccw,turn-cw}-only-{g-sac-2,m-sac,td3,ppo}-*-3bar-s[0-9]-300k-at-300k.json)
# Five times the budget (1.5M steps, seed 0): each landed 1.5M run's curve beside every landed 300k
# seed of G-SAC-2 and M-SAC on its primitive, as 25-episode means (a 1.5M run has 1,500-3,000
# episodes, and two 10-episode curves of that length hide each other; 25 keeps most of a 300k
# turning run's ~200 episodes).
for task in tracking turn-ccw turn-cw; do
  long=$(landed $runs/{g-sac-2,m-sac}-$task-3bar-s0-1500k)
  if [ -n "$long" ]; then
    # shellcheck disable=SC2046,SC2086  # word-split on purpose: one run directory per landed run
    plot "grid_budget_${task//-/_}.png" curves --smooth=25 $long $(landed $runs/{g-sac-2,m-sac}-$task-3bar-s[0-9]-300k)
  else
    echo "not yet:   $FIGURES/grid_budget_${task//-/_}.png (no 1.5M run of $task has landed)"
  fi
done
# Zero-shot transfer of the 3-bar G-SAC-2 tracking policy to 4 and 5 bars (Fig. 7), and the
# composed trajectories of the seed-0 primitives (Fig. 6).
plot grid_cross_morphology_g_sac_2_s0.png cross-morphology results/v1/cross-morphology-g-sac-2-3bar-s0-300k.json
plot grid_trajectory_m_sac_s0.png trajectory results/v1/trajectory-m-sac-3bar-s0-300k.json
plot grid_trajectory_g_sac_2_s0.png trajectory results/v1/trajectory-g-sac-2-3bar-s0-300k.json
# Robustness per perturbation family and level (Fig. 8): M-SAC's seed-0 primitives, G-SAC-2's beside them
# once they land.
plot grid_robustness_m_sac_s0.png robustness results/v1/robustness-m-sac-3bar-s0-300k.json
plot grid_robustness_s0.png robustness results/v1/robustness-{g-sac-2,m-sac}-3bar-s0-300k.json
# ... and over every seed of both that has landed (mean and min-max over seeds).
# shellcheck disable=SC2046  # word-split on purpose: one results file per landed seed
plot grid_robustness_seeds.png robustness $(landed results/v1/robustness-{g-sac-2,m-sac}-3bar-s[0-9]-300k.json)
# The depth ablation (tracking, 1, 2 and 3 message-passing layers): learning curves of every landed
# seed, once a G-SAC-1 or G-SAC-3 run has landed beside G-SAC-2's.
if [ -n "$(landed $runs/g-sac-{1,3}-tracking-3bar-s[0-9]-300k)" ]; then
  # shellcheck disable=SC2046  # word-split on purpose: one run directory per landed seed
  plot grid_depth_ablation.png curves $(landed $runs/g-sac-{1,2,3}-tracking-3bar-s[0-9]-300k)
else
  echo "not yet:   $FIGURES/grid_depth_ablation.png (no G-SAC-1 or G-SAC-3 run has landed)"
fi
# The learning check of M-SAC's compiled update (issue 21; baselines/v1/learning_check.py): its three
# 100k-step tracking runs (baselines/v1/checks/) beside the grid's eager M-SAC seeds 0-4 (300k).
plot check_m_sac_compile.png curves $runs/m-sac-tracking-3bar-s[0-4]-300k baselines/v1/checks/m-sac-compile-tracking-3bar-s[0-2]-100k
# The learning check of G-SAC-2's products on oneDNN (issue 21; --matmul onednn): its three 100k-step
# tracking runs (baselines/v1/checks/) beside the grid's G-SAC-2 seeds 0-4 on the BLAS (300k).
plot check_g_sac_2_onednn.png curves $runs/g-sac-2-tracking-3bar-s[0-4]-300k baselines/v1/checks/g-sac-2-onednn-tracking-3bar-s[0-2]-100k
# The learning check of G-SAC-2's compiled update (issue 21; --compile): its three 100k-step tracking
# runs (baselines/v1/checks/) beside the grid's eager G-SAC-2 seeds 0-4 (300k).
plot check_g_sac_2_compile.png curves $runs/g-sac-2-tracking-3bar-s[0-4]-300k baselines/v1/checks/g-sac-2-compile-tracking-3bar-s[0-2]-100k
