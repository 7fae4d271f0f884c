"""The on-disk store under the cache root: atomic writes and a memo of built arrays.

A leaf module: it imports nothing of the project, so the frame cache, the textures and the
harness can all use it without import cycles.

The root is ``$RANGESCALE_CACHE`` if set, else ``$XDG_CACHE_HOME/rangescale`` (by default
``~/.cache/rangescale``). Files are written to a temporary name in the same folder and
renamed, so a reader never sees half a file; they get the permissions an ordinary
``open()`` would give (``0o666`` less the umask), so a shared cache stays readable.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

import numpy as np

ENV_VAR = "RANGESCALE_CACHE"


def cache_dir() -> Path:
    """The cache root (not created)."""
    if os.environ.get(ENV_VAR):
        return Path(os.environ[ENV_VAR]).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "rangescale"


def _umask() -> int:
    # os.umask can only be read by setting it; restore it at once.
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_write(path: str | os.PathLike, write: Callable[[BinaryIO], object]) -> Path:
    """Call ``write(fh)`` on a temporary file beside ``path``, then rename it to ``path``.

    The parent folder is created. On any error the temporary file is removed and
    ``path`` is left as it was. The file's mode is ``0o666 & ~umask``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600 whatever the umask
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_write`)."""
    return atomic_write(path, lambda fh: fh.write(data))


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (see :func:`atomic_write`)."""
    return atomic_write_bytes(path, text.encode())


def memo_key(name: str, fingerprint: str) -> str:
    """The file stem of a memoised array: its name and a digest of what built it."""
    if not name or any(c in name for c in "/\\\0") or name.startswith("."):
        raise ValueError(f"`name` must be a plain file name, got {name!r}")
    digest = hashlib.sha256(fingerprint.encode()).hexdigest()[:16]
    return f"{name}-{digest}"


def cached_array(name: str, build: Callable[[], np.ndarray], *, fingerprint: str,
                 root: str | os.PathLike | None = None) -> np.ndarray:
    """``build()``, memoised on disk as ``root/arrays/NAME-DIGEST.npy``.

    ``fingerprint`` must change whenever ``build`` could give other bytes: the source of
    the code that builds the array and the versions of the libraries it calls (see
    :mod:`scenes.fingerprint`). A hand-bumped version number alone is not enough: the
    code can change without it. An unreadable entry is built again and replaced; a
    read-only cache costs only time.
    """
    path = Path(root or cache_dir()) / "arrays" / f"{memo_key(name, fingerprint)}.npy"
    if path.exists():
        try:
            return np.load(path, allow_pickle=False)
        except (OSError, ValueError, EOFError):
            pass  # truncated or corrupt: build again below
    array = build()
    try:
        atomic_write(path, lambda fh: np.save(fh, array, allow_pickle=False))
    except OSError:
        pass
    return array
