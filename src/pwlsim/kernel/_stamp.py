"""Invalidate numba's on-disk cache of the kernel when any kernel source changes.

numba's ``cache=True`` checks only the source file of the cached function
itself: ``run_kernel`` (in ``_kernel.py``) compiled against an older
``_propagate.py`` or ``_blocks.py`` is loaded from the cache unchanged -- the
kernel silently runs stale callees. This module closes that hole.

At import of :mod:`pwlsim.kernel`, :func:`refresh_numba_cache` hashes the
sources of the kernel's numba modules together (:func:`kernel_sources`: every
module of ``pwlsim/kernel`` and the pwlsim modules they import, transitively,
that use numba), and compares the hash with the stamp file
``pwlsim_kernel_sources.sha256`` stored in each numba cache directory of those
modules (in-tree ``__pycache__``, ``$NUMBA_CACHE_DIR/...``, the user-wide
cache). On a mismatch (or a cache directory without a stamp) the ``*.nbi`` /
``*.nbc`` files of *all* the group's modules in that directory are deleted
before numba can load them, and the new stamp is written. Nothing else in the
cache directories is touched.
"""

from __future__ import annotations

import ast
import hashlib
import json
import os
import re

__all__ = ["STAMP_NAME", "kernel_sources", "kernel_sources_memo", "sources_hash", "cache_dirs", "refresh_numba_cache"]

STAMP_NAME = "pwlsim_kernel_sources.sha256"
MEMO_NAME = "pwlsim_kernel_sources.json"
_PKG_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # .../pwlsim
_PKG_NAME = "pwlsim"
#: a module "uses numba" when it decorates a function with one of numba's compilers
_NUMBA_DECORATOR = re.compile(r"^\s*@(?:numba\.)?(?:njit|jit|cfunc|vectorize|guvectorize)\b", re.M)


def _module_file(pkg_root, parts):
    """File of the module ``parts`` (relative to the package root), or None."""
    base = os.path.join(pkg_root, *parts)
    for cand in (base + ".py", os.path.join(base, "__init__.py")):
        if os.path.isfile(cand):
            return cand
    return None


def _imports(path, pkg_root, pkg_name):
    """Files of the package's modules imported by the module at ``path``."""
    try:
        with open(path, encoding="utf-8") as f:
            tree = ast.parse(f.read(), path)
    except (OSError, SyntaxError, ValueError):
        return []
    here = os.path.relpath(os.path.dirname(path), pkg_root)
    here_parts = [] if here == "." else here.split(os.sep)
    out = []
    for node in ast.walk(tree):
        mods = []
        if isinstance(node, ast.ImportFrom):
            if node.level:
                up = here_parts[: len(here_parts) - (node.level - 1)] if node.level > 1 else list(here_parts)
                if node.level - 1 > len(here_parts):
                    continue
                base = up + (node.module.split(".") if node.module else [])
            elif node.module and (node.module == pkg_name or node.module.startswith(pkg_name + ".")):
                base = node.module.split(".")[1:]
            else:
                continue
            mods.append(base)
            mods += [base + [a.name] for a in node.names]  # "from . import x" names modules
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith(pkg_name + "."):
                    mods.append(a.name.split(".")[1:])
        for parts in mods:
            f = _module_file(pkg_root, parts) if parts else None
            if f is not None:
                out.append(f)
    return out


def kernel_sources(pkg_root=_PKG_ROOT, start="kernel", pkg_name=_PKG_NAME):
    """Sorted source files of the kernel's numba modules.

    Every module in ``pkg_root/start`` except ``__init__.py``, plus the package's
    modules they import (transitively); of those, the files that use numba.
    """
    d = os.path.join(pkg_root, start)
    todo = sorted(os.path.join(d, f) for f in os.listdir(d) if f.endswith(".py") and f != "__init__.py")
    seen = set()
    while todo:
        p = os.path.abspath(todo.pop())
        if p in seen:
            continue
        seen.add(p)
        todo += [q for q in _imports(p, pkg_root, pkg_name) if os.path.abspath(q) not in seen]
    out = []
    for p in sorted(seen):
        try:
            with open(p, encoding="utf-8") as f:
                if _NUMBA_DECORATOR.search(f.read()):
                    out.append(p)
        except OSError:
            pass
    return out


def _tree_signature(pkg_root):
    """SHA-256 of (relative name, mtime_ns, size) of every ``.py`` file under pkg_root."""
    rows = []
    for d, dirs, files in os.walk(pkg_root):
        dirs[:] = sorted(x for x in dirs if x != "__pycache__")
        for fn in files:
            if fn.endswith(".py"):
                p = os.path.join(d, fn)
                st = os.stat(p)
                rows.append(f"{os.path.relpath(p, pkg_root)}\0{st.st_mtime_ns}\0{st.st_size}")
    return hashlib.sha256("\n".join(sorted(rows)).encode()).hexdigest()


def kernel_sources_memo(pkg_root=_PKG_ROOT, start="kernel", pkg_name=_PKG_NAME, memo_name=MEMO_NAME):
    """:func:`kernel_sources`, remembered across processes while no source file changes.

    Walking the import graph parses every reachable module (~0.1 s, most of
    ``import pwlsim``'s own time). The list is stored beside the in-tree cache
    (``<start>/__pycache__/<memo_name>``) with a signature of every ``.py`` file's
    name, modification time and size under pkg_root, and reused while the
    signature matches (an os.walk and a stat per file). Any edit, added or removed
    module changes the signature and the graph is walked again. The memo only
    replaces the walk: :func:`refresh_numba_cache` still hashes the contents. Where
    the tree is read-only the walk runs every time, as before.
    """
    try:
        sig = _tree_signature(pkg_root)
    except OSError:
        return kernel_sources(pkg_root, start, pkg_name)
    memo = os.path.join(pkg_root, start, "__pycache__", memo_name)
    try:
        with open(memo, encoding="utf-8") as f:
            data = json.load(f)
        if data.get("signature") == sig and data.get("start") == start and data.get("pkg_name") == pkg_name:
            out = [os.path.join(pkg_root, *r.split("/")) for r in data["sources"]]
            if all(os.path.isfile(p) for p in out):
                return out
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        pass
    out = kernel_sources(pkg_root, start, pkg_name)
    try:
        os.makedirs(os.path.dirname(memo), exist_ok=True)
        rel = [os.path.relpath(p, pkg_root).replace(os.sep, "/") for p in out]
        _write_atomic(memo, json.dumps({"signature": sig, "start": start, "pkg_name": pkg_name, "sources": rel}))
    except OSError:
        pass
    return out


def sources_hash(paths, pkg_root=_PKG_ROOT):
    """SHA-256 over the (relative name, content) of every file, in sorted order."""
    h = hashlib.sha256()
    for p in sorted(paths):
        h.update(os.path.relpath(p, pkg_root).replace(os.sep, "/").encode())
        h.update(b"\0")
        with open(p, "rb") as f:
            h.update(f.read())
        h.update(b"\0")
    return h.hexdigest()


def cache_dirs(path):
    """Directories where numba may cache the functions of the module at ``path``.

    The same candidates as numba's locators (``numba.core.caching``): the user
    provided ``NUMBA_CACHE_DIR``, the in-tree ``__pycache__``, the user-wide cache.
    """
    dirs = [os.path.join(os.path.dirname(os.path.abspath(path)), "__pycache__")]
    try:
        from numba.core import config
        from numba.core.caching import _CacheLocator

        sub = _CacheLocator.get_suitable_cache_subpath(path)
        if config.CACHE_DIR:
            dirs.insert(0, os.path.join(config.CACHE_DIR, sub))
        try:
            from numba.misc.appdirs import AppDirs

            dirs.append(os.path.join(AppDirs(appname="numba", appauthor=False).user_cache_dir, sub))
        except Exception:  # pragma: no cover - appdirs moved
            pass
    except Exception:  # pragma: no cover - numba internals moved: in-tree only
        pass
    return dirs


def _write_atomic(path, text):
    tmp = f"{path}.{os.getpid()}.tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(text)
    os.replace(tmp, path)


def refresh_numba_cache(paths, pkg_root=_PKG_ROOT, stamp_name=STAMP_NAME):
    """Delete numba cache files of ``paths`` that may be stale; returns the files deleted.

    For each cache directory of the modules in ``paths`` (see :func:`cache_dirs`)
    whose stamp differs from the modules' joint hash (or is missing), the
    ``<module>.*.nbi`` and ``<module>.*.nbc`` files of those modules are deleted
    and the stamp rewritten. A directory that does not exist holds no stale
    cache; it is created with a stamp when possible. Errors of the file
    system (read-only trees, races with another process) are ignored: at worst the
    cache is recompiled.
    """
    digest = sources_hash(paths, pkg_root)
    by_dir = {}
    for p in paths:
        mod = os.path.splitext(os.path.basename(p))[0]
        for k, d in enumerate(cache_dirs(p)):
            by_dir.setdefault(d, [set(), False])
            by_dir[d][0].add(mod)
            if d.endswith(os.sep + "__pycache__") and os.path.dirname(d) == os.path.dirname(os.path.abspath(p)):
                by_dir[d][1] = True  # in-tree
    deleted = []
    for d, (mods, in_tree) in by_dir.items():
        stamp = os.path.join(d, stamp_name)
        if not os.path.isdir(d):
            # No directory, no stale cache: stamp it now, or numba would create it,
            # fill it, and the next process would find a cache without a stamp and
            # delete it (a recompile in every second process).
            try:
                os.makedirs(d, exist_ok=True)
                _write_atomic(stamp, digest + "\n")
            except OSError:
                pass
            continue
        try:
            with open(stamp, encoding="utf-8") as f:
                if f.read().strip() == digest:
                    continue
        except OSError:
            pass
        try:
            names = os.listdir(d)
        except OSError:
            continue
        for fn in names:
            if not (fn.endswith(".nbi") or fn.endswith(".nbc")):
                continue
            if fn.split(".", 1)[0] in mods:
                try:
                    os.remove(os.path.join(d, fn))
                    deleted.append(os.path.join(d, fn))
                except OSError:
                    pass
        try:
            _write_atomic(stamp, digest + "\n")
        except OSError:
            pass
    return deleted
