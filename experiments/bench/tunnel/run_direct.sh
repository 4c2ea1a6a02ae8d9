#!/bin/bash
# Usage: run_direct.sh <label> <pinger args...>  (both in dir direct, prefix tdirect_, no tunnel)
set -u
E=${E:-$(cd "$(dirname "$0")" && pwd)}; BIN=$E/target-pp/release/pingpong
label=$1; shift
PONGER_EXTRA=${PONGER_EXTRA:-}
L=$E/logs/$label; mkdir -p $L
find /dev/shm /tmp/iceoryx2 -name 'tdirect_*' -delete 2>/dev/null
(cd $E/direct && exec $BIN ponger --secs 200 $PONGER_EXTRA > $L/ponger.log 2>&1) & PP=$!
sleep 0.5
echo "cmd: (direct) pingpong pinger $*" | tee $L/pinger.log
cd $E/direct && timeout 180 $BIN pinger "$@" 2>&1 | tee -a $L/pinger.log
kill $PP; wait $PP 2>/dev/null
sleep 0.5; ps -eo pid,cmd | grep -E "pingpong (ponger|pinger)" | grep -v grep
