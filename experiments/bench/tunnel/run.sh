#!/bin/bash
# Usage: run.sh <label> <tunnel-flags: "default" | "reactive"> <pinger args...>
# Runs ponger (prefix tsb_, dir sideB) + tunnel B, tunnel A (prefix tsa_, dir sideA) + pinger.
# With NETNS=1 each side runs in its network namespace (iox2tA, iox2tB; zenoh-ns.json5).
set -u
E=${E:-$(cd "$(dirname "$0")" && pwd)}
BIN=$E/target-pp/release/pingpong
TUN=$E/target-cli/release/iox2-link-tunnel-zenoh
label=$1; tmode=$2; shift 2
PONGER_EXTRA=${PONGER_EXTRA:-}
if [ "${NETNS:-0}" = 1 ]; then INA="ip netns exec iox2tA"; INB="ip netns exec iox2tB"; Z=zenoh-ns.json5; else INA=""; INB=""; Z=zenoh.json5; fi
case $tmode in
  default) FA=""; FB="";;
  reactive) FA="--reactive --listener ping --listener bigping"; FB="--reactive --listener pong --listener bigpong";;
  *) FA="$tmode"; FB="$tmode";;
esac
L=$E/logs/$label; mkdir -p $L
find /dev/shm /tmp/iceoryx2 -name 'tsa_*' -delete 2>/dev/null; find /dev/shm /tmp/iceoryx2 -name 'tsb_*' -delete 2>/dev/null
(cd $E/sideB && exec $INB $BIN ponger --secs 200 $PONGER_EXTRA > $L/ponger.log 2>&1) & PP=$!
sleep 0.5
(cd $E/sideB && exec $INB $TUN -z $Z $FB > $L/tunB.log 2>&1) & TB=$!
(sleep ${TA_DELAY:-0}; cd $E/sideA && exec $INA $TUN -z $Z $FA > $L/tunA.log 2>&1) & TA=$!
sleep 1
echo "cmd: (sideA) pingpong pinger $* ; tunnel flags A='$FA' B='$FB'" | tee $L/pinger.log
cd $E/sideA && timeout ${PT:-180} $INA $BIN pinger "$@" 2>&1 | tee -a $L/pinger.log
kill $TA $TB $PP 2>/dev/null; wait $TA $TB $PP 2>/dev/null
grep -h -i "drop\|warn\|error" $L/tunA.log $L/tunB.log | sort | uniq -c | head -10
sleep 0.5; ps -eo pid,cmd | grep -E "iox2-link-tunnel-zenoh|pingpong (ponger|pinger)" | grep -v grep
