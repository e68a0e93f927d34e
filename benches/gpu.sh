#!/usr/bin/env bash
# The GPU figures in one run, each beside the CPU's measured in the same run on the same machine:
# `network` (one forward, per stage) and `e2e` (the service under concurrent producers), first on the CPU,
# then on the GPU. Writes benches/results/{network,e2e}.* and {network,e2e}-gpu.*.
#   benches/gpu.sh [--quick]          (builds cofinet-bench with the GPU backend first; BENCH=path skips the build)
# Without a GPU the `gpu` device is whatever wgpu adapter exists (lavapipe runs it on the CPU, slowly):
# the tables name the adapter.
set -euo pipefail
cd "$(dirname "$0")/.."
bench="${BENCH:-}"
if [ -z "$bench" ]; then
    cargo build --workspace --all-targets --locked --features gpu
    bench="${CARGO_TARGET_DIR:-target}/debug/cofinet-bench"
fi
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp/cofinet-bench-xdg}"
mkdir -p "$XDG_RUNTIME_DIR" && chmod 700 "$XDG_RUNTIME_DIR"
for device in cpu gpu; do
    echo "== network, $device"
    "$bench" network --device "$device" "$@"
done
for device in cpu gpu; do
    echo "== e2e, $device"
    "$bench" e2e --device "$device" "$@"
done
