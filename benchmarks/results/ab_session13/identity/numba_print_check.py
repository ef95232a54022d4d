from numba import njit
@njit(_nrt=False)
def f(a):
    for i in range(3):
        if a[i] > 0:
            print("DBG x", i, a[i])
    return 0
import numpy as np
f(np.ones(3))
