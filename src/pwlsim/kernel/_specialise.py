"""The kernel specialised to one circuit's structure: generated code, compiled by numba.

:func:`run_kernel` reads every size (states, inputs, devices, frequency groups, ...)
and every structural table (device kinds and gates, input kinds and groups, the
integral channels, ...) from its array arguments, so one compiled kernel serves
every circuit. The price is paid in every loop: trip counts unknown to the
compiler, a load and a branch for every device's or input's kind.

:func:`specialised_kernel` writes a copy of ``run_kernel`` in which those are
constants -- the sizes as integer literals, the tables as global arrays (numba
freezes a global array into the compiled code) -- and compiles it. The copy is
made from ``run_kernel``'s own syntax tree (:mod:`ast`), not from a second
source: the parameters named in :data:`STRUCT_ARRAYS` and :data:`STRUCT_SCALARS`
are renamed and rebound to the constants at the top of the body, and the size
assignments (:data:`SIZES`) get literal values. Nothing else changes, and no
floating-point operation is reordered (numba does not enable fast-math), so the
results are bit-identical to the general kernel's (``tests/test_kernel_specialise.py``).

Measured on R1 (issue 7, dt = 50 us, integrals off, 0.02 s; ``benchmarks/README.md``):
26.30 M -> 20.92 M instructions in the kernel (callgrind, -20.5 %); R2 -16.9 %, R3
-11.9 %; R1 in process 16.0-16.4 -> 12.4-12.5 ms per 0.1 s simulated; the first 60 s of
the HWFET 11-18 % faster, both drivetrains.

The generated module is keyed by the structure and by the hash of every kernel source
(:func:`pwlsim.kernel._stamp.sources_hash`), and written to
``$PWLSIM_CACHE_DIR/kernels`` (default ``~/.cache/pwlsim/kernels``), where numba caches
its compiled code beside it: the first run of a structure compiles for 25-40 s, later
processes load it in ~0.6 s (session 9: 0.6 s against 38.7 s). With
``PWLSIM_CACHE_DIR=off``, or where that directory (at its real location), its
``__pycache__`` or, when set, ``NUMBA_CACHE_DIR`` (where numba then keeps its index) is
not this user's alone -- owned by another user, or writable by group or others, or below
a directory that is (someone could rename it away and put theirs in its place): the
module and numba's pickled index would be code anyone could plant -- it goes to a
private directory of this process, compiled without numba's cache. (The subdirectory
numba keeps a kernel's index in below ``NUMBA_CACHE_DIR`` is made here, private, and
checked too.) The
module is executed from the text generated in this process, never from the file read back.

The generated kernel checks, at each call, that the arguments it replaces by constants
are those it was compiled for (:func:`_guard`): called with another circuit's arrays it
raises a ``ValueError`` instead of reading out of range.
"""

from __future__ import annotations

import ast
import atexit
import hashlib
import inspect
import os
import shutil
import stat
import sys
import tempfile
import threading
import types
import warnings

import numpy as np

__all__ = ["STRUCT_ARRAYS", "STRUCT_SCALARS", "SIZES", "specialised_kernel", "kernel_dir", "generated_source"]

#: array parameters of run_kernel that describe the circuit's structure (int64, 1-d)
STRUCT_ARRAYS = ("dev_kind", "dev_gate", "in_group", "in_kind", "in_signal", "rec_rows", "int_kind", "int_row",
                 "int_in", "blk_kind")
#: integer parameters that are structure (the device-row offsets) or a fixed setting
STRUCT_SCALARS = ("row_dev_i", "row_dev_v", "fast", "rec_sub")
#: size assignments in run_kernel's body and the structure entries that give them
SIZES = {"n": "n", "m": "in_group", "nd": "dev_kind", "n_out": "n_out", "nb": "blk_kind", "ngrp": "ngrp",
         "ni": "int_kind", "nrec": "rec_rows"}

_LOCK = threading.Lock()
_LOADED = {}  # key -> run_kernel of the generated module
_TMP = []  # this process's directory when the on-disk cache is off
_SRC_HASH = []  # hash of the kernel sources and of this generator, once per process
_WARNED = set()


def kernel_dir():
    """Directory of the generated kernels, or None when ``PWLSIM_CACHE_DIR`` is off."""
    from ..statespace._diskcache import cache_dir

    d = cache_dir()  # .../configurations, or None
    return None if d is None else os.path.join(os.path.dirname(d), "kernels")


def _structure(struct):
    """Validated, canonical copy of a structure: arrays as int64 tuples, ints as int."""
    out = {}
    for k in STRUCT_ARRAYS:
        a = np.asarray(struct[k])
        if a.ndim != 1 or a.dtype.kind not in "iu":
            raise ValueError(f"structure entry {k} must be a 1-d integer array")
        out[k] = tuple(int(v) for v in a)
    for k in STRUCT_SCALARS + ("n", "n_out", "ngrp"):
        out[k] = int(struct[k])
    return out


def _key(s, src_hash):
    h = hashlib.sha256(src_hash.encode())
    h.update(repr(sorted(s.items())).encode())
    return h.hexdigest()[:24]


def _guard_source(s, cache):
    """Source of ``_check_structure``, which stops the generated kernel when it is called
    with another structure.

    The kernel's loops run to the literal sizes over the frozen tables, and numba does
    not check bounds: arrays of another circuit would be read and written out of range.
    So the arguments it replaces are compared with what it froze (every table entry, the
    integer settings, the sizes) -- a few hundred integer comparisons per call, which
    returns after thousands of sub-steps -- and a mismatch raises a ValueError naming the
    argument. A function of its own, called once at the kernel's entry: written into the
    kernel's body, the same checks cost 1.7 % more instructions in its loop (R1,
    callgrind), the compiler treating the whole function differently.
    """
    args = ["x", "c_sn", "omega"] + list(STRUCT_ARRAYS) + [f"_arg_{k}" for k in STRUCT_SCALARS]
    src = [f"@njit(cache={bool(cache)}, _nrt=False)", f"def _check_structure({', '.join(args)}):"]
    for k in STRUCT_SCALARS:
        src += [f"    if _arg_{k} != {s[k]}:",
                f"        raise ValueError('specialised run_kernel: argument {k} differs from the structure compiled')"]
    for k in STRUCT_ARRAYS:
        src += [f"    if {k}.shape[0] != {len(s[k])}:",
                f"        raise ValueError('specialised run_kernel: argument {k} has another length than compiled')",
                f"    for i in range({len(s[k])}):",
                f"        if {k}[i] != _S_{k}[i]:",
                f"            raise ValueError('specialised run_kernel: argument {k} differs from the structure compiled')"]
    checks = [f"x.shape[0] != {s['n']}", f"c_sn.shape[1] != {s['n_out']}", f"omega.shape[0] != {s['ngrp']}"]
    src += [f"    if {' or '.join(checks)}:",
            "        raise ValueError('specialised run_kernel: x, c_sn or omega has the size of another structure')",
            "    return 0"]
    return "\n".join(src), args


def _guard(s):
    """The kernel's first statement: the call of ``_check_structure`` (:func:`_guard_source`)."""
    _, args = _guard_source(s, False)
    return ast.parse(f"_check_structure({', '.join(args)})").body


def generated_source(s, cache):
    """Source of the module holding run_kernel specialised to structure ``s``."""
    from . import _kernel

    src = inspect.getsource(_kernel.run_kernel.py_func)
    fn = ast.parse(src).body[0]
    assert isinstance(fn, ast.FunctionDef) and fn.name == "run_kernel"
    renamed = set(STRUCT_ARRAYS) | set(STRUCT_SCALARS)
    for a in fn.args.args:
        if a.arg in STRUCT_SCALARS:
            a.arg = f"_arg_{a.arg}"  # the argument is passed and ignored
    sizes = {"n": s["n"], "n_out": s["n_out"], "ngrp": s["ngrp"]}
    for name, entry in SIZES.items():
        if entry in STRUCT_ARRAYS:
            sizes[name] = len(s[entry])
    done = set()
    for node in fn.body:
        if (isinstance(node, ast.Assign) and len(node.targets) == 1 and isinstance(node.targets[0], ast.Name)
                and node.targets[0].id in SIZES and node.targets[0].id not in done):
            node.value = ast.Constant(sizes[node.targets[0].id])
            done.add(node.targets[0].id)
    if done != set(SIZES):
        raise RuntimeError(f"run_kernel: size assignments {sorted(set(SIZES) - done)} not found (the generator "
                           "and the kernel disagree)")
    # every read of a structure parameter becomes the constant itself (a global array,
    # an integer literal): a local alias of the global array measured 5 % more
    # instructions than the direct reads on R1
    consts = {k: f"_S_{k}" for k in STRUCT_ARRAYS}

    class _Subst(ast.NodeTransformer):
        def visit_Call(self, node):
            # arguments of calls keep the arrays passed in (helpers compiled once)
            node.func = self.visit(node.func)
            node.args = [a if isinstance(a, ast.Name) and a.id in consts else self.visit(a) for a in node.args]
            node.keywords = [self.visit(k) for k in node.keywords]
            return node

        def visit_Name(self, node):
            if node.id in consts and isinstance(node.ctx, ast.Load):
                return ast.copy_location(ast.Name(consts[node.id], ast.Load()), node)
            if node.id in STRUCT_SCALARS and isinstance(node.ctx, ast.Load):
                return ast.copy_location(ast.Constant(s[node.id]), node)
            if node.id in renamed and not isinstance(node.ctx, ast.Load):
                raise RuntimeError(f"run_kernel assigns to its parameter {node.id}: cannot specialise it")
            return node

    fn.body = _guard(s) + [_Subst().visit(node) for node in fn.body]
    for dec in fn.decorator_list:
        if isinstance(dec, ast.Call):
            for kw in dec.keywords:
                if kw.arg == "cache":
                    kw.value = ast.Constant(bool(cache))
    ast.fix_missing_locations(fn)
    lines = [
        '"""run_kernel specialised to one circuit structure (generated by pwlsim.kernel._specialise)."""',
        "import numpy as np",
        "from numba import njit",
        "import pwlsim.kernel._kernel as _K",
        "",
        "globals().update({k: v for k, v in vars(_K).items() if not k.startswith('__') and k != 'run_kernel'})",
        "",
    ]
    for k in STRUCT_ARRAYS:
        lines.append(f"_S_{k} = np.array({list(s[k])!r}, dtype=np.int64)")
    lines += ["", "", _guard_source(s, cache)[0], "", "", ast.unparse(fn), ""]
    return "\n".join(lines)


def _private(path, missing_ok=False):
    """Is ``path`` a directory of this user that no one else may write?"""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return missing_ok
    except OSError:
        return False
    if not stat.S_ISDIR(st.st_mode):
        return False
    if hasattr(os, "getuid") and (st.st_uid != os.getuid() or st.st_mode & (stat.S_IWGRP | stat.S_IWOTH)):
        return False
    return True


def _ancestors_safe(path):
    """Can no one but this user or root replace ``path`` by renaming a directory above it?

    ``path`` is taken at its real location (the caller uses that resolved path, so no
    symbolic link is followed later): every directory above it must be owned by this
    user or root and not writable by group or others, unless it is sticky (as ``/tmp``:
    others cannot rename what is ours there).
    """
    if not hasattr(os, "getuid"):
        return True
    uid = os.getuid()
    p = os.path.dirname(os.path.realpath(path))
    while True:
        try:
            st = os.lstat(p)
        except OSError:
            return False
        if stat.S_ISLNK(st.st_mode) or st.st_uid not in (uid, 0):
            return False  # (a link here appeared after realpath resolved them all)
        if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH) and not st.st_mode & stat.S_ISVTX:
            return False
        parent = os.path.dirname(p)
        if parent == p:
            return True
        p = parent


def _numba_cache_safe(py_file):
    """With ``NUMBA_CACHE_DIR`` set, numba keeps the pickled index of ``py_file``'s kernel
    in a subdirectory there instead of in ``__pycache__`` beside the module: are that
    directory and the subdirectory this user's alone?

    The subdirectory (numba's own name for it) is made here, mode 0o700, before numba
    would make it with the process's umask.
    """
    from numba.core import caching, config

    given = config.CACHE_DIR
    if not given:
        return True
    root = os.path.realpath(given)
    os.makedirs(root, mode=0o700, exist_ok=True)
    if not (_private(root) and _ancestors_safe(os.path.join(root, "x"))):
        return False
    # numba opens the path as given, not resolved: a symbolic link on it must lie in a
    # directory no one else can write (or it could be repointed after this check)
    p = os.path.abspath(given)
    while os.path.dirname(p) != p:
        if os.path.islink(p) and not _ancestors_safe(os.path.join(os.path.realpath(os.path.dirname(p)), "x")):
            return False
        p = os.path.dirname(p)
    sub = os.path.join(root, caching._CacheLocator.get_suitable_cache_subpath(py_file))
    try:
        os.mkdir(sub, 0o700)
    except FileExistsError:
        pass
    return _private(sub)


def _write_once(d, name, text):
    """Path of ``d/name`` holding ``text``: kept if it does (numba's cache checks the
    file's time stamp), else written whole or not at all (a concurrent writer writes
    the same text)."""
    path = os.path.join(d, name)
    try:
        with open(path, encoding="utf-8") as f:
            if f.read() == text:
                return path
    except (OSError, ValueError):
        pass
    fd, tmp = tempfile.mkstemp(dir=d, prefix=".k_", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path


def _warn_once(msg):
    if msg not in _WARNED:
        _WARNED.add(msg)
        warnings.warn(msg, RuntimeWarning, stacklevel=4)


def _tmp_dir():
    if not _TMP:
        d = tempfile.mkdtemp(prefix="pwlsim-kernels-")
        _TMP.append(d)
        atexit.register(shutil.rmtree, d, True)
    return _TMP[0]


def specialised_kernel(struct):
    """run_kernel compiled for one structure (see the module docstring).

    Parameters
    ----------
    struct : dict
        The arrays named in :data:`STRUCT_ARRAYS` and the integers named in
        :data:`STRUCT_SCALARS`, plus ``n`` (states), ``n_out`` (output rows) and
        ``ngrp`` (frequency groups): exactly the values the call will pass.

    Returns
    -------
    callable
        A function with run_kernel's signature. Its first call compiles it (or
        loads numba's cache of it).
    """
    from ._stamp import kernel_sources_memo, sources_hash

    s = _structure(struct)
    if not _SRC_HASH:
        # the kernel's sources (callees included) and this generator's own (which numba's
        # stamp does not cover: it has no numba function)
        _SRC_HASH.append(sources_hash(sorted(set(kernel_sources_memo()) | {os.path.abspath(__file__)})))
    src_hash = _SRC_HASH[0]
    key = _key(s, src_hash)
    with _LOCK:
        fn = _LOADED.get(key)
        if fn is not None:
            return fn
        path, text = None, None
        d = kernel_dir()
        if d is not None:
            d = os.path.realpath(d)  # checked and used at its real location (no link followed later)
            try:
                os.makedirs(d, mode=0o700, exist_ok=True)
                os.makedirs(os.path.join(d, "__pycache__"), mode=0o700, exist_ok=True)  # (numba's: umask-free)
                # code (and numba's pickled index beside it) is only run from a directory
                # no one else can write, as the configuration cache never unpickles such files
                if (_private(d) and _private(os.path.join(d, "__pycache__")) and _ancestors_safe(d)
                        and _numba_cache_safe(os.path.join(d, f"k_{key}.py"))):
                    text = generated_source(s, cache=True)
                    path = _write_once(d, f"k_{key}.py", text)
                else:
                    _warn_once(f"pwlsim: {d} (its __pycache__, a directory above it, or NUMBA_CACHE_DIR) is not "
                               "this user's alone; "
                               "specialised kernels are "
                               "compiled in a private directory, without numba's cache")
            except OSError as exc:
                _warn_once(f"pwlsim: specialised kernel not cached in {d} ({exc}); compiled in a private directory")
                path = None
        if path is None:
            text = generated_source(s, cache=False)
            path = _write_once(_tmp_dir(), f"k_{key}.py", text)
        # the module runs the text generated here (not the file read back): what is on
        # disk only names the source for numba's cache
        name = f"pwlsim_kernel_{key}"
        mod = types.ModuleType(name)
        mod.__file__ = path
        sys.modules[name] = mod
        try:
            exec(compile(text, path, "exec"), mod.__dict__)
        except BaseException:
            sys.modules.pop(name, None)
            raise
        fn = mod.run_kernel
        _LOADED[key] = fn
        return fn
