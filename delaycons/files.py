"""Writing a set of output files as a whole, without ever losing a user's files.

An output folder (a report, a simulation run, a chart, a study) is built in a hidden sibling
``.NAME.building-PID-XXXX`` and renamed into place when complete, so an interrupted run leaves the
earlier folder as it was. Each finished folder holds ``manifest.json`` listing every file it
contains with its SHA-256; an existing folder is replaced only when its content is exactly what
its manifest says (nothing added, removed or edited since), which is checked once before the
work and again immediately before the swap. Hidden building folders of runs that died are
removed on the next run. Files get the user's umask.
"""
from __future__ import annotations

import errno
import hashlib
import json
import os
import re
import shutil
import tempfile
from pathlib import Path

__all__ = ["MANIFEST", "OutputFolder", "OutputFolderError"]

MANIFEST = "manifest.json"


class OutputFolderError(ValueError):
    """The output folder cannot be written or must not be replaced; the message says why."""


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _listing(folder: Path) -> dict[str, str]:
    """Relative path -> kind ("file", "dir", "other") of everything under ``folder``."""
    out = {}
    for root, dirs, files in os.walk(folder):
        for name in dirs + files:
            path = Path(root) / name
            rel = path.relative_to(folder).as_posix()
            if path.is_symlink():
                out[rel] = "other"
            elif path.is_dir():
                out[rel] = "dir"
            elif path.is_file():
                out[rel] = "file"
            else:
                out[rel] = "other"
    return out


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class OutputFolder:
    """The folder ``target`` of a set of files of kind ``kind`` ("report", "simulation run", ...).

    Use::

        out = OutputFolder(target, kind="report")     # checks, before any work
        out.open()                                    # the hidden building folder, before the work
        ... write files into out.building ...
        out.commit()                                  # manifest, re-check, swap into place

    or as a context manager (``with OutputFolder(...) as building:``), which removes the building
    folder when the block raises.

    Parameters
    ----------
    target : path
        The folder to create or replace.
    kind : str
        What it holds, for messages and the manifest.
    force : bool
        Replace an existing folder that is an earlier output of the same kind even when
        ``replace_existing`` is False (for commands that overwrite only with ``--force``).
    replace_existing : bool
        Replace an earlier output without ``force`` (the report's behaviour).
    """

    def __init__(self, target, *, kind: str, force: bool = False, replace_existing: bool = True):
        self.target = Path(target)
        self.kind = kind
        self.force = force
        self.replace_existing = replace_existing
        self.building: Path | None = None
        self.check()

    # ------------------------------------------------------------------ checks
    def check(self) -> None:
        """Refuse a target that is not a folder this tool may (re)place, or cannot be written."""
        target = self.target
        if target.is_symlink():
            raise OutputFolderError(f"{target} is a symbolic link; name a real folder (links are never followed)")
        parent = target.absolute().parent
        if not parent.is_dir():
            if parent.exists():
                raise OutputFolderError(f"{parent} is not a folder")
            raise OutputFolderError(f"{parent} does not exist; create it first")
        if not os.access(parent, os.W_OK | os.X_OK):
            raise OutputFolderError(f"cannot write in {parent} (permission denied)")
        if not target.exists():
            return
        if not target.is_dir():
            raise OutputFolderError(f"{target} exists and is not a folder")
        resolved, cwd = target.resolve(), Path.cwd().resolve()
        if resolved == cwd or resolved in cwd.parents:
            raise OutputFolderError(f"{target} is the working folder or contains it; name a folder inside it")
        content = _listing(target)
        if not content:
            return
        if not (self.replace_existing or self.force):
            raise OutputFolderError(f"{target} holds an earlier {self.kind}; pass --force to replace it")
        self._check_manifest(target, content)

    def _check_manifest(self, target: Path, content: dict[str, str]) -> None:
        why = f"the {self.kind} replaces its folder as a whole, so choose a new or empty folder"
        manifest_path = target / MANIFEST
        if content.get(MANIFEST) != "file":
            first = sorted(content)[0]
            raise OutputFolderError(f"{target} holds {first!r} but no {MANIFEST} of an earlier {self.kind}; {why}")
        try:
            manifest = json.loads(manifest_path.read_text(encoding="utf-8"))
            files = dict(manifest["files"])
            kind = manifest.get("kind")
        except (OSError, ValueError, KeyError, TypeError):
            raise OutputFolderError(f"{manifest_path} is not a delaycons manifest; {why}") from None
        if kind != self.kind:
            raise OutputFolderError(f"{target} holds a {kind}, not a {self.kind}; {why}")
        dirs = set()
        for rel in files:
            parts = rel.split("/")[:-1]
            dirs.update("/".join(parts[:i]) for i in range(1, len(parts) + 1))
        for rel, kind_of in sorted(content.items()):
            if rel == MANIFEST:
                continue
            if kind_of == "dir" and rel in dirs:
                continue
            if kind_of != "file" or rel not in files:
                raise OutputFolderError(f"{target} holds {rel!r}, which the earlier {self.kind} did not write; {why}")
        for rel, digest in sorted(files.items()):
            path = target / rel
            if not path.is_file():
                raise OutputFolderError(f"{target}: {rel!r} of the earlier {self.kind} is missing; {why}")
            if _sha256(path) != digest:
                raise OutputFolderError(f"{target}: {rel!r} was changed after the earlier {self.kind} wrote it; {why}")

    # ------------------------------------------------------------------ building
    def _clean_stale(self, parent: Path) -> None:
        pattern = re.compile(rf"^\.{re.escape(self.target.name)}\.(?:building|old)-(\d+)-")
        for entry in parent.iterdir():
            match = pattern.match(entry.name)
            if match and entry.is_dir() and not entry.is_symlink() and not _pid_alive(int(match.group(1))):
                shutil.rmtree(entry, ignore_errors=True)

    def open(self) -> Path:
        """Create the hidden building folder (with the user's umask) and return it."""
        parent = self.target.absolute().parent
        self._clean_stale(parent)
        try:
            building = Path(tempfile.mkdtemp(prefix=f".{self.target.name}.building-{os.getpid()}-", dir=parent))
        except OSError as exc:
            raise OutputFolderError(f"cannot create a folder in {parent}: {exc.strerror or exc}") from None
        os.chmod(building, 0o777 & ~_umask())
        self.building = building
        return building

    def commit(self) -> Path:
        """Write the manifest, re-check the target, and swap the building folder into place."""
        if self.building is None:
            raise RuntimeError("open() the output folder first")
        building = self.building
        mask = _umask()
        files = {}
        for rel, kind_of in sorted(_listing(building).items()):
            path = building / rel
            if kind_of == "file":
                os.chmod(path, 0o666 & ~mask)
                files[rel] = _sha256(path)
            elif kind_of == "dir":
                os.chmod(path, 0o777 & ~mask)
        manifest = {"kind": self.kind, "files": files}
        (building / MANIFEST).write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n", encoding="utf-8")
        os.chmod(building / MANIFEST, 0o666 & ~mask)
        self.check()                      # a file saved into the target meanwhile stops the swap
        target = self.target.absolute()
        if not target.exists():
            os.replace(building, target)
        else:
            old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old-{os.getpid()}-", dir=target.parent))
            old.rmdir()
            os.replace(target, old)
            try:
                os.replace(building, target)
            except BaseException:
                os.replace(old, target)
                raise
            shutil.rmtree(old, ignore_errors=True)
        self.building = None
        return target

    def discard(self) -> None:
        if self.building is not None:
            shutil.rmtree(self.building, ignore_errors=True)
            self.building = None

    def __enter__(self) -> Path:
        return self.open()

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.commit()
        else:
            self.discard()
        return False


def disk_full(exc: OSError) -> bool:
    """True for "no space left on device" (and quota) errors."""
    return getattr(exc, "errno", None) in (errno.ENOSPC, errno.EDQUOT)
