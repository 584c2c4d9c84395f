#!/usr/bin/env bash
# benches/race-car-segments.sh [OUT_DIR]: the race car's leave-one-segment-out validation
# (issue 37, item 4). The 550 s drive is cut into five contiguous segments of 110 s; fold
# k trains on the other four with the settings of config/cars/race-car/train.toml (its
# [[data.recorded]] window replaced by the four segments, as one or two stretches) and is
# scored on segment k alone (`sideslip eval --csv --from --to`, the estimator warm from
# the drive's start), beside a least-squares linear map [1, vx, ax, ay, γ, δ] → β fitted
# on the same four segments (instants above 5 m/s). One line per fold on stdout: fused,
# NNLI, linear map RMSE, deg, and fused / linear map. About 10 minutes on 2 cores.
# SIDESLIP_REUSE=1 keeps the fold models OUT_DIR holds; SIDESLIP_BIN=PATH scores that
# binary. Needs tests/setup.sh's venv (numpy).
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-target/race-car-segments}
mkdir -p "$out"
py=${SIDESLIP_PYTHON:-$HOME/.cache/sideslip/venv/bin/python3}
[ -x "$py" ] || { echo "race-car-segments: no $py: run bash tests/setup.sh" >&2; exit 2; }
s=${SIDESLIP_BIN:-}
if [ -z "$s" ]; then
  cargo build --release --bin sideslip -q
  s=target/release/sideslip
fi
drive=$PWD/data/race-car/drive.csv.gz
cars=$PWD/config/cars/race-car
seg=110
printf 'fold\tsegment_s\tfused\tnnli\tlinear_map\tfused_over_linear\n'
for k in 0 1 2 3 4; do
  from=$((k * seg))
  to=$((from + seg))
  cfg=$out/train-$k.toml
  # The shipped training config up to its recorded drives, with absolute paths.
  sed -e '/^\[\[data.recorded\]\]/,$d' \
    -e "s#^car = \"profile.toml\"#car = \"$cars/profile.toml\"#" \
    -e "s#^vehicle = \"vehicle.toml\"#vehicle = \"$cars/vehicle.toml\"#" \
    "$cars/train.toml" >"$cfg"
  for w in "0 $from" "$to 550"; do
    set -- $w
    if [ "$1" -lt "$2" ]; then
      printf '\n[[data.recorded]]\ncsv = "%s"\nfrom_s = %s.0\nto_s = %s.0\n' "$drive" "$1" "$2" >>"$cfg"
    fi
  done
  if [ "${SIDESLIP_REUSE:-}" != 1 ] || [ ! -s "$out/fold-$k.json" ]; then
    "$s" train --config "$cfg" --out "$out/fold-$k.json" >"$out/train-$k.log" 2>&1
  fi
  "$s" eval --config "$cars/profile.toml" --model "$out/fold-$k.json" --csv "$drive" \
    --from "$from" --to "$to" --json --plots "$out/plots" >"$out/eval-$k.json"
  "$py" - "$out/eval-$k.json" "$drive" "$from" "$to" "$k" <<'EOF'
import csv, gzip, json, sys
import numpy as np
ev, drive, lo, hi, k = sys.argv[1], sys.argv[2], float(sys.argv[3]), float(sys.argv[4]), sys.argv[5]
r = json.load(open(ev))["results"][0]
fused, nnli = r["rmse_deg"][0]["median"], r["rmse_deg"][1]["median"]
rows = np.array([[float(x[c]) for c in ("t_s", "vx_mps", "ax_mps2", "ay_mps2", "yaw_rate_radps", "delta_rad", "beta_rad")]
                 for x in csv.DictReader(gzip.open(drive, "rt"))])
t, vx = rows[:, 0] - rows[0, 0], rows[:, 1]
feats = np.column_stack([np.ones(len(rows)), rows[:, 1:6]])
beta = np.degrees(rows[:, 6])
held = (t >= lo) & (t < hi)
train, test = ~held & (vx >= 5.0), held & (vx >= 5.0)
x, *_ = np.linalg.lstsq(feats[train], beta[train], rcond=None)
lin = float(np.sqrt(np.mean((feats[test] @ x - beta[test]) ** 2)))
print(f"{k}\t{lo:.0f}-{hi:.0f}\t{fused:.3f}\t{nnli:.3f}\t{lin:.3f}\t{fused / lin:.2f}")
EOF
done
