#!/usr/bin/env bash
# The main job on defaults: set up .venv, run the default experiment (speed step of the
# DC servo) through the multi-process ROS graph, write its bag under bags/ and a PNG, and
# print where they are.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
bash tools/setup_venv.sh
exec .venv/bin/rig demo "$@"
