#!/bin/bash
# hil-tests.sh: hardware-in-the-loop tests of `telestab monitor` on a real Linux CAN stack.
#
# The daemon runs on vcan0 inside the QEMU guest of scripts/vcan-vm (see vcan-tests.sh for
# why a guest); can-utils' canplayer plays the plant's frames onto the bus in real time and
# candump captures the wire. The plant itself (telestab-sim, rapier3d) runs on the host ahead
# of time: the guest's software-emulated floating point is 12–32× slower. Its ISO 22915-14
# traces are passed in TELESTAB_HIL_TRACES (space-separated .mcap files, default
# traces/iso-test*.mcap); without any, quasi-static synthetic ramps are used.
set -euo pipefail
ROOT=$(cd "$(dirname "$(realpath "$0")")/.." && pwd)
cd "$ROOT"
start=$(date +%s)
# Packages and the VM: the same as the vcan tests.
bash "$ROOT/scripts/vcan-tests.sh" --prepare-only
VM="$ROOT/target/vcanvm"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$ROOT/target}"
# A release daemon, for realistic latency.
cargo build --release --locked --bin telestab
build_log=$(mktemp)
cargo test --locked --features vcan_tests --test hil --no-run 2>&1 | tee "$build_log"
bin=$(sed -n 's/^ *Executable tests\/hil.rs (\(.*\))$/\1/p' "$build_log" | tail -n 1)
rm -f "$build_log"
[ -n "$bin" ] && [ -x "$bin" ] || { echo "hil-tests: test binary not found" >&2; exit 1; }
case "$bin" in /*) ;; *) bin="$ROOT/$bin";; esac
if [ -z "${TELESTAB_HIL_TRACES:-}" ]; then
  TELESTAB_HIL_TRACES=$(ls "$ROOT"/traces/iso-test*.mcap 2>/dev/null | tr '\n' ' ' || true)
fi
echo "hil-tests: traces: ${TELESTAB_HIL_TRACES:-(synthetic ramps)}"
set +e
VCANVM_DIR="$VM" bash "$ROOT/scripts/vcan-vm/vm-run.sh" -w "$ROOT" -T 900 -m 1536 -- \
  env TELESTAB_HIL_TRACES="$TELESTAB_HIL_TRACES" TELESTAB_BIN="$CARGO_TARGET_DIR/release/telestab" \
  "$bin" --test-threads=1 --nocapture
rc=$?
set -e
echo "hil-tests: exit status $rc after $(( $(date +%s) - start )) s"
exit $rc
