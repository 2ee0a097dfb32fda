#!/usr/bin/env bash
# Static checks, configured in pyproject.toml: ruff (lint) and mypy (types). Run by
# scripts/test.sh before pytest and by the pre-commit hooks; any finding fails.
# Usage: scripts/check.sh [ruff|mypy]  (no argument: both). Expects the venv on PATH
# (scripts/env.sh, which scripts/test.sh sources).
set -uo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
which="${1:-all}"
status=0

if [ "$which" = all ] || [ "$which" = ruff ]; then
  start=$SECONDS
  if output="$(ruff check --quiet --output-format concise . 2>&1)"; then
    echo "check: ruff clean ($((SECONDS - start)) s)"
  else
    echo "$output"
    echo "check: ruff found $(grep -cE '^[^ ].*:[0-9]+:[0-9]+: ' <<<"$output") finding(s)" >&2
    status=1
  fi
fi

if [ "$which" = all ] || [ "$which" = mypy ]; then
  start=$SECONDS
  if output="$(mypy 2>&1)"; then
    echo "check: mypy $(tail -n 1 <<<"$output") ($((SECONDS - start)) s)"
  else
    echo "$output"
    echo "check: mypy failed: $(tail -n 1 <<<"$output")" >&2
    status=1
  fi
fi
exit "$status"
