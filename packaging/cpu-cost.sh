#!/usr/bin/env bash
# packaging/cpu-cost.sh: an estimate of sideslipd's CPU cost on an arm64 gateway, from
# instruction counts, not time. The arm64 package's `sideslip replay` (the daemon's own
# pipeline: decode, signal assembly, differentiators, network, filter, friction, encode)
# runs a 1 s and a 3 s single lane change (100 and 300 estimates, 5 input frames each)
# under qemu-user in single-step mode, which logs every instruction it executes; the
# difference over the 200 extra estimates is one 10 ms period without start-up (model
# loading). The same for the x86 build, counted by valgrind (callgrind), as a check.
# Needs packaging/build.sh arm64 and the x86 release build (target/release); ~5 min.
set -euo pipefail
cd "$(dirname "$0")/.."
deb=target/debian/sideslip_$(awk -F'"' '/^version/{print $2; exit}' Cargo.toml)-1_arm64.deb
[ -f "$deb" ] || { echo "cpu-cost: no $deb: run packaging/build.sh arm64" >&2; exit 2; }
x86=target/release/sideslip
[ -x "$x86" ] || { echo "cpu-cost: no $x86: cargo build --release" >&2; exit 2; }
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
dpkg-deb -x "$deb" "$work/root"
for d in 1 3; do
  "$x86-sim" --maneuver single-lane-change --duration "$d" --log "$work/slc$d.log" 2>/dev/null
done
arm() { # log -> instructions
  qemu-aarch64-static -L /usr/aarch64-linux-gnu -singlestep -d exec,nochain -D /dev/fd/3 \
    "$work/root/usr/bin/sideslip" replay --config config/sideslipd.toml --log "$1" --out /dev/null \
    3>&1 >/dev/null 2>/dev/null | grep -c '^Trace'
}
x86() { # log -> instructions
  valgrind --tool=callgrind --callgrind-out-file=/dev/null "$x86" replay --config config/sideslipd.toml \
    --log "$1" --out /dev/null 2>&1 >/dev/null | awk '/Collected :/{print $NF}'
}
a1=$(arm "$work/slc1.log"); a3=$(arm "$work/slc3.log")
x1=$(x86 "$work/slc1.log"); x3=$(x86 "$work/slc3.log")
awk -v a1="$a1" -v a3="$a3" -v x1="$x1" -v x3="$x3" 'BEGIN {
  a = (a3 - a1) / 200; x = (x3 - x1) / 200
  printf "arm64: %d and %d instructions for 100 and 300 estimates: %.0f per estimate\n", a1, a3, a
  printf "x86-64 (callgrind): %d and %d: %.0f per estimate\n", x1, x3, x
  # Cortex-A53: in order, dual issue; 0.5-1 instructions per cycle on such code.
  for (ghz = 1.2; ghz <= 1.81; ghz += 0.6)
    for (ipc = 0.5; ipc <= 1.01; ipc += 0.5)
      # t us per estimate, 100 a second: t * 100 us of every 1e6 us.
      printf "Cortex-A53 at %.1f GHz, IPC %.1f: %.1f us per estimate, %.2f %% of a core at 100 Hz\n", ghz, ipc, a / (ipc * ghz * 1e3), a / (ipc * ghz * 1e3) / 100
}'
