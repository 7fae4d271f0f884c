"""Atomic file writes for report outputs, and what a run folder says about itself
(reports depends on no other package of ours).

A run that did not finish (interrupted, stopped early, tasks or methods failed, or
killed so that its ``run.json`` still says ``running``) is *partial*:
:func:`run_status` says why, and inside :func:`partial_notice` every text the reports
write says so too (a banner in Markdown and HTML, a comment and the caption in LaTeX, a
``run_status`` column in CSV).
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np


def write_atomic(path: str | os.PathLike, data: bytes | str) -> None:
    """Write to a temporary file beside ``path``, then rename it into place.

    The file gets the mode an ordinary ``open()`` would give (``0o666`` less the umask);
    ``mkstemp`` alone would make every report 0600. Only a regular file is replaced: a
    symbolic link, a device or a folder at ``path`` is a ``ValueError``, so that a report
    never lands outside its run folder nor replaces a device node.
    """
    path = Path(path)
    if path.is_symlink():
        raise ValueError(f"{path} is a symbolic link; refusing to replace it")
    if path.exists() and not path.is_file():
        raise ValueError(f"{path} is not a regular file; refusing to replace it")
    path.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(data, str) and _notice:
        data = with_notice(path.suffix, data, _notice)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data.encode() if isinstance(data, str) else data)
        umask = os.umask(0o022)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except OSError as exc:  # a full disk, a file-size limit: name the file meant
        Path(tmp).unlink(missing_ok=True)
        if exc.filename is None:
            raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from None
        raise
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def read_json(path: str | os.PathLike):
    """A JSON file's content, or a one-line ``ValueError`` naming the file and what is
    wrong: not UTF-8 (with the offset of the first bad byte), or not valid JSON (where).
    A leading UTF-8 byte-order mark is read past."""
    path = Path(path)
    raw = path.read_bytes().removeprefix(b"\xef\xbb\xbf")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path} is damaged: not UTF-8 text (byte 0x{raw[exc.start]:02x} "
                         f"at offset {exc.start})") from None
    try:
        return json.loads(text)
    except ValueError as exc:
        raise ValueError(f"{path} is damaged: not valid JSON ({exc})") from None


def read_manifest(run: str | os.PathLike) -> dict:
    """A run folder's ``manifest.json``, or a one-line ``FileNotFoundError`` /
    ``ValueError`` saying why it cannot serve."""
    path = Path(run) / "manifest.json"
    if not path.is_file():
        raise FileNotFoundError(f"no manifest.json in {Path(run)} (run `harness run` first)")
    manifest = read_json(path)
    if not isinstance(manifest, dict):
        raise ValueError(f"{path} is not a run manifest (a JSON object), got "
                         f"{type(manifest).__name__}")
    return manifest


def encode_png(image: np.ndarray) -> bytes:
    """A uint8 image, (H, W) grey or (H, W, 3) BGR, as PNG bytes (OpenCV)."""
    ok, buf = cv2.imencode(".png", image)
    if not ok:  # pragma: no cover - OpenCV encodes any uint8 image
        raise ValueError("PNG encoding failed")
    return buf.tobytes()


def run_status(run: str | os.PathLike, manifest: dict) -> list[str]:
    """Why the run in ``run`` is partial, one phrase per reason (``[]`` when it is
    complete), from its ``manifest`` and its ``run.json``. A manifest from before runs
    recorded their tasks gives no reason."""
    reasons = []
    try:
        owner = json.loads((Path(run) / "run.json").read_bytes())
    except (OSError, ValueError):
        owner = None
    if isinstance(owner, dict) and owner.get("state") == "running":
        reasons.append("a run started in this folder did not finish (killed, or still "
                       "running)")
    if manifest.get("interrupted"):
        reasons.append("the run was interrupted")
    if manifest.get("stopped_early"):
        reasons.append("the run stopped early (its first tasks all failed alike)")
    tasks = manifest.get("tasks")
    if isinstance(tasks, dict) and isinstance(tasks.get("expected"), list):
        done, expected = len(tasks.get("finished") or []), len(tasks["expected"])
        if done < expected:
            reasons.append(f"{done} of {expected} tasks finished")
    methods: dict[str, int] = {}
    for f in manifest.get("failures") or []:
        if isinstance(f, dict) and f.get("method"):
            methods[str(f["method"])] = methods.get(str(f["method"]), 0) + 1
    if methods:
        reasons.append("methods failed on some frames (" + ", ".join(
            f"{m} on {n}" for m, n in methods.items()) + ")")
    return reasons


def partial_note(run: str | os.PathLike, manifest: dict) -> str:
    """One sentence saying that and why a run is partial ("" when it is complete)."""
    reasons = run_status(run, manifest)
    if not reasons:
        return ""
    return ("Partial run: " + "; ".join(reasons) + ". Its tables cover only what "
            "finished.")


_notice = ""


@contextlib.contextmanager
def partial_notice(note: str) -> Iterator[None]:
    """Inside the block, every text :func:`write_atomic` writes carries ``note`` (see
    :func:`with_notice`); an empty ``note`` changes nothing."""
    global _notice
    old, _notice = _notice, note
    try:
        yield
    finally:
        _notice = old


def with_notice(suffix: str, text: str, note: str) -> str:
    """``text`` of a file with ``suffix`` saying ``note``: a banner first in Markdown, a
    comment and the caption's first words in LaTeX, a first column ``run_status`` in
    CSV; other texts unchanged."""
    if suffix == ".md":
        return f"> **{note}**\n\n{text}"
    if suffix == ".tex":
        plain = "".join("\\" + c if c in "&%$#_{}" else c for c in note)
        text = text.replace("\\caption{", f"\\caption{{\\textbf{{{plain}}} ", 1)
        return f"% {note}\n{text}"
    if suffix == ".csv" and text.strip():
        rows = list(csv.reader(io.StringIO(text)))
        out = io.StringIO()
        writer = csv.writer(out, lineterminator="\n")
        writer.writerow(["run_status", *rows[0]])
        writer.writerows([note, *r] for r in rows[1:])
        return out.getvalue()
    return text
