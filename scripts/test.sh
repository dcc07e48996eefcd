#!/usr/bin/env bash
# Set up (with test tools) and run the whole test suite, then prove the colcon install.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh --test
# The test-only vision_msgs stand-in (test/interfaces/), built once into build/test_interfaces/;
# the node's `detections` tests require it here (GAZE_TEST_REQUIRE_VISION_MSGS).
eval "$(bash scripts/build_test_interfaces.sh)"
export GAZE_TEST_REQUIRE_VISION_MSGS=1
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export PYTHONHASHSEED=0
.venv/bin/python -m pytest -q -p no:cacheprovider test "$@"
bash scripts/colcon_check.sh
# The shipped bundles with Ubuntu 24.04's NumPy / SciPy / scikit-learn (a second venv).
bash scripts/check_portability.sh
# The default shipped bundle is what its command makes (fresh simulation and training).
.venv/bin/python scripts/make_models.py --check --only gaze_3d
