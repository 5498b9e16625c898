#!/usr/bin/env bash
# Cross-embodiment, live and end to end (MOG2, tracker, online decoder; misses counted
# wrong): 100 lab-hallway episodes x 40 frames (seed 1), half the TurtleBot and half the
# Pioneer-like robot dealt in shuffled rounds; sanet+ cross-validated on them (5 folds by
# episode, the main job's recipe with the budget doubled for the doubled data), each fold's
# model streamed over its held-out episodes of each body apart; and a TurtleBot-only model
# (MODEL, default the main job's fold 0) streamed over every episode of each body, none of
# which it saw. Prints one table (python scripts/cross_embodiment.py OUT).
# OUT (default runs/mixed) holds everything; every step resumes or is skipped when done.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh >/dev/null
export MUJOCO_GL=egl
OUT=${OUT:-runs/mixed}
MODEL=${MODEL:-runs/main/cv/fold0/model}
S=.venv/bin/sanet
$S generate patrol --episodes 100 --frames 40 --fps 3 --seed 1 --preset lab_hallway \
  --set robot=turtlebot,pioneer --workers 2 --out "$OUT/data" --resume --no-progress
$S cv "$OUT/data" --folds 5 --size quick --arch sanet+ --budget-min 4.4 --epochs 14 --seed 0 \
  --out "$OUT/cv" --resume --no-progress
body_episodes() {  # the episodes of body $2 among those listed in $1 (or all, for "all")
  .venv/bin/python - "$OUT/data" "$1" "$2" <<'EOF'
import json, sys
from pathlib import Path
root, which, body = Path(sys.argv[1]), sys.argv[2], sys.argv[3]
names = sorted(p.name for p in (root / "episodes").glob("ep_*") if (p / "episode.json").exists())
if which != "all":
    names = json.loads(Path(which).read_text())["test_episodes"]
print(" ".join(n for n in names
               if json.loads((root / "episodes" / n / "episode.json").read_text())["robot"] == body))
EOF
}
for body in turtlebot pioneer; do
  for f in 0 1 2 3 4; do
    out="$OUT/live/fold$f-$body"
    [ -f "$out/live.json" ] && continue
    # shellcheck disable=SC2046
    $S evaluate --live "$OUT/cv/fold$f/model" "$OUT/data" \
      --episodes $(body_episodes "$OUT/cv/fold$f/result.json" "$body") --out "$out" >/dev/null
  done
  out="$OUT/live/turtlebot_model-$body"
  if [ ! -f "$out/live.json" ]; then
    # shellcheck disable=SC2046
    $S evaluate --live "$MODEL" "$OUT/data" --episodes $(body_episodes all "$body") --out "$out" \
      >/dev/null
  fi
done
.venv/bin/python scripts/cross_embodiment.py "$OUT"
