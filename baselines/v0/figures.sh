#!/usr/bin/env bash
# The exact commands behind every figure in results/v0/figures/ (results/v0/README.md, README.md), from the
# committed runs in baselines/v0/runs/ and results files in results/v0/. A figure whose inputs have not all
# landed yet is skipped with a line saying so; every other figure is redrawn (the PNGs are
# deterministic: the same inputs and matplotlib give the same bytes).
# Usage: bash baselines/v0/figures.sh   (FIGURES=DIR writes them elsewhere, e.g. to compare)
set -euo pipefail
cd "$(dirname "$0")/../.."
TBENCH=${TBENCH:-.venv/bin/tbench}
FIGURES=${FIGURES:-results/v0/figures}
runs=baselines/v0/runs

# shellcheck source=../plot.sh
source baselines/plot.sh

# Paper Fig. 4: every reference algo on the three primitives under the paper's rewards, seeds 0-2.
plot learning_curves.png curves $runs/{g-sac-2,m-sac,td3,ppo}-{tracking,turn-ccw,turn-cw}-3bar-s?
plot depth_ablation.png curves $runs/g-sac-{1,2,3}-tracking-3bar-s?
# Paper Fig. 5, 7, 8 and 6.
plot tracking_turning.png nominal results/v0/nominal-{g-sac-2,m-sac,td3,ppo}-3bar-s?.json
plot cross_morphology.png cross-morphology results/v0/cross-morphology-g-sac-2-3bar-s0.json
plot robustness.png robustness results/v0/robustness-{g-sac-2,m-sac}-3bar-s?.json
plot trajectories.png trajectory results/v0/trajectory-g-sac-2-3bar-s0.json
# The probes of results/v0/README.md: the yaw term in degrees, and 1M steps under the paper's reward.
plot reward_scale_probe.png curves $runs/{g-sac-2,m-sac,td3,ppo}-turn-{ccw,cw}-deg-3bar-s?
plot budget_probe_1m.png curves $runs/g-sac-2-turn-ccw-3bar-s0-1m
