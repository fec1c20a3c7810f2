#!/usr/bin/env bash
# The test command of the README: lint, the import-layer contract, then the test suite in two
# pytest calls:
#   1. every test not marked `realtime`, on every core (pytest-xdist, one worker per core;
#      --dist loadscope keeps a module on one worker, so its module-scoped fixtures are made once);
#   2. the `realtime` tests (tests/app: programs of the flying system that pace on wall time),
#      alone, so that no other test takes their cores.
# Both calls run; the script fails when either fails. Extra arguments go to both pytest calls
# (e.g. tools/test.sh tests/spline -x); a call that selects no test (pytest's exit code 5) is
# not a failure. TEST_WORKERS sets the number of parallel workers (default: the number of cores).
# The viewer's browser tests drive the system's Chromium (Playwright's own browser download is
# not used): installed here with apt-get when /usr/bin/chromium is missing.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x /usr/bin/chromium ]; then
    echo "tools/test.sh: installing the system Chromium for the viewer tests (apt-get)" >&2
    SUDO=""
    if [ "$(id -u)" != 0 ]; then SUDO="sudo"; fi
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq chromium > /dev/null
fi
.venv/bin/ruff check .
.venv/bin/lint-imports

workers="${TEST_WORKERS:-$(nproc)}"

# run_pytest NAME ARGS...: pytest, its exit code 5 (no test selected) counted as a pass
run_pytest() {
    local name="$1" rc=0
    shift
    .venv/bin/python -m pytest "$@" || rc=$?
    if [ "$rc" = 5 ]; then
        rc=0
    fi
    if [ "$rc" != 0 ]; then
        echo "tools/test.sh: the $name tests failed (pytest exit code $rc)" >&2
    fi
    return "$rc"
}

status=0
run_pytest parallel -m "not realtime" -n "$workers" --dist loadscope "$@" || status=1
run_pytest realtime -m realtime -p no:xdist "$@" || status=1
exit "$status"
