"""Files named on the command line: reading inputs and checking outputs, with messages a user understands.

Commands check every output path before they compute, so that a mistyped path fails at once and a
failing run writes nothing. The checks raise ``ValueError`` with the option and the path in the
message; the commands already turn ``ValueError`` into ``lubmon CMD: message`` and exit status 2.
Standard library only: the commands import this while the parser is built.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


def _reason(exc: OSError) -> str:
    """What went wrong with a file, in words rather than ``[Errno 2] ...``."""
    if isinstance(exc, FileNotFoundError):
        return "no such file"
    if isinstance(exc, IsADirectoryError):
        return "is a directory, not a file"
    if isinstance(exc, NotADirectoryError):
        return "a part of the path is not a directory"
    if isinstance(exc, PermissionError):
        return "permission denied"
    return f"cannot be read ({exc.strerror or type(exc).__name__})"


def read_input_text(path: Path, option: str, kind: str) -> str:
    """The text of the UTF-8 ``kind`` file (``"CSV"``, ``"JSON"``) given as ``option``.

    Raises ValueError naming the option and the path: ``--data sim.png: not a UTF-8 CSV file``.
    """
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ValueError(f"{option} {path}: {_reason(exc)}") from None
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ValueError(f"{option} {path}: not a UTF-8 {kind} file") from None


def _nearest_existing(path: Path) -> Path:
    """``path`` or the closest of its ancestors that exists (the directory a new path is made in)."""
    path = Path(os.path.abspath(path))
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def _check_can_create_in(directory: Path, option: str, path: Path) -> None:
    """ValueError unless a file can be created in the existing ``directory``.

    Tried rather than judged from the mode bits: root passes every permission check, but not a
    read-only file system or /proc. The probe file is removed at once.
    """
    if not directory.is_dir():
        raise ValueError(f"{option} {path}: {directory} is not a directory")
    try:
        fd, probe = tempfile.mkstemp(prefix=".lubmon-write-check-", dir=directory)
    except OSError as exc:
        raise ValueError(f"{option} {path}: cannot write in {directory} ({exc.strerror})") from None
    os.close(fd)
    os.unlink(probe)


def check_output_file(path: Path, option: str, *, suffixes: tuple[str, ...] | None = None) -> None:
    """ValueError unless the command can write the file ``path`` given as ``option``.

    ``suffixes`` (lower case, with the dot) are the file types the command can write. The file's
    directory may not exist yet (the command makes it), but the closest existing one must be writable.
    """
    if suffixes is not None and path.suffix.lower() not in suffixes:
        raise ValueError(
            f"{option} {path}: unsupported file type {path.suffix or '(none)'!r}; use one of "
            + ", ".join(suffixes)
        )
    if path.is_dir():
        raise ValueError(f"{option} {path}: is a directory, not a file")
    if path.exists():
        if not os.access(path, os.W_OK):
            raise ValueError(f"{option} {path}: permission denied")
        return
    _check_can_create_in(_nearest_existing(path.parent), option, path)


def check_output_dir(path: Path, option: str) -> None:
    """ValueError unless the command can write files into the directory ``path`` given as ``option``."""
    if path.exists() and not path.is_dir():
        raise ValueError(f"{option} {path}: exists and is not a directory")
    _check_can_create_in(_nearest_existing(path), option, path)
