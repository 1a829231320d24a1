#!/bin/sh
# A stand-in for the COLMAP binary (tests/reconstruct/colmap_kill_test.cpp): `help` prints a
# banner; any step writes the pid of a long sleep into $HS_FAKE_COLMAP_PID and runs it, in place
# (exec: the step's own process, as COLMAP is), or with HS_FAKE_COLMAP_MODE=background as a
# child in the step's process group (a process that does not get the step's death signal).
if [ "$1" = help ]; then echo "COLMAP 3.8 -- a stand-in for tests (tests/reconstruct/fake_colmap.sh)"; exit 0; fi
if [ "$HS_FAKE_COLMAP_MODE" = background ]; then
  sleep 600 &
  echo $! > "$HS_FAKE_COLMAP_PID.tmp" && mv "$HS_FAKE_COLMAP_PID.tmp" "$HS_FAKE_COLMAP_PID"
  wait
else
  echo $$ > "$HS_FAKE_COLMAP_PID.tmp" && mv "$HS_FAKE_COLMAP_PID.tmp" "$HS_FAKE_COLMAP_PID"
  exec sleep 600
fi
