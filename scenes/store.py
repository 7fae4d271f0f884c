"""The on-disk store under the cache root: atomic writes, a memo of built arrays, and
the checksums that let every stored entry prove it is the one asked for.

A leaf module: it imports nothing of the project, so the frame cache, the textures and the
harness can all use it without import cycles.

A memoised array is one ``.npz`` holding the array and its record: the name and the full
fingerprint it was built under (its key) and the SHA-256 of its bytes, so that a load
refuses an entry that was damaged, partly overwritten, or replaced by another entry's
file, and builds it again (:func:`cached_array`, :func:`memo_problem`). JSON records (task
files, tuning frames) carry the SHA-256 of their canonical text (:func:`sealed_json`,
:func:`unseal`), so a hand edit is caught as well as a torn write.

The root is ``$RANGESCALE_CACHE`` if set, else ``$XDG_CACHE_HOME/rangescale`` (by default
``~/.cache/rangescale``). Files are written to a temporary name in the same folder and
renamed, so a reader never sees half a file; they get the permissions an ordinary
``open()`` would give (``0o666`` less the umask), so a shared cache stays readable.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import tokenize
import zipfile
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

ENV_VAR = "RANGESCALE_CACHE"
#: Everything a damaged ``.npz`` or ``.npy`` can raise while being read. (A bit flip in an
#: array header reaches numpy's header parser: tokenize and syntax errors.)
READ_ERRORS = (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, zlib.error,
               tokenize.TokenError, SyntaxError, TypeError)
#: The key of a sealed JSON record's checksum (:func:`sealed_json`).
CHECKSUM_KEY = "sha256"


def cache_dir() -> Path:
    """The cache root (not created)."""
    if os.environ.get(ENV_VAR):
        return Path(os.environ[ENV_VAR]).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "rangescale"


def check_root(root: str | os.PathLike | None = None, *, name: str = "--cache",
               write: bool = True) -> Path:
    """The cache root (``root``, else :func:`cache_dir`), or ``ValueError`` in one line
    when it cannot serve: an empty name, a file, or (with ``write``) a folder that cannot
    be created or written (read-only, full, no permission). Checked once at the start, so
    that a bad cache is one line at once rather than every task failing later."""
    if root is not None and not str(root).strip():
        raise ValueError(f"`{name}` must name a folder, got an empty string")
    if root is None:
        name = f"${ENV_VAR}" if os.environ.get(ENV_VAR) else "the cache folder"
    path = Path(root).expanduser() if root is not None else cache_dir()
    if path.exists() and not path.is_dir():
        raise ValueError(f"`{name}` {str(path)!r} is a file, not a folder")
    if write:
        try:
            path.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryFile(dir=path):
                pass
        except OSError as exc:
            raise ValueError(f"`{name}` {str(path)!r} cannot be written: "
                             f"{exc.strerror or exc}") from None
    return path


def _umask() -> int:
    # os.umask can only be read by setting it; restore it at once.
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_target(path: str | os.PathLike, *, follow_symlinks: bool = False,
                 inside: str | os.PathLike | None = None) -> Path:
    """The file an atomic write of ``path`` replaces, or ``ValueError`` in one line.

    Only regular files are replaced: a device (``/dev/null``, ``/dev/full``), a folder, a
    pipe or a socket at ``path`` is refused. A symbolic link is refused too, unless
    ``follow_symlinks``: then its target is written (and must itself be absent or a
    regular file), and the link stays. With ``inside`` (a run folder), the path must lie
    inside that folder and no folder between them may be a symbolic link, so that nothing
    written lands outside it.
    """
    path = Path(path)
    if inside is not None:
        root = Path(inside)
        try:
            rel = path.relative_to(root)
        except ValueError:
            raise ValueError(f"{path} is outside {root}; refusing to write it") from None
        if ".." in rel.parts:
            raise ValueError(f"{path} leaves {root} ('..'); refusing to write it")
        folder = root
        for part in rel.parts[:-1]:
            folder = folder / part
            if folder.is_symlink():
                raise ValueError(f"{folder} is a symbolic link; the folders of {root} must "
                                 "be its own, so nothing is written outside it")
    if path.is_symlink():
        if not follow_symlinks:
            raise ValueError(f"{path} is a symbolic link; refusing to replace it")
        path = Path(os.path.realpath(path))
    if path.exists() and not path.is_file():
        what = "a folder" if path.is_dir() else "not a regular file (a device, pipe or socket)"
        raise ValueError(f"{path} is {what}; refusing to replace it")
    return path


def atomic_write(path: str | os.PathLike, write: Callable[[BinaryIO], object], *,
                 follow_symlinks: bool = False,
                 inside: str | os.PathLike | None = None) -> Path:
    """Call ``write(fh)`` on a temporary file beside ``path``, then rename it to ``path``.

    The parent folder is created. On any error the temporary file is removed and
    ``path`` is left as it was. The file's mode is ``0o666 & ~umask``. Only a regular
    file is ever replaced (see :func:`write_target` for ``follow_symlinks`` and
    ``inside``).
    """
    path = write_target(path, follow_symlinks=follow_symlinks, inside=inside)
    path.parent.mkdir(parents=True, exist_ok=True)
    if inside is not None:  # the folders just made, or found, are checked again
        path = write_target(path, inside=inside)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600 whatever the umask
        os.replace(tmp, path)
    except OSError as exc:  # a full disk, a file-size limit: name the file meant
        Path(tmp).unlink(missing_ok=True)
        if exc.filename is None:
            raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from None
        raise
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def atomic_write_bytes(path: str | os.PathLike, data: bytes, **where: Any) -> Path:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_write`)."""
    return atomic_write(path, lambda fh: fh.write(data), **where)


def atomic_write_text(path: str | os.PathLike, text: str, **where: Any) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (see :func:`atomic_write`)."""
    return atomic_write_bytes(path, text.encode(), **where)


def memo_key(name: str, fingerprint: str) -> str:
    """The file stem of a memoised array: its name and a digest of what built it."""
    if not name or any(c in name for c in "/\\\0") or name.startswith("."):
        raise ValueError(f"`name` must be a plain file name, got {name!r}")
    digest = hashlib.sha256(fingerprint.encode()).hexdigest()[:16]
    return f"{name}-{digest}"


def array_checksum(array: np.ndarray) -> str:
    """SHA-256 (hex) of an array's dtype, shape and bytes (C order)."""
    a = np.ascontiguousarray(array)
    h = hashlib.sha256(f"{a.dtype.str}{a.shape}".encode())
    h.update(memoryview(a).cast("B"))
    return h.hexdigest()


#: Suffix of a memoised array's file (``.npy`` files are the format before records).
MEMO_SUFFIX = ".npz"


class MemoError(ValueError):
    """A memoised array's file is damaged or is not the entry asked for."""


def read_memo(path: str | os.PathLike, *, name: str | None = None,
              fingerprint: str | None = None) -> np.ndarray:
    """The array of a memo file, after proving it is the entry its file name (and, when
    given, ``name`` and ``fingerprint``) says.

    Raises
    ------
    MemoError
        In one line: unreadable, no record, a record of another key (another entry's file
        put in its place), made for another name or fingerprint, or bytes that do not
        match the record's checksum (damaged or partly overwritten).
    """
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            if sorted(data.files) != ["meta", "value"]:
                raise MemoError(f"{path.name}: holds {sorted(data.files)}, not a memo record")
            meta = json.loads(data["meta"].tobytes())
            value = data["value"]
    except MemoError:
        raise
    except READ_ERRORS as exc:
        raise MemoError(f"{path.name}: unreadable ({type(exc).__name__}: "
                        f"{exc})".splitlines()[0]) from None
    if not isinstance(meta, dict) or not all(isinstance(meta.get(k), str) for k in
                                             ("name", "fingerprint", CHECKSUM_KEY)):
        raise MemoError(f"{path.name}: its record lacks name, fingerprint or checksum")
    if memo_key(meta["name"], meta["fingerprint"]) != path.stem:
        raise MemoError(f"{path.name}: holds the entry {meta['name']!r} of another key "
                        "(another entry's file put in its place)")
    if name is not None and (meta["name"], meta["fingerprint"]) != (name, fingerprint):
        raise MemoError(f"{path.name}: made for another name or fingerprint")
    if array_checksum(value) != meta[CHECKSUM_KEY]:
        raise MemoError(f"{path.name}: its array does not match its checksum (damaged or "
                        "overwritten)")
    return value


def memo_problem(path: str | os.PathLike) -> str | None:
    """Why a memo file cannot be served (``None`` when it is sound): see :func:`read_memo`."""
    try:
        read_memo(path)
    except MemoError as exc:
        return str(exc)
    return None


def write_memo(path: str | os.PathLike, name: str, fingerprint: str,
               array: np.ndarray) -> Path:
    """Write ``array`` with its record (name, fingerprint, checksum) atomically."""
    meta = json.dumps({"name": name, "fingerprint": fingerprint,
                       CHECKSUM_KEY: array_checksum(array)}).encode()
    return atomic_write(path, lambda fh: np.savez(
        fh, value=np.ascontiguousarray(array), meta=np.frombuffer(meta, np.uint8)))


def cached_array(name: str, build: Callable[[], np.ndarray], *, fingerprint: str,
                 root: str | os.PathLike | None = None) -> np.ndarray:
    """``build()``, memoised on disk as ``root/arrays/NAME-DIGEST.npz``.

    ``fingerprint`` must change whenever ``build`` could give other bytes: the source of
    the code that builds the array and the versions of the libraries it calls (see
    :mod:`scenes.fingerprint`), and for a per-frame array the frame's key and the
    parameters. A hand-bumped version number alone is not enough: the code can change
    without it. The file holds the name and the fingerprint with the array's checksum,
    and every load checks all three (:func:`read_memo`): an entry that is damaged, partly
    overwritten or another entry's is built again and replaced. A read-only cache costs
    only time.
    """
    path = Path(root or cache_dir()) / "arrays" / f"{memo_key(name, fingerprint)}{MEMO_SUFFIX}"
    if path.exists():
        try:
            return read_memo(path, name=name, fingerprint=fingerprint)
        except MemoError:
            pass  # built again below, and replaced
    array = build()
    try:
        write_memo(path, name, fingerprint, array)
    except OSError:
        pass
    return array


def json_checksum(data: Any) -> str:
    """SHA-256 (hex) of the canonical JSON of ``data`` (sorted keys, no spaces)."""
    text = json.dumps(data, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def sealed_json(payload: dict, **dumps: Any) -> str:
    """``payload`` as JSON text with the checksum of its content under
    :data:`CHECKSUM_KEY` (see :func:`unseal`); ``dumps`` go to ``json.dumps``."""
    body = {k: v for k, v in payload.items() if k != CHECKSUM_KEY}
    # The checksum is of what a reader gets back (tuples become lists, keys strings).
    body = json.loads(json.dumps(body))
    return json.dumps({**body, CHECKSUM_KEY: json_checksum(body)}, **dumps)


def unseal(data: Any, *, source: str = "record") -> dict:
    """A sealed record's content (without its checksum), or ``ValueError`` in one line
    when it is not a JSON object, carries no checksum, or its content does not match it
    (edited by hand or damaged)."""
    if not isinstance(data, dict):
        raise ValueError(f"{source}: not a JSON object")
    claimed = data.get(CHECKSUM_KEY)
    if not isinstance(claimed, str):
        raise ValueError(f"{source}: carries no checksum")
    body = {k: v for k, v in data.items() if k != CHECKSUM_KEY}
    if json_checksum(body) != claimed:
        raise ValueError(f"{source}: its content does not match its checksum (edited or "
                         "damaged)")
    return body
