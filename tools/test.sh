#!/usr/bin/env bash
# The test command of the README: lint, the import-layer contract, then the test suite.
# Extra arguments go to pytest (e.g. tools/test.sh tests/spline -x).
set -euo pipefail
cd "$(dirname "$0")/.."
.venv/bin/ruff check .
.venv/bin/lint-imports
.venv/bin/python -m pytest "$@"
