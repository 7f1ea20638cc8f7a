#!/usr/bin/env bash
# Stress loop for issue 14's crash (one `predict` in ~150 exited with SIGSEGV after
# writing a correct output, while another build loaded the machine).
#
#   tools/stress.sh [RUNS] [BINARY]     (defaults: 200, target/release/atppnet)
#
# Runs `predict` on the small m3 golden RUNS times while LOAD busy loops (default: the
# core count) compete for the CPU, with core dumps enabled. Every run's exit status is
# tallied; a run killed by a signal keeps its stderr, and its core's backtrace (gdb,
# all threads) goes to $OUT/crash-N.txt. Each output is compared with the first run's
# (bytes must be identical: sorted metadata, deterministic kernels).
set -u
RUNS=${1:-200}
BIN=${2:-target/release/atppnet}
LOAD=${LOAD:-$(nproc)}
ROOT=$(cd "$(dirname "$0")/.." && pwd)
OUT=${OUT:-$(mktemp -d /tmp/atppnet-stress.XXXXXX)}
mkdir -p "$OUT"
case $BIN in /*) ;; *) BIN=$ROOT/$BIN ;; esac
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-$OUT/xdg}
mkdir -p "$XDG_RUNTIME_DIR"
cd "$OUT" || exit 1
ulimit -c unlimited

# Inputs: the m3 golden checkpoint with its generated tensors filled in, and its past,
# as `cargo test --test reliability` leaves them in /tmp (or give W and IN).
W=${W:-$(ls -d /tmp/atppnet-rel-*-range 2>/dev/null | head -n1)/w.safetensors}
IN=${IN:-$(dirname "$W")/in.safetensors}
if [ ! -f "$W" ] || [ ! -f "$IN" ]; then
  echo "no inputs: run 'cargo test --test reliability' first, or set W and IN" >&2
  exit 2
fi

load_pids=()
for _ in $(seq "$LOAD"); do
  ( while :; do :; done ) &
  load_pids+=($!)
done
trap 'kill "${load_pids[@]}" 2>/dev/null' EXIT

declare -A codes
crashes=0
ref=""
for i in $(seq "$RUNS"); do
  rm -f core core.*
  "$BIN" predict --weights "$W" --input "$IN" --output "$OUT/out.safetensors" 2>"$OUT/err.txt"
  rc=$?
  codes[$rc]=$(( ${codes[$rc]:-0} + 1 ))
  if [ "$rc" -ne 0 ]; then
    if [ "$rc" -gt 128 ]; then
      crashes=$((crashes + 1))
      cp "$OUT/err.txt" "$OUT/crash-$i.stderr"
      c=$(ls core core.* 2>/dev/null | head -n1)
      if [ -n "$c" ] && command -v gdb >/dev/null; then
        gdb -batch -ex "thread apply all bt 20" "$BIN" "$c" >"$OUT/crash-$i.txt" 2>&1
        mv "$c" "$OUT/core-$i"
      fi
      echo "run $i: exit $rc (signal $((rc - 128))), see $OUT/crash-$i.*"
    else
      echo "run $i: exit $rc: $(tail -n1 "$OUT/err.txt")"
    fi
    continue
  fi
  sum=$(sha256sum "$OUT/out.safetensors" | cut -d' ' -f1)
  if [ -z "$ref" ]; then
    ref=$sum
  elif [ "$sum" != "$ref" ]; then
    echo "run $i: output differs from run 1"
  fi
done
echo "stress: $RUNS runs of $BIN with $LOAD busy loops; exit codes:"
for k in "${!codes[@]}"; do echo "  $k: ${codes[$k]}"; done
echo "crashes (signals): $crashes; outputs identical: $([ -n "$ref" ] && echo yes)"
[ "$crashes" -eq 0 ]
