"""job.toml as text: a commented starting file (`robohm init`) and the effective job of a run
(out/job.resolved.toml), both written from pipeline.job's SCHEMA so that every key appears."""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import Any

from pipeline.job import MAX_INPUT_BYTES, SCHEMA, Job, Key, load_job, toml_value
from robot.exceptions import InputError

#: The model an empty `robohm init` starts from: Paper I's test block, so the new job runs as it is.
INIT_BLOCK_MM = [100.0, 50.0, 10.0]


def _comment(key: Key) -> str:
    doc = key.doc + (f" [{key.unit}]" if key.unit else "")
    if key.kind == "choice":
        doc += f" (one of: {', '.join(key.choices)})"
    return f"# {doc}"


def init_text(source: dict[str, Any]) -> str:
    """A job.toml with every key at its default (optional keys commented out) and `source`
    (model keys: file, text or block_mm) as the part."""
    out = [
        "# robohm job: every key at its default (`robohm job-reference` explains them all).",
        "# Uncomment and change what this job needs; lengths in mm, angles in degrees.",
        "",
    ]
    for section, keys in SCHEMA.items():
        out.append(f"[{section}]")
        for k, key in keys.items():
            out.append(_comment(key))
            value = source.get(k, key.default) if section == "model" else key.default
            if value is None:
                out.append(f"# {k} =")
            else:
                out.append(f"{k} = {toml_value(value)}")
        out.append("")
    return "\n".join(out)


def init_job(folder: str | Path, model: str | None = None, text: str | None = None, force: bool = False) -> Path:
    """Write FOLDER/job.toml (the folder made if needed; a model file copied into it); the file written.
    The new job loads as it is (checked before this returns)."""
    folder = Path(folder)
    toml = folder / "job.toml"
    if toml.exists() and not force:
        raise InputError(f"{toml}: exists already (use --force to overwrite it)")
    if model is not None and text is not None:
        raise InputError("init: give --model or --text, not both")
    source: dict[str, Any] = {"block_mm": INIT_BLOCK_MM}
    if folder.is_symlink():
        raise InputError(f"{folder}: is a symbolic link (to {os.readlink(folder)}): give the job folder itself")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{folder}: cannot create the job folder ({exc.strerror})") from None
    if model is not None:
        src = Path(model)
        if not src.is_file():
            raise InputError(f"--model {model}: no such file")
        if src.stat().st_size > MAX_INPUT_BYTES:
            raise InputError(f"--model {model}: larger than {MAX_INPUT_BYTES // 2**20} MB")
        inside = folder / src.name
        if not (inside.exists() and inside.resolve() == src.resolve()):
            if inside.exists() and not force:
                raise InputError(f"{inside}: exists already (use --force to overwrite it)")
            shutil.copyfile(src, inside)
        source = {"file": src.name}
    elif text is not None:
        if not text.strip():
            raise InputError("--text: the text is empty")
        source = {"text": text}
    tmp = toml.with_name(".job.toml.robohm-tmp")
    tmp.write_text(init_text(source), encoding="utf-8")
    tmp.replace(toml)
    load_job(folder)
    return toml


def effective_values(job: Job) -> list[tuple[str, str, Any, bool]]:
    """(section, key, value, auto) of every key with the value the run used: defaults and --set
    overrides applied, paths relative to the job folder, "auto" values resolved (auto True); None: not set."""
    root = job.folder.resolve()
    rows = []
    for section, keys in SCHEMA.items():
        for k in keys:
            v = job[section][k]
            if isinstance(v, (str, Path)) and Path(v).is_absolute() and Path(v).exists():
                p = Path(v).resolve()
                v = p.relative_to(root).as_posix() if p.is_relative_to(root) else str(p)
            rows.append((section, k, v, bool(job[section].get(f"{k}_auto"))))
    return rows


def resolved_text(job: Job) -> str:
    """out/job.resolved.toml: the effective job (effective_values) as TOML that loads as a job.toml."""
    given = f" and --set {' '.join(job.overrides)}" if job.overrides else ""
    out = [f"# the effective job of {job.name}: every key with the value this run used (job.toml, defaults{given})"]
    last = None
    for section, k, v, auto in effective_values(job):
        if section != last:
            out += ["", f"[{section}]"]
            last = section
        out.append(f"# {k}: not set" if v is None else f"{k} = {toml_value(v)}" + ("  # auto" if auto else ""))
    return "\n".join(out) + "\n"
