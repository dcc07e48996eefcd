#!/usr/bin/env bash
# Prove that the shipped bundles load and predict the same, within a stated tolerance, with
# Ubuntu 24.04's rosdep versions (numpy 1.26.4, scipy 1.11.4, scikit-learn 1.4.1.post1) as
# with the pinned ones. Run by scripts/test.sh (so by CI) after the test suite.
# 1. The repo's .venv (pinned versions) simulates a short recording and writes it, its
#    offline windows and both paths' predictions of every shipped bundle (offline
#    Bundle.predict and the node's core.OnlineDetector, every sample).
# 2. A second venv with the old versions loads the bundles from the source tree (no
#    install, PYTHONPATH only), predicts the same windows and samples and compares; it also
#    checks that neither scikit-learn nor SciPy was imported by loading and predicting (the
#    robot's path needs only NumPy).
# Same means: scores and boxes within rtol 1e-9 / atol 1e-9, and the same flags except
# where a score lies within 1e-9 of the threshold (where its last bits decide). Another CPU
# changes the last bits of these floats, never more: docs/portability.md.
# Usage: scripts/check_portability.sh [VENV_DIR] [MINUTES]  (default /tmp/venv_old, reused
# if there; 0.5 minutes of simulated gaze)
set -euo pipefail
REPO="$(cd "$(dirname "$0")/.." && pwd)"
VENV="${1:-/tmp/venv_old}"
MINUTES="${2:-0.5}"
PYTHON="${PYTHON:-python3}"
if [[ ! -x "$VENV/bin/python" ]]; then
  "$PYTHON" -m venv "$VENV"
fi
"$VENV/bin/python" -m pip install --quiet --disable-pip-version-check \
  numpy==1.26.4 scipy==1.11.4 scikit-learn==1.4.1.post1 joblib
WORK="$(mktemp -d)"
trap 'rm -rf "$WORK"' EXIT
cd "$REPO"
.venv/bin/python - "$WORK/ref.npz" "$MINUTES" <<'PY'
import sys
import numpy as np
from gaze_object_detector.core.bundle import load_bundle
from gaze_object_detector.core.detector import OnlineDetector
from gaze_object_detector.core.labels import labelled_windows
from gaze_object_detector.data.simulate.dataset import simulate_recordings
from gaze_object_detector.core.sparse import Csr
from gaze_object_detector.resources import default_bundle_path
PATHS = sorted(default_bundle_path(3).parent.glob('*.npz'))
from gaze_object_detector.data.simulate.camera import CAMERAS
out = {}
for path in PATHS:
    b = load_bundle(path)
    cam = next(c.name for c in CAMERAS.values()
               if (c.width, c.height) == (b.config.width, b.config.height))
    rec = simulate_recordings(1, minutes=float(sys.argv[2]), subjects=1, seed=2024,
                              camera=cam)[0]
    win = labelled_windows([rec], b.config)
    X = Csr.of(win.X)[::3]
    score, det, box = b.predict(X)
    online = OnlineDetector(b)
    rows = [(d.score, float(d.detected)) for d in
            (online.push(int(t), *p).detection for t, p in zip(rec.gaze_t, rec.gaze_xyz))
            if d is not None]
    key = path.stem
    out.update({f'{key}/gaze_t': rec.gaze_t, f'{key}/gaze_xyz': rec.gaze_xyz})
    out.update({f'{key}/indptr': X.indptr, f'{key}/indices': X.indices, f'{key}/data': X.data,
                f'{key}/shape': np.array(X.shape),
                f'{key}/score': score, f'{key}/det': det, f'{key}/box': box,
                f'{key}/online': np.array(rows).reshape(-1, 2)})
np.savez(sys.argv[1], **out)
print(f'reference (numpy {np.__version__}): {len(PATHS)} bundles, '
      f'{len(score)} windows and {len(rows)} online evaluations each')
PY
PYTHONPATH="$REPO" "$VENV/bin/python" - "$WORK/ref.npz" <<'PY'
import sys
import numpy as np
from gaze_object_detector.core.bundle import load_bundle
from gaze_object_detector.core.detector import OnlineDetector
from gaze_object_detector.core.sparse import Csr
from gaze_object_detector.resources import default_bundle_path
PATHS = sorted(default_bundle_path(3).parent.glob('*.npz'))
ref = np.load(sys.argv[1])
TOL = dict(rtol=1e-9, atol=1e-9, equal_nan=True)
fail = 0


def same_flags(det, ref_det, score, threshold):
    differ = np.asarray(det, bool) != np.asarray(ref_det, bool)
    if threshold is None:
        return not differ.any()
    return not (differ & (np.abs(np.asarray(score) - threshold) > 1e-9)).any()


for path in PATHS:
    b, key = load_bundle(path), path.stem
    X = Csr.from_arrays(ref[f'{key}/indptr'], ref[f'{key}/indices'], ref[f'{key}/data'],
                        ref[f'{key}/shape'])
    score, det, box = b.predict(X)
    ok = (np.allclose(score, ref[f'{key}/score'], **TOL)
          and np.allclose(box, ref[f'{key}/box'], **TOL)
          and same_flags(det, ref[f'{key}/det'], score, b.threshold))
    online = OnlineDetector(b)
    rows = np.array([(d.score, float(d.detected)) for d in
                     (online.push(int(t), *p).detection for t, p in zip(ref[f'{key}/gaze_t'], ref[f'{key}/gaze_xyz']))
                     if d is not None]).reshape(-1, 2)
    want = ref[f'{key}/online']
    ok_online = (rows.shape == want.shape and np.allclose(rows[:, 0], want[:, 0], **TOL)
                 and same_flags(rows[:, 1], want[:, 1], rows[:, 0], b.threshold))
    print(f'{path.name}: {len(score)} windows offline, max |score diff| '
          f'{np.nanmax(np.abs(score - ref[f"{key}/score"])):.1e}, max |box diff| '
          f'{np.nanmax(np.abs(box - ref[f"{key}/box"])):.1e} -> {"ok" if ok else "DIFFERENT"}; '
          f'{len(rows)} online evaluations -> {"ok" if ok_online else "DIFFERENT"}')
    fail |= not (ok and ok_online)
used = sorted(m for m in ('sklearn', 'scipy') if m in sys.modules)
print(f'old venv: numpy {np.__version__}; imported by loading and predicting: {used or "none"}')
sys.exit(1 if fail or used else 0)
PY
echo 'portability: ok'
