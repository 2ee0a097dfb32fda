#!/usr/bin/env bash
# The test command: set up (idempotent), then run every package's tests and the
# integration tests with real DDS on loopback, each pytest-xdist worker in a domain of
# its own (conftest.py). Static checks first (scripts/check.sh: ruff, mypy). Extra
# arguments go to pytest (e.g. scripts/test.sh -k planner); -n N overrides the worker
# count, -n 0 or -p no:xdist runs the tests in this one process (for debugging).
set -euo pipefail
# shellcheck disable=SC1091
source "$(dirname "${BASH_SOURCE[0]}")/prepare.sh"
bash scripts/check.sh  # ruff and mypy: a finding fails the run before any test starts

# Workers: the suite mostly waits (node start-up, DDS discovery, paced playback), so more
# workers than cores pay; HEELTOE_TEST_WORKERS overrides this default.
workers="${HEELTOE_TEST_WORKERS:-3}"
# loadgroup: tests sharing a module fixture stay in one worker; no reorder: the units go out
# longest first, in the order conftest.py gives them (schedule_for_workers).
parallel=(-n "$workers" --dist loadgroup --no-loadscope-reorder)
previous=""
for argument in "$@"; do
  case "$previous$argument" in
    -pno:xdist) parallel=() ;;  # "-p no:xdist" or "-pno:xdist"
  esac
  if [ "$argument" = "-p" ]; then previous="-p"; else previous=""; fi
done

set +e
python -m pytest "${parallel[@]}" "$@"
status=$?
set -e
if [ "$status" -eq 5 ]; then
  echo "test: pytest collected no tests" >&2
  exit 1
fi
exit "$status"
