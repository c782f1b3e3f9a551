#!/usr/bin/env bash
# Fuzzes every parser of adaptive_mvs with libFuzzer under AddressSanitizer and
# UndefinedBehaviorSanitizer (the harnesses and their seed corpora are in fuzz/).
#   scripts/fuzz.sh [--seconds N] [--jobs J] [FUZZER...]   fuzz each for N seconds (default 600)
#   scripts/fuzz.sh --no-build ...                          use the harnesses as built
#   scripts/fuzz.sh --replay [FUZZER...]                     run the seed corpora and the fixed
#                                                            crash files once (CI: fast)
#   scripts/fuzz.sh --core-tests [ARGS]                      the core tests and a short adaptation
#                                                            run under ASan + UBSan instead
#                                                            (scripts/sanitize.sh ARGS; not in CI:
#                                                            about 40 min on 2 cores)
# A harness fails on a sanitizer report, a crash, a hang (-timeout), an allocation beyond
# -malloc_limit_mb, or an exception other than adaptive_mvs::InputError. Working corpora and
# crash files go to OUT (default output/fuzz): OUT/<fuzzer>/corpus grows between runs,
# OUT/<fuzzer>/crash-* are the findings (fix them, then copy each into fuzz/regressions/<fuzzer>/
# so that --replay keeps them fixed). OUT/summary.md is the table of the last run.
# env: BUILD_DIR (build-fuzz), OUT, AMVS (an amvs binary for the checkpoint seeds: build/amvs)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=$(realpath -m "${BUILD_DIR:-$root/build-fuzz}")
out=$(realpath -m "${OUT:-$root/output/fuzz}")
seconds=600 jobs=1 replay=0 build_first=1 wanted=()
if [ "${1:-}" = "--core-tests" ]; then
  shift
  exec bash "$root/scripts/sanitize.sh" "$@"
fi
while [ $# -gt 0 ]; do
  case $1 in
    --seconds) seconds=$2; shift 2 ;;
    --jobs) jobs=$2; shift 2 ;;
    --replay) replay=1; shift ;;
    --no-build) build_first=0; shift ;;
    -h|--help) sed -n 2,16p "$0"; exit 0 ;;
    -*) echo "fuzz.sh: unknown option $1 (see --help)" >&2; exit 2 ;;
    *) wanted+=("$1"); shift ;;
  esac
done
command -v clang++ >/dev/null || {
  echo "fuzz.sh: clang++ not found: run scripts/setup.sh (Debian packages clang, libclang-rt-14-dev)" >&2
  exit 1
}

export CCACHE_BASEDIR="$root" CCACHE_NOHASHDIR=1
if [ ! -f "$build/CMakeCache.txt" ]; then
  CC=clang CXX=clang++ cmake -S "$root/fuzz" -B "$build" >"$build.configure.log" 2>&1 ||
    { cat "$build.configure.log"; exit 1; }
fi
if [ $build_first -eq 1 ]; then
  echo "== building the harnesses in $build =="
  cmake --build "$build" -- -j"$(nproc)" >"$build/build.log" 2>&1 || { tail -40 "$build/build.log"; exit 1; }
fi
[ -f "$build/fuzzers.txt" ] || { echo "fuzz.sh: $build has no harnesses yet (run without --no-build)" >&2; exit 1; }
mapfile -t all < "$build/fuzzers.txt"
[ ${#wanted[@]} -gt 0 ] || wanted=("${all[@]}")

# LibTorch's own (uninstrumented) allocations are not ours to report as leaks; the parsers'
# are checked by the leak check of the core tests' sanitizer build.
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=0:allocator_may_return_null=0:abort_on_error=0}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
export TMPDIR=$(mktemp -d /tmp/amvs_fuzz.XXXXXX)
trap 'rm -rf "$TMPDIR"' EXIT
limits=(-rss_limit_mb=3072 -malloc_limit_mb=2048 -timeout=30)

# Seeds that are made rather than kept in fuzz/corpus: checkpoints (about 1.5 MB each), a fresh
# one and the default weights.
seeds_of() {  # FUZZER -> folder of generated seeds (may be empty)
  local dir="$out/generated_seeds/$1"
  mkdir -p "$dir"
  if [ "$1" = fuzz_checkpoint ] && [ ! -f "$dir/init.pt" ]; then
    local amvs=${AMVS:-$root/build/amvs}
    if [ -x "$amvs" ]; then
      "$amvs" init-weights "$dir/init.pt" --num-depths 64 --seed 3 >/dev/null 2>&1 || rm -f "$dir/init.pt"
    fi
    cp "$root/models/adaptive_mvs_default.pt" "$dir/default.pt"
    [ -f "$dir/init.pt" ] || echo "   (no amvs binary at $amvs: fuzz_checkpoint runs without a checkpoint seed)"
  fi
  echo "$dir"
}

failed=() rows=()
for f in "${wanted[@]}"; do
  bin="$build/$f"
  [ -x "$bin" ] || { echo "fuzz.sh: no harness $f (built: ${all[*]})" >&2; exit 2; }
  seeds=()
  for d in "$root/fuzz/corpus/$f" "$(seeds_of "$f")"; do [ -d "$d" ] && seeds+=("$d"); done
  if [ $replay -eq 1 ]; then
    inputs=()
    for d in "${seeds[@]}" "$root/fuzz/regressions/$f"; do
      [ -d "$d" ] && while IFS= read -r -d '' x; do inputs+=("$x"); done < <(find "$d" -type f -print0)
    done
    [ ${#inputs[@]} -gt 0 ] || { echo "fuzz.sh: $f has no inputs to replay" >&2; failed+=("$f"); continue; }
    if "$bin" "${limits[@]}" "${inputs[@]}" >"$TMPDIR/$f.log" 2>&1; then
      echo "   $f: ${#inputs[@]} inputs replayed, all clean"
      rows+=("| $f | replay | ${#inputs[@]} inputs | clean |")
    else
      echo "   $f: FAILED on replay"
      grep -E "ERROR|runtime error|not an InputError|accepted|Running:" "$TMPDIR/$f.log" | tail -8 || true
      failed+=("$f"); rows+=("| $f | replay | ${#inputs[@]} inputs | FAILED |")
    fi
    continue
  fi
  work="$out/$f"
  mkdir -p "$work/corpus"
  echo "== $(date +%T) $f for ${seconds}s =="
  set +e
  parallel=()
  [ "$jobs" -gt 1 ] && parallel=(-fork="$jobs")
  (cd "$work" && "$bin" "${limits[@]}" -max_total_time="$seconds" "${parallel[@]}" \
     -print_final_stats=1 -artifact_prefix="$work/" "$work/corpus" "${seeds[@]}" >"$work/fuzz.log" 2>&1)
  rc=$?
  set -e
  runs=$( (grep -o "stat::number_of_executed_units: *[0-9]*" "$work/fuzz.log" || true) |
         awk '{s += $2} END {print s + 0}')
  cov=$( (grep -oE "cov: [0-9]+" "$work/fuzz.log" || true) | tail -1 | awk '{print $2}')
  crashes=$(find "$work" -maxdepth 1 -name 'crash-*' -o -maxdepth 1 -name 'oom-*' -o -maxdepth 1 -name 'timeout-*' | wc -l)
  if [ $rc -eq 0 ] && [ "$crashes" -eq 0 ]; then
    echo "   clean: $runs inputs, coverage ${cov:-?} edges, corpus $(ls "$work/corpus" | wc -l) files"
    rows+=("| $f | ${seconds} s | $runs | clean (cov ${cov:-?}) |")
  else
    echo "   FINDINGS (rc $rc): $(ls "$work" | grep -E '^(crash|oom|timeout)-' | tr '\n' ' ')"
    grep -E "ERROR|runtime error|not an InputError|accepted|No such file|exiting" "$work/fuzz.log" | head -5 || true
    failed+=("$f"); rows+=("| $f | ${seconds} s | $runs | $crashes finding(s) |")
  fi
done

mkdir -p "$out"
{
  echo "fuzz run of $(date -u +%FT%TZ) on $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)"
  echo
  echo "| harness | time | inputs | outcome |"
  echo "|---|---|---|---|"
  printf '%s\n' "${rows[@]}"
} > "$out/summary.md"
cat "$out/summary.md"
if [ ${#failed[@]} -gt 0 ]; then
  echo "fuzz.sh: findings in ${failed[*]} (inputs and logs under $out)" >&2
  exit 1
fi
