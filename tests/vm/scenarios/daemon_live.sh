# sideslip-sim live -> sideslipd -> candump on vcan0; a broken config on SIGHUP is
# rejected and the old one keeps running; SIGTERM stops it with exit 0.
cp config/sideslipd.toml /tmp/d.toml
sed -i 's/^stats_interval_s = .*/stats_interval_s = 2.0/' /tmp/d.toml
candump -L vcan0 > "$OUT/bus.log" &
cap=$!
sideslipd --config /tmp/d.toml 2> "$OUT/daemon.err" &
d=$!
sleep 1
sideslip-sim --maneuver single-lane-change --interface vcan0 --truth "$OUT/truth.csv" 2> "$OUT/sim.err"
echo "this is = not [toml" > /tmp/d.toml
kill -HUP $d
sleep 0.5
sideslip-sim --maneuver step-steer --duration 3 --interface vcan0 2>> "$OUT/sim.err"
sleep 0.3
kill -TERM $d
wait $d
rc=$?
sleep 0.2
kill $cap
cat "$OUT/daemon.err"
echo "daemon exit $rc"
