#!/usr/bin/env bash
# The network's speed beside other work on the same cores (docs/PERFORMANCE.md, "Under load"):
# `amvs bench` (fast path, forward only) alone, beside a busy loop on one core, and beside a
# second network process with its own thread pool, for each thread count and OpenMP waiting
# policy. Prints a table of the median forward time and its ratio to the same setting alone.
#   scripts/bench_under_load.sh [--config 320x256x64x4] [--repeats 7] [--threads "1 2"]
# Run it on an otherwise idle machine (stop training first); the figures compare within one run.
# env: AMVS (build/amvs), OUT (output/bench_under_load)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
AMVS=${AMVS:-$root/build/amvs}
config=320x256x64x4 repeats=7 thread_counts="1 2"
while [ $# -gt 0 ]; do
  case $1 in
    --config) config=$2; shift 2 ;;
    --repeats) repeats=$2; shift 2 ;;
    --threads) thread_counts=$2; shift 2 ;;
    -h|--help) sed -n 2,8p "$0"; exit 0 ;;
    *) echo "bench_under_load.sh: unknown option $1 (see --help)" >&2; exit 2 ;;
  esac
done
out=$(realpath -m "${OUT:-$root/output/bench_under_load}")
mkdir -p "$out"

forward_ms() {  # JSON -> median forward milliseconds of the fast path
  /usr/bin/python3 -c "import json, sys; r = json.load(open(sys.argv[1]))['results'][0]; \
print('%.1f' % (1000 * r['fast_forward_median_s']))" "$1"
}

bench() {  # THREADS POLICY NAME -> prints the forward ms
  local threads=$1 policy=$2 name=$3
  env ${policy:+OMP_WAIT_POLICY=$policy} "$AMVS" bench --device cpu --config "$config" \
    --fast-only --no-backward --threads "$threads" --repeats "$repeats" --json "$out/$name.json" \
    >"$out/$name.log" 2>&1
  forward_ms "$out/$name.json"
}

rows=()
for threads in $thread_counts; do
  for policy in "" passive; do
    label="threads $threads, OMP_WAIT_POLICY ${policy:-unset}"
    tag="t${threads}_${policy:-default}"
    alone=$(bench "$threads" "$policy" "${tag}_alone")
    # Beside a busy loop on one core.
    ( while :; do :; done ) & busy=$!
    loop=$(bench "$threads" "$policy" "${tag}_busy")
    kill $busy; wait $busy 2>/dev/null || true
    # Beside a second network process (2 threads, the same policy) running for the whole time.
    ( while :; do env ${policy:+OMP_WAIT_POLICY=$policy} "$AMVS" bench --device cpu \
        --config "$config" --fast-only --no-backward --threads 2 --repeats 50 >/dev/null 2>&1; done ) &
    other=$!
    sleep 3
    second=$(bench "$threads" "$policy" "${tag}_second")
    pkill -P $other 2>/dev/null || true; kill $other 2>/dev/null || true; wait $other 2>/dev/null || true
    ratio() { awk -v a="$1" -v b="$2" 'BEGIN {printf (a > 0 ? "%.2fx" : "n/a"), b / a}'; }
    rows+=("| $label | $alone | $loop ($(ratio "$alone" "$loop")) | $second ($(ratio "$alone" "$second")) |")
    echo "  $label: alone $alone ms, beside a busy loop $loop ms, beside a second network $second ms"
  done
done
{
  echo "forward pass $config (fast path), median of $repeats, $(date -u +%FT%TZ) on $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), $(nproc) cores"
  echo
  echo "| setting | alone (ms) | beside a busy loop on one core (ms) | beside a second network, 2 threads (ms) |"
  echo "|---|---|---|---|"
  printf '%s\n' "${rows[@]}"
} | tee "$out/table.md"
