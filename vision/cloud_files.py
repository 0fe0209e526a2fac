"""Completeness checks of PLY and PCD point-cloud files, before any reader fills gaps with zeros.

A scan copied half-way (an interrupted transfer) still opens in most readers, which pad the
missing points with zeros or stop early without a word. These checks read the header, work
out how many bytes (binary) or rows (ASCII) it promises, and compare with what the file holds.
Each problem is an InputError naming the file and the byte offset or line. `raw` is the file's
bytes or a read-only mmap of them (a large binary scan is then never copied into memory).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from robot.exceptions import InputError

_PLY_SIZES = {
    "char": 1,
    "int8": 1,
    "uchar": 1,
    "uint8": 1,
    "short": 2,
    "int16": 2,
    "ushort": 2,
    "uint16": 2,
    "int": 4,
    "int32": 4,
    "uint": 4,
    "uint32": 4,
    "float": 4,
    "float32": 4,
    "double": 8,
    "float64": 8,
}
_PLY_DTYPES = {1: "u1", 2: "u2", 4: "u4"}
MAX_HEADER_BYTES = 64 * 1024


def _header(raw: bytes, path: Path, end: bytes) -> tuple[list[str], int]:
    """Header lines (decoded) and the byte offset where the data starts."""
    stop = raw.find(end, 0, MAX_HEADER_BYTES)
    if stop < 0:
        raise InputError(
            f"{path}: no complete header (no '{end.decode().strip()}' in the first {MAX_HEADER_BYTES // 1024} KB)"
        )
    nl = raw.find(b"\n", stop + 1)
    data = len(raw) if nl < 0 else nl + 1
    try:
        text = raw[:data].decode("ascii")
    except UnicodeDecodeError:
        raise InputError(f"{path}: the header is not ASCII text") from None
    return [ln.strip() for ln in text.splitlines()], data


def _count(value: str, path: Path, line: str) -> int:
    try:
        n = int(value)
    except ValueError:
        raise InputError(f"{path}: header line '{line}': expected a whole number") from None
    if n < 0:
        raise InputError(f"{path}: header line '{line}': a negative count")
    return n


def check_ply(path: Path, raw) -> int:
    """The vertex count of a complete PLY file; InputError if the file holds less (or other) than its header says."""
    if raw[:3] != b"ply":
        raise InputError(f"{path}: not a PLY file (it does not start with 'ply')")
    lines, start = _header(raw, path, b"end_header")
    fmt = None
    elements: list[list] = []  # [name, count, [(kind, size or (count size, item size))]]
    for ln in lines[1:]:
        parts = ln.split()
        if not parts or parts[0] in ("comment", "obj_info", "end_header"):
            continue
        if parts[0] == "format" and len(parts) >= 2:
            fmt = parts[1]
        elif parts[0] == "element" and len(parts) == 3:
            elements.append([parts[1], _count(parts[2], path, ln), []])
        elif parts[0] == "property" and elements and len(parts) >= 3:
            if parts[1] == "list" and len(parts) == 5 and parts[2] in _PLY_SIZES and parts[3] in _PLY_SIZES:
                elements[-1][2].append(("list", (_PLY_SIZES[parts[2]], _PLY_SIZES[parts[3]])))
            elif parts[1] in _PLY_SIZES and len(parts) == 3:
                elements[-1][2].append((parts[2], _PLY_SIZES[parts[1]]))
            else:
                raise InputError(f"{path}: header line '{ln}': not a PLY property")
        else:
            raise InputError(f"{path}: header line '{ln}': not a PLY header line")
    vertex = next((e for e in elements if e[0] == "vertex"), None)
    if vertex is None or vertex[1] == 0:
        raise InputError(f"{path}: the header declares no vertices")
    if fmt == "ascii":
        _check_ascii_rows(path, raw[start:], elements, lines)
    elif fmt in ("binary_little_endian", "binary_big_endian"):
        _check_binary(path, raw, start, elements, "<" if fmt == "binary_little_endian" else ">")
    else:
        raise InputError(
            f"{path}: unknown PLY format {fmt!r} (expected ascii, binary_little_endian, binary_big_endian)"
        )
    return vertex[1]


def _check_binary(path: Path, raw: bytes, start: int, elements: list, order: str) -> None:
    offset = start
    for name, count, props in elements:
        fixed = sum(size for kind, size in props if kind != "list")
        lists = [size for kind, size in props if kind == "list"]
        if not lists:
            need = count * fixed
            if offset + need > len(raw):
                raise InputError(
                    f"{path}: truncated: {count:,} {name} records need {need:,} bytes from offset "
                    f"{offset:,}, the file ends at {len(raw):,}"
                )
            offset += need
            continue
        # records with list properties: walk them (counts are read where each record says)
        for rec in range(count):
            for kind, size in props:
                if kind != "list":
                    offset += size
                    continue
                csize, isize = size
                if offset + csize > len(raw):
                    raise InputError(f"{path}: truncated in {name} record {rec} at offset {offset:,}")
                n = int(np.frombuffer(raw, dtype=order + _PLY_DTYPES.get(csize, "u1"), count=1, offset=offset)[0])
                offset += csize + n * isize
            if offset > len(raw):
                raise InputError(f"{path}: truncated in {name} record {rec}: the file ends at {len(raw):,}")
    if offset != len(raw):
        raise InputError(
            f"{path}: {len(raw) - offset:,} bytes after the last record (offset {offset:,}): "
            "the header does not describe this file"
        )


def _check_ascii_rows(path: Path, body: bytes, elements: list, header: list[str]) -> None:
    rows = [r for r in body.split(b"\n") if r.strip()]
    need = sum(e[1] for e in elements)
    first = len(header) + 1
    if len(rows) < need:
        raise InputError(
            f"{path}: truncated: the header declares {need:,} records, the file holds {len(rows):,} (from line {first})"
        )
    vertex = next(e for e in elements if e[0] == "vertex")
    before = sum(e[1] for e in elements[: elements.index(vertex)])
    width = len(vertex[2])
    for k, row in enumerate(rows[before : before + vertex[1]]):
        parts = row.split()
        try:
            ok = len(parts) == width and all(np.isfinite(float(p)) for p in parts)
        except ValueError:
            ok = False
        if not ok:
            raise InputError(
                f"{path}, line {first + before + k}: expected {width} finite numbers, got "
                f"{row.decode('ascii', 'replace')[:60]!r}"
            )


def check_pcd(path: Path, raw) -> int:
    """The point count of a complete PCD file; InputError if the file holds less than its header says."""
    lines, start = _header(raw, path, b"\nDATA")
    head = {ln.split()[0].upper(): ln.split()[1:] for ln in lines if ln and not ln.startswith("#")}
    try:
        points = _count(head["POINTS"][0], path, "POINTS")
        sizes = [int(v) for v in head["SIZE"]]
        counts = [int(v) for v in head.get("COUNT", ["1"] * len(sizes))]
        data = head["DATA"][0].lower()
    except (KeyError, IndexError, ValueError):
        raise InputError(f"{path}: not a PCD header (POINTS, SIZE, COUNT and DATA lines expected)") from None
    if points == 0:
        raise InputError(f"{path}: the header declares no points")
    if data == "ascii":
        rows = [r for r in raw[start:].split(b"\n") if r.strip()]
        if len(rows) < points:
            raise InputError(
                f"{path}: truncated: the header declares {points:,} points, the file holds {len(rows):,} rows"
            )
    elif data == "binary":
        need = points * sum(s * c for s, c in zip(sizes, counts))
        if start + need > len(raw):
            raise InputError(
                f"{path}: truncated: {points:,} points need {need:,} bytes from offset {start:,}, "
                f"the file ends at {len(raw):,}"
            )
    elif data == "binary_compressed":
        if start + 8 > len(raw):
            raise InputError(f"{path}: truncated right after the header (offset {start:,})")
        compressed = int(np.frombuffer(raw, dtype="<u4", count=1, offset=start)[0])
        if start + 8 + compressed > len(raw):
            raise InputError(
                f"{path}: truncated: {compressed:,} compressed bytes from offset {start + 8:,}, the file "
                f"ends at {len(raw):,}"
            )
    else:
        raise InputError(f"{path}: unknown PCD DATA {data!r} (expected ascii, binary or binary_compressed)")
    return points
