#!/bin/bash
# Idle CPU of the two tunnel processes with given flags while only the ponger exists (4 services bridged).
E=${E:-$(cd "$(dirname "$0")" && pwd)}; BIN=$E/target-pp/release/pingpong; TUN=$E/target-cli/release/iox2-link-tunnel-zenoh
F="$1"; L=$E/logs/idle_$(echo $F | tr -c 'a-z0-9' _); mkdir -p $L
find /dev/shm /tmp/iceoryx2 -name 'tsa_*' -delete 2>/dev/null; find /dev/shm /tmp/iceoryx2 -name 'tsb_*' -delete 2>/dev/null
(cd $E/sideB && exec $BIN ponger --secs 60 > $L/ponger.log 2>&1) & PP=$!
sleep 0.3
(cd $E/sideB && exec $TUN -z zenoh.json5 $F > $L/tunB.log 2>&1) & TB=$!
(cd $E/sideA && exec $TUN -z zenoh.json5 $F > $L/tunA.log 2>&1) & TA=$!
sleep 3
tick=$(getconf CLK_TCK)
cpu() { awk '{print $14+$15}' /proc/$1/stat; }
a0=$(cpu $TA); b0=$(cpu $TB); sleep 5; a1=$(cpu $TA); b1=$(cpu $TB)
echo "flags '$F': tunnel A cpu $(( (a1-a0)*1000/tick/5 )) ms/s, tunnel B cpu $(( (b1-b0)*1000/tick/5 )) ms/s (idle, 5 s window)"
kill $TA $TB $PP; wait $TA $TB $PP 2>/dev/null
