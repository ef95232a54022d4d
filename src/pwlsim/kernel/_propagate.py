"""Exact propagation of a linear system with complex-exponential inputs (numba).

For one configuration ``dx/dt = A x + B u`` with ``A = V diag(lam) V^-1`` and every
input ``u_k(t) = Re(U_k e^{s_k t})`` (``s_k = j*omega_g`` of its frequency group g;
DC inputs have ``omega = 0``), the solution over a sub-step ``tau`` is

    x(tau) = Re V [ e^{lam tau} (V^-1 x0) + sum_g g(lam, s_g, tau) (V^-1 B U)_g ],
    g(lam, s, tau) = int_0^tau e^{lam (tau - r)} e^{s r} dr = (e^{s tau} - e^{lam tau}) / (s - lam),

evaluated as ``tau e^{lam tau} phi1((s - lam) tau)`` when ``|(s - lam) tau|`` is small
(phi1(z) = (e^z - 1)/z), which is exact to rounding for any step.

The kernel's hot path uses the *half-step coefficients* of a sub-step (:func:`coef`
at tau/2: ``E = e^{lam tau/2}``, ``G = g(lam, s_g, tau/2)``, ``R = e^{s_g tau/2}``),
applied twice (:func:`apply_coef`): start -> middle (Simpson's midpoint) -> end, since

    g(lam, s, tau) = e^{lam tau/2} g(lam, s, tau/2) + e^{s tau/2} g(lam, s, tau/2).

For a full fixed step the same map is precomputed per configuration as a real
``Phi = Re V diag(E) V^-1`` and a complex ``Gam[:, k] = V diag(G[:, g_k]) W[:, k]``
(:func:`fast_coef`, :func:`step_fast`): ``x_mid = Phi x0 + Re(Gam U)``,
``x_end = Phi x_mid + Re(Gam (U R))``.
"""

import numpy as np
from numba import njit

#: 1/(k+2), k = 0..15: the Horner factors of phi1 (a global array is a constant in
#: numba: no division in the dependency chain)
_RECIP2 = np.array([1.0 / (k + 2) for k in range(16)])


@njit(cache=True, _nrt=False)
def phi1(z):
    """phi1(z) = (e^z - 1)/z for complex z, accurate near 0."""
    if abs(z) < 0.5:
        # Taylor series: sum z^k / (k+1)!
        term = 1.0 + 0.0j
        s = 1.0 + 0.0j
        for k in range(1, 18):
            term = term * z / (k + 1)
            s += term
        return s
    return (np.exp(z) - 1.0) / z


@njit(cache=True, _nrt=False)
def phi1_horner(z):
    """phi1(z) = sum_j z^j/(j+1)! for |z| < 0.5 by Horner, terms chosen by |z|.

    The truncation remainder is below 3e-18 relative in every band; real
    reciprocals instead of complex divisions.
    """
    a2 = z.real * z.real + z.imag * z.imag
    if a2 < 1e-8:
        K = 3
    elif a2 < 1e-6:
        K = 4
    elif a2 < 1e-4:
        K = 6
    elif a2 < 1e-2:
        K = 9
    else:
        K = 14
    zr, zi = z.real, z.imag
    pr, pi = 1.0, 0.0
    for k in range(K - 1, -1, -1):
        c = _RECIP2[k]
        pr, pi = 1.0 + (zr * pr - zi * pi) * c, (zr * pi + zi * pr) * c
    return complex(pr, pi)


@njit(cache=True, _nrt=False)
def phi1_real(z):
    """phi1(z) for real |z| < 0.5 (Horner, as :func:`phi1_horner`)."""
    a2 = z * z
    if a2 < 1e-8:
        K = 3
    elif a2 < 1e-6:
        K = 4
    elif a2 < 1e-4:
        K = 6
    elif a2 < 1e-2:
        K = 9
    else:
        K = 14
    p = 1.0
    for k in range(K - 1, -1, -1):
        p = 1.0 + (z * p) * _RECIP2[k]
    return p


@njit(cache=True, _nrt=False, inline="always")
def cis(x):
    """e^{jx} = cos x + j sin x; |x| < 0.25 (a sub-step's rotation) by the Taylor
    polynomials to x^14 / x^15 (truncation < 1e-21, within an ulp of libm's; a third
    of the cost of its sincos call), else by libm."""
    if abs(x) < 0.25:
        x2 = x * x
        c = 1.0 + x2 * (-0.5 + x2 * (1.0 / 24 + x2 * (-1.0 / 720 + x2 * (1.0 / 40320 + x2 * (
            -1.0 / 3628800 + x2 * (1.0 / 479001600 + x2 * (-1.0 / 87178291200)))))))
        sn = x * (1.0 + x2 * (-1.0 / 6 + x2 * (1.0 / 120 + x2 * (-1.0 / 5040 + x2 * (1.0 / 362880 + x2 * (
            -1.0 / 39916800 + x2 * (1.0 / 6227020800 + x2 * (-1.0 / 1307674368000))))))))
        return complex(c, sn)
    return complex(np.cos(x), np.sin(x))


@njit(cache=True, _nrt=False)
def cmul(a, b):
    """a b for complex a, b without numba's NaN-recovery branches (CPython's algorithm:
    ~12 % of a drive-cycle run); the operands here are finite."""
    return complex(a.real * b.real - a.imag * b.imag, a.real * b.imag + a.imag * b.real)


@njit(cache=True, _nrt=False)
def rmul(r, a):
    """r a for real r and complex a (numba promotes r to complex and multiplies fully)."""
    return complex(r * a.real, r * a.imag)


@njit(cache=True, _nrt=False)
def cdiv(a, b):
    """a / b for complex b != 0 by a conj(b) / |b|^2 (numba's complex division, with its
    overflow scaling, was 8 % of a drive-cycle run; |b| here is a rate, ~1e-3..1e9 1/s)."""
    br, bi = b.real, b.imag
    inv = 1.0 / (br * br + bi * bi)
    return complex((a.real * br + a.imag * bi) * inv, (a.imag * br - a.real * bi) * inv)


@njit(cache=True, _nrt=False)
def coef(lam, omega, th, E, G, R):
    """Coefficients of a sub-interval of length th (see module docstring).

    E[i] = e^{lam_i th}, R[g] = e^{j omega_g th}, G[i, g] = g(lam_i, j omega_g, th).
    """
    n = lam.shape[0]
    ngrp = omega.shape[0]
    for g in range(ngrp):
        w = omega[g]
        if w == 0.0:
            R[g] = 1.0 + 0.0j
        else:
            R[g] = complex(np.cos(w * th), np.sin(w * th))
    for i in range(n):
        li = lam[i]
        real = li.imag == 0.0
        if real:
            er = np.exp(li.real * th)
            e = complex(er, 0.0)
        else:
            e = np.exp(li * th)
        E[i] = e
        for g in range(ngrp):
            w = omega[g]
            if w == 0.0 and real:
                # DC input, real eigenvalue: real arithmetic
                zr = -li.real * th
                if zr == 0.0:
                    G[i, g] = th
                elif abs(zr) < 0.5:
                    G[i, g] = th * er * phi1_real(zr)
                else:
                    G[i, g] = (1.0 - er) / (-li.real)
                continue
            s = complex(0.0, w)
            z = (s - li) * th
            if z.real * z.real + z.imag * z.imag < 0.25:
                G[i, g] = th * e * phi1_horner(z)
            else:
                G[i, g] = cdiv(R[g] - e, s - li)


@njit(cache=True, _nrt=False)
def input_wu(W, U, in_group, wu):
    """wu[g, i] = sum over inputs k of group g of W[i, k] U[k]."""
    ngrp, n = wu.shape
    for g in range(ngrp):
        for i in range(n):
            wu[g, i] = 0.0
    for k in range(U.shape[0]):
        uk = U[k]
        if uk == 0.0:
            continue
        g = in_group[k]
        for i in range(n):
            wu[g, i] += W[i, k] * uk


@njit(cache=True, _nrt=False)
def apply_coef(V, Vinv, x0, wu, E, G, R, rotate, work_c, x_out):
    """x_out = Re V [E (V^-1 x0) + sum_g G[:, g] wu[g] (R[g] if rotate)].

    With ``rotate`` the input phasors are those advanced by R (the second half of
    a sub-step whose first half had the same coefficients).
    """
    n = x0.shape[0]
    ngrp = wu.shape[0]
    for i in range(n):
        acc = 0.0j
        for j in range(n):
            acc += Vinv[i, j] * x0[j]
        acc *= E[i]
        for g in range(ngrp):
            wg = wu[g, i]
            if wg == 0.0:
                continue
            if rotate:
                acc += G[i, g] * (wg * R[g])
            else:
                acc += G[i, g] * wg
        work_c[i] = acc
    for i in range(n):
        acc = 0.0
        for j in range(n):
            v = V[i, j]
            c = work_c[j]
            acc += v.real * c.real - v.imag * c.imag
        x_out[i] = acc


@njit(cache=True, _nrt=False)
def fast_coef(V, Vinv, W, in_group, E, G, Phi, Gam):
    """Phi = Re V diag(E) V^-1 (real), Gam[:, k] = V diag(G[:, g_k]) W[:, k]."""
    n = V.shape[0]
    m = W.shape[1]
    for i in range(n):
        for j in range(n):
            acc = 0.0j
            for l in range(n):
                acc += V[i, l] * E[l] * Vinv[l, j]
            Phi[i, j] = acc.real
        for k in range(m):
            g = in_group[k]
            acc = 0.0j
            for l in range(n):
                acc += V[i, l] * G[l, g] * W[l, k]
            Gam[i, k] = acc


@njit(cache=True, _nrt=False)
def step_fast(Phi, Gam, x0, U, x_out):
    """x_out = Phi x0 + Re(Gam U) (one precomputed half step)."""
    n = x0.shape[0]
    m = U.shape[0]
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += Phi[i, j] * x0[j]
        for k in range(m):
            gk = Gam[i, k]
            uk = U[k]
            acc += gk.real * uk.real - gk.imag * uk.imag
        x_out[i] = acc


@njit(cache=True, _nrt=False)
def gfun(lam, s, tau, elt, est):
    """int_0^tau e^{lam (tau-r)} e^{s r} dr given elt = e^{lam tau}, est = e^{s tau}."""
    z = (s - lam) * tau
    if abs(z) < 0.5:
        return tau * elt * phi1(z)
    return (est - elt) / (s - lam)


@njit(cache=True, _nrt=False)
def input_phasors(in_group, in_kind, in_amp, in_phase, in_value, in_signal, bus, theta, U):
    """Complex amplitude of every input at the present instant.

    in_kind: 0 constant one, 1 DC value, 2 sine, 3 control signal (from ``bus``).
    A sine input is amp*sin(theta_g + phase) = Re(amp e^{j(theta_g + phase - pi/2)}).
    """
    for k in range(U.shape[0]):
        kind = in_kind[k]
        if kind == 0:
            U[k] = 1.0
        elif kind == 1:
            U[k] = in_value[k]
        elif kind == 2:
            U[k] = in_amp[k] * np.exp(1j * (theta[in_group[k]] + in_phase[k] - 0.5 * np.pi))
        else:
            U[k] = bus[in_signal[k]]


@njit(cache=True, _nrt=False)
def propagate(lam, V, Vinv, W, x0, U, in_group, omega, tau, work_c, work_g, x_out):
    """x_out = state after ``tau`` from ``x0`` (see module docstring).

    work_c: complex (n,), work_g: complex (n_groups, n) scratch arrays.
    """
    n = x0.shape[0]
    m = U.shape[0]
    ngrp = work_g.shape[0]
    # c = V^-1 x0
    for i in range(n):
        acc = 0.0j
        for j in range(n):
            acc += Vinv[i, j] * x0[j]
        work_c[i] = acc
    # (V^-1 B U) per frequency group
    for g in range(ngrp):
        for i in range(n):
            work_g[g, i] = 0.0
    for k in range(m):
        uk = U[k]
        if uk == 0.0:
            continue
        g = in_group[k]
        for i in range(n):
            work_g[g, i] += W[i, k] * uk
    for i in range(n):
        li = lam[i]
        elt = np.exp(li * tau)
        acc = elt * work_c[i]
        for g in range(ngrp):
            wg = work_g[g, i]
            if wg == 0.0:
                continue
            s = 1j * omega[g]
            est = np.exp(s * tau)
            acc += wg * gfun(li, s, tau, elt, est)
        work_c[i] = acc
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += (V[i, j] * work_c[j]).real
        x_out[i] = acc


@njit(cache=True, _nrt=False)
def input_values(U, in_group, omega, tau, u_out):
    """Real input values at time t + tau given phasors U at t."""
    for k in range(U.shape[0]):
        w = omega[in_group[k]]
        if w == 0.0:
            u_out[k] = U[k].real
        else:
            u_out[k] = (U[k] * np.exp(1j * w * tau)).real


@njit(cache=True, _nrt=False)
def output_row(C, D, r, x, u):
    """y_r = C[r] x + D[r] u."""
    acc = 0.0
    for j in range(x.shape[0]):
        acc += C[r, j] * x[j]
    for k in range(u.shape[0]):
        acc += D[r, k] * u[k]
    return acc
