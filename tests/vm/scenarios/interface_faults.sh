# sideslip-sim keeps running through vcan0 down/up and delete/re-create.
sideslip-sim --maneuver circle --duration 14 --interface vcan0 --log "$OUT/live.log" 2> "$OUT/live.err" &
sim=$!
# The simulator sizes its maneuver before sending, which under a busy TCG host can take
# seconds: inject the faults only once its frames are on the bus.
candump -n 1 vcan0 > /dev/null
sleep 1
ip link set vcan0 down
sleep 2
ip link set vcan0 up
sleep 2
ip link delete vcan0
sleep 2
ip link add dev vcan0 type vcan
ip link set up vcan0
candump -L vcan0 > "$OUT/after.log" &
cap=$!
wait $sim
rc=$?
sleep 0.5
kill $cap
cat "$OUT/live.err"
echo "simulator exit $rc"
exit $rc
