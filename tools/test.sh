#!/usr/bin/env bash
# The test command of the README: lint, the import-layer contract, then the test suite.
# Extra arguments go to pytest (e.g. tools/test.sh tests/spline -x).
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
.venv/bin/python -m pytest "$@"
