"""Cost of fresh memory on this host: first touch of a new 40 MB array, with numpy's
transparent-huge-page advice on and off, against rewriting it (session 13)."""
import time

import numpy as np
from numpy._core.multiarray import _set_madvise_hugepage

n = 5_000_000
for hp in (True, False, True, False):
    _set_madvise_hugepage(hp)
    t = time.perf_counter(); a = np.empty(n); a[:] = 1.0; t1 = time.perf_counter() - t
    t = time.perf_counter(); a[:] = 2.0; t2 = time.perf_counter() - t
    t = time.perf_counter(); b = a.copy(); t3 = time.perf_counter() - t
    del a, b
    print(f"hugepage advice {hp}: 40 MB first touch {t1 * 1e3:.1f} ms, rewrite {t2 * 1e3:.1f} ms, copy into new {t3 * 1e3:.1f} ms")
