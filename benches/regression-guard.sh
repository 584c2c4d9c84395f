#!/usr/bin/env bash
# benches/regression-guard.sh OUT.tsv: every figure of the regression guard (an estimator
# or model change ships only if none gets more than 10 % worse, README), one line each:
# case, the published β's RMSE p90, the network's alone, deg.
# - `sideslip eval --json` (the test maneuvers) and `eval --generalization --json`;
# - the race car through its measurement file (`eval --csv`, models/race-car.json):
#   clean, ay-noise=4, another vx, both;
# - the race car through its bus (data/race-car/bus/, config/cars/race-car-bus/): the
#   test part as its own candump log, clean and degraded, with the shipped model and with
#   one trained on the bus log's first 330 s (config/cars/race-car-bus/train.toml); and the
#   whole drive as one log scored from 330 s (the estimator warm, as --csv --from 330 is).
# benches/regression-guard.sh --compare BEFORE.tsv AFTER.tsv: the change of each case, %;
# exit 1 when any case is more than 10 % worse.
# About 15 minutes on 2 cores (the suites' 20 sensor seeds). Needs tests/setup.sh's venv
# (cantools, numpy) for the bus logs. SIDESLIP_BIN=PATH scores that binary instead of
# building this tree's.
set -euo pipefail
cd "$(dirname "$0")/.."
die() { echo "regression-guard: $*" >&2; exit 2; }

if [ "${1:-}" = --compare ]; then
  [ -f "${2:-}" ] && [ -f "${3:-}" ] || die "--compare needs BEFORE.tsv AFTER.tsv"
  exec python3 - "$2" "$3" <<'EOF'
import sys
def read(p):
    return {l.split("\t")[0]: [float(x) for x in l.rstrip("\n").split("\t")[1:]]
            for l in open(p) if l.strip() and not l.startswith("#")}
b, a = read(sys.argv[1]), read(sys.argv[2])
worse = []
print(f"{'case':58} {'before':>8} {'after':>8} {'change':>8}   (published RMSE p90, deg)")
for k in b:
    if k not in a:
        print(f"{k:58} {b[k][0]:8.3f} {'-':>8}  missing after"); worse.append(k); continue
    ch = 100.0 * (a[k][0] - b[k][0]) / max(b[k][0], 1e-9)
    flag = "  WORSE > 10 %" if ch > 10.0 else ""
    if flag: worse.append(k)
    print(f"{k:58} {b[k][0]:8.3f} {a[k][0]:8.3f} {ch:+7.1f}%{flag}")
for k in a:
    if k not in b: print(f"{k:58} {'-':>8} {a[k][0]:8.3f}  new")
print(f"{len(worse)} of {len(b)} cases more than 10 % worse" + (": " + ", ".join(worse) if worse else ""))
sys.exit(1 if worse else 0)
EOF
fi

out=${1:?usage: benches/regression-guard.sh OUT.tsv | --compare BEFORE.tsv AFTER.tsv}
py=${SIDESLIP_PYTHON:-$HOME/.cache/sideslip/venv/bin/python3}
[ -x "$py" ] || die "no $py: run bash tests/setup.sh (its venv has cantools and numpy)"
# SIDESLIP_BIN: a sideslip binary built before (the "before" of a change), else this tree's.
s=${SIDESLIP_BIN:-}
if [ -z "$s" ]; then
  cargo build --release --bin sideslip -q
  s=target/release/sideslip
fi
work=target/guard
mkdir -p "$work"
bus=data/race-car/bus
drive=data/race-car/drive.csv.gz
for part in "train --to 330" "test --from 330" "test_degraded --from 330 --degrade" "full"; do
  set -- $part
  name=$1
  shift
  [ -s "$work/$name.log" ] || "$py" "$bus/to_candump.py" "$drive" "$work/$name.log" "$work/$name.csv" "$@"
done

# One eval's JSON → lines "LABEL<TAB>published p90<TAB>network p90", labels prefixed.
rows() {
  python3 -c '
import json, sys
prefix = sys.argv[1]
for r in json.load(sys.stdin)["results"]:
    label, f, n = r["label"], r["rmse_deg"][0]["p90"], r["rmse_deg"][1]["p90"]
    print(f"{prefix}{label}\t{f:.4f}\t{n:.4f}")' "$1"
}
plots=$work/plots
tmp=$(mktemp)
trap 'rm -f "$tmp"' EXIT
{
  echo "# $(git rev-parse --short HEAD)$(git diff --quiet HEAD || echo +changes) $(date -u +%FT%TZ)"
  $s eval --json --plots "$plots" | rows "eval: "
  $s eval --generalization --json --plots "$plots" | rows "generalization: "
  rc=config/cars/race-car/profile.toml
  for d in none ay-noise=4 vx-lowpass=2,vx-delay=0.1,vx-scale=1.01 ay-noise=4,vx-lowpass=2,vx-delay=0.1,vx-scale=1.01; do
    deg=()
    [ $d = none ] || deg=(--degrade "$d")
    $s eval --config $rc --csv $drive --from 330 "${deg[@]}" --json --plots "$plots" | rows "race car csv, degrade $d: "
  done
  bc=config/cars/race-car-bus/profile.toml
  $s train --config config/cars/race-car-bus/train.toml --out "$work/bus-trained.json" >&2
  for m in models/race-car.json "$work/bus-trained.json"; do
    for log in test test_degraded; do
      $s eval --config $bc --model "$m" --log "$work/$log.log" --json --plots "$plots" | rows "race car bus, $(basename "$m" .json): "
    done
  done
  $s eval --config $bc --log "$work/full.log" --from 330 --json --plots "$plots" | rows "race car bus, race-car, whole log: "
} >"$tmp"
mv "$tmp" "$out"
trap - EXIT
echo "regression-guard: $(grep -vc '^#' "$out") cases in $out" >&2
