"""The kernel's compiler (noalias arguments, SLP vectorisation) and the guard its
callers rely on (no two array arguments share memory).

That the kernel's results are bit-identical with and without these optimisations is
checked by ``benchmarks/identity.py`` (a second compilation of the kernel is too
costly for the suite); here: that the compiler does what it claims on a small
function, leaves numba's configuration as it was, and is the kernel's.
"""

import os
import re

import numpy as np
import pytest
from numba import njit
from numba.core import config

from pwlsim.kernel._compiler import KernelCompiler, check_disjoint
from pwlsim.kernel._kernel import run_kernel

JIT = os.environ.get("NUMBA_DISABLE_JIT", "0") in ("", "0")


def _accumulate(q, c, z):
    # the pattern of the kernel's complementarity check: every device's sum, column
    # by column (here 4 devices, fully unrolled as the specialised kernel's)
    for j in range(z.shape[0]):
        zj = z[j]
        q[0] += c[j, 0] * zj
        q[1] += c[j, 1] * zj
        q[2] += c[j, 2] * zj
        q[3] += c[j, 3] * zj
    return 0


def _ir(fn):
    return list(fn.inspect_llvm().values())[0]


@pytest.mark.skipif(not JIT, reason="needs the JIT")
def test_kernel_compiler_vectorises_and_marks_arguments_noalias():
    default = njit(_nrt=False)(_accumulate)
    ours = njit(_nrt=False, pipeline_class=KernelCompiler)(_accumulate)
    slp_before = config.SLP_VECTORIZE
    rng = np.random.default_rng(1)
    c, z = rng.normal(size=(5, 4)), rng.normal(size=5)
    q1, q2 = np.zeros(4), np.zeros(4)
    default(q1, c, z)
    ours(q2, c, z)
    assert config.SLP_VECTORIZE == slp_before  # restored after the compilation
    np.testing.assert_array_equal(q1, q2)  # bit for bit
    ir_default, ir_ours = _ir(default), _ir(ours)
    vec = re.compile(r"<\d+ x double>")
    assert not vec.search(ir_default)  # numba's default: SLP off, so scalar code
    assert vec.search(ir_ours)  # the stores into q combined into vector ones
    # noalias on the arrays' pointers, not only on numba's own return/exception slots
    define = re.search(r"define [^\n]*_accumulate[^\n]*", ir_ours).group(0)
    assert re.search(r"noalias[^,]*%arg\.q\.", define)
    define_default = re.search(r"define [^\n]*_accumulate[^\n]*", ir_default).group(0)
    assert not re.search(r"noalias[^,]*%arg\.q\.", define_default)


@pytest.mark.skipif(not JIT, reason="needs the JIT")
def test_the_kernel_is_compiled_by_it():
    assert run_kernel._compiler.pipeline_class is KernelCompiler


def test_check_disjoint_names_the_arguments_that_overlap():
    base = np.zeros(10)
    other = np.zeros(3)
    check_disjoint([base[:5], base[5:], other, np.zeros(0), np.zeros(0)], ["a", "b", "c", "d", "e"])
    with pytest.raises(RuntimeError, match="kernel arguments a and c share memory"):
        check_disjoint([base[:6], other, base[5:]], ["a", "b", "c"])
    with pytest.raises(RuntimeError, match="x and y share memory"):
        check_disjoint([base, base], ["x", "y"])
    m = np.zeros((4, 4))
    with pytest.raises(RuntimeError, match="share memory"):
        check_disjoint([m[:, 0], m[1]], ["column", "row"])
