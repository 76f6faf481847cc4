#!/usr/bin/env bash
# The whole test suite from a fresh clone: set-up (idempotent), ruff, then pytest.
# Extra arguments go to pytest, e.g. scripts/test.sh -m unit -x
# Two workers: the timed tests on one, in order; the untimed ones beside (test/workers.py).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$ROOT/scripts/setup.sh"
# shellcheck disable=SC1091
source "$ROOT/scripts/env.sh"
cd "$ROOT"
echo "test: ruff check"
ruff check .
echo "test: pytest"
exec python -m pytest -n 2 "$@"
