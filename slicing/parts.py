"""Loading part models (STEP/STP, STL, OBJ, PLY, 3MF, GLB) as closed trimesh meshes in mm.

What was repaired is listed in ``mesh.metadata["robohm_repairs"]``; what cannot be repaired
(no faces, open edges, inverted or zero volume) is an InputError naming the file and defect.
"""

from __future__ import annotations

import difflib
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import trimesh

from robot.exceptions import InputError
from robot.native_messages import message_lines
from slicing.crosssection import to_manifold
from slicing.seams import split_touching

MAX_MODEL_BYTES = 1024 * 1024 * 1024  # 1 GiB
MAX_EXTENT_MM = 50_000.0  # no robot cell is larger: a part beyond this has the wrong units
FORMATS = {".step": "step", ".stp": "step", ".stl": "stl", ".obj": "obj", ".ply": "ply", ".3mf": "3mf", ".glb": "glb"}
# units assumed when the file does not say: STEP and glTF are metres by their standards
_DEFAULT_UNITS = {"step": "meters", "glb": "meters"}


def load_model(path: str | Path, units: str | None = None) -> trimesh.Trimesh:
    """Load a part model as one watertight trimesh mesh in millimetres.

    ``units`` overrides the file's length unit ("mm", "m", "inch", ...). Merges vertices,
    drops degenerate and duplicate faces, fixes winding and normals and fills small holes.
    """
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such file")
    kind = FORMATS.get(path.suffix.lower())
    if kind is None:
        raise InputError(
            f"{path}: unsupported model format '{path.suffix}' (expected {', '.join(sorted(set(FORMATS)))})"
        )
    if not path.is_file():
        raise InputError(f"{path}: not a file")
    size = path.stat().st_size
    if size == 0:
        raise InputError(f"{path}: the file is empty")
    if size > MAX_MODEL_BYTES:
        raise InputError(f"{path}: larger than {MAX_MODEL_BYTES // 2**20} MB")
    if kind == "obj":
        _check_obj_faces(path)
    try:
        # process=False: the raw vertices and faces, so that a NaN vertex or a bad index is an error
        # (trimesh's processing would drop such faces silently, cutting a corner off the part)
        loaded = (
            _load_step(path) if kind == "step" else trimesh.load(str(path), file_type=kind, force=None, process=False)
        )
    except InputError:
        raise
    except Exception as exc:  # the readers raise many types on malformed files
        raise InputError(f"{path}: cannot read the {kind.upper()} file ({type(exc).__name__}: {exc})") from None
    mesh = _as_single_mesh(loaded, path)
    bad = ~np.isfinite(mesh.vertices).all(axis=1)
    if bad.any():
        raise InputError(
            f"{path}: vertex {int(np.flatnonzero(bad)[0])} is not finite (NaN or inf; {int(bad.sum())} "
            "such vertices): the file is damaged"
        )
    if len(mesh.faces) and (mesh.faces.min() < 0 or mesh.faces.max() >= len(mesh.vertices)):
        raise InputError(f"{path}: a face refers to a vertex that does not exist")
    repairs: list[str] = []
    scale = _unit_scale(loaded, kind, units, path, repairs)
    if scale != 1.0:
        mesh.apply_scale(scale)
    extent = float(np.ptp(mesh.vertices, axis=0).max())
    if not extent <= MAX_EXTENT_MM:
        raise InputError(
            f"{path}: the part is {extent:.4g} mm across, larger than any cell (limit {MAX_EXTENT_MM:g} mm): "
            "are its units right? (set [model] units)"
        )
    mesh = repair(mesh, str(path), repairs)
    mesh.metadata["robohm_repairs"] = repairs
    mesh.metadata["robohm_source"] = str(path)
    mesh.metadata["robohm_unit_scale"] = scale
    mesh.metadata["robohm_units"] = _unit_name(loaded, kind, units)
    return mesh


#: Length units a model may have been drawn in, for the hint of check_part_size: (units = value, name, mm per unit).
UNIT_HINTS = (("mm", "millimetres", 1.0), ("inch", "inches", 25.4), ("m", "metres", 1000.0))


def check_part_size(mesh: trimesh.Trimesh, layer_mm: float, track_mm: float) -> None:
    """Refuse a model file's part (mm) that is thinner than two layers or narrower than two tracks: its
    units are likely wrong. The message names units = "inch" (or "m", "mm") with the size the part
    would have. Parts not read from a file (text, block) are not checked."""
    source = mesh.metadata.get("robohm_source")
    if source is None or "robohm_unit_scale" not in mesh.metadata:
        return  # a text or a block: made in mm, as thin as asked
    ext = np.asarray(mesh.extents, dtype=float)
    if ext[2] >= 2 * layer_mm and max(ext[0], ext[1]) >= 2 * track_mm:
        return
    why = (
        f"thinner than two layers ({2 * layer_mm:g} mm; or lower the layer height)"
        if ext[2] < 2 * layer_mm
        else f"narrower than two tracks ({2 * track_mm:g} mm; or narrow the track)"
    )
    scale = float(mesh.metadata.get("robohm_unit_scale", 1.0))  # mm per unit of the file as it was read
    hints = []
    for value, name, mm in UNIT_HINTS:
        size = ext / scale * mm
        if mm <= scale:
            continue  # the part is too small: only a larger unit can be the right one
        if size[2] >= 2 * layer_mm and max(size[0], size[1]) >= 2 * track_mm and size.max() <= MAX_EXTENT_MM:
            hints.append(f'in {name}, units = "{value}" makes it {_size(size)} mm')
    where = "[model] units in job.toml, --units for slice and plan"
    hint = f" If it was drawn {'; if '.join(hints)} ({where})." if hints else ""
    units = mesh.metadata.get("robohm_units") or "mm"
    raise InputError(f"{source}: the part is {_size(ext)} mm (read as {units}), {why}: are its units right?{hint}")


def _size(ext: np.ndarray) -> str:
    return " x ".join(f"{e:.4g}" for e in ext)


def _unit_name(loaded, kind: str, units: str | None) -> str:
    """The length unit the file was read in (a name trimesh knows, or mm by convention)."""
    return units or getattr(loaded, "units", None) or _DEFAULT_UNITS.get(kind) or "mm"


#: Longest a STEP conversion may take (s): OpenCASCADE on a hostile file must not hang a run.
STEP_TIMEOUT_S = 900.0
_STEP_TO_GLB = "import sys, cascadio; sys.exit(cascadio.step_to_glb(sys.argv[1], sys.argv[2], merge_primitives=True))"


def _load_step(path: Path):
    """A STEP file as trimesh geometry (metres, as cascadio's GLB is), converted by OpenCASCADE
    (cascadio) in a child process: what OpenCASCADE prints of a file it cannot read becomes the
    error's reason, and a crash or a hang in it is an error, not the end of robohm."""
    with tempfile.TemporaryDirectory() as tmp:
        glb = Path(tmp) / "part.glb"
        try:
            done = subprocess.run(
                [sys.executable, "-c", _STEP_TO_GLB, str(path), str(glb)],
                capture_output=True,
                timeout=STEP_TIMEOUT_S,
            )
        except subprocess.TimeoutExpired:
            raise InputError(f"{path}: OpenCASCADE did not read the STEP file within {STEP_TIMEOUT_S:g} s") from None
        if done.returncode != 0 or not glb.is_file() or glb.stat().st_size == 0:
            lines = message_lines(done.stdout + done.stderr)
            if done.returncode < 0:
                lines.append(f"OpenCASCADE stopped on signal {-done.returncode}")
            why = "; ".join(lines)[:200] or "no solid could be read from it"
            raise InputError(f"{path}: cannot read the STEP file ({why})")
        return trimesh.load(str(glb), file_type="glb", force=None, process=False, merge_primitives=True)


def looks_like_path(arg: str) -> bool:
    """Could `arg` be meant as a file name: a folder separator, or a suffix that is (or is one typo from)
    a model format's? Such an argument that names no file is a mistake, not a text to write."""
    if "/" in arg or "\\" in arg:
        return True
    suffix = Path(arg).suffix.lower()
    if not re.fullmatch(r"\.[a-z0-9]{2,5}", suffix):
        return False
    return suffix in FORMATS or bool(difflib.get_close_matches(suffix, list(FORMATS), n=1, cutoff=0.7))


def _check_obj_faces(path: Path) -> None:
    """OBJ face indices are 1-based (negative: relative); 0, or one beyond the vertices so far, is an error."""
    vertices = 0
    with open(path, "rb") as fh:
        for no, raw in enumerate(fh, start=1):
            if raw.startswith(b"v "):
                vertices += 1
            elif raw.startswith(b"f "):
                for tok in raw.split()[1:]:
                    head = tok.split(b"/")[0]
                    try:
                        i = int(head)
                    except ValueError:
                        raise InputError(
                            f"{path}, line {no}: face index {head.decode('ascii', 'replace')!r} is not a whole number"
                        ) from None
                    if i == 0 or i > vertices or -i > vertices:
                        raise InputError(
                            f"{path}, line {no}: face index {i} refers to no vertex (OBJ indices run "
                            f"from 1 to the {vertices} vertices defined so far, or -1 backwards)"
                        )


def _as_single_mesh(loaded, path: Path) -> trimesh.Trimesh:
    if isinstance(loaded, trimesh.Scene):
        if not loaded.geometry:
            raise InputError(f"{path}: the file holds no geometry")
        loaded = loaded.to_geometry()
    if not isinstance(loaded, trimesh.Trimesh):
        raise InputError(f"{path}: holds {type(loaded).__name__}, not a surface mesh with faces")
    if len(loaded.faces) == 0:
        raise InputError(f"{path}: the model has no faces")
    return loaded


def _unit_scale(loaded, kind: str, units: str | None, path: Path, repairs: list[str]) -> float:
    src = units or getattr(loaded, "units", None) or _DEFAULT_UNITS.get(kind)
    if src is None:
        return 1.0  # STL/OBJ/PLY carry no unit: millimetres by convention
    try:
        scale = float(trimesh.units.unit_conversion(src, "millimeters"))
    except Exception:
        raise InputError(f"{path}: unknown length unit {src!r} (expected e.g. mm, m, inch)") from None
    if scale != 1.0:
        repairs.append(f"converted {src} to mm (x{scale:g})")
    return scale


def repair(mesh: trimesh.Trimesh, what: str = "mesh", notes: list[str] | None = None) -> trimesh.Trimesh:
    """Repair what can be repaired and check the result is a closed volume; returns a new mesh."""
    notes = notes if notes is not None else []
    mesh = mesh.copy()
    if not np.all(np.isfinite(mesh.vertices)):
        raise InputError(f"{what}: vertex coordinates are not all finite")
    n_v = len(mesh.vertices)
    mesh.merge_vertices()
    if len(mesh.vertices) != n_v:
        notes.append(f"merged {n_v - len(mesh.vertices)} duplicate vertices")
    n_f = len(mesh.faces)
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.update_faces(mesh.unique_faces())
    mesh.remove_unreferenced_vertices()
    if len(mesh.faces) != n_f:
        notes.append(f"removed {n_f - len(mesh.faces)} degenerate or duplicate faces")
    if len(mesh.faces) == 0:
        raise InputError(f"{what}: no faces left after removing degenerate ones")
    # a surface that touches itself along edges: None unless it does, cleanly
    seam = None if mesh.is_watertight else split_touching(mesh.vertices, mesh.faces)
    if seam is not None:
        mesh = trimesh.Trimesh(seam.vertices, seam.faces, process=False)
        notes.append(
            f"split {seam.edges} edge{'s' if seam.edges != 1 else ''} where the surface touches itself "
            f"({seam.added} vertices doubled): "
            "one 2-manifold, same volume"
        )
    if not mesh.is_watertight:
        before = _open_edges(mesh)
        trimesh.repair.fill_holes(mesh)
        after = _open_edges(mesh)
        if after < before:
            notes.append(f"filled holes ({before - after} open edges closed)")
        if after:
            raise InputError(f"{what}: not a closed volume ({after} open edges remain after filling small holes)")
        if not mesh.is_watertight:
            shared = sum(len(g) > 2 for g in trimesh.grouping.group_rows(mesh.edges_sorted))
            raise InputError(
                f"{what}: not a closed 2-manifold ({shared} edges are shared by "
                "more than two faces: touching bodies or stray faces)"
            )
    if not mesh.is_winding_consistent:
        trimesh.repair.fix_winding(mesh)
        notes.append("made face winding consistent")
    if mesh.volume < 0:
        mesh.invert()
        notes.append("turned inside-out faces outwards")
    if not mesh.volume > 0:
        raise InputError(f"{what}: encloses no volume")
    to_manifold(mesh, what)  # the slicer's own check: an oriented 2-manifold
    return mesh


def _open_edges(mesh: trimesh.Trimesh) -> int:
    """Edges used by one face only (a closed mesh has none)."""
    return len(trimesh.grouping.group_rows(mesh.edges_sorted, require_count=1))


def centre_on_base(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """A copy moved into the part frame: bounding-box centre on x = y = 0, lowest point at z = 0."""
    lo, hi = mesh.bounds
    out = mesh.copy()
    out.apply_translation([-(lo[0] + hi[0]) / 2.0, -(lo[1] + hi[1]) / 2.0, -lo[2]])
    return out
