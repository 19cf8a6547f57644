#!/bin/bash
# vcan-tests.sh: telestab-can's SocketCAN tests against a real Linux CAN stack, from nothing.
#
# The host kernel may have no CAN at all, so the tests run in a throwaway QEMU guest (software
# emulation, a stock Debian kernel with vcan; see scripts/vcan-vm/). The guest sees the host's
# root read-only and this repository read-write at the same paths, so the test binary is built
# here and run there, with can-utils (canplayer, candump, cansend, cangen) and iproute2 as the
# peer. Steps:
#   1. apt-install what is missing: qemu-system-x86, busybox-static, can-utils, iproute2;
#   2. prepare the VM under target/vcanvm (kernel + initramfs, cached);
#   3. cargo test -p telestab-can --features vcan_tests --no-run (on the host);
#   4. boot the guest and run the test binary with --test-threads=1.
# Exits with the tests' status (non-zero on any failure, 125 when the guest gave no result).
set -euo pipefail
ROOT=$(cd "$(dirname "$(realpath "$0")")/.." && pwd)
cd "$ROOT"
case "$ROOT" in *" "*) echo "vcan-tests: the repository path must not contain spaces" >&2; exit 2;; esac
start=$(date +%s)
export DEBIAN_FRONTEND=noninteractive
need=""
command -v qemu-system-x86_64 >/dev/null || need="$need qemu-system-x86"
dpkg -s busybox-static >/dev/null 2>&1 || need="$need busybox-static"
command -v canplayer >/dev/null && command -v candump >/dev/null && command -v cangen >/dev/null \
  || need="$need can-utils"
command -v ip >/dev/null || need="$need iproute2"
command -v xz >/dev/null || need="$need xz-utils"
if [ -n "$need" ]; then
  echo "vcan-tests: installing$need"
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends $need >/dev/null
fi

VM="$ROOT/target/vcanvm"
bash "$ROOT/scripts/vcan-vm/prepare-vm.sh" "$VM"
# hil-tests.sh shares the packages and the VM.
if [ "${1:-}" = "--prepare-only" ]; then exit 0; fi

# The guest only sees this repository: the test binary must be built inside it.
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$ROOT/target}"
case "$(realpath -m "$CARGO_TARGET_DIR")/" in "$ROOT"/*) ;; *)
  echo "vcan-tests: CARGO_TARGET_DIR must be inside $ROOT (the guest sees only that)" >&2; exit 2;; esac
build_log=$(mktemp)
cargo test -p telestab-can --features vcan_tests --test vcan --no-run 2>&1 | tee "$build_log"
bin=$(sed -n 's/^ *Executable tests\/vcan.rs (\(.*\))$/\1/p' "$build_log" | tail -n 1)
rm -f "$build_log"
[ -n "$bin" ] && [ -x "$bin" ] || { echo "vcan-tests: test binary not found" >&2; exit 1; }
case "$bin" in /*) ;; *) bin="$ROOT/$bin";; esac
echo "vcan-tests: running $bin in the vcan guest"
set +e
VCANVM_DIR="$VM" bash "$ROOT/scripts/vcan-vm/vm-run.sh" -w "$ROOT" -T 600 -- \
  "$bin" --test-threads=1
rc=$?
set -e
echo "vcan-tests: exit status $rc after $(( $(date +%s) - start )) s"
exit $rc
