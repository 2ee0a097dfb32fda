#!/usr/bin/env bash
# The test command: set up (idempotent), then run every package's tests and the
# integration tests with real DDS on loopback in a domain of this run's own.
# Static checks first (scripts/check.sh: ruff, mypy). Extra arguments go to pytest
# (e.g. scripts/test.sh -k planner).
set -euo pipefail
# shellcheck disable=SC1091
source "$(dirname "${BASH_SOURCE[0]}")/prepare.sh"
bash scripts/check.sh  # ruff and mypy: a finding fails the run before any test starts
set +e
python -m pytest "$@"
status=$?
set -e
if [ "$status" -eq 5 ]; then
  echo "test: pytest collected no tests" >&2
  exit 1
fi
exit "$status"
