#!/usr/bin/env bash
# The main job on built-in simulated data: set up (idempotent), generate a small
# TurtleBot patrol data set (the lab hallway preset: one building, four vantage points
# dealt out in turn, an observer parked at marked spots; 3 Hz frames), look at it, and
# 5-fold cross-validate the sanet+ recogniser on it (split by episode), raw and
# sequence-decoded, and live (each fold's held-out episodes streamed through the runtime
# `sanet stream` runs: MOG2, tracker, online decoder; misses counted wrong), each fold trained for at most EPOCHS epochs (14: on the patrol
# development set 14 epochs decode better than 30; docs/design/training.md) within a
# wall-clock budget. About 14 minutes on a 2-core AMD EPYC with bf16 (README, "Results");
# longer on a CPU without native bf16, which trains in fp32.
# OUT (default runs/main) holds everything; BUDGET_MIN sets the minutes per fold; ROBOT and
# TASK (a built-in name or a file: sanet generate --robot/--task) another body and building,
# e.g. ROBOT=pioneer TASK=lab_bend.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export MUJOCO_GL=egl
OUT=${OUT:-runs/main}
EPISODES=${EPISODES:-50}
FRAMES=${FRAMES:-40}
S=.venv/bin/sanet
$S generate patrol --episodes "$EPISODES" --out "$OUT/data" --frames "$FRAMES" --fps 3 --seed 0 \
  --preset lab_hallway --robot "${ROBOT:-turtlebot}" --task "${TASK:-patrol}" --workers 2 \
  --resume --no-progress
$S inspect "$OUT/data" --sheet "$OUT/contact_sheet.png"
$S cv "$OUT/data" --folds 5 --size quick --arch sanet+ --budget-min "${BUDGET_MIN:-2.2}" \
  --epochs "${EPOCHS:-14}" \
  --seed 0 --out "$OUT/cv" --resume --no-progress
echo "report: $OUT/cv/report.md (learning curves: curves.png, confusion matrices: confusion.png), data: $OUT/data"
