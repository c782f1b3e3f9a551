#!/usr/bin/env bash
# Runs `amvs train` as N processes (data-parallel over c10d Gloo; docs/TRAINING.md, "Training on
# several processes").
#
# On this machine: N local processes, the cores split between them:
#   scripts/train_distributed.sh N [amvs train arguments...]
#   e.g. scripts/train_distributed.sh 2 --mode sup --train data/syn/indoor-room --out runs/sup2
# Rank 0's output is shown (and kept in OUT/rank_0.log); the others' go to OUT/rank_R.log.
# Ctrl-C stops every process at the same step (rank 0 saves the state; --resume continues).
#
# Under Slurm, inside an allocation (sbatch or salloc), one process per task:
#   scripts/train_distributed.sh --slurm [amvs train arguments...]
# runs `srun amvs train ...`; each task reads its rank and the world size from SLURM_PROCID and
# SLURM_NTASKS, rank 0 runs on the allocation's first host. --out must be on a file system
# every node sees (rank 0 writes it; --resume reads it on every node).
#
# env: AMVS (build/amvs), THREADS_PER_PROCESS (default: the cores / N, at least 1; under Slurm
#      SLURM_CPUS_PER_TASK), MASTER_ADDR (127.0.0.1; Slurm: the first host), MASTER_PORT (a free
#      port; Slurm: 29500), GLOO_SOCKET_IFNAME (the interface the hosts share, when the one
#      their names resolve to is not it)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
AMVS=${AMVS:-$root/build/amvs}

usage() {
  sed -n '2,20p' "$0" | sed 's/^# \{0,1\}//' >&2
  exit 2
}
[ $# -ge 1 ] || usage

if [ "$1" = "--slurm" ]; then
  shift
  if [ -z "${SLURM_JOB_NODELIST:-}" ]; then
    echo "error: --slurm runs inside a Slurm allocation (sbatch or salloc): SLURM_JOB_NODELIST is not set" >&2
    exit 2
  fi
  MASTER_ADDR=${MASTER_ADDR:-$(scontrol show hostnames "$SLURM_JOB_NODELIST" | head -n 1)}
  export MASTER_ADDR MASTER_PORT=${MASTER_PORT:-29500}
  threads=${THREADS_PER_PROCESS:-${SLURM_CPUS_PER_TASK:-0}}
  echo "train_distributed: ${SLURM_NTASKS:-?} tasks, rendezvous at $MASTER_ADDR:$MASTER_PORT" >&2
  exec srun --kill-on-bad-exit=1 "$AMVS" train "$@" --threads "$threads"
fi

n=$1
shift
if ! [[ "$n" =~ ^[0-9]+$ ]] || [ "$n" -lt 1 ]; then
  echo "error: the first argument is the number of processes (a positive integer) or --slurm, not '$n'" >&2
  exit 2
fi
if [ ! -x "$AMVS" ]; then
  echo "error: $AMVS is not an executable (build first: bash scripts/build.sh, or set AMVS)" >&2
  exit 2
fi
out=""
args=("$@")
for ((i = 0; i < ${#args[@]}; ++i)); do
  case "${args[$i]}" in
    -o|--out) out=${args[$((i + 1))]:-} ;;
    --out=*) out=${args[$i]#--out=} ;;
  esac
done
if [ -z "$out" ]; then
  echo "error: give the run folder with --out (the processes' logs go there)" >&2
  exit 2
fi
mkdir -p "$out"

cores=$(nproc)
threads=${THREADS_PER_PROCESS:-$(( cores / n > 0 ? cores / n : 1 ))}
export MASTER_ADDR=${MASTER_ADDR:-127.0.0.1}
if [ -z "${MASTER_PORT:-}" ]; then
  MASTER_PORT=$(/usr/bin/python3 -c 'import socket
s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
fi
export MASTER_PORT WORLD_SIZE=$n
echo "train_distributed: $n processes x $threads thread(s) on $cores cores, rendezvous at" \
     "$MASTER_ADDR:$MASTER_PORT, logs in $out/rank_*.log" >&2

pids=()
stop_all() {
  for p in "${pids[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
}
trap 'stop_all' INT TERM
for ((r = n - 1; r >= 0; --r)); do
  if [ "$r" -eq 0 ]; then
    RANK=0 "$AMVS" train "$@" --threads "$threads" 2>&1 | tee "$out/rank_0.log" &
  else
    RANK=$r "$AMVS" train "$@" --threads "$threads" >"$out/rank_$r.log" 2>&1 &
  fi
  pids+=($!)
done

# Every process's exit code (rank 0's through the pipe into tee).
status=0
for ((i = 0; i < ${#pids[@]}; ++i)); do
  r=$((n - 1 - i))
  rc=0
  wait "${pids[$i]}" || rc=$?
  if [ "$r" -ne 0 ] && [ "$rc" -ne 0 ] && [ "$rc" -ne 130 ]; then
    echo "train_distributed: rank $r ended with code $rc; its log: $out/rank_$r.log" >&2
    tail -n 3 "$out/rank_$r.log" | sed 's/^/  /' >&2
  fi
  if [ "$r" -eq 0 ]; then
    status=$rc
  elif [ "$status" -eq 0 ] && [ "$rc" -ne 0 ]; then
    status=$rc
  fi
done
exit "$status"
