#!/bin/sh
# Runs "$@" so that it dies with the process that started it (PR_SET_PDEATHSIG, set by
# util-linux's setpriv before the exec): a SIGKILLed browser test leaves no Chromium or
# station behind. Without setpriv it runs the program as it is.
if command -v setpriv >/dev/null 2>&1; then exec setpriv --pdeathsig KILL -- "$@"; fi
exec "$@"
