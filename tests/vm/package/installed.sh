# With a package's files installed at / (run.sh SIDESLIP_VM_DEB; an arm64 board with
# SIDESLIP_VM_ARCH=arm64): the packaged conffile pointed at vcan0 and checked, then the
# packaged sideslipd fed by the packaged sideslip-sim, all of vcan0 captured by candump,
# and SIGTERM. The host replays the captured input on x86 and compares (tests/vm/main.rs).
set -e
conf=/etc/sideslip/sideslipd.toml
[ -f "$conf" ] || { echo "no $conf: the package is not installed"; exit 1; }
sed -i 's/^interface = "can0"$/interface = "vcan0"/' "$conf"
grep -q '^interface = "vcan0"$' "$conf" || { echo "the conffile has no interface = \"can0\" line"; exit 1; }
cp "$conf" "$OUT/sideslipd.toml"
sideslipd --check-config "$conf" > "$OUT/check.txt"
cat "$OUT/check.txt"
# The package's man page where the guest has man (run.sh gives the amd64 guest man-db).
if command -v man >/dev/null; then
  MANPAGER=cat MAN_DISABLE_SECCOMP=1 man sideslipd > "$OUT/man.txt" 2> "$OUT/man.err"
  echo "man sideslipd exit $?"
  cat "$OUT/man.err"
fi
uname -m
candump -L vcan0 > "$OUT/bus.log" &
cap=$!
sideslipd --config "$conf" 2> "$OUT/daemon.err" &
d=$!
sleep 2
ticks() { awk '{ print $14 + $15 }' /proc/$d/stat; }
c0=$(ticks); w0=$(cut -d' ' -f1 /proc/uptime)
sideslip-sim --maneuver single-lane-change --interface vcan0 2> "$OUT/sim.err"
c1=$(ticks); w1=$(cut -d' ' -f1 /proc/uptime)
echo "cpu_ticks $((c1 - c0)) wall_s $w0 $w1" > "$OUT/resources.txt"
grep -E '^(VmRSS|VmHWM)' /proc/$d/status >> "$OUT/resources.txt"
sleep 1
set +e
kill -TERM $d
wait $d
rc=$?
sleep 0.3
kill $cap
cat "$OUT/sim.err" "$OUT/daemon.err"
echo "daemon exit $rc"
