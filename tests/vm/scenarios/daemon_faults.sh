# sideslipd through bus trouble, a silenced sensor, corrupted inputs and a flood.
# Then bus error frames, a 10x burst of the inputs, and the wall clock stepped both ways.
# Phases are marked on the bus with frames of ID 7F0 (data 01, 02, then A503..A509:
# two bytes once the random flood has begun, which a flood frame is unlikely to mimic).
sideslip capture --interface vcan0 > "$OUT/bus.log" 2> "$OUT/capture.err" &
cap=$!
sideslipd --config config/sideslipd.toml 2> "$OUT/daemon.err" &
d=$!
sleep 1
# A: live simulation; vcan0 down 2 s, up; deleted 2 s, re-created.
sideslip-sim --maneuver circle --duration 16 --interface vcan0 2> "$OUT/sim-a.err" &
sim=$!
candump -n 1 vcan0 > /dev/null
sleep 2
ip link set vcan0 down
sleep 2
ip link set vcan0 up
sleep 2
ip link delete vcan0
sleep 2
ip link add dev vcan0 type vcan
ip link set up vcan0
wait $sim
sleep 0.5
# B: a prepared log: INVERTER_RR silent from 2 s to 3 s, every IMU CRC wrong from 4 s to 5 s.
sideslip-sim --maneuver step-steer --duration 6 --log /tmp/b.log 2> /dev/null
awk '{ t = substr($1, 2, length($1) - 2) + 0; if (NR == 1) t0 = t; dt = t - t0;
       split($3, f, "#");
       if (f[1] == "1A2" && dt >= 2.0 && dt < 3.0) next;
       if (f[1] == "130" && dt >= 4.0 && dt < 5.0) {
         c = substr(f[2], 15, 2); c = (c == "00") ? "01" : "00";
         $3 = f[1] "#" substr(f[2], 1, 14) c }
       print }' /tmp/b.log > /tmp/b2.log
cansend vcan0 7F0#01
canplayer -I /tmp/b2.log
sleep 0.5
# C: a flood of random IDs and lengths at the VM's highest rate while the simulator runs.
cansend vcan0 7F0#02
sideslip-sim --maneuver circle --duration 5 --interface vcan0 2> "$OUT/sim-c.err" &
sim=$!
sleep 0.5
cangen vcan0 -i -g 0 -I r -L r -D r -n 50000 2> "$OUT/cangen.err"
wait $sim
cansend vcan0 7F0#A503
# D: error frames as a controller reports them (vcan has no controller, so they are
# injected; 8 hex digits with CAN_ERR_FLAG make cansend write an error frame):
# error-passive (CAN_ERR_CRTL, RX then TX passive), bus-off twice, restarted. Then the
# inputs again.
sleep 0.5
cansend vcan0 20000004#0010000000000000
cansend vcan0 20000004#0020000000000000
cansend vcan0 20000040#0000000000000000
cansend vcan0 20000040#0000000000000000
cansend vcan0 20000100#0000000000000000
cansend vcan0 7F0#A504
sideslip-sim --maneuver circle --duration 3 --interface vcan0 2> "$OUT/sim-d.err"
# E: the inputs in a burst, ten times their rate.
cansend vcan0 7F0#A505
sideslip-sim --maneuver circle --duration 5 --speedup 10 --interface vcan0 2> "$OUT/sim-e.err"
cat "$OUT/sim-e.err"
sleep 0.5
# F: the wall clock (the kernel's receive stamps) stepped back an hour, then forward
# two, while the inputs flow.
cansend vcan0 7F0#A506
sideslip-sim --maneuver circle --duration 7 --interface vcan0 2> "$OUT/sim-f.err" &
sim=$!
candump -n 1 vcan0,130:7FF > /dev/null   # the simulator sizes its maneuver first
sleep 1
date -s "@$(( $(date +%s) - 3600 ))" > /dev/null
cansend vcan0 7F0#A507
sleep 2
date -s "@$(( $(date +%s) + 7200 ))" > /dev/null
cansend vcan0 7F0#A508
wait $sim
cansend vcan0 7F0#A509
sleep 2.5
kill -TERM $d
wait $d
rc=$?
sleep 0.2
kill $cap
wait $cap
cat "$OUT/daemon.err"
echo "daemon exit $rc"
