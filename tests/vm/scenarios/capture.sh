# sideslip capture: kernel filters, receive timestamps, interface down/up and re-creation,
# to candump, ASC, BLF and MF4.
set -e
sideslip capture --interface vcan0 --ids 0A0,130,12345678 --duration 10 > "$OUT/capture.log" 2> "$OUT/capture.err" &
cap=$!
# The same capture as BLF, MF4 (files: their headers are completed at the end) and ASC.
sideslip capture --interface vcan0 --ids 0A0,130,12345678 --duration 10 --out "$OUT/capture.blf" 2> "$OUT/capture-blf.err" &
blf=$!
sideslip capture --interface vcan0 --ids 0A0,130,12345678 --duration 10 --out "$OUT/capture.mf4" 2> "$OUT/capture-mf4.err" &
mf4=$!
sideslip capture --interface vcan0 --ids 0A0,130,12345678 --duration 10 --format asc > "$OUT/capture.asc" 2> "$OUT/capture-asc.err" &
asc=$!
candump -L vcan0 > "$OUT/candump.log" &
sleep 1
cansend vcan0 0A0#0102
cansend vcan0 7FF#03
cansend vcan0 130#04
cansend vcan0 12345678#05
cansend vcan0 00000130#06
sleep 0.5
ip link set vcan0 down
sleep 1
ip link set vcan0 up
sleep 1
cansend vcan0 0A0#07
ip link delete vcan0
sleep 1
ip link add dev vcan0 type vcan
ip link set up vcan0
sleep 1
cansend vcan0 130#08
wait $cap $blf $mf4 $asc
cat "$OUT/capture.err" "$OUT/capture-blf.err" "$OUT/capture-mf4.err" "$OUT/capture-asc.err"
