#!/usr/bin/env bash
# Renders the training corpus of the default weights: the four training domains
# (object-turntable, indoor-room, outdoor-facades, kitchen-clutter) with `amvs render --realism`
# (photographs from the installed wallpaper packages on 55 % of the surfaces, untextured and
# glossy or mirror-like surfaces, exposure drift, sensor noise, motion blur, pauses and pure
# rotations), in the MVSNet layout `amvs train` reads. warehouse-aisle and low-light-noisy stay
# held out. Resumable (amvs render --resume): a scene whose folder holds .complete is kept.
#   scripts/render_corpus.sh [OUT_DIR]            (default: output/corpus)
# env: AMVS (build/amvs), SCENES (train scenes per domain, 60), VAL_SCENES (4), VIEWS (24),
#      WIDTH x HEIGHT (320 x 256), THREADS (render threads, 0 = all cores), DOMAINS
# 4 domains x 60 scenes x 24 views = 5,760 training samples (every view is a reference).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
out=${1:-$root/output/corpus}
AMVS=${AMVS:-$root/build/amvs}
scenes=${SCENES:-60}
val_scenes=${VAL_SCENES:-4}
views=${VIEWS:-24}
domains=${DOMAINS:-object-turntable indoor-room outdoor-facades kitchen-clutter}
common=(--format mvsnet --realism --views "$views" --width "${WIDTH:-320}" --height "${HEIGHT:-256}"
        --num-depths 64 --threads "${THREADS:-0}")
mkdir -p "$out"
log=$out/render.log
start=$(date +%s)
render_split() {  # split first_seed count
  local split=$1 first=$2 count=$3 d chunk n
  # Chunks of 10 scenes, domain after domain, so that an interrupted run leaves every domain
  # represented; one process per chunk decodes the photographs once for its scenes.
  for ((chunk = 0; chunk < count; chunk += 10)); do
    n=$(( count - chunk < 10 ? count - chunk : 10 ))
    for d in $domains; do
      "$AMVS" render --domain "$d" --scenes "$n" --seed $((first + chunk)) --resume "${common[@]}" \
        --out "$out/$split/$d" >>"$log" 2>&1 ||
        { echo "render_corpus.sh: $split $d failed; see $log" >&2; exit 1; }
      echo "$(date +%T) $split $d: $(find "$out/$split/$d" -name .complete | wc -l) scenes" \
        "($(( $(date +%s) - start )) s)"
    done
  done
}
render_split val 1000 "$val_scenes"
render_split train 0 "$scenes"
n_train=$(find "$out/train" -name '.complete' | wc -l)
n_val=$(find "$out/val" -name '.complete' | wc -l)
echo "render_corpus.sh: $n_train training and $n_val validation scenes of $views views in $out"
