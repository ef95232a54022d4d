"""Configurations on disk: a process starts with the configurations earlier ones built.

Building a switch configuration (MNA, projection, eigen-decomposition; see
:meth:`StateSpaceModel._build`) takes ~0.5-2 ms of Python and LAPACK. A model
visits tens (the three-phase inverter: ~90) to thousands (the dual inverter over
a drive cycle: ~5000) of them, and every new process built them all again: about
0.1-0.2 s of R1's warm start, 0.6 s of the first 0.2 s of the dual-inverter drive
and ~10 s of a dual-inverter drive cycle.

A configuration is a pure function of the model (netlist and probes: the
:attr:`StateSpaceModel.fingerprint`) and of the code that builds it. The file of a
model is keyed by both: by the fingerprint and by :func:`code_key`, a hash of the
sources of every module that shapes a configuration (``pwlsim/statespace``,
``pwlsim/circuit``, ``pwlsim/_simulate.py``, which adds the kernel's watch lists)
and of the numpy, Python and machine it was built with. A changed source, numpy or
interpreter starts a new file; a stale one is never read. The loaded arrays are the
arrays that were built, bit for bit (pickle), so a run gives the same bits with or
without the cache.

Where: ``$PWLSIM_CACHE_DIR/configurations``, by default
``${XDG_CACHE_HOME:-~/.cache}/pwlsim/configurations``; ``PWLSIM_CACHE_DIR`` set to
``off`` (or ``0``, ``none``, the empty string) disables it. The cache is an
optimisation only: an unreadable, corrupt or foreign file is ignored (and
replaced), an unwritable directory costs one warning, and nothing here raises.
The files are pickles read back by the same user who wrote them, as numba's own
cache is.
"""

from __future__ import annotations

import hashlib
import os
import pickle
import platform
import sys
import tempfile
import warnings

__all__ = ["cache_dir", "code_key", "model_path", "load", "save", "FORMAT"]

#: file layout version (part of the key)
FORMAT = 1
#: a model's file is not written beyond this size (a guard, not a limit reached in
#: practice: the dual inverter's ~5000 drive-cycle configurations take ~50 MB)
MAX_BYTES = 512 * 2**20
_OFF = {"", "0", "off", "none", "false", "no"}
_PKG_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # .../pwlsim
#: sources that shape a configuration (relative to the package root; folders: every .py)
SOURCES = ("statespace", "circuit", "_simulate.py")
_code_key = None
_warned = set()


def cache_dir():
    """The configuration cache's directory, or None when ``PWLSIM_CACHE_DIR`` disables it."""
    root = os.environ.get("PWLSIM_CACHE_DIR")
    if root is None:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        root = os.path.join(base, "pwlsim")
    elif root.strip().lower() in _OFF:
        return None
    return os.path.join(root, "configurations")


def _source_files(pkg_root=_PKG_ROOT):
    out = []
    for s in SOURCES:
        p = os.path.join(pkg_root, s)
        if os.path.isdir(p):
            out += sorted(os.path.join(p, f) for f in os.listdir(p) if f.endswith(".py"))
        elif os.path.isfile(p):
            out.append(p)
    return out


def code_key(pkg_root=_PKG_ROOT):
    """Hash of the code and platform that built the configurations (memoised per process)."""
    global _code_key
    if _code_key is not None and pkg_root == _PKG_ROOT:
        return _code_key
    import numpy as np

    h = hashlib.sha256()
    h.update(f"format {FORMAT}; numpy {np.__version__}; python {sys.version}; {platform.machine()}".encode())
    for path in _source_files(pkg_root):
        h.update(b"\0" + os.path.relpath(path, pkg_root).encode() + b"\0")
        with open(path, "rb") as f:
            h.update(f.read())
    key = h.hexdigest()
    if pkg_root == _PKG_ROOT:
        _code_key = key
    return key


def model_path(fingerprint):
    """The cache file of the model with this fingerprint, or None (cache disabled)."""
    d = cache_dir()
    if d is None:
        return None
    key = hashlib.sha256(f"{fingerprint}\0{code_key()}".encode()).hexdigest()
    return os.path.join(d, f"{key[:40]}.pkl")


def load(fingerprint):
    """``{mask: ConfigData}`` stored for the model, or ``{}`` (none, disabled, unreadable)."""
    path = model_path(fingerprint)
    if path is None or not os.path.isfile(path):
        return {}
    try:
        with open(path, "rb") as f:
            blob = pickle.load(f)
        if (not isinstance(blob, dict) or blob.get("format") != FORMAT or blob.get("fingerprint") != fingerprint
                or blob.get("code") != code_key()):
            return {}
        configs = blob["configs"]
        if not isinstance(configs, dict):
            return {}
        return configs
    except Exception:  # a corrupt or truncated file is a miss (and is replaced at the next save)
        return {}


def save(fingerprint, configs):
    """Write ``{mask: ConfigData}`` as the model's file (atomically); True if written."""
    path = model_path(fingerprint)
    if path is None:
        return False
    d = os.path.dirname(path)
    tmp = None
    try:
        os.makedirs(d, exist_ok=True)
        blob = {"format": FORMAT, "fingerprint": fingerprint, "code": code_key(), "configs": dict(configs)}
        data = pickle.dumps(blob, protocol=pickle.HIGHEST_PROTOCOL)
        if len(data) > MAX_BYTES:
            return False
        fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".pkl", dir=d)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
        tmp = None
        return True
    except OSError as exc:
        if d not in _warned:
            _warned.add(d)
            warnings.warn(f"pwlsim: configuration cache not written to {d} ({exc}); set PWLSIM_CACHE_DIR "
                          "to a writable directory, or to 'off'", RuntimeWarning, stacklevel=3)
        return False
    finally:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass
