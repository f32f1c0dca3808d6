#!/usr/bin/env bash
# End to end: the board firmware (this crate) under QEMU netduinoplus2, its USART1 on a TCP
# port, streamed a trial by `intentmotion stream --rate 0`. Every reply, each prediction in
# particular, must equal byte for byte the reply of a host Session with the same weight files
# and storage (`--reference-*`, `--int8`): a reply's numbers are the shortest decimals of the
# f32 bits, so equal text is equal bits. Then the same for two synthetic trials, and one over a
# pseudo-terminal (QEMU's -serial pty: the client's serial-device path).
#
# Usage: firmware-example/stm32f405/e2e.sh [TRIAL.csv]   (default: a dhd-handover receiver trial)
# Honours INTENTMOTION_SHARED, INTENTMOTION_{PREDICTOR,CLASSIFIER}_WEIGHTS, INTENTMOTION_WEIGHT_STORAGE
# (default int8), CARGO_BUILD_JOBS, E2E_PORT, E2E_FEATURES (the firmware's cargo features, e.g.
# `defmt,pll`: the USART bytes must be the same). Exits non-zero on any mismatch, error reply, lost
# reply or timeout.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
shared=${INTENTMOTION_SHARED:-$root/../shared}
trial=${1:-$shared/datasets/dhd-handover/receiver/motion_000.csv}
test -f "$trial" || { echo "e2e: no trial CSV $trial"; exit 1; }

# The firmware's tables and the reference come from the same files with the same storage.
export INTENTMOTION_WEIGHT_STORAGE=${INTENTMOTION_WEIGHT_STORAGE:-int8}
export INTENTMOTION_PREDICTOR_WEIGHTS=${INTENTMOTION_PREDICTOR_WEIGHTS:-$root/weights/predictor.imw}
export INTENTMOTION_CLASSIFIER_WEIGHTS=${INTENTMOTION_CLASSIFIER_WEIGHTS:-$root/weights/classifier.imw}
case $INTENTMOTION_WEIGHT_STORAGE in
  int8) int8=(--int8) ;;
  f32) int8=() ;;
  *) echo "e2e: INTENTMOTION_WEIGHT_STORAGE must be f32 or int8"; exit 1 ;;
esac

features=${E2E_FEATURES:-}
echo "--- build: board firmware ($INTENTMOTION_WEIGHT_STORAGE tables${features:+, features $features}) and the intentmotion CLI"
(cd "$here" && CARGO_TARGET_DIR="$here/target" cargo build --release -q ${features:+--features "$features"})
(cd "$root" && cargo build --release -q -p intentmotion-trainer --bin intentmotion --example fault_proxy)
elf=$here/target/thumbv7em-none-eabihf/release/intentmotion-stm32f405
cli=$root/target/release/intentmotion
proxy=$root/target/release/examples/fault_proxy

echo "board firmware, $INTENTMOTION_WEIGHT_STORAGE tables (1 MB of flash; aimed at: 512 KB): $(bash "$root/firmware-example/size.sh" "$elf")"

# A free port (python3), else a random one in 20000..39999.
free_port() {
  python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])' 2>/dev/null ||
    echo $((20000 + RANDOM % 20000))
}
port=${E2E_PORT:-$(free_port)}
log=$(mktemp -d)
qemu_pid=
pty_pid=
proxy_pid=
cleanup() {
  for pid in $proxy_pid $qemu_pid $pty_pid; do
    kill "$pid" 2>/dev/null || true
    wait "$pid" 2>/dev/null || true
  done
  rm -rf "$log"
}
trap cleanup EXIT
# The monitor (on a TCP port too) dumps the RAM after the streams, for the peak stack.
monitor_port=$(free_port)
qemu-system-arm -machine netduinoplus2 -display none -monitor "tcp:127.0.0.1:$monitor_port,server=on,wait=off" \
  -kernel "$elf" -serial "tcp:127.0.0.1:$port,server=on,wait=off" </dev/null >"$log/qemu.log" 2>&1 &
qemu_pid=$!

# One trial through the firmware at port $2; the client retries the connection while QEMU starts.
stream() {
  local name=$1 device=$2
  shift 2
  local start=$SECONDS status=0
  timeout 900 "$cli" stream --port "$device" --rate 0 --frames 25 \
    --reference-predictor "$INTENTMOTION_PREDICTOR_WEIGHTS" --reference-classifier "$INTENTMOTION_CLASSIFIER_WEIGHTS" \
    "${int8[@]}" "$@" >"$log/out" 2>"$log/err" || status=$?
  local summary predictions
  summary=$(tail -1 "$log/out")
  predictions=$(grep -c '^{"frame":' "$log/out" || true)
  echo "$name: $summary ($((SECONDS - start)) s)"
  if [ "$status" -ne 0 ] || [ "$predictions" -eq 0 ] || grep -q '"match":false' "$log/out"; then
    head -20 "$log/err"
    [ "$status" -eq 124 ] && echo "e2e: $name timed out"
    echo "e2e: $name FAILED (exit $status, $predictions predictions)"
    exit 1
  fi
}

echo "--- QEMU netduinoplus2 (USART1 on tcp:127.0.0.1:$port), $(qemu-system-arm --version | head -1)"
stream "$(basename "$trial")" "tcp:127.0.0.1:$port" --csv "$trial"
stream "synthetic trial 0 (collaborative)" "tcp:127.0.0.1:$port" --synthetic-trial 0
stream "synthetic trial 1 (non-collaborative)" "tcp:127.0.0.1:$port" --synthetic-trial 1

# The wire budget (README): the trial with a 25-frame pipeline prediction after every K-th frame,
# projected to the tracker's 30 Hz by the client's summary (mean bytes per line kind, 8N1). Every
# 3rd frame: without options (reported only); the full body at 3 decimals (50.0 % measured: within
# 55 %) and in whole millimetres, within 50 % of 921,600 Bd each way; the right hand alone within
# 100 % of 115,200 Bd each way. Every frame: text replies reported only; the full body packed
# (`"encoding":"packed"`, whole millimetres as base64 varints) within 50 % of 921,600 Bd each way.
# Frame lines go out with the reply's decimals (--decimals), else shortest.
budget() { # NAME LIMIT EVERY [client options]
  local name=$1 limit=$2 every=$3
  shift 3
  stream "$name" "tcp:127.0.0.1:$port" --csv "$trial" --every "$every" "$@"
  local use
  use=$(tail -1 "$log/out" | sed -n 's/.* Bd: \([0-9.]*\) % device to host, \([0-9.]*\) % host to device$/\1 \2/p')
  echo "  wire budget, $name: $use (% device to host, % host to device; limit $limit %)"
  awk -v use="$use" -v limit="$limit" 'BEGIN { split(use, u, " "); exit !(u[1] != "" && u[1] <= limit && u[2] <= limit) }' ||
    { echo "e2e: $name exceeds its wire budget"; exit 1; }
}
echo "--- wire budget: $(basename "$trial"), a 25-frame prediction every 3rd frame, projected to 30 Hz"
budget "no reply options, 921600 Bd" 1000 3
budget "full body, 3 decimals, 921600 Bd" 55 3 --decimals 3
budget "full body, whole millimetres, 921600 Bd" 50 3 --unit mm
budget "right hand, 3 decimals, 115200 Bd" 100 3 --decimals 3 --joints right-hand --baud 115200
budget "right hand, whole millimetres, 115200 Bd" 100 3 --unit mm --joints right-hand --baud 115200
budget "right hand, whole millimetres, frames 5,10,15,20,25, 115200 Bd" 100 3 --unit mm --joints right-hand \
  --horizons 5,10,15,20,25 --baud 115200
echo "--- wire budget: $(basename "$trial"), a 25-frame prediction after every frame, projected to 30 Hz"
budget "every frame, no reply options, 921600 Bd" 1000 1
budget "every frame, full body, whole millimetres, 921600 Bd" 1000 1 --unit mm
budget "every frame, full body, packed whole millimetres, 921600 Bd" 50 1 --encoding packed
budget "every frame, right hand, packed whole millimetres, 115200 Bd" 100 1 --encoding packed --joints right-hand \
  --baud 115200

# Faults on the wire: a proxy (host-trainer/examples/fault_proxy.rs) between the client and the
# firmware replaces one byte of every 7th line the client sends and drops one of every 11th (seeded
# positions and bytes). It passes only if the firmware's output equals, byte for byte, that of a
# host Session fed the bytes the firmware received (each damaged line answered with an error reply
# or the right answer to what arrived; nothing missing). The client must end on its own (no hang)
# and, the faults being errors, with exit status 1 and errors in its summary. Twice: plain lines
# (a digit changed into another digit is a valid frame: the client must see mismatches, which
# shows its comparison firing), then checksummed lines (`--checksum`), where every damaged line
# must be refused: 0 mismatches.
faults() { # LABEL MISMATCHES(some|none) [client options]
  local label=$1 mismatches=$2
  shift 2
  proxy_port=$(free_port)
  echo "--- faults on the wire, $label: fault_proxy on tcp:127.0.0.1:$proxy_port, seed 14"
  "$proxy" --listen "127.0.0.1:$proxy_port" --device "127.0.0.1:$port" --predictor "$INTENTMOTION_PREDICTOR_WEIGHTS" \
    --classifier "$INTENTMOTION_CLASSIFIER_WEIGHTS" "${int8[@]}" --seed 14 --corrupt-every 7 --drop-every 11 \
    --linger-ms 3000 >"$log/proxy.out" 2>"$log/proxy.err" &
  proxy_pid=$!
  start=$SECONDS
  status=0
  timeout 300 "$cli" stream --port "tcp:127.0.0.1:$proxy_port" --rate 0 --frames 25 --every 3 --synthetic-trial 0 \
    --timeout-ms 3000 --reference-predictor "$INTENTMOTION_PREDICTOR_WEIGHTS" \
    --reference-classifier "$INTENTMOTION_CLASSIFIER_WEIGHTS" "${int8[@]}" "$@" >"$log/out" 2>"$log/err" || status=$?
  echo "client (exit $status): $(tail -1 "$log/out" | sed 's/; wire budget.*//') ($((SECONDS - start)) s)"
  proxy_status=0
  wait "$proxy_pid" || proxy_status=$?
  proxy_pid=
  echo "$(grep -c '^fault proxy: line' "$log/proxy.err" || true) faults injected; $(cat "$log/proxy.out")"
  local clean=yes
  if [ "$mismatches" = none ] && ! tail -1 "$log/out" | grep -q ', 0 mismatches;'; then clean=no; fi
  local fired=yes
  if [ "$mismatches" = some ] && ! tail -1 "$log/out" | grep -q ', [1-9][0-9]* mismatches;'; then fired=no; fi
  if [ "$status" -ne 1 ] || ! tail -1 "$log/out" | grep -q ' replies, [1-9][0-9]* errors, ' || [ "$proxy_status" -ne 0 ] ||
    [ "$clean" = no ] || [ "$fired" = no ]; then
    [ "$status" -eq 124 ] && echo "e2e: the client hung behind the fault proxy"
    [ "$clean" = no ] && echo "e2e: a damaged checksummed line was answered as if it were right"
    [ "$fired" = no ] && echo "e2e: damaged plain lines gave no mismatch: the comparison did not fire"
    head -20 "$log/err"
    tail -20 "$log/proxy.err"
    echo "e2e: faults on the wire, $label, FAILED (client exit $status, proxy exit $proxy_status)"
    exit 1
  fi
}
faults "plain lines" some
faults "checksummed lines" none --checksum
kill -0 "$qemu_pid" 2>/dev/null || { echo "e2e: QEMU died"; cat "$log/qemu.log"; exit 1; }

# RAM: the firmware painted its free RAM at reset (src/stack.rs); after every stream above (25-frame
# pipeline commands, damaged lines) a dump of the RAM shows how deep the stack went.
exec {monitor}<>"/dev/tcp/127.0.0.1/$monitor_port"
printf 'pmemsave 0x20000000 0x20000 "%s"\n' "$log/ram.bin" >&"$monitor"
for _ in $(seq 100); do
  [ "$(stat -c %s "$log/ram.bin" 2>/dev/null || echo 0)" -eq 131072 ] && break
  sleep 0.1
done
exec {monitor}>&-
ram=$(bash "$root/firmware-example/size.sh" "$elf" "$log/ram.bin" 0x20000000 | tail -1)
echo "board firmware, $INTENTMOTION_WEIGHT_STORAGE tables: $ram"
total=$(echo "$ram" | sed -n 's/.* = \([0-9]*\) B of 65536 B.*/\1/p')
[ -n "$total" ] && [ "$total" -le 65536 ] || { echo "e2e: RAM above 64 KB"; exit 1; }

# The serial-device path of the client: USART1 on a pseudo-terminal (-serial pty).
qemu-system-arm -machine netduinoplus2 -display none -monitor none -kernel "$elf" -serial pty \
  </dev/null >"$log/qemu-pty.log" 2>&1 &
pty_pid=$!
for _ in $(seq 50); do
  pty=$(grep -o '/dev/pts/[0-9]*' "$log/qemu-pty.log" | head -1 || true)
  [ -n "$pty" ] && break
  sleep 0.1
done
[ -n "$pty" ] || { echo "e2e: QEMU gave no pseudo-terminal"; cat "$log/qemu-pty.log"; exit 1; }
echo "--- QEMU netduinoplus2 (USART1 on $pty)"
stream "synthetic trial 1 over $pty, a prediction every 5 frames" "$pty" --synthetic-trial 1 --every 5
echo "e2e: every reply equals the host's, bit for bit"
