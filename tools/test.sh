#!/usr/bin/env bash
# The whole test suite on a fresh machine: creates/refreshes .venv from the pinned
# requirements, installs the rig's packages, then runs unit, replay and topic-level
# integration tests (each integration test in its own ROS_DOMAIN_ID, localhost only).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
bash tools/setup_venv.sh
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
exec .venv/bin/python -m pytest "$@"
