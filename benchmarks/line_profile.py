#!/usr/bin/env python
"""Where the kernel's instructions go, by source line: callgrind on a debug-info build.

    python benchmarks/line_profile.py [--case R1|R2|R3] [--t-end T] [--dt DT] [--integrals]
        [--specialise] [--top 40] [--keep DIR] [--json OUT.json]
    python benchmarks/line_profile.py --analyse DIR [--src CHECKOUT/src] [--top 40] [--json OUT.json]

:mod:`instructions` counts the kernel as one number: numba's code is generated at run
time, so valgrind sees neither its symbols nor its lines. This script recovers them.

1. A private numba cache is filled by a process with ``NUMBA_DEBUGINFO=1`` (line tables
   in the object code). Two of the side effects numba ties to debug info are switched
   off in that process, since they change the code: bounds checking, and the extended
   variable lifetimes (``dbg_extend_lifetimes``). The first compilation takes about three
   minutes and 1.1 GB. Both builds are compiled for the CPU valgrind presents (it has no
   AVX-512; ``NUMBA_CPU_NAME``/``NUMBA_CPU_FEATURES`` set to it), so that numba's cache is
   valid inside valgrind, where compiling would take hours.
2. Under ``valgrind --tool=callgrind --dump-instr=yes`` a second process loads the
   kernel from that cache, keeps a copy of the object code numba hands to LLVM's
   linker, and records where run_kernel's code was placed. Collection is switched on
   only around one ``simulate()``, after a warm-up run, as in :mod:`instructions`.
3. Each instruction address the kernel executed is mapped to its offset in the
   object's ``.ltext`` section and, through the DWARF line table (``addr2line -i``), to
   its source line and the kernel line it is inlined into. The instructions of calls
   that leave numba's code (libm's ``exp``, ``sincos``) are charged to the line that
   makes the call, and so are those of the small functions the debug build leaves out
   of line (``cmul``, ``phi1_horner``, ...) where the production build inlines them.

Prints the kernel's instructions by function, by section of ``run_kernel`` (found by the
text of its comments: :data:`PARTS`) and by line (the top ``--top``), and, for comparison,
the total of the same run with the production build (no debug info): the difference is
what debug info changes in the code. ``--specialise`` profiles the kernel specialised to
the circuit's structure (:mod:`pwlsim.kernel._specialise`): its lines, in the generated
module, are mapped back to run_kernel's by pairing the two functions' statements. A copy
of the profiled sources is kept with the dumps (``--keep DIR``; ``--analyse DIR`` prints
the report again). Needs valgrind with its headers, binutils' ``addr2line`` and
``objdump``, and a C compiler.
"""

from __future__ import annotations

import argparse
import bisect
import collections
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
KERNEL = os.path.join("pwlsim", "kernel", "_kernel.py")

_C = r"""
#include <valgrind/callgrind.h>
void cg_start(void) { CALLGRIND_ZERO_STATS; CALLGRIND_START_INSTRUMENTATION; }
void cg_stop(void) { CALLGRIND_STOP_INSTRUMENTATION; CALLGRIND_DUMP_STATS_AT("measured"); }
"""

# run in the child: numba's debug-info side effects off, and a copy of the cached object
_HOOKS = r"""
import numba.core.cpu as _cpu
import numba.core.codegen as _cg
_fin = _cpu.CPUTargetOptions.finalize
def _finalize(self, flags, options):
    if {debug!r}:
        flags.dbg_extend_lifetimes = False
        flags.boundscheck = False
    _fin(self, flags, options)
_cpu.CPUTargetOptions.finalize = _finalize
_set = _cg.CPUCodeLibrary._set_compiled_object
def _set_compiled_object(self, value):
    self._pwl_object = value
    _set(self, value)
_cg.CPUCodeLibrary._set_compiled_object = _set_compiled_object
"""

_RUN = r"""
import ctypes, json, sys
sys.path.insert(0, {here!r})
{hooks}
import _worker as W
T, dt, integ, case, spec = {t_end!r}, {dt!r}, {integ!r}, {case!r}, {spec!r}
if case in ("R2", "R3"):
    from pwlsim import simulate
    from pwlsim.scenario import load_scenario
    from pwlsim.studies import build_conventional, build_dual_inverter
    s = (build_conventional if case == "R2" else build_dual_inverter)(load_scenario())
    run = lambda t: simulate(s.circuit, t_end=t, dt=dt, controls=s.controls, probes=[s.v_phase_probe],
                             settings={{"specialise": spec}})
else:
    run = lambda t: W._simulate("R1", t, dt, integrals=integ, specialise=spec)
run({warm!r})  # compile or load the kernel, build the configurations
if sys.argv[1] == "compile":
    sys.exit(0)
lib = ctypes.CDLL(sys.argv[2])
lib.cg_start()
run(T)
lib.cg_stop()
if spec:
    from pwlsim.kernel import _specialise
    (run_kernel,) = _specialise._LOADED.values()
    generated = run_kernel.py_func.__code__.co_filename
else:
    from pwlsim.kernel._kernel import run_kernel
    generated = None
(ov,) = run_kernel.overloads.values()
L = ov.library
obj = getattr(L, "_pwl_object", None)
if obj is None:
    sys.exit("line_profile: the kernel was not loaded from the cache")
with open(sys.argv[3], "wb") as f:
    f.write(obj)
with open(sys.argv[3] + ".json", "w") as f:
    import os, pwlsim
    json.dump({{"symbol": ov.fndesc.llvm_func_name, "address": L.get_pointer_to_function(ov.fndesc.llvm_func_name),
               "src": os.path.dirname(os.path.dirname(os.path.abspath(pwlsim.__file__))),
               "generated": generated}}, f)
"""


_CPU = ("import llvmlite.binding as ll; ll.initialize_native_target(); "
        "print(ll.get_host_cpu_name(), ll.get_host_cpu_features().flatten())")


def parse_callgrind(path):
    """Self instructions per address, and calls (site, target, inclusive instructions).

    For a dump written with ``--dump-instr=yes --compress-pos=no --compress-strings=no``:
    every cost line starts with the absolute instruction address (then the line, 0 for
    code without debug info that valgrind can read), then the Ir count.
    """
    self_ir = collections.Counter()
    calls = []
    target = None
    fn = None
    incl = collections.Counter()
    with open(path) as f:
        for line in f:
            c = line[0]
            if c == "0":
                parts = line.split()
                addr = int(parts[0], 16)
                ir = int(parts[2]) if len(parts) > 2 else 0
                if target is not None:
                    calls.append((addr, target, ir))
                    incl[fn] += ir
                    target = None
                else:
                    self_ir[addr] += ir
                    incl[fn] += ir
            elif line.startswith("calls="):
                target = int(line.split()[1], 16)
            elif line.startswith("fn="):
                fn = line[3:].strip()
    return self_ir, calls, incl


def symbols(obj):
    """(offset, size, name) of the functions in the object's .ltext/.text, sorted."""
    out = subprocess.run(["objdump", "-t", obj], check=True, capture_output=True, text=True).stdout
    syms = []
    for ln in out.splitlines():
        p = ln.split()
        if len(p) >= 6 and p[2] == "F" and p[3] in (".ltext", ".text"):
            syms.append((int(p[0], 16), int(p[4], 16), p[5]))
    return sorted(syms)


def demangle_short(name):
    """'_ZN6pwlsim6kernel7_kernel10run_kernelB2v1...' -> 'pwlsim.kernel._kernel.run_kernel'."""
    wrap = ""
    if name.startswith("cfunc."):
        wrap, name = "cfunc ", name[6:]
    m = re.match(r"_ZN((?:\d+[A-Za-z_][A-Za-z0-9_]*?)+)B", name)
    if not m:
        return wrap + name[:60]
    s, parts = m.group(1), []
    while s and s[0].isdigit():
        k = re.match(r"(\d+)", s)
        n = int(k.group(1))
        parts.append(s[len(k.group(1)):len(k.group(1)) + n])
        s = s[len(k.group(1)) + n:]
    return wrap + ".".join(parts).replace("_3clocals_3e", "<locals>")


def lines_of(obj, offsets):
    """Inline chain (innermost first) of 'file:line' for each .ltext offset."""
    inp = "\n".join(hex(o) for o in offsets) + "\n"
    out = subprocess.run(["addr2line", "-a", "-i", "-j", ".ltext", "-e", obj], input=inp, check=True,
                         capture_output=True, text=True).stdout
    chains, cur = {}, None
    for ln in out.splitlines():
        if ln.startswith("0x"):
            cur = int(ln, 16)
            chains[cur] = []
        elif cur is not None:
            chains[cur].append(ln.split(" (discriminator")[0].strip())
    return chains


#: (first source text of a part of run_kernel, its name): each part runs to the next
#: one found; located by text, so the kernel's line numbers may move
PARTS = (
    ("def run_kernel(", "set-up and loop control"),
    ("# input phasors", "input phasors at the present instant"),
    ("# ------------------------------------------------ pending consistency iteration", "consistency iteration"),
    ("# record events: devices whose state changed", "consistency: event records, lookups"),
    ("# ------------------------------------------------ record at grid points", "record at grid points"),
    ("# ------------------------------------------------ discrete events due now", "discrete events (controllers)"),
    ("# apply due edges in time order", "discrete events: gate edges"),
    ("# ------------------------------------------------ propagate to the next instant", "propagate: set-up"),
    ("# full fixed step: precomputed", "propagate: full fixed step"),
    ("# general sub-step of length tau", "propagate: general sub-step, W U"),
    ("# the eigen-coefficients, only where", "propagate: general sub-step, exponentials"),
    ("for half in range(2):", "propagate: general sub-step, two half-steps"),
    ("# crossing detection: the devices", "crossing detection"),
    ("# root finding of f(s) on [lo, hi]", "crossing: root finding"),
    ("# cutsets of current sources only", "crossing: current-source cutsets"),
    ("# Simpson integrals over", "integrals"),
    ("if not np.isfinite(x1[j]):", "advance the state and time"),
)


def sections(src):
    """(first line, name) of the parts of run_kernel (:data:`PARTS`), and the line
    ranges of the other functions of the kernel's module (their inlined copies)."""
    import ast

    with open(src) as f:
        text = f.read()
    lines = text.splitlines()
    parts, start = [], 0
    for marker, name in PARTS:
        for i in range(start, len(lines)):
            if lines[i].strip().startswith(marker):
                parts.append((i + 1, name))
                start = i + 1
                break
        else:
            raise SystemExit(f"line_profile.py: {marker!r} not found in {src}")
    funcs = [(node.lineno, node.end_lineno, node.name) for node in ast.parse(text).body
             if isinstance(node, ast.FunctionDef)]
    return parts, funcs


def generated_line_map(generated, kernel_src):
    """{line of the generated module: line of _kernel.py} for the specialised kernel.

    The generator (:mod:`pwlsim.kernel._specialise`) rewrites expressions of run_kernel's
    syntax tree and puts its guard statements first, but adds or removes no other
    statement: the statements of the two functions, in the order of ``ast.walk``, pair up.
    """
    import ast

    with open(generated) as f:
        gen = next(n for n in ast.parse(f.read()).body if isinstance(n, ast.FunctionDef) and n.name == "run_kernel")
    with open(kernel_src) as f:
        orig = next(n for n in ast.parse(f.read()).body if isinstance(n, ast.FunctionDef) and n.name == "run_kernel")
    g_st = [n for n in ast.walk(gen) if isinstance(n, ast.stmt)]
    o_st = [n for n in ast.walk(orig) if isinstance(n, ast.stmt)]
    extra = len(gen.body) - len(orig.body)  # the guard
    guard = set(map(id, gen.body[:extra]))
    g_st = [n for n in g_st if id(n) not in guard]
    if len(g_st) != len(o_st) or any(type(a) is not type(b) for a, b in zip(g_st, o_st)):
        raise SystemExit("line_profile.py: the generated kernel's statements do not pair with run_kernel's")
    return {a.lineno: b.lineno for a, b in zip(g_st, o_st)}


def source_line(cache, loc, real_path=lambda p: p):
    path, _, no = loc.rpartition(":")
    path = real_path(path)
    try:
        no = int(no)
    except ValueError:
        return ""
    if path not in cache:
        try:
            with open(path) as f:
                cache[path] = f.read().splitlines()
        except OSError:
            cache[path] = []
    lines = cache[path]
    return lines[no - 1].strip() if 0 < no <= len(lines) else ""


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--case", choices=("R1", "R2", "R3"), default="R2")
    ap.add_argument("--t-end", type=float, default=0.01)
    ap.add_argument("--dt", type=float, default=None, help="default 5e-5 (R1), 25e-6 (R2, R3)")
    ap.add_argument("--integrals", action="store_true", help="R1 with the conduction integrals")
    ap.add_argument("--specialise", action="store_true", help="the kernel specialised to the structure")
    ap.add_argument("--warm-up", type=float, default=0.002,
                    help="simulated seconds of the warm-up run (default 0.002); as long as --t-end, the profiled "
                         "run adds no configuration (no returns to Python, whose per-call costs a short run "
                         "overstates)")
    ap.add_argument("--top", type=int, default=40)
    ap.add_argument("--keep", default=None, help="directory to keep the object, dump and cache in")
    ap.add_argument("--json", default=None)
    ap.add_argument("--analyse", default=None, metavar="DIR", help="only analyse the dumps kept in DIR by --keep")
    ap.add_argument("--src", default=None, help="with --analyse: the profiled code's src tree (default DIR/src)")
    a = ap.parse_args()
    if a.analyse:
        dumps = {b: sorted(p for p in os.listdir(a.analyse) if p.startswith(f"cg_{b}.out."))[-1]
                 for b in ("debug", "production")}
        obj = os.path.join(a.analyse, "kernel.o")
        snap = a.src or os.path.join(a.analyse, "src")
        report = analyse(os.path.join(a.analyse, dumps["debug"]), obj, os.path.join(a.analyse, dumps["production"]),
                         obj + ".prod", a.top, snap if os.path.isdir(snap) else None)
        print_report(report)
        if a.json:
            with open(a.json, "w") as f:
                json.dump(report, f, indent=1)
        return
    dt = a.dt if a.dt is not None else (5e-5 if a.case == "R1" else 25e-6)
    for tool in ("valgrind", "addr2line", "objdump", "cc"):
        if shutil.which(tool) is None:
            sys.exit(f"line_profile.py: {tool} is not installed")
    d = a.keep or tempfile.mkdtemp(prefix="pwlsim-lp-")
    os.makedirs(d, exist_ok=True)
    lib = os.path.join(d, "libcgctl.so")
    with open(os.path.join(d, "cgctl.c"), "w") as f:
        f.write(_C)
    subprocess.run(["cc", "-shared", "-fPIC", "-O2", "-o", lib, os.path.join(d, "cgctl.c")], check=True)
    py = os.path.realpath(sys.executable)
    obj = os.path.join(d, "kernel.o")
    # the CPU valgrind presents (it has no AVX-512): compiled for it outside valgrind, the
    # kernel is loaded from numba's cache inside it instead of compiled there (hours)
    cpu = subprocess.run(["valgrind", "--tool=none", py, "-c", _CPU], check=True, capture_output=True,
                         text=True).stdout.split()
    cpu_env = {"NUMBA_CPU_NAME": cpu[0], "NUMBA_CPU_FEATURES": cpu[1]}
    result = {}
    for build, debug in (("debug", True), ("production", False)):
        script = os.path.join(d, f"run_{build}.py")
        with open(script, "w") as f:
            f.write(_RUN.format(here=HERE, hooks=_HOOKS.format(debug=debug), t_end=a.t_end, dt=dt,
                                integ=a.integrals, case=a.case, spec=a.specialise, warm=a.warm_up))
        env = dict(os.environ, PWLSIM_CACHE_DIR=os.path.join(d, f"pwlsim-{build}") if a.specialise else "off",
                   NUMBA_CACHE_DIR=os.path.join(d, f"numba-{build}"), **cpu_env)
        env.pop("NUMBA_DEBUGINFO", None)
        if debug:
            env["NUMBA_DEBUGINFO"] = "1"
        print(f"line_profile: compiling the {build} build (cached in {env['NUMBA_CACHE_DIR']})", file=sys.stderr)
        subprocess.run([py, script, "compile"], check=True, env=env)
        out = os.path.join(d, f"cg_{build}.out")
        print(f"line_profile: callgrind, {build} build", file=sys.stderr)
        subprocess.run(["valgrind", "--tool=callgrind", "--instr-atstart=no", "--dump-instr=yes",
                        "--compress-strings=no", "--compress-pos=no", f"--callgrind-out-file={out}",
                        py, script, "run", lib, obj if debug else obj + ".prod"], check=True, env=env,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        dumps = sorted(p for p in os.listdir(d) if p.startswith(f"cg_{build}.out."))
        if not dumps:
            sys.exit("line_profile.py: callgrind wrote no measured dump")
        result[build] = os.path.join(d, dumps[-1])
    with open(obj + ".json") as f:
        src = json.load(f)["src"]
    shutil.copytree(os.path.join(src, "pwlsim"), os.path.join(d, "src", "pwlsim"),
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc", "data"))
    report = analyse(result["debug"], obj, result["production"], obj + ".prod", a.top, os.path.join(d, "src"))
    report.update(cpu=cpu[0], case=a.case, t_end=a.t_end, dt=dt, warm_up=a.warm_up, integrals=a.integrals or a.case != "R1",
                  dir=d)
    print_report(report)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(report, f, indent=1)
    if not a.keep:
        shutil.rmtree(d, ignore_errors=True)


def kernel_total(dump, obj):
    """Instructions of numba's code (self) plus the calls it makes out of it."""
    with open(obj + ".json") as f:
        base = json.load(f)["address"]
    syms = symbols(obj)
    size = max(o + s for o, s, _ in syms)
    self_ir, calls, _ = parse_callgrind(dump)
    inside = {x - base: ir for x, ir in self_ir.items() if base <= x < base + size}
    ext = collections.Counter()
    internal = []
    for site, tgt, ir in calls:
        if base <= site < base + size:
            if base <= tgt < base + size:
                internal.append((site - base, tgt - base, ir))
            else:
                ext[site - base] += ir
    return inside, ext, syms, internal


def charge_to_call_sites(inside, ext, syms, internal, names):
    """Move the instructions of the functions ``names`` (those the production build
    inlines) to the sites that call them, as inlining would."""
    starts = [s[0] for s in syms]

    def fn_of(o):
        i = bisect.bisect_right(starts, o) - 1
        return demangle_short(syms[i][2]) if i >= 0 else "?"

    moved = 0
    for o in list(inside):
        if fn_of(o) in names:
            moved += inside.pop(o)
    for o in list(ext):
        if fn_of(o) in names:
            moved += ext.pop(o)
    for site, tgt, ir in internal:
        if fn_of(tgt) in names and fn_of(site) not in names:
            ext[site] += ir
            moved -= ir
    return moved  # 0 when every call of them came from outside them


def analyse(dump, obj, dump_prod, obj_prod, top, snapshot=None):
    """The report of a debug-build and a production-build dump. ``snapshot``: a copy of
    the profiled ``src`` tree (the line table names the files where they were; they may
    have changed since)."""
    with open(obj + ".json") as f:
        orig = json.load(f)["src"]
    SRC = os.path.join(orig, KERNEL)
    snap = snapshot or orig

    def real_path(path):
        return os.path.join(snap, os.path.relpath(path, orig)) if path.startswith(orig + os.sep) else path

    real_path_of = real_path
    inside, ext, syms, internal = kernel_total(dump, obj)
    p_inside, p_ext, p_syms, _ = kernel_total(dump_prod, obj_prod)
    total = sum(inside.values()) + sum(ext.values())
    prod_fn = collections.Counter()
    p_starts = [s[0] for s in p_syms]
    for o, ir in list(p_inside.items()) + list(p_ext.items()):
        prod_fn[demangle_short(p_syms[bisect.bisect_right(p_starts, o) - 1][2])] += ir
    prod_total = sum(p_inside.values()) + sum(p_ext.values())
    # the debug build leaves some small functions (cmul, ...) out of line: charged to their
    # callers, as in the production build
    d_starts = [s[0] for s in syms]
    dbg_fns = {demangle_short(syms[bisect.bisect_right(d_starts, o) - 1][2]) for o in inside if inside[o]}
    inlined = sorted(f for f in dbg_fns if f not in prod_fn and f.startswith("pwlsim."))
    charge_to_call_sites(inside, ext, syms, internal, set(inlined))
    total_after = sum(inside.values()) + sum(ext.values())
    if abs(total_after - total) > 1e-3 * total:
        raise SystemExit(f"line_profile.py: charging calls to their sites moved the total by "
                         f"{total_after - total:,} instructions")
    offs = sorted(set(inside) | set(ext))
    chains = lines_of(obj, offs)
    with open(obj + ".json") as f:
        generated = json.load(f).get("generated")
    if generated:  # the specialised kernel: its lines as run_kernel's in _kernel.py
        gmap = generated_line_map(generated, real_path_of(SRC))
        starts_g = sorted(gmap)

        def to_kernel(loc):
            path, _, no = loc.rpartition(":")
            if path != generated:
                return loc
            if not no.isdigit():
                return SRC + ":?"
            k = bisect.bisect_right(starts_g, int(no)) - 1
            return f"{SRC}:{gmap[starts_g[k]]}" if k >= 0 else SRC + ":?"

        chains = {o: [to_kernel(x) for x in ch] for o, ch in chains.items()}
    starts = [s[0] for s in syms]
    secs, funcs = sections(real_path(SRC))
    sec_starts = [s[0] for s in secs]
    rk = next(f for f in funcs if f[2] == "run_kernel")
    by_fn = collections.Counter()
    by_sec = collections.Counter()
    by_line = collections.Counter()
    by_site = collections.Counter()
    ext_by_line = collections.Counter()
    unknown = 0
    for o in offs:
        ir = inside.get(o, 0) + ext.get(o, 0)
        i = bisect.bisect_right(starts, o) - 1
        fn = demangle_short(syms[i][2]) if i >= 0 else "?"
        by_fn[fn] += ir
        chain = chains.get(o) or ["??:0"]
        inner, outer = chain[0], chain[-1]
        outer_sec = outer
        if outer.endswith(":?") or outer.endswith(":0"):
            unknown += ir
        by_line[inner] += ir
        by_site[outer] += ir
        ext_by_line[outer] += ext.get(o, 0)
        no = outer_sec.rsplit(":", 1)[-1]
        in_kernel = fn.endswith(".run_kernel") and not fn.startswith(("cpython.", "cfunc "))
        if in_kernel and not no.isdigit():
            by_sec["(run_kernel code without a line in the line table)"] += ir
        elif in_kernel and outer_sec.startswith(SRC + ":"):
            no = int(no)
            if rk[0] <= no <= rk[1]:
                by_sec[secs[bisect.bisect_right(sec_starts, no) - 1][1]] += ir
            else:  # a helper of the module inlined by numba (no call site in the line table)
                name = next((f[2] for f in funcs if f[0] <= no <= f[1]), "?")
                by_sec[f"(inlined {name}, call sites not known)"] += ir
        else:
            by_sec[f"(in {fn})"] += ir
    cache = {}

    def rows(counter, n):
        return [{"where": k.replace(os.path.dirname(SRC) + "/", ""), "instructions": v,
                 "share": round(v / total, 4), "source": source_line(cache, k, real_path)} for k, v in counter.most_common(n)]

    return {"kernel_instructions_debug_build": total, "without_line": unknown,
            "charging_difference": total_after - total,
            "charged_to_call_sites": inlined, "kernel_instructions_production_build": prod_total,
            "by_function": [{"function": k, "instructions": v, "share": round(v / total, 4)}
                            for k, v in by_fn.most_common()],
            "by_function_production_build": [{"function": k, "instructions": v, "share": round(v / prod_total, 4)}
                                             for k, v in prod_fn.most_common()],
            "by_section": [{"section": k, "instructions": v, "share": round(v / total, 4)}
                           for k, v in by_sec.most_common()],
            "by_line": rows(by_line, top), "by_kernel_line": rows(by_site, top),
            "calls_out_by_kernel_line": rows(ext_by_line, 10)}


def print_report(r):
    print(f"kernel instructions: debug-info build {r['kernel_instructions_debug_build']:,}, "
          f"production build {r['kernel_instructions_production_build']:,}")
    print(f"instructions without a line in the line table: {r['without_line']:,} "
          f"({100 * r['without_line'] / r['kernel_instructions_debug_build']:.1f} %; a section of their own)")
    print("out of line in the debug build only, charged to their call sites: " + ", ".join(r["charged_to_call_sites"]))
    print("\nby function:")
    for x in r["by_function"][:15]:
        print(f"  {x['instructions']:>13,} {100 * x['share']:5.1f} %  {x['function']}")
    print("\nby function, production build:")
    for x in r["by_function_production_build"][:15]:
        print(f"  {x['instructions']:>13,} {100 * x['share']:5.1f} %  {x['function']}")
    print("\nby section of run_kernel:")
    for x in r["by_section"]:
        print(f"  {x['instructions']:>13,} {100 * x['share']:5.1f} %  {x['section']}")
    for key, title in (("by_kernel_line", "by kernel line (inlined calls charged to their call site)"),
                       ("by_line", "by innermost line")):
        print(f"\n{title}:")
        for x in r[key]:
            print(f"  {x['instructions']:>13,} {100 * x['share']:5.1f} %  {x['where']:<22} {x['source'][:70]}")


if __name__ == "__main__":
    main()
