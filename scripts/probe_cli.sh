#!/usr/bin/env bash
# Replays the bad inputs that once gave a silent wrong result or an opaque message
# (docs/RELIABILITY.md, "Probes"), and checks that each now fails with a message naming what
# is wrong, writes nothing it should not, or gives the right result. Run by ctest
# (probe_cli_test) against the amvs it was built with:
#   scripts/probe_cli.sh [AMVS]    (default: build/amvs)
# Exit status 1 with one line per case that regressed.
set -uo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
AMVS=${1:-$root/build/amvs}
work=$(mktemp -d "${TMPDIR:-/tmp}/amvs_probe.XXXXXX")
trap 'rm -rf "$work"' EXIT
failed=0 cases=0

# fails WORDS -- COMMAND...: the command must exit non-zero and print WORDS (a fixed string).
fails() {
  local words=$1; shift 2
  cases=$((cases + 1))
  local out rc
  out=$("$@" 2>&1); rc=$?
  if [ "$rc" -eq 0 ]; then
    echo "REGRESSED (exit 0): $*"; failed=$((failed + 1))
  elif [[ "$out" != *"$words"* ]]; then
    echo "REGRESSED (message lacks '$words'): $*"; echo "  got: ${out:0:300}"
    failed=$((failed + 1))
  fi
}
# absent FILE: a refused command must not have written FILE.
absent() {
  cases=$((cases + 1))
  if [ -e "$1" ]; then echo "REGRESSED (wrote $1)"; failed=$((failed + 1)); fi
}

# Checkpoints that every loader would refuse are not written (the option is named).
for d in 0 7 -8 100000; do
  fails "--num-depths" -- "$AMVS" init-weights "$work/d$d.pt" --num-depths "$d"
  absent "$work/d$d.pt"
done
fails "give the checkpoint file" -- "$AMVS" init-weights ""
"$AMVS" init-weights "$work/w.pt" --num-depths 16 >/dev/null 2>&1 ||
  { echo "REGRESSED: init-weights of a valid checkpoint failed"; failed=$((failed + 1)); }
for args in "--width 33" "--width 0" "--depth-min 5 --depth-max 1" "--depth-min -1" \
            "--depth-max inf"; do
  # shellcheck disable=SC2086
  fails "nothing was written" -- "$AMVS" import-weights "$work/w.pt" "$work/imported.pt" $args
  absent "$work/imported.pt"
done
cp "$work/w.pt" "$work/copy.pt"
fails "is the input state dict itself" -- "$AMVS" import-weights "$work/w.pt" "$work/w.pt"
cmp -s "$work/w.pt" "$work/copy.pt" ||
  { echo "REGRESSED: import-weights a.pt a.pt changed its input"; failed=$((failed + 1)); }
cases=$((cases + 1))

# Numbers that used to be replaced by defaults without a word.
fails "--views" -- "$AMVS" render --views 0 --out "$work/r"
fails "--noise" -- "$AMVS" render --noise -1 --out "$work/r"
fails "--threads" -- "$AMVS" render --threads -1 --out "$work/r"
fails "--max-width" -- "$AMVS" infer "$work" --max-width 20 -o "$work/i"
printf 'mode: sup\nlr: -1\n' > "$work/lr.yaml"
fails "lr: must be in" -- "$AMVS" train --config "$work/lr.yaml" --train "$work" --out "$work/t"

# Damaged or broken weights are named, not used.
"$AMVS" check "$work/w.pt" > "$work/check.txt" 2>&1
cases=$((cases + 1))
grep -q "tensor checksums verified" "$work/check.txt" ||
  { echo "REGRESSED: amvs check does not verify tensor checksums"; failed=$((failed + 1)); }
/usr/bin/python3 - "$work/w.pt" "$work/damaged.pt" <<'EOF'
import sys
data = bytearray(open(sys.argv[1], "rb").read())
for i in range(len(data) // 2, len(data) // 2 + 2000):
    data[i] ^= 0x5A
open(sys.argv[2], "wb").write(data)
EOF
fails "checksum" -- "$AMVS" check "$work/damaged.pt"

# A trace that cannot be written is an error, not a claim that it was.
fails "could not write the trace" -- "$AMVS" bench --config 64x64x8x1 --threads 1 \
  --trace "$work/no_such_folder/trace.json"

# Sizes no machine holds are refused with the memory estimate, before LibTorch fails inside.
fails "needs about" -- "$AMVS" bench --config 100000x100000x8x1 --threads 1
fails "out of range" -- "$AMVS" bench --config 99999999999x64x8x1 --threads 1

# A state dict of one tensor (Python pickles it with an opcode LibTorch lacks) is named.
if /usr/bin/python3 -c 'import torch' >/dev/null 2>&1; then
  /usr/bin/python3 -c "import torch; torch.save({'w': torch.ones(2)}, '$work/one.pt')"
  fails "a dict with a single entry" -- "$AMVS" import-weights "$work/one.pt" \
    "$work/one_imported.pt"
  absent "$work/one_imported.pt"
fi

# Over a file-size limit: a clear error (rc 2) like a full disk, no temporary file left.
mkdir -p "$work/fsize"
fails "File too large" -- bash -c "ulimit -f 100; exec \"$AMVS\" init-weights \"$work/fsize/w.pt\""
cases=$((cases + 1))
if [ -n "$(ls -A "$work/fsize")" ]; then
  echo "REGRESSED: a write over the file-size limit left $(ls "$work/fsize")"; failed=$((failed + 1))
fi

# Huge declared sizes are clear errors, not allocation failures.
printf 'ply\nformat ascii 1.0\nelement vertex 1000000000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n' > "$work/huge.ply"
fails "truncated ASCII body" -- "$AMVS" check "$work/huge.ply"
# The bag tools exist only in builds with ROS (not in the core-only build).
if "$AMVS" --help 2>/dev/null | grep -q "make-bag"; then
  fails "--rate" -- "$AMVS" make-bag "$work" -o "$work/x.bag" --rate 1e-300
fi

# A small rendered scan for the commands that need data.
if "$AMVS" render --domain object-turntable --views 4 --width 64 --height 64 --num-depths 16 \
     --supersampling 1 --out "$work/scan" >/dev/null 2>&1; then
  scan=$work/scan/object-turntable_0
  # The train summary lists only what the run wrote: no validation, no val.csv or model_best.pt.
  "$AMVS" train --train "$scan" --init "$work/w.pt" --iterations 1 --val-every 0 --width 64 \
    --height 64 --crop-width 0 --crop-height 0 --num-sources 2 --threads 1 \
    --out "$work/train" > "$work/train.txt" 2>&1
  cases=$((cases + 1))
  if ! grep -q "outputs: .*model_last.pt" "$work/train.txt" ||
     grep -q "outputs: .*\(model_best.pt\|val.csv\)" "$work/train.txt"; then
    echo "REGRESSED: the train summary lists files --val-every 0 does not write"
    grep "outputs" "$work/train.txt"; failed=$((failed + 1))
  fi
  # A training step that no memory holds is refused before anything is written.
  fails "needs about" -- "$AMVS" train --train "$scan" --init "$work/w.pt" --iterations 1 \
    --val-every 0 --width 16384 --height 16384 --num-sources 2 --threads 1 --out "$work/big"
  absent "$work/big/model_last.pt"
  # fuse -o with an extension other than .ply is refused, not made a folder.
  "$AMVS" infer "$scan" -c "$work/w.pt" -o "$work/inferred" --threads 1 >/dev/null 2>&1
  fails "neither a .ply file" -- "$AMVS" fuse "$work/inferred" -o "$work/f.txt"
  absent "$work/f.txt"
else
  echo "REGRESSED: amvs render of the probe scan failed"; failed=$((failed + 1))
fi

echo "probe_cli: $((cases - failed)) of $cases cases hold"
[ "$failed" -eq 0 ]
