"""Write to a temporary name beside the target, then rename: nothing is ever half-written."""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

from trackstamp.errors import InputError


def ensure_dir(path: Path | str) -> Path:
    """Make the folder ``path`` (and its parents) or say in one line why it cannot be written."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"cannot write here ({e.strerror})", path=path) from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise InputError("cannot write here (no permission)", path=path)
    return path


def check_output_dir(target: Path | str, *, overwrite: bool = False) -> Path:
    """Fail before any work when ``target`` cannot become a fresh output folder (see atomic_dir)."""
    target = Path(target)
    if target.exists() and (not target.is_dir() or (any(target.iterdir()) and not overwrite)):
        raise InputError("output folder exists and is not empty (use --overwrite)", path=target)
    ensure_dir(target.parent)
    return target


@contextlib.contextmanager
def atomic_path(target: Path | str) -> Iterator[Path]:
    """Yield a temporary file path next to ``target``; rename onto it when the block succeeds."""
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp_path, 0o666 & ~umask)  # mkstemp makes 0600; the file should look like any other
    try:
        yield tmp_path
        os.replace(tmp_path, target)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


@contextlib.contextmanager
def atomic_dir(target: Path | str, replace: bool = False) -> Iterator[Path]:
    """Yield a temporary directory next to ``target``; rename onto it when the block succeeds.

    ``target`` must not exist or be an empty directory, unless ``replace``: then the old
    folder is swapped out only once the new one is complete.
    """
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent))
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o777 & ~umask)
    old = target.with_name(f".{target.name}.old")
    try:
        yield tmp
        if target.exists() and replace and any(target.iterdir()):
            shutil.rmtree(old, ignore_errors=True)
            os.replace(target, old)
        elif target.exists():
            target.rmdir()
        os.replace(tmp, target)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
        if old.exists():
            shutil.rmtree(old, ignore_errors=True)


def write_text_atomic(target: Path | str, text: str) -> Path:
    with atomic_path(target) as tmp:
        tmp.write_text(text)
    return Path(target)
