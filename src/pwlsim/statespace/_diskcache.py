"""Configurations on disk: a process starts with the configurations earlier ones built.

Building a switch configuration (MNA, projection, eigen-decomposition; see
:meth:`StateSpaceModel._build`) takes ~0.5-2 ms of Python and LAPACK. A model
visits tens (the three-phase inverter: ~90) to thousands (the dual inverter over
a drive cycle: ~5000) of them, and every new process built them all again: about
0.1 s of R1's warm start (87 configurations), 0.4 s of the first 0.2 s of the
dual-inverter drive at 50 kW (350) and 1.3-1.4 s of the first 20 s of its HWFET
(1123). Read from here, they take 0.03, 0.09 and 0.43 s.

A configuration is a pure function of the model (netlist and probes: the
:attr:`StateSpaceModel.fingerprint`) and of the code and numerics that build it.
The file of a model is keyed by both: by the fingerprint and by :func:`code_key`,
a hash of the sources of every module that shapes a configuration
(``pwlsim/statespace``, ``pwlsim/circuit``, ``pwlsim/_simulate.py``, which adds the
kernel's watch lists), pwlsim's version, the numpy version and its BLAS/LAPACK
build, the Python version, and the machine and CPU (model name and flags: the
BLAS picks its kernels by CPU, so another CPU may round an eigen-decomposition
differently). A changed source, library or host starts a new file; a stale one is
never read. The loaded arrays are the arrays that were built, bit for bit
(pickle), so on one host a run gives the same bits with or without the cache: the
configurations are stored as one pickled byte string beside its SHA-256, and a file
whose bytes do not match it (a flipped bit, an edit) is a miss, never a changed run.

Where: ``$PWLSIM_CACHE_DIR/configurations``, by default
``${XDG_CACHE_HOME:-~/.cache}/pwlsim/configurations``; ``PWLSIM_CACHE_DIR`` set to
``off`` (or ``0``, ``none``, the empty string) disables it. The directory is kept
under ``PWLSIM_CACHE_MAX_MB`` (default 1024): after a write, the least recently
used files go first. Processes that share a model merge their configurations
under the directory's lock (``fcntl.flock`` on ``.lock``; where there is none, the
last writer wins).

The cache is an optimisation only: an unreadable, corrupt or foreign file is
ignored (and replaced), a failed write costs one warning per directory and is not
retried for that model, and nothing here raises. The files are pickles: only
files owned by the current user and not writable by others are read.
"""

from __future__ import annotations

import hashlib
import math
import os
import pickle
import platform
import stat
import sys
import tempfile
import warnings

try:  # POSIX
    import fcntl
except ImportError:  # pragma: no cover - Windows: no lock, the last writer wins
    fcntl = None

__all__ = ["cache_dir", "code_key", "model_path", "load", "save", "FORMAT", "SOURCES"]

#: file layout version (part of the key; 3: the configurations' SHA-256)
FORMAT = 3
#: a model's file is not written beyond this size (a guard: the dual inverter's
#: ~5000 drive-cycle configurations take ~50 MB)
MAX_BYTES = 512 * 2**20
_OFF = {"", "0", "off", "none", "false", "no"}
_PKG_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # .../pwlsim
#: sources that shape a configuration (relative to the package root; folders: every .py)
SOURCES = ("statespace", "circuit", "_simulate.py")
_code_key = None
_warned = set()
#: model files whose write failed in this process (not retried: each try pickles all)
_failed = set()
#: (mtime_ns, size) of each model file when this process last read or wrote it
_seen = {}


def cache_dir():
    """The configuration cache's directory, or None when disabled (``PWLSIM_CACHE_DIR``
    off, or no home directory to put it in)."""
    root = os.environ.get("PWLSIM_CACHE_DIR")
    if root is None:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        root = os.path.join(base, "pwlsim")
        if not os.path.isabs(root):  # no home directory: no cache (not one in the working directory)
            return None
    elif root.strip().lower() in _OFF:
        return None
    return os.path.join(root, "configurations")


_WARNED_MAX = set()


def _max_bytes_dir():
    raw = os.environ.get("PWLSIM_CACHE_MAX_MB", "1024")
    try:
        mb = float(raw)
        if not (math.isfinite(mb) and mb >= 0.0):
            raise ValueError(raw)
        return int(mb * 2**20)
    except ValueError:
        if raw not in _WARNED_MAX:  # (the cache never raises: one warning per value)
            _WARNED_MAX.add(raw)
            warnings.warn(f"pwlsim: PWLSIM_CACHE_MAX_MB={raw!r} is not a size in MB (a number >= 0); using 1024",
                          RuntimeWarning, stacklevel=2)
        return 1024 * 2**20


def _source_files(pkg_root=_PKG_ROOT):
    out = []
    for s in SOURCES:
        p = os.path.join(pkg_root, s)
        if os.path.isdir(p):
            out += sorted(os.path.join(p, f) for f in os.listdir(p) if f.endswith(".py"))
        elif os.path.isfile(p):
            out.append(p)
    return out


def _numerics():
    """numpy's BLAS/LAPACK build and the CPU: what an eigen-decomposition's bits depend on."""
    import numpy as np

    parts = [f"numpy {np.__version__}"]
    try:
        deps = np.__config__.CONFIG["Build Dependencies"]
        for k in ("blas", "lapack"):
            d = deps.get(k, {})
            parts.append(f"{k} {d.get('name')} {d.get('version')} {d.get('openblas configuration', '')}")
    except Exception:  # pragma: no cover - another numpy layout: the version alone
        pass
    cpu = platform.processor()
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            seen = set()
            for line in f:
                key = line.split(":", 1)[0].strip()
                if key in ("model name", "flags", "vendor_id", "cpu family", "model") and key not in seen:
                    seen.add(key)
                    cpu += "|" + line.strip()
    except OSError:
        pass
    parts.append(f"{platform.machine()} {cpu}")
    return "; ".join(parts)


def code_key(pkg_root=_PKG_ROOT):
    """Hash of the code, libraries and host that build the configurations (memoised
    per process), or None when the builder's sources are not found (no cache then)."""
    global _code_key
    if _code_key is not None and pkg_root == _PKG_ROOT:
        return _code_key
    from .. import __version__

    files = _source_files(pkg_root)
    if not files:
        return None
    h = hashlib.sha256()
    h.update(f"format {FORMAT}; pwlsim {__version__}; python {sys.version}; {_numerics()}".encode())
    for path in files:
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
    ck = code_key() if d is not None else None
    if ck is None:
        return None
    key = hashlib.sha256(f"{fingerprint}\0{ck}".encode()).hexdigest()
    return os.path.join(d, f"{key[:40]}.pkl")


def _read(path, fingerprint):
    """The configurations in ``path`` if it is a valid file of this model, else None."""
    try:
        with open(path, "rb") as f:
            st = os.fstat(f.fileno())
            if hasattr(os, "getuid") and (st.st_uid != os.getuid() or st.st_mode & (stat.S_IWGRP | stat.S_IWOTH)):
                return None  # not ours, or others could have written it: never unpickled
            blob = pickle.load(f)
        if (not isinstance(blob, dict) or blob.get("format") != FORMAT or blob.get("fingerprint") != fingerprint
                or blob.get("code") != code_key() or not isinstance(blob.get("configs"), bytes)
                or blob.get("sha256") != hashlib.sha256(blob["configs"]).hexdigest()):
            return None
        configs = pickle.loads(blob["configs"])
        if not isinstance(configs, dict):
            return None
        _seen[path] = (st.st_mtime_ns, st.st_size)
        return configs
    except Exception:  # a corrupt or truncated file is a miss (and is replaced at the next save)
        return None


def load(fingerprint):
    """``{mask: ConfigData}`` stored for the model, or ``{}`` (none, disabled, unreadable)."""
    path = model_path(fingerprint)
    if path is None or not os.path.isfile(path):
        return {}
    configs = _read(path, fingerprint)
    if configs is None:
        return {}
    try:
        os.utime(path)  # recently used: kept longest when the directory is pruned
        st = os.stat(path)
        _seen[path] = (st.st_mtime_ns, st.st_size)
    except OSError:
        pass
    return configs


def _prune(d, keep):
    """Delete the least recently used model files until the directory is under its cap."""
    try:
        files = []
        for name in os.listdir(d):
            if name.endswith(".pkl") and not name.startswith("."):
                p = os.path.join(d, name)
                st = os.stat(p)
                files.append((st.st_mtime_ns, st.st_size, p))
        total = sum(s for _, s, _ in files)
        cap = _max_bytes_dir()
        for _, size, p in sorted(files):
            if total <= cap:
                break
            if p == keep:
                continue
            os.remove(p)
            total -= size
    except OSError:
        pass


def save(fingerprint, configs):
    """Write ``{mask: ConfigData}`` as the model's file, merged with what other
    processes wrote there since this one read it (atomically); True if written."""
    path = model_path(fingerprint)
    if path is None or path in _failed:
        return False
    d = os.path.dirname(path)
    tmp = None
    lock = None
    try:
        os.makedirs(d, exist_ok=True)
        if fcntl is not None:
            lock = open(os.path.join(d, ".lock"), "a")  # one per directory: saves are short
            fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            st = os.stat(path)
            if _seen.get(path) != (st.st_mtime_ns, st.st_size):  # written by another process
                theirs = _read(path, fingerprint)
                if theirs:
                    theirs.update(configs)
                    configs = theirs
        except OSError:
            pass
        body = pickle.dumps(dict(configs), protocol=pickle.HIGHEST_PROTOCOL)
        blob = {"format": FORMAT, "fingerprint": fingerprint, "code": code_key(), "configs": body,
                "sha256": hashlib.sha256(body).hexdigest()}
        data = pickle.dumps(blob, protocol=pickle.HIGHEST_PROTOCOL)
        if len(data) > MAX_BYTES:
            _failed.add(path)
            return False
        fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".part", dir=d)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
        tmp = None
        st = os.stat(path)
        _seen[path] = (st.st_mtime_ns, st.st_size)
        _prune(d, keep=path)
        return True
    except Exception as exc:  # never fail a finished run for a cache
        _failed.add(path)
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
        if lock is not None:
            lock.close()  # releases the lock
