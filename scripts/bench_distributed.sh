#!/usr/bin/env bash
# Steps/s and samples/s of `amvs train` as 1 process x C threads against C processes x 1
# thread on this machine (C = its cores), at the same global batch, and the share of each
# step the processes spent in collectives (docs/PERFORMANCE.md, "Training on several
# processes"). The training configuration is the default weights' (160x128 crops of 320x256
# renders, D = 64, the refinement, relative L1).
#   scripts/bench_distributed.sh [WORK_DIR]      (default: a temporary folder, removed)
# env: AMVS (build/amvs), STEPS (30 supervised steps; meta: a third of them), PROCESSES (the
#      cores), MODES ("sup meta")
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
AMVS=${AMVS:-$root/build/amvs}
steps=${STEPS:-30}
procs=${PROCESSES:-$(nproc)}
modes=${MODES:-sup meta}
if [ -n "${1:-}" ]; then
  work=$(realpath -m "$1")
  mkdir -p "$work"
else
  work=$(mktemp -d)
  trap 'rm -rf "$work"' EXIT
fi
if [ ! -d "$work/data/indoor-room" ]; then
  "$AMVS" render --domain indoor-room --scenes 4 --views 16 --width 320 --height 256 \
    --out "$work/data/indoor-room" >"$work/render.log" 2>&1
fi
train=()
for scene in "$work"/data/indoor-room/*/; do train+=(--train "$scene"); done
common=("${train[@]}" --width 320 --height 256 --crop-width 160 --crop-height 128
        --num-depths 64 --depth-sampling inverse_depth --depth-min 0.25 --depth-max 80
        --per-sample-range true --range-jitter 2 --refine true --sup-loss relative_l1
        --val-every 0 --checkpoint-every 0 --log-every 1000 --seed 1)

# Mean seconds per step, samples/s and collective share over the steps after the first fifth
# (the sample cache fills during the first ones).
summarise() {  # LABEL RUN_DIR SAMPLES_PER_STEP
  /usr/bin/python3 - "$@" <<'EOF'
import csv, sys
label, run, per_step = sys.argv[1], sys.argv[2], float(sys.argv[3])
rows = list(csv.DictReader(open(run + "/train.csv")))
rows = rows[max(1, len(rows) // 5):]
sec = sum(float(r["seconds"]) for r in rows) / len(rows)
comm = sum(float(r.get("comm_seconds") or 0) for r in rows) / len(rows)
print(f"{label:<34} {sec:8.3f} s/step {1 / sec:8.3f} steps/s {per_step / sec:8.3f} samples/s"
      f"   collectives {100 * comm / sec:5.1f} % of a step")
EOF
}

echo "CPU: $(lscpu | sed -n 's/^Model name: *//p' | head -n 1), $(nproc) cores; $steps steps" \
     "(meta: $((steps / 3)))"
for mode in $modes; do
  if [ "$mode" = meta ]; then
    n=$((steps / 3)); share=(--meta-k 3); one=(--meta-batch "$procs")
    per_step=$((procs * 4))  # 3 inner + 1 outer sample per task
  else
    n=$steps; share=(); one=(--accumulate "$procs"); per_step=$procs
  fi
  rm -rf "$work/$mode-1" "$work/$mode-$procs"
  "$AMVS" train --mode "$mode" "${common[@]}" "${share[@]}" "${one[@]}" --iterations "$n" \
    --threads "$procs" --out "$work/$mode-1" >"$work/$mode-1.log" 2>&1
  AMVS=$AMVS THREADS_PER_PROCESS=1 bash "$root/scripts/train_distributed.sh" "$procs" \
    --mode "$mode" "${common[@]}" "${share[@]}" --iterations "$n" --out "$work/$mode-$procs" \
    >"$work/$mode-$procs.log" 2>&1
  summarise "$mode: 1 process x $procs threads" "$work/$mode-1" "$per_step"
  summarise "$mode: $procs processes x 1 thread" "$work/$mode-$procs" "$per_step"
done
