"""Content-hash cache of stage results in JOB_DIR/.robohm-cache/.

A stage's key hashes its settings, its input files' bytes, the key of the stage before it
and the code version (every .py file of robohm), so changing one setting reruns only the
stages after it. Results are stored as plain arrays (npz without pickles) and JSON: loading a
cache never runs code from the job folder.
"""

from __future__ import annotations

import hashlib
import json
import re
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import shapely
import trimesh

from pipeline.digests import code_version, file_digest
from robot.exceptions import InputError
from slicing.layers import Layer
from slicing.npz import write_npz
from slicing.toolpath import Toolpath


def content_key(name: str, *parts, memo: dict | None = None) -> str:
    """A key of the content of values (arrays by their dtype, shape and bytes' digest; anything else by
    its JSON or repr) and the code version: the same inputs give the same key. memo: arrays' digests
    by the array (an id with the array kept), for keys made of the same unchanged arrays again."""
    h = hashlib.sha256(f"{name}|{code_version()}".encode())
    for part in parts:
        if isinstance(part, np.ndarray):
            h.update(f"|{part.dtype.str}{part.shape}".encode())
            h.update(_array_digest(part) if memo is None else _memo_digest(part, memo))
        else:
            h.update(b"|" + json.dumps(part, sort_keys=True, default=repr).encode())
    return h.hexdigest()[:24]


def _array_digest(a: np.ndarray) -> bytes:
    return hashlib.sha256(np.ascontiguousarray(a).data).digest()


def _memo_digest(a: np.ndarray, memo: dict) -> bytes:
    kept = memo.get(id(a))
    if kept is None or kept[0] is not a:
        kept = memo[id(a)] = (a, _array_digest(a))
    return kept[1]


def stage_key(stage: str, upstream: str | None, settings: Any, files: list[Path] = ()) -> str:
    """The key of a stage: its name, the upstream key, settings (JSON) and input file digests."""
    doc = {
        "stage": stage,
        "code": code_version(),
        "upstream": upstream,
        "settings": settings,
        "files": [file_digest(f) for f in files],
    }
    return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()[:24]


#: Entries kept per stage (the newest): the job's own and a few --set variants.
KEEP = 3
_ENTRY = re.compile(r"(?P<stage>[a-z][a-z0-9_]*)-[0-9a-f]{24}\.(npz|json|bin)(\.sha256)?(\.tmp)?")
#: The file extension of each kind of entry (the others are npz).
_EXT = {"json": "json", "bytes": "bin"}


class Cache:
    """Stage results by key; `hits` and `misses` record what a run reused and recomputed.

    Each entry `STAGE-KEY.npz|json` has a `.sha256` beside it, the digest of its bytes: an
    entry whose bytes no longer match (a damaged or edited file) is recomputed, never used.
    The newest KEEP entries of a stage are kept.
    Only files of this naming are ever deleted, and a symbolic-link cache folder is refused.
    """

    def __init__(self, folder: Path, enabled: bool = True):
        self.folder = folder
        self.enabled = enabled
        self.hits: list[str] = []
        self.misses: list[str] = []
        self.damaged: list[str] = []
        if folder.is_symlink() or (folder.exists() and not folder.is_dir()):
            raise InputError(
                f"{folder}: is not a plain folder (a link or a file); robohm keeps its cache only in "
                "a real folder (remove it)"
            )

    def _path(self, stage: str, key: str, ext: str) -> Path:
        return self.folder / f"{stage}-{key}.{ext}"

    def get(self, stage: str, key: str, kind: str, record: bool = True):
        """The entry's value, or None (absent, damaged or the cache off); record: count it in hits."""
        if not self.enabled:
            return None
        p = self._path(stage, key, _EXT.get(kind, "npz"))
        digest = p.with_name(p.name + ".sha256")
        if not p.is_file() or p.is_symlink():
            return None
        try:
            if digest.is_symlink() or digest.read_text(encoding="ascii").strip() != file_digest(p):
                self.damaged.append(stage)
                return None
            value = _LOAD[kind](p)
        except Exception:  # a damaged cache entry is recomputed, never trusted
            self.damaged.append(stage)
            return None
        if record:
            self.hits.append(stage)
        return value

    def _prune(self, stage: str) -> None:
        """Make room for a new entry of `stage`: keep its KEEP - 1 newest entries (a run with --set
        does not evict the job's own), delete the older ones and any leftover temporary files."""
        entries, stale = [], []
        for old in self.folder.iterdir():
            m = _ENTRY.fullmatch(old.name)
            if not m or m.group("stage") != stage or old.is_dir():
                continue
            if old.name.endswith(".tmp"):
                stale.append(old)
            elif not old.name.endswith(".sha256"):
                entries.append(old)
        entries.sort(key=lambda p: (p.stat().st_mtime_ns, p.name), reverse=True)
        for old in entries[KEEP - 1 :]:
            stale += [old, old.with_name(old.name + ".sha256")]
        for old in stale:
            old.unlink(missing_ok=True)

    def put(self, stage: str, key: str, kind: str, value, record: bool = True) -> None:
        """Store the value under the key (record: count it in misses, the stages computed)."""
        if record:
            self.misses.append(stage)
        if not self.enabled:
            return
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            self._prune(stage)
            p = self._path(stage, key, _EXT.get(kind, "npz"))
            tmp = p.with_suffix(p.suffix + ".tmp")
            _SAVE[kind](tmp, value)
            digest = file_digest(tmp)
            # the digest first, then the entry: an entry is never seen without its digest
            sidecar = p.with_name(p.name + ".sha256.tmp")
            sidecar.write_text(digest + "\n", encoding="ascii")
            sidecar.replace(p.with_name(p.name + ".sha256"))
            tmp.replace(p)
        except OSError as exc:
            raise InputError(f"{self.folder}: cannot write the cache ({exc.strerror})") from None


def _save_npz(path: Path, **arrays) -> None:
    write_npz(path, **arrays)


def _load_npz(path: Path) -> dict:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


#: What a cached mesh keeps of its metadata: the repairs made, its file and its unit (slicing.parts).
MESH_METADATA = ("robohm_repairs", "robohm_source", "robohm_unit_scale", "robohm_units")


def _save_mesh(path: Path, mesh: trimesh.Trimesh) -> None:
    _save_npz(
        path,
        vertices=np.asarray(mesh.vertices),
        faces=np.asarray(mesh.faces),
        notes=np.asarray(json.dumps({k: v for k, v in mesh.metadata.items() if k in MESH_METADATA})),
    )


def _load_mesh(path: Path) -> trimesh.Trimesh:
    z = _load_npz(path)
    mesh = trimesh.Trimesh(z["vertices"], z["faces"], process=False)
    notes = json.loads(str(z["notes"]))
    mesh.metadata.update(notes if isinstance(notes, dict) else {"robohm_repairs": notes})
    return mesh


def _save_layers(path: Path, layers: list[Layer]) -> None:
    wkb = [shapely.to_wkb(layer.polygon) for layer in layers]
    sizes = np.array([len(w) for w in wkb], dtype=np.int64)
    _save_npz(
        path,
        wkb=np.frombuffer(b"".join(wkb), dtype=np.uint8),
        sizes=sizes,
        index=np.array([layer.index for layer in layers]),
        z=np.array([layer.z for layer in layers]),
        top=np.array([layer.top for layer in layers]),
        frame=np.array([np.concatenate([layer.origin, layer.u, layer.v, layer.normal]) for layer in layers]).reshape(
            -1, 12
        ),
    )


def _load_layers(path: Path) -> list[Layer]:
    z = _load_npz(path)
    raw = z["wkb"].tobytes()
    ends = np.cumsum(z["sizes"])
    out = []
    for k, (a, b) in enumerate(zip(np.concatenate([[0], ends[:-1]]), ends)):
        f = z["frame"][k]
        out.append(
            Layer(
                int(z["index"][k]),
                float(z["z"][k]),
                float(z["top"][k]),
                shapely.from_wkb(raw[a:b]),
                f[0:3],
                f[3:6],
                f[6:9],
                f[9:12],
            )
        )
    return out


def _save_toolpath(path: Path, tp: Toolpath) -> None:
    tp.to_npz(path)


def _load_toolpath(path: Path) -> Toolpath:
    return Toolpath.from_npz(path)


def _save_arrays(path: Path, value: dict) -> None:
    _save_npz(path, **{k: np.asarray(v) for k, v in value.items()})


def _save_record(path: Path, value: dict) -> None:
    """A record of JSON values, numpy arrays and a "files" dict of ASCII texts, as one .npz: the arrays
    and the texts (as bytes) are its members, the rest one JSON document (a posted job's programs and
    joints: no float written out as decimal text)."""
    files = value.get("files", {})
    arrays = {k: v for k, v in value.items() if isinstance(v, np.ndarray)}
    doc = {k: v for k, v in value.items() if k != "files" and k not in arrays}
    # each text read (from disk, for spilled texts) as its member is written: one at a time
    texts = {f"file_{k}": partial(_text_bytes, files, n) for k, n in enumerate(files)}
    meta = {"doc": doc, "arrays": sorted(arrays), "files": list(files) if "files" in value else None}
    write_npz(path, record=np.asarray(json.dumps(meta, sort_keys=True)), **arrays, **texts)


def _text_bytes(files, name: str) -> np.ndarray:
    return np.frombuffer(files[name].encode("ascii"), dtype=np.uint8)


def _load_record(path: Path) -> dict:
    with np.load(path, allow_pickle=False) as z:
        meta = json.loads(str(z["record"]))
        out = dict(meta["doc"])
        out.update({k: z[k] for k in meta["arrays"]})
        if meta["files"] is not None:
            out["files"] = {n: z[f"file_{k}"].tobytes().decode("ascii") for k, n in enumerate(meta["files"])}
    return out


def _save_json(path: Path, value) -> None:
    path.write_text(json.dumps(value, sort_keys=True), encoding="utf-8")


def _load_json(path: Path):
    return json.loads(path.read_text(encoding="utf-8"))


_SAVE = {
    "bytes": lambda path, data: path.write_bytes(data),
    "mesh": _save_mesh,
    "layers": _save_layers,
    "toolpath": _save_toolpath,
    "json": _save_json,
    "arrays": _save_arrays,
    "record": _save_record,
}
_LOAD = {
    "bytes": lambda path: path.read_bytes(),
    "mesh": _load_mesh,
    "layers": _load_layers,
    "toolpath": _load_toolpath,
    "json": _load_json,
    "arrays": _load_npz,
    "record": _load_record,
}
