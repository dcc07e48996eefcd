#!/usr/bin/env bash
# Set up (with test tools) and run the whole test suite, then prove the colcon install.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh --test
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export PYTHONHASHSEED=0
.venv/bin/python -m pytest -q -p no:cacheprovider test "$@"
bash scripts/colcon_check.sh
