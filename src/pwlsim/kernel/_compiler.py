"""numba's compiler for the kernel, with two LLVM optimisations numba leaves off.

:class:`KernelCompiler` is numba's default compiler (``pipeline_class`` of
:func:`~pwlsim.kernel._kernel.run_kernel` and of its specialised copies) with

- **the array arguments marked** ``noalias`` (numba's ``noalias`` flag, which
  ``njit`` does not expose): LLVM may then assume that a store into one array
  argument (the scratch ``wf``: the checked quantities ``Q``, the integrand rows)
  changes no other (the configuration tables ``c_KC``, ``c_IC``, ...). The caller
  guarantees it: :func:`check_disjoint` before every call with new arrays;
- **SLP vectorisation** (LLVM's superword-level parallelism: straight-line
  operations on neighbouring array elements combined into vector instructions)
  while the kernel is compiled. numba switched it off by default in 0.57 after
  miscompilations in the LLVM of the time (numba PR 8852); an explicit
  ``NUMBA_SLP_VECTORIZE`` in the environment is obeyed instead.

Neither reorders a floating-point operation (no fast-math: vector lanes compute
the same operations as the scalar code), so the results are bit-identical to the
default compiler's (``benchmarks/identity.py``, issue 7, session 17). Together
they cut the specialised R2 kernel's instructions by 11 %; each alone changes
less than 1 % (SLP needs the aliasing facts to combine the stores of the
fully unrolled loops over the devices; ``benchmarks/README.md``).

numba reads ``config.SLP_VECTORIZE`` when it builds each LLVM pass pipeline, and
keeps a value set in its config module as long as no ``NUMBA_*`` variable of the
environment changes; compilation holds numba's global compiler lock, so the value
set here is seen by this compilation only (and by the callees compiled inside it;
every callee's code is linked into the kernel's module and optimised again with it).
"""

from __future__ import annotations

import os

import numpy as np
from numba.core import config as _nb_config
from numba.core.compiler import Compiler

__all__ = ["KernelCompiler", "check_disjoint"]

try:  # numpy >= 2
    from numpy.lib.array_utils import byte_bounds as _byte_bounds
except ImportError:  # pragma: no cover - numpy 1.26
    _byte_bounds = np.byte_bounds


class KernelCompiler(Compiler):
    """numba's compiler with ``noalias`` array arguments and SLP vectorisation."""

    def __init__(self, typingctx, targetctx, library, args, return_type, flags, locals):
        flags.noalias = True  # (a fresh Flags object per compilation)
        super().__init__(typingctx, targetctx, library, args, return_type, flags, locals)

    def _compile_core(self):
        if "NUMBA_SLP_VECTORIZE" in os.environ:
            return super()._compile_core()
        old = _nb_config.SLP_VECTORIZE
        _nb_config.SLP_VECTORIZE = 1
        try:
            return super()._compile_core()
        finally:
            _nb_config.SLP_VECTORIZE = old


def check_disjoint(arrays, names):
    """Raise ``RuntimeError`` if two of the (non-empty) arrays share memory.

    The kernel's array arguments are ``noalias`` (:class:`KernelCompiler`): two that
    overlap would let LLVM's optimised code read stale values. pwlsim allocates each
    one separately, so this is a guard against a change that breaks it.

    Parameters
    ----------
    arrays : sequence of numpy.ndarray
        The kernel's array arguments.
    names : sequence of str
        Their parameter names, for the message.
    """
    spans = []
    for a, name in zip(arrays, names):
        if a.size == 0:
            continue
        lo, hi = _byte_bounds(a)
        spans.append((lo, hi, name))
    spans.sort()
    for (lo1, hi1, n1), (lo2, hi2, n2) in zip(spans, spans[1:]):
        if lo2 < hi1:
            raise RuntimeError(f"kernel arguments {n1} and {n2} share memory (the kernel assumes they do not)")
