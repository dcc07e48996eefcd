"""The paper's gaze heatmap feature (Eq. 1 and 2), online and offline.

Each gaze sample falls into one cell of a G x G (2D) or G x G x Gz (3D) grid; per axis the
cell is ``p / R * G`` (R the scene width, height or the maximum depth), floored (equal-width
cells, the default) or rounded (``binning='round'``, the paper's Eq. 1), then clamped into
``[0, G - 1]``. A window's feature vector is the cell counts divided by their sum (Eq. 2),
flattened in C order of an array indexed ``[ix, iy, iz]``.

:class:`SlidingHeatmap` keeps a window online and updates it in O(1) per sample (one cell
incremented, one decremented). :func:`featurize_arrays` computes the windows of a whole
stream offline, one per scene frame, bit-identical to the online heatmap fed the same
samples (``labels.labelled_windows`` does it for recordings). Pure NumPy; no ROS.
"""

from __future__ import annotations

from collections import deque
import dataclasses
import math
import struct
from typing import Any

from gaze_object_detector.core.errors import FeatureConfigError
from gaze_object_detector.core.event_windows import stream_events
from gaze_object_detector.core.events import event_names, EventConfig
from gaze_object_detector.core.sparse import append_columns, Csr
import numpy as np
from numpy.typing import ArrayLike, NDArray

BINNINGS = ('floor', 'round')


@dataclasses.dataclass(frozen=True)
class FeatureConfig:
    """What a heatmap feature is: grid, window and scene geometry.

    Attributes:
        dims: 2 (x, y) or 3 (x, y, depth).
        grid: Cells per image axis, G (the paper: 5..50).
        grid_z: Cells along depth in 3D (default: ``grid``).
        window: Window length T in valid gaze samples (200 Hz: T / 200 seconds).
        window_s: If set, a time window of this many seconds of sample time replaces the
            count window (the newest sample's time minus ``window_s``, exclusive).
        binning: ``'floor'`` (equal-width cells) or ``'round'`` (the paper's Eq. 1).
        width: Scene width in pixels (R for x).
        height: Scene height in pixels (R for y).
        depth_max: Depth in metres that maps to the last depth cell (R for z).
        events: If set, the eye-movement event features (:mod:`.events`, with this camera
            geometry and these thresholds) follow the cells as extra columns.
    """

    dims: int = 3
    grid: int = 10
    grid_z: int | None = None
    window: int = 300
    window_s: float | None = None
    binning: str = 'floor'
    width: int = 1088
    height: int = 1080
    depth_max: float = 10.0
    events: EventConfig | None = None

    def __post_init__(self) -> None:
        """Validate every field; raise :class:`FeatureConfigError` naming the bad one."""
        def bad(name: str, allowed: str) -> FeatureConfigError:
            return FeatureConfigError(
                f'feature config: {name}={getattr(self, name)!r} is invalid; {allowed}')
        if self.dims not in (2, 3) or isinstance(self.dims, bool):
            raise bad('dims', 'use 2 or 3')
        for name in ('grid', 'window', 'width', 'height'):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < 1:
                raise bad(name, 'use a positive integer')
            object.__setattr__(self, name, int(value))
        if self.grid_z is not None:
            if not isinstance(self.grid_z, (int, np.integer)) or self.grid_z < 1:
                raise bad('grid_z', 'use a positive integer or None (= grid)')
            object.__setattr__(self, 'grid_z', int(self.grid_z))
        if self.window_s is not None and not (
                isinstance(self.window_s, (int, float)) and math.isfinite(self.window_s)
                and self.window_s > 0):
            raise bad('window_s', 'use a positive number of seconds or None')
        if self.binning not in BINNINGS:
            raise bad('binning', f'use one of {BINNINGS}')
        if not (isinstance(self.depth_max, (int, float)) and math.isfinite(self.depth_max)
                and self.depth_max > 0):
            raise bad('depth_max', 'use a positive number of metres')
        object.__setattr__(self, 'depth_max', float(self.depth_max))
        if isinstance(self.events, dict):
            object.__setattr__(self, 'events', EventConfig.from_dict(self.events))
        elif self.events is not None and not isinstance(self.events, EventConfig):
            raise bad('events', 'use an events config (mapping) or None')
        if self.n_cells > 2_000_000:
            raise FeatureConfigError(f'feature config: {self.n_cells} cells is too many '
                                     '(at most 2,000,000)')

    @property
    def gz(self) -> int:
        """Depth cells in 3D (``grid_z`` or ``grid``); 1 in 2D."""
        if self.dims == 2:
            return 1
        return self.grid_z if self.grid_z is not None else self.grid

    @property
    def shape(self) -> tuple[int, ...]:
        """Grid shape, indexed ``[ix, iy]`` or ``[ix, iy, iz]``."""
        return (self.grid, self.grid) if self.dims == 2 else (self.grid, self.grid, self.gz)

    @property
    def n_cells(self) -> int:
        """Length of the flattened feature vector."""
        return self.grid * self.grid * self.gz

    @property
    def n_events(self) -> int:
        """Event feature columns after the cells (0 without ``events``)."""
        return (0 if self.events is None
                else len(event_names(self.dims, self.events.depth_stats)))

    @property
    def n_features(self) -> int:
        """Columns of a window's feature row: the cells, then the event features."""
        return self.n_cells + self.n_events

    @property
    def seconds(self) -> float:
        """Window length in seconds at 200 Hz (the paper's Sec = T / 200) or ``window_s``."""
        return self.window_s if self.window_s is not None else self.window / 200.0

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form (inverse of :meth:`from_dict`; no ``events`` key without events).

        The events' ``depth_stats`` is stored only when not ``raw``, so the first bundles'
        config is written as before.
        """
        out = dataclasses.asdict(self)
        if self.events is None:
            del out['events']
        elif out['events']['depth_stats'] == 'raw':
            del out['events']['depth_stats']
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> FeatureConfig:
        """Build from :meth:`to_dict` output; unknown keys are an error."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise FeatureConfigError(f'feature config: unknown field(s) {unknown}; '
                                     f'allowed: {sorted(names)}')
        return cls(**data)

    def describe(self) -> str:
        """Short human-readable summary, e.g. ``3D grid 10x10x10, T=300 (1.5 s), floor``."""
        grid = 'x'.join(str(s) for s in self.shape)
        win = (f'{self.window_s:g} s' if self.window_s is not None
               else f'T={self.window} ({self.seconds:g} s)')
        events = ', eye-movement events' if self.events is not None else ''
        return f'{self.dims}D grid {grid}, {win}, {self.binning}{events}'


def _axis_cells(values: NDArray[np.float64], resolution: float, cells: int,
                binning: str) -> NDArray[np.int64]:
    with np.errstate(over='ignore'):   # huge finite values become inf, clipped below
        scaled = values / resolution * cells
    if binning == 'round':
        scaled = np.floor(scaled + 0.5)
    else:
        scaled = np.floor(scaled)
    return np.clip(scaled, 0, cells - 1).astype(np.int64)


def cell_indices(xyz: ArrayLike, config: FeatureConfig) -> NDArray[np.int64]:
    """Compute the flat cell index per sample (int64), -1 where the sample is invalid.

    A sample is invalid when x or y is not finite, or, in 3D, when z is not finite.

    Args:
        xyz: (n, 2) or (n, 3) array of x, y pixels and z metres.
        config: The feature configuration.
    """
    xyz = np.asarray(xyz, dtype=np.float64)
    if xyz.ndim != 2 or xyz.shape[1] < config.dims:
        raise FeatureConfigError(f'gaze array must have shape (n, {config.dims}) or more '
                                 f'columns, got {xyz.shape}')
    valid = np.isfinite(xyz[:, :config.dims]).all(axis=1)
    out = np.full(len(xyz), -1, dtype=np.int64)
    pts = xyz[valid]
    ix = _axis_cells(pts[:, 0], config.width, config.grid, config.binning)
    iy = _axis_cells(pts[:, 1], config.height, config.grid, config.binning)
    flat = ix * config.grid + iy
    if config.dims == 3:
        iz = _axis_cells(pts[:, 2], config.depth_max, config.gz, config.binning)
        flat = flat * config.gz + iz
    out[valid] = flat
    return out


def _scalar_cell(value: float, resolution: float, cells: int, rounding: bool) -> int:
    scaled = value / resolution * cells
    if not math.isfinite(scaled):  # a huge finite value overflowed: clip as np.clip does
        return 0 if scaled < 0 else cells - 1
    index = math.floor(scaled + 0.5) if rounding else math.floor(scaled)
    return 0 if index < 0 else (cells - 1 if index >= cells else index)


class SlidingHeatmap:
    """Online heatmap of the last T valid gaze samples (or the last S seconds).

    ``push`` costs O(1): the new sample's cell is incremented, the evicted one decremented;
    the window is never rebuilt. Invalid samples are counted and skipped.

    Example:
        >>> hm = SlidingHeatmap(FeatureConfig(dims=2, grid=4, window=2))
        >>> hm.push(0, 10.0, 10.0); hm.push(5_000_000, 1000.0, 10.0)
        True
        True
        >>> float(hm.features().reshape(4, 4)[0, 0])
        0.5
    """

    def __init__(self, config: FeatureConfig) -> None:
        """Create an empty window for ``config``."""
        self.config = config
        # The counts live in ``_nonzero`` (cell -> count); the NumPy array ``_counts`` is
        # brought up to date only when read (a NumPy scalar update costs several us cold,
        # at every sample), ``_counts_set`` its non-zero cells.
        self._counts = np.zeros(config.n_cells, dtype=np.int64)
        self._counts_set: list[int] = []
        self._counts_fresh = True
        self._nonzero: dict[int, int] = {}
        self._cells: deque[int] = deque()
        self._times: deque[int] = deque()
        self._window_ns = None if config.window_s is None else int(round(config.window_s * 1e9))
        self._rounding = config.binning == 'round'
        # The binning's numbers, looked up once (cell_of runs for every sample).
        self._bins = (float(config.width), float(config.height), config.grid,
                      float(config.depth_max), config.gz if config.dims == 3 else 0)
        self.n_invalid = 0
        self.n_pushed = 0

    def __len__(self) -> int:
        """Return the number of valid samples in the window."""
        return len(self._cells)

    @property
    def full(self) -> bool:
        """True once a count window holds T samples (a time window: always True if any)."""
        if self._window_ns is not None:
            return len(self._cells) > 0
        return len(self._cells) >= self.config.window

    @property
    def fill(self) -> float:
        """Share of the count window that is filled (1.0 for a non-empty time window)."""
        if self._window_ns is not None:
            return 1.0 if self._cells else 0.0
        return len(self._cells) / self.config.window

    @property
    def t_first(self) -> int | None:
        """Time (ns) of the oldest sample in the window."""
        return self._times[0] if self._times else None

    @property
    def t_last(self) -> int | None:
        """Time (ns) of the newest sample in the window."""
        return self._times[-1] if self._times else None

    def cell_of(self, x: float, y: float, z: float = math.nan) -> int:
        """Flat cell of one sample, -1 if invalid (same rule as :func:`cell_indices`)."""
        if not (math.isfinite(x) and math.isfinite(y)):
            return -1
        width, height, grid, depth_max, gz = self._bins
        rounding = self._rounding
        flat = (_scalar_cell(x, width, grid, rounding) * grid
                + _scalar_cell(y, height, grid, rounding))
        if gz:
            if not math.isfinite(z):
                return -1
            flat = flat * gz + _scalar_cell(z, depth_max, gz, rounding)
        return flat

    def push(self, t_ns: int, x: float, y: float, z: float = math.nan) -> bool:
        """Add one sample; return False (and count it) if it is invalid."""
        self.n_pushed += 1
        cell = self.cell_of(x, y, z)
        if cell < 0:
            self.n_invalid += 1
            return False
        self._add(cell, int(t_ns))
        if self._window_ns is None:
            if len(self._cells) > self.config.window:
                self._evict()
        else:
            horizon = int(t_ns) - self._window_ns
            while self._times and self._times[0] <= horizon:
                self._evict()
        return True

    def _add(self, cell: int, t_ns: int) -> None:
        self._cells.append(cell)
        self._times.append(t_ns)
        self._counts_fresh = False
        self._nonzero[cell] = self._nonzero.get(cell, 0) + 1

    def _evict(self) -> int:
        cell = self._cells.popleft()
        self._times.popleft()
        self._counts_fresh = False
        left = self._nonzero[cell] - 1
        if left:
            self._nonzero[cell] = left
        else:
            del self._nonzero[cell]
        return cell

    def reset(self) -> None:
        """Empty the window (counters of invalid/pushed samples are kept)."""
        self._counts_fresh = False
        self._nonzero.clear()
        self._cells.clear()
        self._times.clear()

    def _count_array(self) -> NDArray[np.int64]:
        """Return the counts as the array ``_counts``, updated here (O(occupied cells))."""
        counts = self._counts
        if not self._counts_fresh:
            nonzero = self._nonzero
            counts[self._counts_set] = 0
            self._counts_set = list(nonzero)
            counts[self._counts_set] = list(nonzero.values())
            self._counts_fresh = True
        return counts

    def counts(self) -> NDArray[np.int64]:
        """Return a copy of the cell counts, int64, flattened."""
        return self._count_array().copy()

    def features(self, out: NDArray[np.float32] | None = None) -> NDArray[np.float32]:
        """Normalised dense feature vector (float32); all zeros for an empty window.

        O(cells): for display, tests and offline use; the online detector reads
        :meth:`shares` or :meth:`sparse` (``core.detector.window_cells``).

        Args:
            out: Optional float32 array of ``n_cells`` to write into (no allocation).
        """
        if out is None:
            out = np.empty(self.config.n_cells, dtype=np.float32)
        n = len(self._cells)
        if n == 0:
            out[:] = 0.0
        else:
            np.divide(self._count_array(), n, out=out, casting='unsafe')
        return out

    def sparse(self) -> tuple[NDArray[np.int64], NDArray[np.float32]]:
        """Non-zero cells: ``(indices int64 sorted, values float32)``, at most T entries."""
        n = len(self._cells)
        if not n:
            return np.zeros(0, np.int64), np.zeros(0, np.float32)
        idx = np.fromiter(sorted(self._nonzero), dtype=np.int64, count=len(self._nonzero))
        values = (self._count_array()[idx] / n).astype(np.float32)
        return idx, values

    def shares(self) -> tuple[list[int], list[float]]:
        """:meth:`sparse` as Python lists (the float32 shares as floats), with no NumPy call."""
        n, nonzero = len(self._cells), self._nonzero
        cells = sorted(nonzero)
        k = len(cells)
        packed = struct.pack(f'{k}f', *[nonzero[c] / n for c in cells])
        return cells, list(struct.unpack(f'{k}f', packed))

    def image(self) -> NDArray[np.uint8]:
        """Render the window as 8-bit grey levels (rows y, columns x; depth summed)."""
        grid = self._count_array().reshape(self.config.shape)
        if self.config.dims == 3:
            grid = grid.sum(axis=2)
        peak = grid.max()
        if peak <= 0:
            return np.zeros((self.config.grid, self.config.grid), np.uint8)
        return np.ascontiguousarray((grid.T * (255.0 / peak)).astype(np.uint8))


def featurize_arrays(gaze_t: np.ndarray, gaze_xyz: np.ndarray, frame_t: np.ndarray,
                     config: FeatureConfig) -> tuple[Csr, np.ndarray, np.ndarray, np.ndarray]:
    """Compute the offline windows of one stream: one per scene frame with a full window.

    The window of a frame at time ``t_f`` holds the last T valid samples with timestamp
    <= ``t_f`` (frames with fewer are skipped), or with a time window, the valid samples
    within ``window_s`` of the newest such sample.

    Returns:
        ``(X Csr float32, t_first, t_end, t_last)`` with one row per kept frame.
    """
    cells = cell_indices(gaze_xyz, config)
    valid = cells >= 0
    v_t = np.asarray(gaze_t, dtype=np.int64)[valid]
    v_cell = cells[valid]
    frame_t = np.asarray(frame_t, dtype=np.int64)
    end = np.searchsorted(v_t, frame_t, side='right')
    if config.window_s is None:
        start = end - config.window
        keep = start >= 0
    else:
        keep = end > 0
        newest = v_t[np.maximum(end - 1, 0)] if len(v_t) else np.zeros_like(end)
        horizon = newest - int(round(config.window_s * 1e9))
        start = np.searchsorted(v_t, horizon, side='right')
    start, end, frames = start[keep], end[keep], frame_t[keep]
    lengths = end - start
    n_rows = len(frames)
    if n_rows == 0:
        z = np.zeros(0, np.int64)
        return Csr.empty(config.n_features), z, z.copy(), z.copy()
    # Gather each window's cells; equal (row, cell) pairs are counted.
    rows = np.repeat(np.arange(n_rows, dtype=np.int64), lengths)
    offsets = np.arange(lengths.sum()) - np.repeat(np.cumsum(lengths) - lengths, lengths)
    cols = v_cell[np.repeat(start, lengths) + offsets]
    keys, counts = np.unique(rows * config.n_cells + cols, return_counts=True)
    key_rows = keys // config.n_cells
    indptr = np.zeros(n_rows + 1, np.int64)
    np.cumsum(np.bincount(key_rows, minlength=n_rows), out=indptr[1:])
    data = (counts / lengths[key_rows]).astype(np.float32)
    X = Csr(indptr, (keys % config.n_cells).astype(np.int32), data, (n_rows, config.n_cells))
    if config.events is not None:
        ev = config.events
        ev_start = np.maximum(end - ev.window, 0) if ev.window else start
        events = stream_events(gaze_t, gaze_xyz, valid, ev_start, end, ev, config.dims)
        X = append_columns(X, events.astype(np.float32))
    return X, v_t[start], frames, v_t[end - 1]
