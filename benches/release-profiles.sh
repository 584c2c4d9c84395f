#!/usr/bin/env bash
# benches/release-profiles.sh [PROFILE...]: the release profile's choices measured
# (docs/TESTING.md, "The release profile"). Each of fat, thin and no LTO with 1 and 16
# codegen units, set through cargo's CARGO_PROFILE_RELEASE_* overrides, in a target
# folder of its own:
# - the build from a fresh clone (`cargo build --release --bins`, the registry warm):
#   wall and CPU seconds;
# - the estimator bench (criterion's median of one fused estimate as shipped);
# - one LM training epoch (criterion's median of 20 epochs, 11-18-1, 50k samples, / 20);
# - the replay of a 10-minute simulated drive (median of 5 runs of `sideslip replay`).
# PROFILE is NAME=LTO,CGU[,DEBUG] (e.g. thin16=thin,16; DEBUG the debug level, default
# 1); default: all six with debug = 1. One line per profile
# on stdout, as a table row. Takes about 10 minutes a profile on 2 cores. The timed runs
# hold the lock file $SIDESLIP_BENCH_LOCK (/tmp/sideslip-bench.lock) with flock, so a
# build run as `flock /tmp/sideslip-bench.lock cargo …` never runs beside them.
set -euo pipefail
cd "$(dirname "$0")/.."
profiles=("$@")
[ ${#profiles[@]} -gt 0 ] || profiles=(fat1=fat,1 fat16=fat,16 thin1=thin,1 thin16=thin,16 off1=off,1 off16=off,16)
work=target/release-profiles
lock=${SIDESLIP_BENCH_LOCK:-/tmp/sideslip-bench.lock}
mkdir -p "$work"
drive=$work/drive.log

median() { sort -g | awk '{v[NR]=$1} END {print (NR % 2) ? v[(NR+1)/2] : (v[NR/2] + v[NR/2+1]) / 2}'; }
# criterion's median point estimate, in ns, of the benchmark folder $1.
criterion_median() {
  local dir
  dir=$(find "$1" -maxdepth 1 -type d -name "$2*" | head -n 1)
  [ -n "$dir" ] || { echo "no criterion results for $2 in $1" >&2; exit 1; }
  python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["median"]["point_estimate"])' "$dir/new/estimates.json"
}

echo "| profile | build from a fresh clone | one estimate (bench median) | one training epoch | replay of a 10-minute drive |"
echo "| --- | --- | --- | --- | --- |"
for p in "${profiles[@]}"; do
  name=${p%%=*}
  IFS=, read -r lto cgu debug <<<"${p#*=}"
  debug=${debug:-1}
  case $lto in off) lto_value=false ;; *) lto_value=$lto ;; esac
  export CARGO_PROFILE_RELEASE_LTO=$lto_value CARGO_PROFILE_RELEASE_CODEGEN_UNITS=$cgu
  export CARGO_PROFILE_BENCH_LTO=$lto_value CARGO_PROFILE_BENCH_CODEGEN_UNITS=$cgu
  export CARGO_PROFILE_RELEASE_DEBUG=$debug CARGO_PROFILE_BENCH_DEBUG=$debug
  export CARGO_TARGET_DIR=$work/$name
  rm -rf "$CARGO_TARGET_DIR"
  # Wall and CPU seconds (user + sys of cargo and its children: what another load on
  # the machine changes least).
  TIMEFORMAT='%R %U %S'
  times=$( { time cargo build --quiet --release --locked --bins 2>/dev/null; } 2>&1 | tail -n 1)
  build=$(awk '{printf "%.0f s (CPU %.0f s)", $1, $2 + $3}' <<<"$times")
  bin=$CARGO_TARGET_DIR/release
  [ -f "$drive" ] || "$bin/sideslip-sim" --maneuver training --duration 600 --log "$drive" --truth "$work/drive.csv" >/dev/null 2>&1
  # The measurements hold $lock (flock): another job that takes it waits, and is waited for.
  exec 9>"$lock"
  flock 9
  replay=$(for _ in 1 2 3 4 5; do
    s=$(date +%s.%N)
    "$bin/sideslip" replay --log "$drive" --out "$work/est.log" >/dev/null 2>&1
    e=$(date +%s.%N)
    awk -v a="$s" -v b="$e" 'BEGIN{printf "%.3f\n", b-a}'
  done | median)
  cargo bench --quiet --locked --bench estimator -- --noplot "estimator/one fused estimate as shipped" >/dev/null 2>&1
  est=$(criterion_median "$CARGO_TARGET_DIR/criterion/estimator" "one fused estimate as shipped")
  cargo bench --quiet --locked --bench training -- --noplot >/dev/null 2>&1
  epoch=$(criterion_median "$CARGO_TARGET_DIR/criterion/training" "20 LM epochs")
  flock -u 9
  printf '| lto = %s, codegen-units = %s, debug = %s | %s | %.2f µs | %.1f ms | %.2f s |\n' \
    "$lto" "$cgu" "$debug" "$build" "$(awk -v n="$est" 'BEGIN{print n/1000}')" \
    "$(awk -v n="$epoch" 'BEGIN{print n/20/1e6}')" "$replay"
done
