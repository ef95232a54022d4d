"""Atomic output files: write to a temporary file in the same directory, then
:func:`os.replace` it onto the final name.

A failed write (an exception while serialising, a full disk, a file-size limit)
leaves any previous file of that name intact and removes the temporary file, so a
study never leaves a half-written output under its final name.

The rename replaces whatever has the final name, so an existing path that is not a
regular file (a symbolic link, a FIFO, a device such as ``/dev/null``, a socket) is
refused with a :class:`~pwlsim.ResultFileError` (:func:`check_output_file`).
"""

from __future__ import annotations

import contextlib
import json
import os
import stat
from pathlib import Path

from ._errors import ResultFileError

__all__ = ["atomic_path", "check_output_file", "write_text_atomic", "write_json_atomic", "savefig_atomic"]

_KINDS = ((stat.S_ISLNK, "a symbolic link"), (stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
          (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def check_output_file(path):
    """Refuse an output path that exists and is not a regular file.

    An atomic write renames its temporary file onto `path`, which replaces whatever
    is there: a symbolic link would become a regular file (its target untouched), and
    a FIFO or a device node (``/dev/null``, as root) would be removed.

    Parameters
    ----------
    path : str or os.PathLike
        The output file.

    Raises
    ------
    ResultFileError
        If `path` exists (as itself: a symbolic link is not followed) and is not a
        regular file.
    """
    try:
        mode = os.lstat(path).st_mode
    except OSError:  # (absent, or its directory is not there or not searchable: the write says so)
        return
    if stat.S_ISREG(mode):
        return
    kind = next((what for test, what in _KINDS if test(mode)), "not a regular file")
    raise ResultFileError(f"output path {os.fspath(path)!r} exists and is {kind}, not a regular file: "
                          "refusing to replace it (remove it or give another name)")


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path next to `path` (same extension); replace `path` with it on success.

    The temporary name is ``STEM.tmp-PID.EXT`` in the same directory (same file
    system, so :func:`os.replace` is atomic; the extension lets writers such as
    matplotlib infer the format).  On any exception the temporary file is removed
    and the exception propagates; `path` is untouched. An existing `path` that is
    not a regular file is refused (:func:`check_output_file`), before the write and
    again before the rename.
    """
    path = Path(os.fspath(path))
    check_output_file(path)
    tmp = path.with_name(f"{path.stem}.tmp-{os.getpid()}{path.suffix}")
    try:
        yield tmp
        check_output_file(path)
        os.replace(tmp, path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if exc.errno is not None and (exc.filename is None or os.fspath(exc.filename) == os.fspath(tmp)):
            # a failed write() names no file (a full disk), a failed open() the temporary
            # one: name the file the caller asked for
            try:
                named = type(exc)(exc.errno, exc.strerror or str(exc), os.fspath(path))
            except Exception:  # (an OSError subclass with another signature)
                raise exc from None
            raise named from exc
        raise
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def write_text_atomic(path, text, encoding="utf-8", newline=None):
    """Write `text` to `path` atomically (see :func:`atomic_path`)."""
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding=encoding, newline=newline) as f:
            f.write(text)


def write_json_atomic(path, obj, **dump_kw):
    """``json.dump(obj, ...)`` to `path` atomically; `dump_kw` go to :func:`json.dump`."""
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8") as f:
            json.dump(obj, f, **dump_kw)


def savefig_atomic(fig, path, **kw):
    """``fig.savefig`` to `path` atomically (format from the extension of `path`)."""
    path = Path(os.fspath(path))
    kw.setdefault("format", path.suffix.lstrip(".") or None)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, **kw)
