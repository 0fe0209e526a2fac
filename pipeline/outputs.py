"""Output folders that never lose a file: written aside, switched in whole, locked, owned.

Everything is written to a temporary sibling (`.NAME.robohm-tmp-*`) and switched into place only when
the whole command succeeded, so a failed or interrupted run leaves the previous outputs as
they were. Where the file system allows it the switch is one atomic exchange of the two
folders (Linux renameat2 RENAME_EXCHANGE): there is no moment without a complete folder.

robohm deletes only what it wrote: each folder it makes holds a marker (`.robohm-output`)
listing its files. An existing target must be empty, or hold robohm's marker and nothing
else; a symbolic link, or a folder with files robohm did not write, is refused. A lock on the
parent folder (flock, no lock file) serialises the writing of outputs there, and leftovers of
killed runs are removed by the next one.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fcntl
import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Iterator

from robot.exceptions import InputError

MARKER = ".robohm-output"  # JSON {"files": [relative paths]} of a folder robohm wrote
LEGACY_MANIFEST = "manifest.json"  # out/ folders of robohm 0.x listed their files here


def _listed(folder: Path) -> set[str] | None:
    """The files robohm's marker (or an older run's manifest) lists in folder; None if it has neither."""
    for name, key in ((MARKER, "files"), (LEGACY_MANIFEST, "files")):
        p = folder / name
        if p.is_file() and not p.is_symlink():
            try:
                doc = json.loads(p.read_text(encoding="utf-8"))
                files = doc[key]
                if name == LEGACY_MANIFEST and "robohm" not in doc:
                    continue
                return {str(f) for f in files} | {name}
            except (OSError, ValueError, KeyError, TypeError):
                return None
    return None


def _written(folder: Path) -> set[str] | None:
    """The files robohm wrote in folder: those its marker lists, and those of every folder inside it that
    holds a marker of its own (robohm adapt's out/adapt-K); None if folder has no marker."""
    listed = _listed(folder)
    if listed is None:
        return None
    for marker in folder.rglob(MARKER):
        inner = marker.parent
        if inner == folder or marker.is_symlink() or any(p.is_symlink() for p in inner.relative_to(folder).parents):
            continue
        rel = inner.relative_to(folder).as_posix()
        listed |= {f"{rel}/{f}" for f in (_listed(inner) or set())}
    return listed


def _present(folder: Path) -> set[str]:
    return {p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file() or p.is_symlink()}


def check_replaceable(target: Path) -> None:
    """InputError unless `target` is absent, an empty folder, or a folder holding only what robohm wrote."""
    if target.is_symlink():
        raise InputError(f"{target}: is a symbolic link; robohm writes only into real folders (remove the link)")
    if not target.exists():
        return
    if not target.is_dir():
        raise InputError(f"{target}: exists and is not a folder")
    if not any(target.iterdir()):
        return
    listed = _written(target)
    if listed is None:
        raise InputError(
            f"{target}: exists, is not empty and was not written by robohm; choose another output "
            "folder (robohm never deletes files it did not write)"
        )
    foreign = sorted(_present(target) - listed)
    if foreign:
        shown = ", ".join(foreign[:3]) + (f" and {len(foreign) - 3} more" if len(foreign) > 3 else "")
        raise InputError(f"{target}: holds files robohm did not write ({shown}); move them away first")
    links = [p for p in target.rglob("*") if p.is_symlink()]
    if links:
        raise InputError(
            f"{target}: holds a symbolic link ({links[0].relative_to(target)}); robohm does not follow links"
        )


def remove_written(folder: Path) -> bool:
    """Delete the files robohm's marker lists in folder, then the folders left empty; True if folder is gone."""
    listed = _written(folder) or set()
    for rel in sorted(listed, key=lambda r: -r.count("/")):
        p = folder / rel
        if p.is_symlink() or p.is_file():
            p.unlink(missing_ok=True)
    for d in sorted((p for p in folder.rglob("*") if p.is_dir() and not p.is_symlink()), key=lambda p: -len(p.parts)):
        with contextlib.suppress(OSError):
            d.rmdir()
    with contextlib.suppress(OSError):
        folder.rmdir()
    return not folder.exists()


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (renameat2 RENAME_EXCHANGE); False where the system cannot."""
    fn = getattr(ctypes.CDLL(None, use_errno=True), "renameat2", None)
    if fn is None:
        return False
    at_fdcwd, rename_exchange = -100, 2
    if fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def _leftovers(parent: Path, name: str) -> None:
    """Remove temporary folders that killed runs left beside the target (only robohm's own)."""
    for p in list(parent.glob(f".{name}.robohm-tmp-*")) + list(parent.glob(f".{name}.robohm-old-*")):
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p, ignore_errors=True)


@contextlib.contextmanager
def folder_lock(folder: Path, wait: bool = False) -> Iterator[None]:
    """Hold an exclusive lock on a folder (flock on the folder itself: no lock file is left).

    wait=False: InputError at once if another robohm command holds it; wait=True: wait for it
    (used around the short write-and-switch of an output folder).
    """
    try:
        fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    except OSError as exc:
        raise InputError(f"{folder}: cannot open the folder ({exc.strerror})") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
        except BlockingIOError:
            raise InputError(f"{folder}: another robohm command is working here; wait for it to finish") from None
        yield
    finally:
        os.close(fd)


def _umask_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o777 & ~mask


@contextlib.contextmanager
def atomic_dir(target: str | Path, lock: bool = True) -> Iterator[Path]:
    """Yield a fresh temporary folder; on success it replaces `target` whole (see the module doc).

    lock=False when the caller already holds a lock covering the target (a job folder's).
    """
    target = Path(target)
    parent = target.parent if str(target.parent) else Path(".")
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{parent}: cannot create the output folder ({exc.strerror})") from None
    with folder_lock(parent, wait=True) if lock else contextlib.nullcontext():
        _leftovers(parent, target.name)
        check_replaceable(target)
        try:
            tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.robohm-tmp-", dir=parent))
        except OSError as exc:
            raise InputError(f"{parent}: cannot write here ({exc.strerror})") from None
        try:
            yield tmp
            tmp.chmod(_umask_mode())
            files = sorted(_present(tmp))
            (tmp / MARKER).write_text(json.dumps({"files": files}, indent=0) + "\n", encoding="utf-8")
        except OSError as exc:
            shutil.rmtree(tmp, ignore_errors=True)
            if exc.filename or exc.errno not in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EIO):
                raise
            # a full disk names no file: name the folder being written, and say nothing of it was kept
            raise InputError(f"{target}: cannot write the outputs ({exc.strerror}); nothing was written") from None
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        _switch(tmp, target)


def _switch(new: Path, target: Path) -> None:
    """Put the finished folder `new` at `target`; the folder it replaces is removed (its listed files)."""
    if not target.exists():
        os.rename(new, target)
        return
    if _exchange(new, target):
        old = new  # after the exchange the old outputs sit at the temporary name
    else:  # two renames: a short moment without target
        old = Path(tempfile.mkdtemp(prefix=f".{target.name}.robohm-old-", dir=target.parent))
        os.rmdir(old)
        os.replace(target, old)
        os.replace(new, target)
    if not remove_written(old):  # files appeared that robohm did not write: keep them, in plain sight
        kept = Path(tempfile.mkdtemp(prefix=f"{target.name}.kept-", dir=target.parent))
        os.rmdir(kept)
        os.replace(old, kept)
