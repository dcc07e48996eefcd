#!/usr/bin/env bash
# Robot install path: `colcon build` this package in a temporary workspace and check that
# `ros2 run gaze_object_detector <exe>` would find every executable and the ament index
# marker (the `ros2` command itself is not available as a wheel).
set -euo pipefail
REPO="$(cd "$(dirname "$0")/.." && pwd)"
WS="$(mktemp -d)"
trap 'rm -rf "$WS"' EXIT
PKG="$WS/src/gaze_object_detector"
mkdir -p "$PKG"
# The tracked files plus untracked, not ignored ones (what a clone of this tree would hold).
(cd "$REPO" && git ls-files -z --cached --others --exclude-standard \
  | xargs -0 cp --parents -t "$PKG")
cd "$WS"
PATH="$REPO/.venv/bin:$PATH" "$REPO/.venv/bin/colcon" build --packages-select gaze_object_detector \
  --event-handlers console_direct- > "$WS/colcon.log" 2>&1 || { cat "$WS/colcon.log"; exit 1; }
fail=0
for exe in detector lifecycle_detector replay gaze-object-detector pupil_core_bridge neon_bridge scene_overlay; do
  if [[ -x "install/gaze_object_detector/lib/gaze_object_detector/$exe" ]]; then
    echo "colcon: lib/gaze_object_detector/$exe ok"
  else
    echo "colcon: lib/gaze_object_detector/$exe MISSING"; fail=1
  fi
done
for f in share/ament_index/resource_index/packages/gaze_object_detector \
         share/gaze_object_detector/package.xml \
         share/gaze_object_detector/requirements-neon.txt \
         share/gaze_object_detector/config/detector.yaml \
         share/gaze_object_detector/launch/detector.launch.py \
         share/gaze_object_detector/models/gaze_3d.npz \
         share/gaze_object_detector/models/gaze_3d.npz.sha256 \
         share/gaze_object_detector/models/gaze_2d.npz \
         share/gaze_object_detector/bags/rec00/metadata.yaml; do
  if [[ -e "install/gaze_object_detector/$f" ]]; then echo "colcon: $f ok"
  else echo "colcon: $f MISSING"; fail=1; fi
done
# The installed detector finds the shipped bundle through the ament index, as on a robot.
AMENT_PREFIX_PATH="$WS/install/gaze_object_detector" PYTHONPATH="$REPO" \
  "$REPO/.venv/bin/python" -c "
from gaze_object_detector.resources import default_bundle_path
p = default_bundle_path(3)
assert '$WS/install' in str(p), p
print('colcon: default bundle via ament_index:', p)" || fail=1
exit $fail
