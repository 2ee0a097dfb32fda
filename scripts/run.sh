#!/usr/bin/env bash
# The main job: set up (idempotent), then run the node suite: optimise both objectives
# at the default speeds through the service loop, store the optima, serve one to a
# checking controller client, record a bag and write a report into output/run/.
# Extra arguments go to heeltoe_bringup.main_job (see scripts/run.sh --help).
set -euo pipefail
# shellcheck disable=SC1091
source "$(dirname "${BASH_SOURCE[0]}")/prepare.sh"
exec python -m heeltoe_bringup.main_job "$@"
