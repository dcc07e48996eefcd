"""Model bundles: one pickle-free file with classifier, regressor and metadata.

An ``.npz`` archive (``allow_pickle=False``): both models' exported arrays and a JSON metadata
entry (feature config, training, versions, CV figures); its SHA-256 in ``<bundle>.sha256``
is checked before anything is parsed. :mod:`.predict` evaluates the arrays with NumPy, so
loading needs neither scikit-learn nor pickle and gives the same results with Ubuntu
24.04's NumPy 1.26 / scikit-learn 1.4 as with the pinned versions.
"""

from __future__ import annotations

from collections.abc import Callable
import io
import json
import os
from pathlib import Path
import tempfile
from typing import Any, cast
import zipfile

from gaze_object_detector._fs import atomic_write_text, name_target
from gaze_object_detector.core.checksum import check_file, sha256_of, sidecar_path
from gaze_object_detector.core.checksum import verify as verify_bundle
from gaze_object_detector.core.errors import BundleError, FeatureConfigError, GazeDetectorError
from gaze_object_detector.core.events import with_events
from gaze_object_detector.core.flag_filter import (check_filter_spec, check_threshold,
                                                   LIMITS as FILTER_LIMITS)
from gaze_object_detector.core.heatmap import FeatureConfig
from gaze_object_detector.core.predict import ExportedModel, lean_model
from gaze_object_detector.core.predict.base import (as_rows, FloatArray, Matrix, OneOut,
                                                    RowsIn)
from gaze_object_detector.core.predict.forest import LeanForest
from gaze_object_detector.core.sparse import Csr
import numpy as np
from numpy.typing import NDArray

FORMAT = 'gaze-object-detector-bundle'
FORMAT_VERSION = 1
_META_KEY = '__metadata__'


class Bundle:
    """A trained classifier and regressor with the feature config they expect.

    Attributes:
        config: The :class:`~gaze_object_detector.core.heatmap.FeatureConfig` of the windows.
        metadata: JSON-able metadata (methods, training data, versions, CV figures).
        path: File the bundle was loaded from or saved to (None if only in memory).
        estimators: The scikit-learn pipelines when freshly trained (never saved).
    """

    def __init__(self, config: FeatureConfig, classifier: ExportedModel,
                 regressor: ExportedModel, metadata: dict[str, Any] | None = None,
                 path: Path | None = None) -> None:
        """Build from exported models (``models.export_model`` output)."""
        self.config = config
        self.metadata = dict(metadata or {})
        self.path = path
        self.estimators: tuple[object, object] | None = None
        self.classifier_model = classifier
        self.regressor_model = regressor
        n = config.n_features
        try:
            self._clf = lean_model(classifier, n)
            self._reg = lean_model(regressor, n)
        except Exception as err:  # any inconsistency of stored arrays is a bad bundle
            raise BundleError(f'bundle {path or "(in memory)"}: model arrays do not fit the '
                              f'feature config ({config.describe()}, {n} cells): {err}') from err
        clf, reg = self._clf, self._reg   # moments forests share the window summary
        self._moments = (clf, reg) if (isinstance(clf, LeanForest) and clf.moments
                                       and isinstance(reg, LeanForest) and reg.moments
                                       and clf.depth == reg.depth) else None
        self.reads_summary = self._moments is not None   # predict_window takes plain lists
        if not self._clf.classifier or self._reg.classifier or self._reg.n_out != 4:
            raise BundleError(f'bundle {path or "(in memory)"}: needs a classifier and a '
                              'regressor of 4 box targets')
        self._threshold = check_threshold(self.metadata.get('threshold'), path)
        check_filter_spec(self.metadata.get('flag_filter'), path)

    @property
    def threshold(self) -> float | None:
        """``detected = score > threshold``; None: the model's own rule (bundles without one).

        From the metadata's ``threshold`` (``train --cv``) unless set here.
        """
        return self._threshold

    @threshold.setter
    def threshold(self, value: float | None) -> None:
        self._threshold = check_threshold(value, self.path)

    @property
    def flag_filter(self) -> dict[str, float]:
        """Flag-filter defaults: each key of ``flag_filter.LIMITS``, 0 when not stored."""
        spec = self.metadata.get('flag_filter') or {}
        return {name: float(spec.get(name, 0.0)) for name in FILTER_LIMITS}

    def _detect(self, score: float, detected: bool, threshold: float | None) -> bool:
        t = self._threshold if threshold is None else check_threshold(threshold, self.path)
        return detected if t is None else bool(float(score) > t)

    def _detect_many(self, score: FloatArray, detected: NDArray[np.bool_],
                     threshold: float | None) -> NDArray[np.bool_]:
        t = self._threshold if threshold is None else check_threshold(threshold, self.path)
        return detected if t is None else np.asarray(score) > t

    def predict(self, X: RowsIn, threshold: float | None = None
                ) -> tuple[FloatArray, NDArray[np.bool_], FloatArray]:
        """Score, detection and normalised ``(cx, cy, w, h)`` of many windows.

        Args:
            X: Dense ``(n, n_cells)`` array, a :class:`~gaze_object_detector.core.sparse.Csr`
                or a SciPy CSR matrix.
            threshold: Overrides :attr:`threshold` for this call.
        """
        rows = self._rows(X)
        scored, box = self._clf.predict_batch(rows), self._reg.predict_batch(rows)
        if not isinstance(scored, tuple) or isinstance(box, tuple):   # checked in __init__
            raise BundleError(f'bundle {self.path or "(in memory)"}: models swapped')
        return scored[0], self._detect_many(scored[0], scored[1], threshold), box

    def predict_window(self, idx: NDArray[np.integer] | list[int],
                       val: NDArray[np.floating] | list[float],
                       events: list[float] | None, threshold: float | None,
                       decide: Callable[[bool, float], bool]
                       ) -> tuple[float, bool, FloatArray | None]:
        """Score, flag and box of one window: the one per-window path, the box only if needed.

        The numbers of :meth:`predict` on the window's row (its cells, then its event
        features, float32; ``test_detector`` checks it), without building that row when both
        models read the window summary (moments forests: every shipped bundle).
        ``idx``, ``val``: the window's non-zero cells, sorted
        (``core.detector.window_cells``: ``SlidingHeatmap.shares()`` if
        :attr:`reads_summary`, else ``sparse()``); ``events``: ``SlidingEvents.features()``
        (None without); ``threshold``: overrides :attr:`threshold`; ``decide(raw flag,
        score)``: the flag to publish; the box is None when it is off.
        """
        if self._moments is not None:
            x = self._moments[0].window_features(idx, val, events)
            return self._score_box(x, None, threshold, decide)
        if events is not None:
            idx, val = with_events(np.asarray(idx), np.asarray(val), self.config.n_cells, events)
        return self._score_box(None, (np.asarray(idx, dtype=np.intp), np.asarray(
            val, dtype=np.float64)), threshold, decide)

    def _score_box(self, x: list[int] | None,
                   row: tuple[NDArray[np.intp], FloatArray] | None, threshold: float | None,
                   decide: Callable[[bool, float], bool]
                   ) -> tuple[float, bool, FloatArray | None]:
        """Both models on the window summary ``x`` (moments forests) or its sparse ``row``."""
        box: Callable[[], OneOut]
        if x is not None and self._moments is not None:
            clf, reg = self._moments
            scored, box = clf.predict_keys(x), lambda: reg.predict_keys(x)
        elif row is not None:
            scored, box = self._clf.predict_sparse(*row), lambda: self._reg.predict_sparse(*row)
        else:
            raise ValueError('_score_box needs the window summary or the sparse row')
        # __init__ checked that the classifier scores (a tuple) and the regressor boxes.
        score, detected = cast('tuple[float, bool]', scored)
        flag = decide(self._detect(score, detected, threshold), score)
        if not flag:
            return float(score), flag, None
        return float(score), flag, cast('FloatArray', box())

    def _rows(self, X: RowsIn) -> Matrix:
        rows = as_rows(X, np.float64)
        if not isinstance(rows, Csr) and rows.ndim != 2:
            raise FeatureConfigError(f'features must be 2D rows, got shape {rows.shape}')
        if rows.shape[1] != self.config.n_features:
            raise FeatureConfigError(f'features have {rows.shape[1]} cells; the bundle expects '
                                     f'{self.config.n_features} ({self.config.describe()})')
        return rows

    @property
    def memory_bytes(self) -> int:
        """Bytes held by the exported model arrays."""
        return self._clf.nbytes + self._reg.nbytes

    def describe(self) -> str:
        """Human-readable summary (methods, features, training data, CV, versions)."""
        meta = self.metadata
        clf, reg = meta.get('classifier', {}), meta.get('regressor', {})
        lines = [f'bundle: {self.path or "(in memory)"}',
                 f'features: {self.config.describe()} ({self.config.n_cells} cells, '
                 f'{self.config.width}x{self.config.height} px, depth max '
                 f'{self.config.depth_max:g} m)',
                 f'classifier: {clf.get("method")} ({clf.get("preset")}, label '
                 f'{clf.get("label", "window")}) [{self._clf.summary()}]',
                 f'regressor: {reg.get("method")} ({reg.get("preset")}) [{self._reg.summary()}]',
                 f'model arrays: {self.memory_bytes / 1e6:.2f} MB']
        train = meta.get('training', {})
        if train:
            lines.append(f'trained on: {len(train.get("recordings", []))} recordings, '
                         f'{train.get("windows")} windows ({train.get("positive")} with an '
                         f'object), simulated={train.get("simulated")}')
        for key in ('made_by', 'command'):   # made_by: scripts/make_models.py's bundles
            if meta.get(key):
                lines.append(f'{key.replace("_", " ")}: {meta[key]}')
        lines.append(f'operating point: detected = score > {self._threshold:.4g}'
                     if self._threshold is not None else
                     "operating point: the classifier's own rule (score > 0.5)")
        if meta.get('flag_filter') is not None:
            f = self.flag_filter
            lines.append('flag filter defaults: ' + ', '.join(f'{k}={v:g}'
                                                              for k, v in f.items()))
        if meta.get('protocol_phases'):
            lines.append(f'protocol phases at training: {meta["protocol_phases"]}')
        if meta.get('depth_models'):   # train --depth-model
            lines.append('training depth redrawn with: ' + ', '.join(meta['depth_models']))
        for name, cv in meta.get('cv', {}).items():
            figures = ', '.join(f'{k}={v:.4g}' if isinstance(v, float) else f'{k}={v}'
                                for k, v in cv.items())
            lines.append(f'cv {name}: {figures}')
        if meta.get('versions'):
            lines.append('versions: ' + ', '.join(f'{k} {v}' for k, v in
                                                  meta['versions'].items()))
        return '\n'.join(lines)


def _flat_arrays(bundle: Bundle) -> tuple[dict[str, NDArray[np.generic]], dict[str, Any]]:
    arrays: dict[str, NDArray[np.generic]] = {}
    models, n_features = {}, bundle.config.n_features
    for role, model in (('classifier', bundle.classifier_model),
                        ('regressor', bundle.regressor_model)):
        for name, arr in model['arrays'].items():
            arrays[f'{role}__{name}'] = np.ascontiguousarray(arr)
        models[role] = {'kind': model['kind'], 'classifier': bool(model['classifier']),
                        'params': model.get('params', {}), 'arrays': sorted(model['arrays']),
                        'n_features': n_features}
    return arrays, models


def save_bundle(bundle: Bundle, path: Path | str) -> Path:
    """Write ``bundle`` to ``path`` (``.npz``) and its checksum to ``<path>.sha256``.

    Both files are written to temporary names and renamed when complete.
    """
    path = Path(path)
    if path.suffix != '.npz':
        raise BundleError(f'bundle file {path} must end in .npz')
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays, models = _flat_arrays(bundle)
    meta = dict(bundle.metadata)
    meta.update({'format': FORMAT, 'format_version': FORMAT_VERSION,
                 'feature_config': bundle.config.to_dict(), 'models': models})
    payload = json.dumps(meta, sort_keys=True, default=_json_default).encode()
    arrays[_META_KEY] = np.frombuffer(payload, dtype=np.uint8)
    fd, tmp = tempfile.mkstemp(prefix=f'.{path.name}.', suffix='.tmp', dir=path.parent)
    side = sidecar_path(path)
    side_tmp = side.with_name(f'.{side.name}.tmp')
    try:
        with os.fdopen(fd, 'wb') as fh:
            np.savez_compressed(fh, **arrays)  # type: ignore[arg-type]
            fh.flush()
            os.fsync(fh.fileno())
        apply_default_mode(Path(tmp))
        digest = sha256_of(Path(tmp))
        side_tmp.write_text(f'{digest}  {path.name}\n')
        os.replace(tmp, path)
        os.replace(side_tmp, side)
    except BaseException as err:
        for leftover in (Path(tmp), side_tmp):
            leftover.unlink(missing_ok=True)
        name_target(err, path)   # a full disk's write() names no file
        raise
    bundle.path = path
    bundle.metadata = {k: v for k, v in meta.items() if k != 'models'}
    return path


def apply_default_mode(path: Path) -> None:
    """Give a file made by mkstemp (mode 0600) the mode a new file gets under the umask."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(path, 0o666 & ~umask)


def _json_default(obj: object) -> object:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f'{type(obj).__name__} is not JSON serialisable')


#: Default limit of a bundle's arrays once decompressed (``load_bundle(max_bytes=...)``,
#: ``--max-bundle-mb``): about 20 x the largest shipped bundle (1.4 MB of arrays).
DEFAULT_MAX_BYTES = 32 * 1024 * 1024


def _read_member(zf: zipfile.ZipFile, info: zipfile.ZipInfo) -> NDArray[np.generic]:
    """One ``.npy`` member, its header checked against its declared size before reading."""
    with zf.open(info) as fh:
        raw = fh.read(info.file_size + 1)
    if len(raw) != info.file_size:
        raise ValueError(f'{info.filename}: {len(raw)} bytes, the archive declares '
                         f'{info.file_size}')
    bio = io.BytesIO(raw)
    version = np.lib.format.read_magic(bio)
    if version == (1, 0):
        shape, _fortran, dtype = np.lib.format.read_array_header_1_0(bio)
    else:
        shape, _fortran, dtype = np.lib.format.read_array_header_2_0(bio)
    if dtype.hasobject:
        raise ValueError(f'{info.filename}: holds Python objects (pickled data)')
    need = int(np.prod(shape, dtype=object)) * dtype.itemsize
    if need != len(raw) - bio.tell():
        raise ValueError(f'{info.filename}: header declares {need} bytes of data, the member '
                         f'holds {len(raw) - bio.tell()}')
    bio.seek(0)
    return np.lib.format.read_array(bio, allow_pickle=False)


def _read_archive(path: Path, max_bytes: int) -> dict[str, NDArray[np.generic]]:
    """Every array of the archive, declared sizes checked against ``max_bytes`` first."""
    limit = f'{max_bytes / 1e6:g} MB (raise it with --max-bundle-mb)'
    if path.stat().st_size > max_bytes:
        raise BundleError(f'bundle {path}: the file is larger than the limit of {limit}')
    try:
        with zipfile.ZipFile(path) as zf:
            infos = zf.infolist()
            total = 0
            for info in infos:
                total += info.file_size
                if info.file_size > max_bytes or total > max_bytes:
                    raise BundleError(f'bundle {path}: member {info.filename!r} declares '
                                      f'{info.file_size} bytes, {total} in all; the limit is '
                                      f'{limit}')
                if not info.filename.endswith('.npy'):
                    raise ValueError(f'member {info.filename!r} is not a .npy array')
            return {info.filename[:-4]: _read_member(zf, info) for info in infos}
    except GazeDetectorError:
        raise
    except Exception as err:  # zlib, zipfile, numpy header parsing: all mean a bad file
        raise BundleError(f'bundle {path}: not a model bundle (.npz archive of arrays): '
                          f'{type(err).__name__}: {err}') from err


def _metadata(path: Path, data: dict[str, NDArray[np.generic]]) -> dict[str, Any]:
    if _META_KEY not in data:
        raise BundleError(f'bundle {path}: not a model bundle (no {_META_KEY} entry)')
    try:
        meta = json.loads(data.pop(_META_KEY).tobytes().decode())
    except (UnicodeDecodeError, ValueError, RecursionError) as err:
        raise BundleError(f'bundle {path}: metadata is not valid JSON: {err}') from err
    if not isinstance(meta, dict) or meta.get('format') != FORMAT:
        raise BundleError(f'bundle {path}: not a {FORMAT} file')
    version = meta.get('format_version')
    if not isinstance(version, int) or isinstance(version, bool) or version > FORMAT_VERSION:
        raise BundleError(f'bundle {path}: format version {version!r} is newer than this '
                          f'package reads ({FORMAT_VERSION}); upgrade gaze_object_detector')
    return meta


def _models(path: Path, meta: dict[str, Any],
            data: dict[str, NDArray[np.generic]]) -> dict[str, ExportedModel]:
    specs = meta.pop('models', None)
    models: dict[str, ExportedModel] = {}
    for role in ('classifier', 'regressor'):
        spec = specs.get(role) if isinstance(specs, dict) else None
        names = spec.get('arrays') if isinstance(spec, dict) else None
        if (not isinstance(spec, dict) or not isinstance(names, list)
                or not all(isinstance(n, str) for n in names)):
            raise BundleError(f'bundle {path}: no {role} (with a list of arrays) in the '
                              'metadata')
        missing = [n for n in names if f'{role}__{n}' not in data]
        if missing:
            raise BundleError(f'bundle {path}: {role} arrays missing: {missing}')
        # kind, classifier, n_features as stored; lean_model checks them
        models[role] = cast(ExportedModel, {**spec, 'params': spec.get('params', {}),
                                            'arrays': {n: data[f'{role}__{n}'] for n in names}})
    return models


def load_bundle(path: Path | str, config: FeatureConfig | None = None,
                verify: bool = True, max_bytes: int = DEFAULT_MAX_BYTES) -> Bundle:
    """Load and validate a bundle.

    Args:
        path: The ``.npz`` bundle file.
        config: If given, the bundle's feature config must equal it.
        verify: Check the SHA-256 sidecar first (default True).
        max_bytes: Refuse archives whose arrays declare more bytes than this (decompressed).

    Raises:
        BundleError: missing, not a bundle, truncated or altered (SHA-256 mismatch), too
            large, an unsupported format version, or an incompatible feature config.
    """
    path = Path(path)
    if verify:
        verify_bundle(path)
    else:
        check_file(path)
    data = _read_archive(path, max_bytes)
    meta = _metadata(path, data)
    try:
        bundle_config = FeatureConfig.from_dict(meta.get('feature_config', {}))
    except (FeatureConfigError, TypeError, AttributeError) as err:
        raise BundleError(f'bundle {path}: incompatible feature config: {err}') from err
    if config is not None and config != bundle_config:
        diff = {k: (v, getattr(config, k)) for k, v in bundle_config.to_dict().items()
                if getattr(config, k) != v}
        raise BundleError(f'bundle {path}: feature config differs from the expected one '
                          f'(field: bundle vs expected): {diff}')
    models = _models(path, meta, data)
    try:
        bundle = Bundle(bundle_config, models['classifier'], models['regressor'], meta, path)
        bundle.describe()  # the metadata must be printable, too
    except GazeDetectorError as err:
        raise BundleError(f'bundle {path}: {err}') from err
    except Exception as err:  # odd metadata values (e.g. a list where a table belongs)
        raise BundleError(f'bundle {path}: metadata does not describe a bundle: '
                          f'{type(err).__name__}: {err}') from err
    return bundle


def write_checksum(path: Path | str, max_bytes: int = DEFAULT_MAX_BYTES) -> Path:
    """Write ``<path>.sha256`` after checking that the file loads as a bundle; return it."""
    path = Path(path)
    load_bundle(path, verify=False, max_bytes=max_bytes)
    side = sidecar_path(path)
    try:
        atomic_write_text(side, f'{sha256_of(path)}  {path.name}\n')
    except OSError as err:
        raise BundleError(f'bundle {path}: cannot write {side}: {err}') from err
    return side
