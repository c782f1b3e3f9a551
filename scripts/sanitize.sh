#!/usr/bin/env bash
# The core and its tests under AddressSanitizer (leak check included) and
# UndefinedBehaviorSanitizer, built with the system's GCC into build-asan/ (no ROS):
#   1. every core test (ctest), each report a failure;
#   2. the tools end to end on a rendered scene of VIEWS views: `amvs render`, STEPS
#      self-supervised fine-tuning steps from the default weights (`amvs train --mode finetune`),
#      `amvs infer` with the result, `amvs fuse`, `amvs check`; exit codes and reports checked.
# The core tests include the mapping pipeline with online adaptation (mapping_pipeline_test,
# online_adapter_test), so their leak check covers the node's core; the ROS tools (adapt-bag) are
# not built here (no ROS).
# Reports go to OUT (default output/sanitize): ctest.log, tools.log, summary.md.
#   scripts/sanitize.sh [--no-build] [--no-tests] [--views 12] [--steps 10] [--tests REGEX]
# env: BUILD_DIR (build-asan), OUT, JOBS (nproc), THREADS (1, of the tools)
# LibTorch, OpenBLAS and OpenMP are not instrumented, but their allocations are still seen by the
# leak check (it replaces malloc for the whole process); no leak is suppressed.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=$(realpath -m "${BUILD_DIR:-$root/build-asan}")
out=$(realpath -m "${OUT:-$root/output/sanitize}")
views=12 steps=10 build_first=1 run_tests=1 tests=""
while [ $# -gt 0 ]; do
  case $1 in
    --no-build) build_first=0; shift ;;
    --no-tests) run_tests=0; shift ;;
    --views) views=$2; shift 2 ;;
    --steps) steps=$2; shift 2 ;;
    --tests) tests=$2; shift 2 ;;
    -h|--help) sed -n 2,17p "$0"; exit 0 ;;
    -*) echo "sanitize.sh: unknown option $1 (see --help)" >&2; exit 2 ;;
    *) echo "sanitize.sh: unexpected argument $1 (see --help)" >&2; exit 2 ;;
  esac
done
export PATH=/usr/bin:$PATH
mkdir -p "$out"
export CCACHE_BASEDIR="$root" CCACHE_NOHASHDIR=1
export CCACHE_SLOPPINESS=pch_defines,time_macros,include_file_mtime,include_file_ctime
flags="-fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer -g1"
t0=$(date +%s)
if [ $build_first -eq 1 ]; then
  echo "== $(date +%T) building the core and its tests with ASan + UBSan into $build =="
  mkdir -p "$build"
  cmake -S "$root" -B "$build" -DBUILD_ROS=OFF -DPYTHON_EXECUTABLE=/usr/bin/python3 \
    -DAMVS_DISTRIBUTED=AUTO -DCMAKE_BUILD_TYPE=Release -DCMAKE_CXX_FLAGS="$flags" \
    -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=address,undefined" \
    -DCMAKE_SHARED_LINKER_FLAGS="-fsanitize=address,undefined" >"$build/configure.log" 2>&1 ||
    { cat "$build/configure.log"; exit 1; }
  cmake --build "$build" -j"${JOBS:-$(nproc)}" >"$build/build.log" 2>&1 ||
    { tail -40 "$build/build.log"; exit 1; }
fi
t_built=$(date +%s)
[ -x "$build/amvs" ] || { echo "sanitize.sh: $build/amvs missing (run without --no-build)" >&2; exit 1; }

# halt_on_error: the first report ends the process (a test failure); leaks are reported at exit.
export ASAN_OPTIONS=detect_leaks=1:halt_on_error=1:abort_on_error=0:allocator_may_return_null=0:detect_stack_use_after_return=0
export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1

echo "== $(date +%T) 1/2 the core tests under the sanitizers =="
rc_tests=0 reports=0
if [ $run_tests -eq 1 ]; then
  (cd "$build" && ctest --output-on-failure -j"${JOBS:-$(nproc)}" --timeout 1800 \
    ${tests:+-R "$tests"}) >"$out/ctest.log" 2>&1 || rc_tests=$?
  tail -5 "$out/ctest.log"
  reports=$(grep -c -E "ERROR: (AddressSanitizer|LeakSanitizer)|runtime error:" "$out/ctest.log" || true)
else
  echo "(skipped: --no-tests)" >"$out/ctest.log"
fi
t_tests=$(date +%s)

echo "== $(date +%T) 2/2 the tools end to end: render, fine-tune, infer, fuse (leak check at each exit) =="
seq_dir=$out/sequence
rm -rf "$seq_dir" "$out/tools"
# Self-supervised steps on a rendered scene from the default weights (the adaptation path of the
# network: forward, L_self, backward, optimiser), then inference and fusion with what they wrote.
rc_soak=0
{
  "$build/amvs" render --domain warehouse-aisle --views "$views" --width 160 --height 128 \
    --threads 1 --out "$seq_dir" &&
  "$build/amvs" train --mode finetune --train "$seq_dir" --init "$root/models/adaptive_mvs_default.pt" \
    --iterations "$steps" --val-every "$steps" --threads "${THREADS:-1}" -o "$out/tools/train" &&
  "$build/amvs" infer "$seq_dir" -c "$out/tools/train/model_last.pt" -o "$out/tools/infer" \
    --threads "${THREADS:-1}" &&
  "$build/amvs" fuse "$out/tools/infer/warehouse-aisle_0" -o "$out/tools/cloud.ply" --min-views 1 &&
  "$build/amvs" check "$out/tools/cloud.ply" "$out/tools/train/model_last.pt"
} >"$out/tools.log" 2>&1 || rc_soak=$?
soak_reports=$(grep -c -E "ERROR: (AddressSanitizer|LeakSanitizer)|runtime error:" "$out/tools.log" || true)
t_end=$(date +%s)

{
  echo "# Sanitizer run ($(date -u +%F), $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs))"
  echo
  echo "| part | outcome | sanitizer reports | minutes |"
  echo "|---|---|---|---|"
  echo "| build (ASan + UBSan, GCC) | $([ $build_first -eq 1 ] && echo built || echo reused) | | $(( (t_built - t0) / 60 )) |"
  echo "| core tests (ctest) | $(grep -E 'tests passed|tests failed|skipped' "$out/ctest.log" | tail -1) | $reports | $(( (t_tests - t_built) / 60 )) |"
  echo "| tools: render $views views, fine-tune $steps steps, infer, fuse, check | rc $rc_soak | $soak_reports | $(( (t_end - t_tests) / 60 )) |"
} >"$out/summary.md"
cat "$out/summary.md"
if [ $rc_tests -ne 0 ] || [ "$reports" != 0 ] || [ $rc_soak -ne 0 ] || [ "$soak_reports" != 0 ]; then
  echo "sanitize.sh: failures or sanitizer reports: see $out/ctest.log and $out/tools.log" >&2
  exit 1
fi
echo "sanitize.sh: no sanitizer report"
