# A CAN FD car end to end on vcan0: the Hyundai/Kia E-GMP profile (32-, 24- and 16-byte
# frames with Hyundai's CRC-16), sideslip-sim live on the car's bus -> sideslipd on
# its CAN FD socket -> candump (`##` lines). vcan0 becomes a CAN FD interface (MTU 72).
set -e
ip link set vcan0 down
ip link set vcan0 mtu 72
ip link set vcan0 up
echo "mtu $(cat /sys/class/net/vcan0/mtu)"
# The profile with its paths made absolute and the interface set to vcan0.
sed -e "s|\"\.\./\.\./\.\./|\"$PWD/|g" -e 's/^interface = .*/interface = "vcan0"/' \
  config/cars/hyundai-egmp/profile.toml > /tmp/car.toml
sideslipd --check-config /tmp/car.toml
candump -L vcan0 > "$OUT/bus.log" &
cap=$!
sideslipd --config /tmp/car.toml 2> "$OUT/daemon.err" &
d=$!
sleep 1
sideslip-sim --config /tmp/car.toml --maneuver single-lane-change --interface vcan0 --truth "$OUT/truth.csv" 2> "$OUT/sim.err"
sleep 0.5
kill -TERM $d
wait $d
echo "daemon exit $?"
sleep 0.2
kill $cap
cat "$OUT/sim.err" "$OUT/daemon.err"
