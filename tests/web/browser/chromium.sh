#!/bin/sh
# The Chromium that playwright launches for the browser tests ($HS_CHROMIUM), dying with the test.
exec "$(dirname "$0")/dies_with_parent.sh" "${HS_CHROMIUM:-/usr/bin/chromium}" "$@"
