# sideslip-sim live -> sideslipd -> candump on vcan0; a broken config on SIGHUP is
# rejected and the old one keeps running; a good one whose DBC moves the IMU to 0x131
# is applied (new kernel filters); SIGTERM stops it with exit 0.
# Copies in /tmp: the config's paths (relative to its own folder) made absolute.
{ echo 'metrics_listen = "127.0.0.1:9464"'; sed "s|\"\.\./|\"$PWD/|" config/sideslipd.toml; } > /tmp/d.toml
cp /tmp/d.toml /tmp/good.toml
sed 's/ 304/ 305/' dbc/sideslip.dbc > /tmp/moved.dbc
sed -i 's|^dbc = .*|dbc = "/tmp/moved.dbc"|' /tmp/good.toml
sed -i 's/^stats_interval_s = .*/stats_interval_s = 2.0/' /tmp/d.toml
candump -L vcan0 > "$OUT/bus.log" &
cap=$!
sideslipd --config /tmp/d.toml 2> "$OUT/daemon.err" &
d=$!
sleep 1
# CPU time (utime + stime, in USER_HZ = 100 ticks) and wall time over the 8 s run at
# the real rate (100 Hz IMU, 500 input frames/s), and the resident memory after it.
ticks() { awk '{ print $14 + $15 }' /proc/$d/stat; }
c0=$(ticks); w0=$(cut -d' ' -f1 /proc/uptime)
sideslip-sim --maneuver single-lane-change --interface vcan0 --truth "$OUT/truth.csv" 2> "$OUT/sim.err"
c1=$(ticks); w1=$(cut -d' ' -f1 /proc/uptime)
echo "cpu_ticks $((c1 - c0)) wall_s $w0 $w1" > "$OUT/resources.txt"
grep -E '^(VmRSS|VmHWM)' /proc/$d/status >> "$OUT/resources.txt"
sleep 1.2
wget -q -O "$OUT/metrics.txt" http://127.0.0.1:9464/metrics || echo "metrics: wget failed"
echo "this is = not [toml" > /tmp/d.toml
kill -HUP $d
sleep 0.5
sideslip-sim --maneuver step-steer --duration 3 --interface vcan0 2>> "$OUT/sim.err"
sleep 0.3
cp /tmp/good.toml /tmp/d.toml
kill -HUP $d
sleep 0.5
sideslip-sim --maneuver step-steer --duration 3 --dbc /tmp/moved.dbc --interface vcan0 2>> "$OUT/sim.err"
sleep 0.3
kill -TERM $d
wait $d
rc=$?
sleep 0.2
kill $cap
# How much slower the emulated CPU runs our user-space code: five replays of the capture.
r0=$(cut -d' ' -f1 /proc/uptime)
for i in 1 2 3 4 5; do sideslip replay --log "$OUT/bus.log" --out /tmp/r.log 2> /dev/null; done
r1=$(cut -d' ' -f1 /proc/uptime)
echo "replay_wall_s $r0 $r1" >> "$OUT/resources.txt"
cat "$OUT/daemon.err"
echo "daemon exit $rc"
