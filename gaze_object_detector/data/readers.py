"""Reading CSV and JSON text files into checked values: the data layer's one implementation.

Every reader of the package (the native format and the importers) goes through these
functions, so each rule below is applied in one place and every failure is a
:class:`~gaze_object_detector.core.errors.RecordingError` naming the file, the line and
the problem:

- the path must be a regular file: a missing file, a folder, a FIFO or socket, a symlink loop
  are each named as such;
- text is UTF-8 (a leading BOM is allowed); other bytes are an error at their line;
- a CSV row must have exactly the header's number of fields (short rows and extra fields are
  errors, not NaN or silently ignored); a field may hold at most :data:`MAX_FIELD_CHARS`;
- timestamps are integers in ``[0, 2**62)`` ns (:data:`MAX_TIME_NS`, about the year 2116);
- JSON must be standard: ``NaN``/``Infinity``, numbers that overflow a float and nesting
  deeper than :data:`MAX_JSON_DEPTH` are errors.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import csv
import decimal
import io
import json
import math
import os
from pathlib import Path
import stat
from typing import Any

from gaze_object_detector.core.errors import RecordingError
import numpy as np

#: Largest timestamp accepted (ns, exclusive): leaves room for differences and sums in int64.
MAX_TIME_NS = 2 ** 62
#: Longest CSV field accepted (characters); the csv module's default limit.
MAX_FIELD_CHARS = 131072
#: Deepest JSON nesting accepted.
MAX_JSON_DEPTH = 64


def _kind(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return 'a folder'
    if stat.S_ISFIFO(mode):
        return 'a FIFO (named pipe)'
    if stat.S_ISSOCK(mode):
        return 'a socket'
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return 'a device'
    return 'not a regular file'


def check_regular_file(path: Path) -> None:
    """Raise a RecordingError saying what ``path`` is unless it is a readable regular file."""
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        if path.is_symlink():
            raise RecordingError(f'{path}: broken symbolic link') from None
        raise RecordingError(f'{path}: file not found') from None
    except OSError as err:
        if err.errno == 40:  # ELOOP
            raise RecordingError(f'{path}: symbolic link loop, not a file') from err
        raise RecordingError(f'{path}: cannot read: {err.strerror}') from err
    if not stat.S_ISREG(mode):
        raise RecordingError(f'{path}: is {_kind(mode)}, not a file')


def present(path: Path) -> bool:
    """Whether an optional file is there: it exists, or is a (broken) symlink to be reported."""
    return path.exists() or path.is_symlink()


def read_text(path: Path | str) -> str:
    """Return the UTF-8 text of a regular file (BOM stripped)."""
    path = Path(path)
    check_regular_file(path)
    try:
        data = path.read_bytes()
    except OSError as err:
        raise RecordingError(f'{path}: cannot read: {err.strerror}') from err
    try:
        return data.decode('utf-8-sig')
    except UnicodeDecodeError as err:
        line = data[:err.start].count(b'\n') + 1
        raise RecordingError(f'{path}:{line}: not UTF-8 text (byte 0x{data[err.start]:02x} '
                             f'at offset {err.start})') from err


class CsvTable:
    """The rows of a CSV file with a header, checked for shape.

    Attributes:
        path: The file.
        fields: Header names, stripped.
        rows: ``(line number, cells)`` per data row; every row has ``len(fields)`` cells.
    """

    def __init__(self, path: Path | str, required: Sequence[str] = (),
                 headerless: Callable[[list[str]], Sequence[str] | None] | None = None) -> None:
        """Read ``path``; raise RecordingError if a ``required`` column is missing.

        ``headerless`` is for formats whose header is optional (MOT): given the first row,
        it returns the column names when that row is data, or None when it is the header.
        """
        self.path = Path(path)
        reader = csv.reader(io.StringIO(read_text(self.path), newline=''), strict=True)
        start = 1
        try:
            header = next(reader, None)
            names = headerless(header) if headerless is not None and header else None
            self.fields = [f.strip() for f in (names or header or [])]
            self.rows: list[tuple[int, list[str]]] = []
            if names is not None and header:
                self._add(1, header)
            start = reader.line_num + 1
            for cells in reader:
                self._add(start, cells)
                start = reader.line_num + 1
        except csv.Error as err:
            raise RecordingError(f'{self.path}:{start}: bad CSV: {err} (in the record starting '
                                 'at this line)') from err
        missing = [c for c in required if c not in self.fields]
        if missing:
            raise RecordingError(f'{self.path}:1: missing column(s) {missing}; found '
                                 f'{self.fields}')

    def _add(self, line: int, cells: list[str]) -> None:
        if not cells:
            return
        if len(cells) != len(self.fields):
            what = 'fewer' if len(cells) < len(self.fields) else 'more'
            raise RecordingError(
                f'{self.path}:{line}: {len(cells)} fields, {what} than the '
                f"header's {len(self.fields)} ({','.join(self.fields)[:200]})")
        self.rows.append((line, cells))

    def has(self, column: str | None) -> bool:
        """Whether the header has ``column``."""
        return column is not None and column in self.fields

    def column(self, column: str) -> list[tuple[int, str]]:
        """``(line, stripped text)`` of one column for every row."""
        i = self.fields.index(column)
        return [(line, cells[i].strip()) for line, cells in self.rows]

    def floats(self, column: str) -> np.ndarray:
        """One column as float64; empty cells are NaN, non-finite values stay non-finite."""
        i = self.fields.index(column)
        try:   # fast path; the per-cell parse below names the first bad cell
            return np.array([cells[i].strip() or 'nan' for _, cells in self.rows],
                            dtype=np.float64).reshape(-1)
        except (ValueError, OverflowError):
            pass
        return np.array([parse_float(text, self.path, line, column)
                         for line, text in self.column(column)], dtype=np.float64)

    def times(self, column: str) -> tuple[np.ndarray, list[int]]:
        """One column of integer ns timestamps (checked range) and the rows' line numbers."""
        i = self.fields.index(column)
        lines = [line for line, _ in self.rows]
        try:   # fast path for plain integers; the per-cell parse names the first bad cell
            values = np.array([cells[i] for _, cells in self.rows], dtype=np.int64).reshape(-1)
            if ((values >= 0) & (values < MAX_TIME_NS)).all():
                return values, lines
        except (ValueError, OverflowError):
            pass
        pairs = self.column(column)
        times = [parse_time(text, self.path, line, column) for line, text in pairs]
        return np.asarray(times, dtype=np.int64), lines


csv.field_size_limit(MAX_FIELD_CHARS)


def parse_float(text: str, path: Path, line: int, column: str) -> float:
    """Parse a number; empty text is NaN."""
    text = text.strip()
    if text == '':
        return math.nan
    try:
        return float(text)
    except ValueError:
        raise RecordingError(f'{path}:{line}: column {column!r}: {text[:40]!r} is not a '
                             'number') from None


def check_time(value: int, where: str) -> int:
    """Return ``value`` if it is an int timestamp in ``[0, MAX_TIME_NS)``, else raise."""
    if not 0 <= value < MAX_TIME_NS:
        raise RecordingError(f'{where}: timestamp {value} is outside [0, 2**62) ns')
    return value


def parse_time(text: str, path: Path, line: int, column: str) -> int:
    """Parse an integer timestamp in ns, exactly (``1.6e18`` is allowed: a whole number).

    The text is read as a decimal, never through a float: ``1600000000000000638.9`` is an
    error, not ``...640``.
    """
    text = text.strip()
    try:
        value = int(text)
    except ValueError:
        try:
            number = decimal.Decimal(text)
            whole = number.is_finite() and number == number.to_integral_value()
        except decimal.InvalidOperation:
            whole = False
        if not whole:
            raise RecordingError(f'{path}:{line}: column {column!r}: {text[:40]!r} is not an '
                                 'integer timestamp (ns)') from None
        if number.adjusted() >= 19:   # 10**19 > 2**62: out of range, never int() a 1e308
            raise RecordingError(f'{path}:{line}: column {column!r}: timestamp {text[:40]} is '
                                 'outside [0, 2**62) ns')
        value = int(number)
    return check_time(value, f'{path}:{line}: column {column!r}')


def seconds_to_ns(seconds: float, path: Path, line: int, column: str) -> int:
    """Convert a timestamp in seconds to ns, checked like :func:`parse_time`."""
    if not math.isfinite(seconds):
        raise RecordingError(f'{path}:{line}: column {column!r}: timestamp is missing or not '
                             'finite')
    if not 0 <= seconds < MAX_TIME_NS / 1e9:
        raise RecordingError(f'{path}:{line}: column {column!r}: {seconds} s is outside '
                             '[0, 2**62) ns')
    return int(round(seconds * 1e9))


def check_order(times: np.ndarray, lines: Sequence[int], path: Path, column: str,
                strict: bool = True) -> None:
    """Rows must be in time order; with ``strict`` two rows may not share a timestamp."""
    step = np.diff(np.asarray(times, dtype=np.int64))
    bad = np.flatnonzero(step <= 0 if strict else step < 0)
    if not bad.size:
        return
    i = int(bad[0]) + 1
    if times[i] == times[i - 1]:
        equal = int(np.count_nonzero(step == 0))
        note = (f'all {len(times)} rows have the same timestamp' if equal == len(step)
                else f'{equal} row(s) repeat the previous timestamp')
        raise RecordingError(f'{path}:{lines[i]}: {column} {times[i]} repeats the previous '
                             f'row ({note}); timestamps must increase')
    raise RecordingError(f'{path}:{lines[i]}: {column} goes backwards ({times[i]} after '
                         f'{times[i - 1]}); rows must be in time order')


#: The scene frame time columns of a world timestamps CSV, in nanoseconds first.
NS_TIME_COLUMN = 'timestamp [ns]'
#: Seconds columns: Pupil Player's ``# timestamps [seconds]`` (and any ``... [seconds]``).
SECONDS_MARK = '[seconds]'


def scene_frame_times(path: Path | str, seconds: bool = True) -> np.ndarray:
    """Read the scene frame times of a world timestamps CSV: the one rule of its columns.

    ``timestamp [ns]`` if present; else (with ``seconds``) the column named ``... [seconds]``
    (Pupil Player's ``# timestamps [seconds]``), never another column taken for seconds. At
    least one frame, in strictly increasing time order.

    Raises:
        RecordingError: no such column (the columns found are named), no frame (a header
            only), or times out of order; with the file and line.
    """
    table = CsvTable(path)
    if not table.fields:
        raise RecordingError(f'{table.path}:1: no header')
    marked = [f for f in table.fields if SECONDS_MARK in f]
    if table.has(NS_TIME_COLUMN):
        col = NS_TIME_COLUMN
        frames, lines = table.times(col)
    elif seconds and marked:
        col = marked[0]
        lines = [line for line, _ in table.rows]
        frames = np.asarray([seconds_to_ns(v, table.path, line, col) for v, line
                             in zip(table.floats(col), lines)], dtype=np.int64)
    else:
        allowed = repr(NS_TIME_COLUMN) + (" or '# timestamps [seconds]'" if seconds else '')
        raise RecordingError(f'{table.path}:1: no scene frame time column: expected '
                             f'{allowed}, found {table.fields}'[:400])
    if not len(frames):
        raise RecordingError(f'{table.path}: no scene frames (only a header): a recording '
                             'needs at least one')
    check_order(frames, lines, table.path, col)
    return frames


def _no_constant(name: str) -> float:
    raise ValueError(f'{name} is not standard JSON')


def _finite(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(f'number {text[:40]} is out of range')
    return value


def _depth(value: Any, limit: int) -> int:
    if limit < 0:
        return 1
    if isinstance(value, dict):
        return 1 + max((_depth(v, limit - 1) for v in value.values()), default=0)
    if isinstance(value, list):
        return 1 + max((_depth(v, limit - 1) for v in value), default=0)
    return 0


def read_json(path: Path | str) -> Any:
    """Parse a standard JSON file (see the module's rules)."""
    path = Path(path)
    text = read_text(path)
    try:
        value = json.loads(text, parse_constant=_no_constant, parse_float=_finite)
    except json.JSONDecodeError as err:
        raise RecordingError(f'{path}:{err.lineno}: invalid JSON: {err.msg}') from err
    except RecursionError as err:
        raise RecordingError(f'{path}: invalid JSON: nested deeper than {MAX_JSON_DEPTH} '
                             'levels') from err
    except ValueError as err:  # NaN/Infinity, float overflow, int longer than 4300 digits
        raise RecordingError(f'{path}: invalid JSON: {err}') from err
    if _depth(value, MAX_JSON_DEPTH) > MAX_JSON_DEPTH:
        raise RecordingError(f'{path}: invalid JSON: nested deeper than {MAX_JSON_DEPTH} '
                             'levels')
    return value


def read_json_object(path: Path | str) -> dict[str, Any]:
    """Parse a JSON file that must hold an object."""
    value = read_json(path)
    if not isinstance(value, dict):
        raise RecordingError(f'{path}: expected a JSON object, got {type(value).__name__}')
    return value
