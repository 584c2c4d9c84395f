# Runs every scenario given in $IN (*.sh) in turn, in one boot: each on a new vcan0, in
# a session of its own (whatever a failed one leaves running is stopped before the
# next), with the wall clock put back to what it would be had no scenario stepped it.
# SCENARIO's $OUT is $OUT/SCENARIO/, its output $OUT/SCENARIO.output, its exit status
# $OUT/SCENARIO.rc.   tests/vm/run.sh tests/vm/all.sh tests/vm/scenarios/*.sh
for s in "$IN"/*.sh; do
  name=$(basename "$s" .sh)
  mkdir -p "$OUT/$name"
  ip link delete vcan0 2>/dev/null
  ip link add dev vcan0 type vcan && ip link set up vcan0
  wall=$(date +%s)
  up=$(cut -d. -f1 /proc/uptime)
  echo "vm: scenario $name from $(cut -d' ' -f1 /proc/uptime) s"
  OUT="$OUT/$name" setsid sh "$s" > "$OUT/$name.output" 2>&1 &
  pid=$!
  wait $pid
  echo $? > "$OUT/$name.rc"
  kill -TERM -- -$pid 2>/dev/null
  echo "vm: scenario $name exit $(cat "$OUT/$name.rc") at $(cut -d' ' -f1 /proc/uptime) s"
  date -s "@$((wall + $(cut -d. -f1 /proc/uptime) - up))" > /dev/null
done
