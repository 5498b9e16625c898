#!/usr/bin/env bash
# The paper's Table 2 at the paper's scale: about 60,000 patrol samples (350 episodes x 100
# frames at 3 Hz, two patrollers, the lab hallway preset) and 10,000 manipulation samples
# (100 episodes x 100 frames), fold 0 of a 5-fold CV of each network under the paper's frame
# split and under the episode split; the paper's network trained until its validation
# accuracy stops improving (patience 8 epochs, its one cycle planned over at most 40 epochs),
# sanet+ with its own recipe.
# Every step resumes where it stopped (generation per episode, a training from its last
# epoch), so the script can be run again until it has finished; a finished step is skipped.
#   bash scripts/paper_scale.sh                      # every step, in order
#   bash scripts/paper_scale.sh patrol_paper_frame   # only the named steps
# OUT (default runs/paper_scale) holds everything; THREADS the torch threads per training
# (two steps side by side on 2 cores: THREADS=1 each); EPOCHS the epochs the paper network's
# cycle is planned over (default 40). docs/paper_scale/ has the results.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh >/dev/null
export MUJOCO_GL=egl
OUT=${OUT:-runs/paper_scale}
S=.venv/bin/sanet
generate() {  # the step's data set (complete: nothing to do)
  local want=350; [ "$1" = manipulation ] && want=100
  local have; have=$(find "$OUT/data/$1/episodes" -maxdepth 2 -name episode.json 2>/dev/null | wc -l)
  [ "$have" -ge "$want" ] && return 0
  case $1 in
  patrol) $S generate patrol --episodes 350 --frames 100 --fps 3 --seed 0 --preset lab_hallway \
    --workers "${WORKERS:-1}" --out "$OUT/data/patrol" --resume --no-progress ;;
  manipulation) $S generate manipulation --episodes 100 --frames 100 --fps 3 --seed 0 \
    --workers "${WORKERS:-1}" --out "$OUT/data/manipulation" --resume --no-progress ;;
  esac
}

common=(--size quick --folds 5 --only-folds 0 --seed 0 --memory-mapped --threads "${THREADS:-0}" --no-progress)
paper=(--arch paper --epochs "${EPOCHS:-40}" --patience 8 --val-fraction 0.15 --class-weights inverse)
plus=(--arch sanet+ --epochs 14)
steps=("$@")
[ ${#steps[@]} -gt 0 ] || steps=(patrol_paper_frame patrol_paper_episode patrol_plus_episode
  manipulation_paper_frame manipulation_paper_episode manipulation_plus_episode)
for step in "${steps[@]}"; do
  IFS=_ read -r data arch split <<<"$step"
  out="$OUT/cv/$step"
  if [ -f "$out/fold0/result.json" ]; then echo "$step: finished"; continue; fi
  generate "$data"
  if [ "$arch" = paper ]; then recipe=("${paper[@]}"); else recipe=("${plus[@]}"); fi
  timed=()  # GNU time's wall clock and peak memory of the step, where it is installed
  [ -x /usr/bin/time ] && timed=(/usr/bin/time -a -v -o "$OUT/$step.time")
  "${timed[@]}" $S cv "$OUT/data/$data" --split "$split" "${recipe[@]}" "${common[@]}" --out "$out"
done
