#!/usr/bin/env bash
# The main job on built-in simulated data: set up (idempotent), generate a small
# TurtleBot patrol data set (one hallway, observed from 4 vantage points dealt out in
# turn, with little camera jitter, as an observer parked at marked spots; 3 Hz frames),
# look at it, and 5-fold cross-validate SA-Net on it (episode split).
# About 15 minutes on 2 CPU cores (15 min 13 s measured on an idle machine).
# OUT (default runs/main) holds everything.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export MUJOCO_GL=egl
OUT=${OUT:-runs/main}
EPISODES=${EPISODES:-30}
FRAMES=${FRAMES:-40}
S=.venv/bin/sanet
$S generate patrol --episodes "$EPISODES" --out "$OUT/data" --frames "$FRAMES" --fps 3 --seed 0 \
  --set vantages=west_end,east_end,west_corner,east_corner --set appearance_seed=0 --set vantage_order=cycle \
  --set 'camera_height=[0.7,0.8]' --set yaw_jitter_deg=2 --set tilt_jitter_deg=1 --set camera_jitter=0.02 \
  --workers 2 --resume --no-progress
$S inspect "$OUT/data" --sheet "$OUT/contact_sheet.png"
$S cv "$OUT/data" --folds 5 --size quick --epochs "${EPOCHS:-5}" --seed 0 --out "$OUT/cv" --resume --no-progress
echo "report: $OUT/cv/report.md, confusion matrices: $OUT/cv/confusion.png, data: $OUT/data"
