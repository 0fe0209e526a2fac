"""The Toolpath type: points (mm), tool axes, move kinds, layers and speeds, with NPZ/CSV/JSON I/O.

Contiguous runs of one kind are segments. Transforms and I/O are vectorised over all points.
"""

from __future__ import annotations

import io
import json
import zipfile
import zlib
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from robot.exceptions import InputError
from slicing.npz import unpacked_bytes, write_npz

#: Move kinds (Toolpath.kind values) and their names in files.
TRAVEL, DEPOSIT, MACHINE, INK = 0, 1, 2, 3
KIND_NAMES = ("travel", "deposit", "machine", "ink")
#: The kinds a work path can have, by their job.toml / CLI names.
WORK_KINDS = {"deposit": DEPOSIT, "ink": INK, "machine": MACHINE}
#: The cell tool a kind of work uses when the job does not name one.
DEFAULT_TOOLS = {"deposit": "extruder", "ink": "ink", "machine": "spindle"}
#: The format mark of a toolpath .npz (Toolpath.to_npz).
#: No toolpath coordinate lies further from the origin than this (mm): the largest cell's reach, with room.
MAX_COORDINATE_MM = 100_000.0
#: No toolpath speed is faster than this (mm/s).
MAX_SPEED_MM_S = 100_000.0
#: A work segment shorter than this (mm) lays no bead: Toolpath.without_short_work makes it travel.
MIN_WORK_MM = 0.05
NPZ_FORMAT = "robohm-toolpath/1"
_CSV_HEADER = "x_mm,y_mm,z_mm,axis_x,axis_y,axis_z,layer,speed_mm_s,kind"
_CSV_HEADER_WIDTH = _CSV_HEADER + ",width_mm"


def hours_minutes(seconds: float) -> str:
    """A duration as "H h MM min" (or "M min SS s" under an hour)."""
    s = int(round(float(seconds)))
    if s >= 3600:
        return f"{s // 3600} h {s % 3600 // 60:02d} min"
    return f"{s // 60} min {s % 60:02d} s"


@dataclass(frozen=True)
class Toolpath:
    """A tool path: ``points`` (N,3) mm, ``axis`` (N,3) unit tool axis (pointing from the
    work towards the tool), ``kind`` (N,) of TRAVEL/DEPOSIT/MACHINE/INK, ``layer`` (N,) int,
    ``speed`` (N,) mm/s for the move that ends at each point, ``frame`` "part" or "base";
    ``width`` (N,) mm: the width of the layer the move ending at each point fills, so that its
    material is width x layer height x length (the slicer's volume balance, see
    slicing.raster); NaN where the path does not say (then the nominal track spacing is used).
    """

    points: np.ndarray
    axis: np.ndarray
    kind: np.ndarray
    layer: np.ndarray
    speed: np.ndarray
    frame: str = "part"
    meta: dict = field(default_factory=dict)
    width: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = len(self.points)
        p = np.asarray(self.points, dtype=float)
        if p.ndim != 2 or p.shape[1] != 3:
            raise InputError(f"toolpath points: expected shape (N, 3), got {p.shape}")
        if self.width is None:
            object.__setattr__(self, "width", np.full(n, np.nan))
        shapes = {"axis": (n, 3), "kind": (n,), "layer": (n,), "speed": (n,), "width": (n,)}
        for name, shape in shapes.items():
            if np.shape(getattr(self, name)) != shape:
                raise InputError(f"toolpath {name}: expected shape {shape}, got {np.shape(getattr(self, name))}")
        if self.frame not in ("part", "base"):
            raise InputError(f"toolpath frame: expected 'part' or 'base', got {self.frame!r}")
        for name in ("points", "axis", "speed"):
            bad = ~np.isfinite(np.asarray(getattr(self, name), dtype=float).reshape(n, -1)).all(axis=1)
            if bad.any():
                raise InputError(f"toolpath {name}: point {int(np.flatnonzero(bad)[0])} is not finite (NaN or inf)")
        far = np.flatnonzero(np.abs(p).max(axis=1, initial=0.0) > MAX_COORDINATE_MM) if n else []
        if len(far):
            raise InputError(
                f"toolpath points: point {int(far[0])} is at {p[far[0]].tolist()} mm, beyond "
                f"+-{MAX_COORDINATE_MM:g} mm of any cell (are the units right?)"
            )
        fast = np.flatnonzero(np.asarray(self.speed, dtype=float) > MAX_SPEED_MM_S)
        if len(fast):
            raise InputError(
                f"toolpath speed: point {int(fast[0])} asks {float(self.speed[fast[0]]):.4g} mm/s, beyond "
                f"{MAX_SPEED_MM_S:g} mm/s (no robot moves that fast)"
            )
        width = np.asarray(self.width, dtype=float)
        if np.any(np.isinf(width) | (width < 0)):
            bad = int(np.flatnonzero(np.isinf(width) | (width < 0))[0])
            raise InputError(f"toolpath width: point {bad} must be a finite width >= 0 mm (or unknown, NaN)")
        if np.any(np.asarray(self.speed, dtype=float) < 0):
            raise InputError(
                f"toolpath speed: point {int(np.flatnonzero(np.asarray(self.speed) < 0)[0])} has a negative speed"
            )
        if n and not np.isin(np.asarray(self.kind), list(range(len(KIND_NAMES)))).all():
            raise InputError(f"toolpath kind: codes must be 0..{len(KIND_NAMES) - 1} ({', '.join(KIND_NAMES)})")
        object.__setattr__(self, "points", p)
        object.__setattr__(self, "axis", np.asarray(self.axis, dtype=float))
        object.__setattr__(self, "kind", np.asarray(self.kind, dtype=np.int8))
        object.__setattr__(self, "layer", np.asarray(self.layer, dtype=np.int32))
        object.__setattr__(self, "speed", np.asarray(self.speed, dtype=float))
        object.__setattr__(self, "width", width)

    def __len__(self) -> int:
        return int(self.points.shape[0])

    @staticmethod
    def concatenate(paths: list["Toolpath"]) -> "Toolpath":
        """Join paths (same frame) end to end."""
        if not paths:
            raise InputError("no toolpaths to join")
        frames = {p.frame for p in paths}
        if len(frames) != 1:
            raise InputError(f"cannot join toolpaths in different frames: {sorted(frames)}")
        return Toolpath(
            np.concatenate([p.points for p in paths]),
            np.concatenate([p.axis for p in paths]),
            np.concatenate([p.kind for p in paths]),
            np.concatenate([p.layer for p in paths]),
            np.concatenate([p.speed for p in paths]),
            frame=paths[0].frame,
            meta=dict(paths[0].meta),
            width=np.concatenate([p.width for p in paths]),
        )

    def transformed(self, T: np.ndarray, frame: str | None = None) -> "Toolpath":
        """The path moved by a 4x4 rigid transform T (points and axes), in `frame` if given."""
        T = np.asarray(T, dtype=float)
        R, t = T[:3, :3], T[:3, 3]
        return Toolpath(
            self.points @ R.T + t,
            self.axis @ R.T,
            self.kind,
            self.layer,
            self.speed,
            frame=frame or self.frame,
            meta=dict(self.meta),
            width=self.width,
        )

    def segments(self) -> list[tuple[int, int, int]]:
        """Runs of one kind as (kind, start, stop) with stop exclusive.

        A run's moves end at points start..stop-1; the move into `start` comes from start-1.
        """
        if len(self) == 0:
            return []
        change = np.flatnonzero(np.diff(self.kind) != 0) + 1
        starts = np.concatenate([[0], change])
        stops = np.concatenate([change, [len(self)]])
        return [(int(self.kind[s]), int(s), int(e)) for s, e in zip(starts, stops)]

    def without_short_work(self, min_mm: float = MIN_WORK_MM) -> tuple["Toolpath", list[str]]:
        """The path with every work segment shorter than min_mm mm turned into travel (a dab of
        material at a point, or a move of no length that would carry a bead's width to infinity: the
        robot would switch the tool on and off in place), and a note per kind of what was dropped."""
        if len(self) < 2:
            return self, []
        d = np.concatenate([[0.0], np.linalg.norm(np.diff(self.points, axis=0), axis=1)])
        kind = np.array(self.kind, copy=True)
        dropped: dict[int, list[int]] = {}
        for k, a, b in self.segments():
            a1 = max(a, 1)
            if k != TRAVEL and float(d[a1:b].sum()) < min_mm:
                kind[a:b] = TRAVEL
                dropped.setdefault(k, []).append(int(self.layer[a]))
        if not dropped:
            return self, []
        notes = []
        for k, layers in sorted(dropped.items()):
            where = ", ".join(str(v) for v in sorted(set(layers))[:8]) + (", ..." if len(set(layers)) > 8 else "")
            notes.append(
                f"dropped {len(layers)} {KIND_NAMES[k]} segment{'s' * (len(layers) != 1)} shorter than {min_mm:g} mm "
                f"(layer{'s' * (len(set(layers)) != 1)} {where}): too short to work, moved over as travel"
            )
        return replace(self, kind=kind), notes

    def length_by_kind(self) -> dict[str, float]:
        """Total move length (mm) per kind name, a move counted by the kind of its end point."""
        if len(self) < 2:
            return {name: 0.0 for name in KIND_NAMES}
        d = np.linalg.norm(np.diff(self.points, axis=0), axis=1)
        k = self.kind[1:]
        return {name: float(d[k == i].sum()) for i, name in enumerate(KIND_NAMES)}

    def duration_s(self) -> float:
        """Time (s) to run the path at the programmed speeds (no acceleration)."""
        if len(self) < 2:
            return 0.0
        d = np.linalg.norm(np.diff(self.points, axis=0), axis=1)
        return float((d / np.maximum(self.speed[1:], 1e-9)).sum())

    # ---- files -----------------------------------------------------------------------------

    def to_csv(self, path: str | Path) -> None:
        """Write the path as CSV: a frame comment, the header, one row a point (kind by name; a
        last column width_mm when the path knows its widths, "nan" where a point does not)."""
        numbers = np.column_stack([self.points, self.axis, self.layer, self.speed])
        buf = io.StringIO()
        np.savetxt(buf, numbers, fmt=["%.6f"] * 6 + ["%d", "%.3f"], delimiter=",")
        rows = np.char.add(
            np.char.add(np.asarray(buf.getvalue().splitlines(), dtype=str), ","), np.asarray(KIND_NAMES)[self.kind]
        )
        header = _CSV_HEADER
        if np.isfinite(self.width).any():
            wbuf = io.StringIO()
            np.savetxt(wbuf, self.width[:, None], fmt="%.6f")
            rows = np.char.add(np.char.add(rows, ","), np.asarray(wbuf.getvalue().splitlines(), dtype=str))
            header = _CSV_HEADER_WIDTH
        text = f"# frame={self.frame}\n{header}\n" + "\n".join(rows.tolist()) + ("\n" if len(self) else "")
        Path(path).write_text(text, encoding="ascii")

    @staticmethod
    def from_csv(path: str | Path) -> "Toolpath":
        """Read a path written by to_csv (with or without its width_mm column); errors name the file and line."""
        path = Path(path)
        lines = _read_text(path).splitlines()
        frame, first = "part", 0
        if lines and lines[0].startswith("# frame="):
            frame, first = lines[0].split("=", 1)[1].strip(), 1
        header = lines[first].strip() if len(lines) > first else ""
        if header not in (_CSV_HEADER, _CSV_HEADER_WIDTH):
            raise InputError(f"{path}, line {first + 1}: expected the header '{_CSV_HEADER}' (optionally ',width_mm')")
        cols = header.count(",") + 1
        body = lines[first + 1 :]
        index = {name: i for i, name in enumerate(KIND_NAMES)}
        try:  # fast path: numpy parses the whole table
            numbers = np.loadtxt(body, delimiter=",", usecols=range(8), ndmin=2) if body else np.empty((0, 8))
            names = np.loadtxt(body, delimiter=",", usecols=8, dtype=str, ndmin=1) if body else np.empty(0, str)
            width = None
            if cols == 10:
                width = np.loadtxt(body, delimiter=",", usecols=9, ndmin=1) if body else np.empty(0)
            order = np.argsort(KIND_NAMES)
            ordered = np.asarray(KIND_NAMES)[order]
            pos = np.minimum(np.searchsorted(ordered, names), len(KIND_NAMES) - 1)
            kinds = order[pos]
            if np.all(np.isfinite(numbers)) and numbers.shape[1] == 8 and np.all(ordered[pos] == names):
                return Toolpath(
                    numbers[:, :3],
                    numbers[:, 3:6],
                    kinds,
                    numbers[:, 6].astype(int),
                    numbers[:, 7],
                    frame=frame,
                    width=width,
                )
        except ValueError:
            pass
        # slow path, only to name the first bad line
        numbers = np.empty((len(body), 8))
        width = np.full(len(body), np.nan)
        kinds = np.empty(len(body), dtype=np.int8)
        for i, line in enumerate(body):  # parsing text: one pass, errors with their line number
            fields = line.split(",")
            where = f"{path}, line {first + 2 + i}"
            if len(fields) != cols:
                raise InputError(f"{where}: expected {cols} comma-separated fields, got {len(fields)}")
            if fields[8].strip() not in index:
                raise InputError(f"{where}: kind must be one of {', '.join(KIND_NAMES)}, got {fields[8]!r}")
            kinds[i] = index[fields[8].strip()]
            try:
                numbers[i] = [float(v) for v in fields[:8]]
                if cols == 10:
                    width[i] = float(fields[9])
            except ValueError:
                raise InputError(
                    f"{where}: expected numbers in the first 8 fields (and width_mm), got {line!r}"
                ) from None
            if not np.all(np.isfinite(numbers[i])):
                raise InputError(f"{where}: numbers must be finite")
        return Toolpath(
            numbers[:, :3], numbers[:, 3:6], kinds, numbers[:, 6].astype(int), numbers[:, 7], frame=frame, width=width
        )

    def to_npz(self, path: str | Path) -> None:
        """Write the path as one compressed binary .npz (numpy arrays, exact float64, no pickles; the meta as
        JSON)."""
        write_npz(
            path,
            format=np.asarray(NPZ_FORMAT),
            points=self.points,
            axis=self.axis,
            kind=self.kind,
            layer=self.layer,
            speed=self.speed,
            width=self.width,
            frame=np.asarray(self.frame),
            meta=np.asarray(json.dumps(self.meta, sort_keys=True)),
        )

    @staticmethod
    def from_npz(path: str | Path) -> "Toolpath":
        """Read a path written by to_npz; errors name the file and the array."""
        path = Path(path)
        if not path.is_file():
            raise InputError(f"{path}: no such file")
        if path.stat().st_size > _MAX_BYTES:
            raise InputError(f"{path}: larger than {_MAX_BYTES // 2**20} MB")
        if not zipfile.is_zipfile(path):  # numpy would read it as a pickle and advise loading it unsafely
            raise InputError(f"{path}: not a readable .npz file (not a zip archive: damaged, cut short or not .npz)")
        try:
            if unpacked_bytes(path) > _MAX_BYTES:  # a compressed file's arrays, before they are inflated
                raise InputError(f"{path}: its arrays unpack to more than {_MAX_BYTES // 2**20} MB")
            with np.load(path, allow_pickle=False) as z:
                doc = {k: z[k] for k in z.files}
        except ValueError as exc:
            if "pickle" in str(exc):  # numpy's advice (allow_pickle=True) would run code from the file
                raise InputError(
                    f"{path}: holds an array of Python objects, which robohm does not load (it could run code); "
                    "a toolpath .npz holds plain numeric arrays (robohm slice writes one)"
                ) from None
            raise InputError(f"{path}: not a readable .npz file ({exc})") from None
        # a damaged header or stream; zipfile raises NotImplementedError (not a stub here) for a header that
        # names a compression method or zip version it cannot read
        except (OSError, EOFError, zipfile.BadZipFile, zlib.error, NotImplementedError) as exc:
            raise InputError(f"{path}: not a readable .npz file, damaged or cut short ({exc})") from None
        if str(doc.get("format", "")) != NPZ_FORMAT:
            raise InputError(f"{path}: not a robohm toolpath (expected the array format = {NPZ_FORMAT!r})")
        for name in ("points", "axis"):
            if name in doc and (doc[name].ndim != 2 or doc[name].shape[1:] != (3,)):
                raise InputError(f"{path}: array {name!r} has shape {doc[name].shape}; expected (N, 3)")
        try:
            return Toolpath(
                doc["points"].astype(float),
                doc["axis"].astype(float),
                doc["kind"].astype(np.int8),
                doc["layer"].astype(np.int32),
                doc["speed"].astype(float),
                frame=str(doc["frame"]),
                meta=json.loads(str(doc["meta"])),
                width=doc["width"].astype(float),
            )
        except KeyError as exc:
            raise InputError(f"{path}: missing array {exc.args[0]!r}") from None
        except (TypeError, ValueError) as exc:
            raise InputError(f"{path}: malformed array ({exc})") from None

    def to_json(self, path: str | Path) -> None:
        """Write the path as JSON with one array a field (compact, exact to 1e-6 mm)."""
        doc = {
            "format": "robohm-toolpath/1",
            "frame": self.frame,
            "units": {"points": "mm", "speed": "mm/s"},
            "kinds": list(KIND_NAMES),
            "points": np.round(self.points, 6).tolist(),
            "axis": np.round(self.axis, 9).tolist(),
            "kind": self.kind.tolist(),
            "layer": self.layer.tolist(),
            "speed": np.round(self.speed, 6).tolist(),
            "meta": self.meta,
        }
        if np.isfinite(self.width).any():  # unknown widths (NaN) as null
            w = np.round(self.width, 6)
            doc["width"] = np.where(np.isnan(w), None, w).tolist()
        Path(path).write_text(json.dumps(doc, separators=(",", ":"), sort_keys=True), encoding="utf-8")

    @staticmethod
    def from_json(path: str | Path) -> "Toolpath":
        """Read a path written by to_json; errors name the file and field."""
        path = Path(path)
        try:
            doc = json.loads(_read_text(path))
        except json.JSONDecodeError as exc:
            raise InputError(f"{path}, line {exc.lineno}: invalid JSON ({exc.msg})") from None
        except RecursionError:
            raise InputError(f"{path}: nested too deeply to be a toolpath") from None
        if not isinstance(doc, dict) or doc.get("format") != "robohm-toolpath/1":
            raise InputError(f'{path}: not a robohm toolpath (expected "format": "robohm-toolpath/1")')
        try:
            for name in ("points", "axis"):
                shape = np.shape(doc[name])
                if len(shape) != 2 or shape[1:] != (3,):
                    raise InputError(f"{path}: field {name!r} has shape {shape}; expected N rows of 3 numbers")
            return Toolpath(
                np.asarray(doc["points"], dtype=float),
                np.asarray(doc["axis"], dtype=float),
                np.asarray(doc["kind"], dtype=np.int8),
                np.asarray(doc["layer"], dtype=np.int32),
                np.asarray(doc["speed"], dtype=float),
                frame=doc.get("frame", "part"),
                meta=doc.get("meta", {}),
                width=(np.asarray(doc["width"], dtype=float) if "width" in doc else None),
            )
        except KeyError as exc:
            raise InputError(f"{path}: missing field {exc.args[0]!r}") from None
        except (TypeError, ValueError) as exc:
            raise InputError(f"{path}: malformed field ({exc})") from None


#: The file formats a toolpath is written in: the binary .npz always, CSV and JSON on request.
FORMATS = ("npz", "csv", "json")


def write_toolpath(path: Toolpath, folder: str | Path, stem: str, formats=("npz",)) -> list[str]:
    """Write `path` as folder/stem.npz (always) and .csv / .json when `formats` names them; the file names."""
    folder = Path(folder)
    unknown = sorted(set(formats) - set(FORMATS))
    if unknown:
        raise InputError(f"toolpath formats: {', '.join(unknown)} unknown (expected {', '.join(FORMATS)})")
    names = []
    for fmt, write in (("npz", path.to_npz), ("csv", path.to_csv), ("json", path.to_json)):
        if fmt == "npz" or fmt in formats:
            write(folder / f"{stem}.{fmt}")
            names.append(f"{stem}.{fmt}")
    return names


def load_toolpath(path: str | Path) -> Toolpath:
    """Read a Toolpath from .npz, .json or .csv; every error names the file."""
    path = Path(path)
    readers = {".npz": Toolpath.from_npz, ".json": Toolpath.from_json, ".csv": Toolpath.from_csv}
    reader = readers.get(path.suffix.lower())
    if reader is None:
        raise InputError(f"{path}: expected a toolpath .npz, .json or .csv file")
    try:
        return reader(path)
    except InputError as exc:
        if str(exc).startswith(str(path)):
            raise
        raise InputError(f"{path}: {exc}") from None


_MAX_BYTES = 512 * 1024 * 1024


def _read_text(path: Path) -> str:
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    if path.stat().st_size > _MAX_BYTES:
        raise InputError(f"{path}: larger than {_MAX_BYTES // 2**20} MB")
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise InputError(f"{path}: not UTF-8 text") from None
