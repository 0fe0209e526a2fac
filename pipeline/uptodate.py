"""Is a job's out/ up to date? Answered from out/manifest.json alone, with the standard library only.

A run records in its manifest what it read: the digest of job.toml's bytes, the --set overrides,
the digest of robohm's own code and of every input file its stages hashed (the model, the font, the
robot and cell files, the measurements). Where all of them are unchanged, the run would compute
exactly what out/ holds; the files of out/ must then still have the digests the manifest lists.
Anything odd (no manifest, a link, a file missing) is "not up to date": the full run decides.
"""

from __future__ import annotations

import json
from pathlib import Path

from pipeline.digests import PACKAGES, code_version, file_digest

MANIFEST = "manifest.json"
#: The run's log in out/ (its lines carry the time of the run: the manifest lists no digest of it).
LOG = "robohm.log"
_ROOT = Path(__file__).resolve().parents[1]


def _job_toml(arg: str | Path) -> Path:
    """The job.toml a `robohm run` argument names (the folder or the file itself)."""
    p = Path(arg)
    return p if p.suffix == ".toml" and not p.is_dir() else p / "job.toml"


def _name(path: Path, folder: Path) -> str | None:
    """How the manifest names an input file: relative to the job folder when inside it, absolute when
    outside; None for robohm's own files (the code's digest covers them)."""
    p = path.resolve()
    if any(p.is_relative_to(_ROOT / pkg) for pkg in PACKAGES):
        return None
    return p.relative_to(folder).as_posix() if p.is_relative_to(folder) else str(p)


def quick_record(folder: Path, overrides: tuple[str, ...], inputs: list[Path]) -> dict:
    """What a run read, for the manifest: job.toml's digest, the overrides, the code's digest, inputs."""
    folder = Path(folder).resolve()
    files = {}
    for f in inputs:
        name = _name(Path(f), folder)
        if name is not None:
            files[name] = file_digest(Path(f))
    return {
        "job_toml": file_digest(folder / "job.toml"),
        "overrides": list(overrides),
        "code": code_version(),
        "inputs": dict(sorted(files.items())),
    }


def up_to_date(arg: str | Path, overrides: tuple[str, ...] = ()) -> str | None:
    """The job's name when out/ is up to date for this job.toml and these overrides, else None."""
    try:
        toml = _job_toml(arg)
        folder = toml.parent.resolve()
        out = folder / "out"
        if toml.is_symlink() or out.is_symlink() or (folder / ".robohm-cache").is_symlink():
            return None
        manifest = json.loads((out / MANIFEST).read_text(encoding="utf-8"))
        quick, files, name = manifest["quick"], manifest["files"], manifest["job"]
        if quick["overrides"] != list(overrides) or quick["code"] != code_version():
            return None
        if quick["job_toml"] != file_digest(toml):
            return None
        for rel, digest in quick["inputs"].items():
            p = Path(rel) if Path(rel).is_absolute() else folder / rel
            if not p.is_file() or file_digest(p) != digest:
                return None
        for rel, digest in files.items():
            p = out / rel
            if not p.is_file() or p.is_symlink() or file_digest(p) != digest:
                return None
        return str(name)
    except (OSError, ValueError, KeyError, TypeError):
        return None
