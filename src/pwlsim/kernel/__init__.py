"""The numba kernel: exact propagation, event location, in-kernel control blocks.

Every kernel function is compiled with ``@njit(cache=True, _nrt=False)``: numba's
reference counting is off. None of them allocates (scratch arrays come from the
caller, small vectors are tuples), and every array they see is owned by the
caller for the whole call, so the counts would only ever go up and down again --
two atomic operations per array argument of every call and per view, which were
~8 % of a drive-cycle run (``benchmarks/README.md``). A kernel function that
allocated would fail to compile, not misbehave. ``_nrt`` is a numba compiler flag
(``numba.core.options.TargetOptions``), not part of its documented API: should a numba
release drop it, removing it from the decorators restores the counted build (same
results, ~8 % slower).
"""

from ._stamp import kernel_sources_memo, refresh_numba_cache

# numba's cache=True does not notice edits of a callee's module: drop every cached
# kernel function when any kernel source changed, before numba can load them.
try:
    refresh_numba_cache(kernel_sources_memo())
except Exception:  # pragma: no cover - never block the import; at worst a stale cache
    pass

from ._kernel import run_kernel  # noqa: E402

__all__ = ["run_kernel"]
