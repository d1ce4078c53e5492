"""Blade-to-blade kernels of the dipole (pressure-jump) formulation, and their antiderivatives.

Transformed variables (PHYSICS.md): P = p exp(i mu x), Y = beta y, mu = k M^2/beta^2,
nu = k M/beta^2, kappa = k/beta^2; P obeys P_xx - P_YY + nu^2 P = 0 with x time-like.  A layer of
pressure jump D(xi) = [P] on a blade radiates, at (X, Y) relative to the source point,
  normal velocity  (beta/2) [ delta(X - |Y|) + H(X - |Y|) g(X, |Y|) ] * D,
  g = -nu X J1(nu r)/r + i kappa J0(nu r) + (nu^2 - kappa^2) h(X, Y),   r = sqrt(X^2 - Y^2),
  h = int_|Y|^X exp(i kappa (X - X')) J0(nu sqrt(X'^2 - Y^2)) dX'
and pressure  (1/2) sgn(Y) delta(X - |Y|) - (1/2) H(X - |Y|) nu Y J1(nu r)/r.
Because all blades are parallel plates of unit chord, the kernel between a target point x and a
source point xi depends on u = x - xi only; the solver needs its first and second antiderivatives
G1, G2 in u on [-1, 1], computed here by Gauss-Legendre quadrature on a node grid that contains
the kernel's jump (the Mach line u = s).

Far field.  h = exp(i kappa X) [int_|Y|^inf - int_X^inf] exp(-i kappa X') J0(nu sqrt(X'^2 - Y^2))
dX', and the first integral is exp(-q |Y|) / q, q = sqrt(nu^2 - kappa^2) = k / beta (Gradshteyn
& Ryzhik 6.616.1, int_a^inf exp(-p x) J0(b sqrt(x^2 - a^2)) dx = exp(-a sqrt(p^2 + b^2)) /
sqrt(p^2 + b^2), continued to p = i kappa; nu > kappa).  So g has a hydrodynamic part
    g_hyd = (nu^2 - kappa^2) exp(i kappa X) exp(-q |Y|) / q = q exp(i kappa X - q |Y|),
in physical variables exp(-i k x - k |y|): the convected near field, which decays exponentially
across the blades but only over 1/k chords; the rest (the second integral and the Bessel terms)
is the cylindrical waves of tail.py.  hydrodynamic_antiderivatives gives G1, G2 of g_hyd.
"""
from dataclasses import dataclass

import numpy as np

from .special import j0, j0j1, j1

_GU, _GW = np.polynomial.legendre.leggauss(6)      # per u-interval
_HU, _HW = np.polynomial.legendre.leggauss(8)      # per rho-panel of the h integral
_TU, _TW = np.polynomial.legendre.leggauss(3)      # between consecutive h targets
_PANEL = 0.25                                       # max rho-panel length for h


@dataclass(frozen=True)
class Wavenumbers:
    """mu, nu, kappa, beta for (mach, k)."""

    beta: float
    mu: float
    nu: float
    kappa: float

    @classmethod
    def of(cls, mach: float, k: float):
        b2 = mach * mach - 1.0
        return cls(np.sqrt(b2), k * mach * mach / b2, k * mach / b2, k / b2)


def _gauss_segments(edges, nodes, weights):
    """Gauss points and weights on consecutive segments given by sorted edges."""
    a, b = edges[:-1, None], edges[1:, None]
    half = 0.5 * (b - a)
    return (a + half * (nodes + 1.0)).ravel(), (half * weights).ravel()


def _h_integral(x, y, w: Wavenumbers):
    """h(X, Y) for increasing X >= Y >= 0 (array X, scalar Y).

    Panels of at most _PANEL from rho = 0 to the first target (8-point Gauss), then 3-point Gauss
    between consecutive targets (spacing ~ du / 6, far below the integrand's scale 1/(nu + kappa))."""
    r = np.sqrt(np.maximum(x * x - y * y, 0.0))
    n0 = max(1, int(np.ceil(r[0] / _PANEL)))
    head_rho, head_w = _gauss_segments(np.linspace(0.0, r[0], n0 + 1), _HU, _HW)
    tail_rho, tail_w = _gauss_segments(r, _TU, _TW)
    head = np.sum(_h_integrand(head_rho, y, w) * head_w)
    seg = (_h_integrand(tail_rho, y, w) * tail_w).reshape(-1, _TU.size).sum(axis=1)
    return np.exp(1j * w.kappa * x) * (head + np.concatenate([[0.0], np.cumsum(seg)]))


def _h_integrand(rho, y, w: Wavenumbers):
    q = np.sqrt(rho * rho + y * y)
    ratio = np.where(q > 0, rho / np.where(q > 0, q, 1.0), 1.0)
    return np.exp(-1j * w.kappa * q) * j0(w.nu * rho) * ratio


def velocity_kernel(x, y, w: Wavenumbers):
    """g(X, Y) of the module docstring for X >= Y >= 0 (X increasing)."""
    r = np.sqrt(np.maximum(x * x - y * y, 0.0))
    j0r, j1r = j0j1(w.nu * r)
    safe = np.where(r > 1e-12, r, 1.0)
    xj1 = np.where(r > 1e-12, x * j1r / safe, x * w.nu / 2.0)
    return -w.nu * xj1 + 1j * w.kappa * j0r + (w.nu ** 2 - w.kappa ** 2) * _h_integral(x, y, w)


def pressure_kernel(x, y_signed, w: Wavenumbers):
    """Smooth part of the pressure kernel, -(1/2) nu Y J1(nu r)/r, for X >= |Y|."""
    y = y_signed
    r = np.sqrt(np.maximum(x * x - y * y, 0.0))
    safe = np.where(r > 1e-12, r, 1.0)
    j1r = np.where(r > 1e-12, j1(w.nu * r) / safe, w.nu / 2.0)
    return -0.5 * w.nu * y * j1r


@dataclass(frozen=True)
class UGrid:
    """Node grid on u in [-1, 1] with the kernels' jump points included."""

    nodes: np.ndarray

    @classmethod
    def build(cls, du: float, jumps):
        base = np.linspace(-1.0, 1.0, int(np.ceil(2.0 / du)) + 1)
        extra = [j for j in jumps if -1.0 < j < 1.0]
        nodes = np.sort(np.concatenate([base, extra]))
        # = np.unique, which in numpy 2.4 imports numpy.ma on first use (13-16 ms of a cold solve)
        return cls(nodes[np.concatenate([[True], nodes[1:] != nodes[:-1]])])


def antiderivatives(grid: UGrid, shift: float, dx: float, kernel):
    """G1, G2 at the grid nodes of a kernel k(X) = kernel(u - dx) that vanishes for u < shift.

    kernel(X) takes increasing X >= the Mach-line value and returns complex values.
    """
    u = grid.nodes
    a, b = u[:-1], u[1:]
    active = a >= shift - 1e-14
    i1 = np.zeros(a.size, complex)
    i2 = np.zeros(a.size, complex)
    if np.any(active):
        aa, bb = a[active], b[active]
        half = 0.5 * (bb - aa)
        ug = aa[:, None] + half[:, None] * (_GU + 1.0)
        wg = half[:, None] * _GW
        vals = kernel(ug.ravel() - dx).reshape(ug.shape)
        i1[active] = np.sum(wg * vals, axis=1)
        i2[active] = np.sum(wg * (bb[:, None] - ug) * vals, axis=1)
    g1 = np.concatenate([[0.0], np.cumsum(i1)])
    g2 = np.zeros_like(g1)
    g2[1:] = np.cumsum(np.diff(u) * g1[:-1] + i2)
    return g1, g2


def hydrodynamic_antiderivatives(grid: UGrid, dx, y, w: Wavenumbers):
    """G1, G2 (n_sources, n_nodes) of g_hyd = q exp(i kappa (u - dx) - q y), q = k / beta (module
    docstring), from u = -1, for sources whose Mach line lies behind the chord (shift <= -1, so
    the kernel is active on all of [-1, 1]): the far blades below, where the tail starts."""
    dx, y = (np.atleast_1d(np.asarray(v, dtype=float)) for v in (dx, y))
    u = grid.nodes[None, :] + 1.0                               # from u = -1
    q = np.sqrt(max(w.nu ** 2 - w.kappa ** 2, 0.0))
    if q == 0.0:                                                # k = 0: no hydrodynamic part
        zero = np.zeros((dx.size, u.size), complex)
        return zero, zero.copy()
    ik = 1j * w.kappa
    amp = (q * np.exp(-ik * (dx + 1.0) - q * y))[:, None]      # g_hyd = amp exp(i kappa (u + 1))
    z = ik * u
    return amp * (u * _phi1(z)), amp * (u * u * _phi2(z))


def _phi1(z):
    """(exp(z) - 1) / z, exact at z -> 0."""
    safe = np.where(z == 0, 1.0, z)
    return np.where(np.abs(z) < 1e-3, 1 + z / 2 + z * z / 6 + z ** 3 / 24, np.expm1(z) / safe)


def _phi2(z):
    """(exp(z) - 1 - z) / z^2 without cancellation at small z."""
    safe = np.where(z == 0, 1.0, z)
    series = 0.5 + z / 6 + z * z / 24 + z ** 3 / 120 + z ** 4 / 720
    return np.where(np.abs(z) < 1e-2, series, (np.expm1(z) - z) / (safe * safe))


# ------------------------------------------------------------------ all sources at once
#
# The batched path integrates h in X, not in rho: exp(-i kappa X') J0(nu sqrt(X'^2 - Y^2)) is an
# entire function of X' (J0(sqrt z) is entire in z), so on every u-interval the same Gauss
# points that carry the kernel carry h too, through the Gauss-Legendre integration matrix
# (integrals from the interval's start to each node, exact for polynomials of degree order-1);
# J0(nu r) is then evaluated once per point for both terms and exp(-i kappa X) is a product
# of a node factor and a source factor.  From the Mach line to a source's first u-node (far
# blades below) h is integrated in rho with 64-point Gauss panels of at most _HEAD_PHASE rad
# (0.8 points per radian; 16 points per 10 rad agree to 2e-14, k = 0.3-2, alternate spacing).
_HEAD_U, _HEAD_W = np.polynomial.legendre.leggauss(64)
_HEAD_PHASE = 80.0


def _integration_matrix(order: int):
    """Gauss nodes t, weights w and S with S @ f(t) = int_-1^t_i f for polynomials of degree
    < order."""
    t, w = np.polynomial.legendre.leggauss(order)
    s = np.empty((order, order))
    for j in range(order):
        c = np.zeros(order)
        c[j] = 1.0
        lag = np.polynomial.Polynomial.fit(t, c, order - 1, domain=[-1, 1], window=[-1, 1])
        anti = lag.integ(lbnd=-1.0)
        s[:, j] = anti(t)
    return t, w, s


_INTEGRATION = {}


def _segment_sums(values, owner, n):
    """Sum of complex values per owner index 0..n-1."""
    return np.bincount(owner, values.real, n) + 1j * np.bincount(owner, values.imag, n)


def _head_integrals(r0, y0, w: Wavenumbers):
    """int_0^r0 exp(-i kappa q) J0(nu rho) rho / q d rho, q = sqrt(rho^2 + y^2), per source:
    the part of H = exp(-i kappa X) h from the Mach line X = |Y| to X(r0)."""
    rate = w.nu + w.kappa
    panel = _HEAD_PHASE / rate if rate > 0 else np.inf
    n0 = np.maximum(1, np.ceil(r0 / panel)).astype(int)
    owner = np.repeat(np.arange(r0.size), n0)
    j = np.arange(owner.size) - np.repeat(np.cumsum(n0) - n0, n0)
    h = (r0 / n0)[owner]
    rho = (j * h)[:, None] + 0.5 * h[:, None] * (_HEAD_U + 1.0)
    f = _h_integrand(rho, y0[owner][:, None], w) @ _HEAD_W * (0.5 * h)
    return _segment_sums(f, owner, r0.size)


def velocity_antiderivatives(grid: UGrid, shift, dx, y, w: Wavenumbers, order: int = 4):
    """G1, G2 (n_sources, n_nodes) of the velocity kernels g(u - dx_i, y_i), each vanishing for
    u < shift_i (what antiderivatives() gives with velocity_kernel), for every source in one
    vectorised pass with order-point Gauss per u-interval."""
    return _batched_antiderivatives(grid, shift, dx, y, w, order, velocity=True)


def pressure_antiderivatives(grid: UGrid, shift, dx, y_signed, w: Wavenumbers, order: int = 4):
    """G1, G2 of the smooth pressure kernels for every source (zero where y = 0)."""
    return _batched_antiderivatives(grid, shift, dx, y_signed, w, order, velocity=False)


def _batched_antiderivatives(grid, shift, dx, y, w, order, velocity):
    u = grid.nodes
    a, b = u[:-1], u[1:]
    shift, dx, y = (np.atleast_1d(np.asarray(v, dtype=float)) for v in (shift, dx, y))
    n_src = shift.size
    active = a[None, :] >= shift[:, None] - 1e-14
    if not velocity:
        active &= (y != 0.0)[:, None]
    sid, iid = np.nonzero(active)               # grouped by source, intervals increasing
    g1 = np.zeros((n_src, u.size), complex)
    g2 = np.zeros_like(g1)
    if sid.size == 0:
        return g1, g2
    if order not in _INTEGRATION:
        _INTEGRATION[order] = _integration_matrix(order)
    gu, gw, smat = _INTEGRATION[order]
    half = 0.5 * (b - a)[iid][:, None]
    ug = a[iid][:, None] + half * (gu + 1.0)                   # (n_active, order)
    wg = half * gw
    x = ug - dx[sid][:, None]
    ys = y[sid][:, None]
    if velocity:
        r = np.sqrt(np.maximum(x * x - ys * ys, 0.0))
        j0r, j1r = j0j1(w.nu * r)
        safe = np.where(r > 1e-12, r, 1.0)
        xj1 = np.where(r > 1e-12, x * j1r / safe, x * w.nu / 2.0)
        vals = -w.nu * xj1 + 1j * w.kappa * j0r
        c = w.nu ** 2 - w.kappa ** 2
        if c != 0.0:
            # exp(-i kappa X) = exp(-i kappa u) exp(i kappa dx): node factor times source factor
            used = np.flatnonzero(np.bincount(iid, minlength=a.size))     # sorted unique iid
            e_grid = np.empty((a.size, order), complex)
            e_grid[used] = np.exp(-1j * w.kappa * (a[used, None] + 0.5 * (b - a)[used, None]
                                                   * (gu + 1.0)))
            e = e_grid[iid] * np.exp(1j * w.kappa * dx)[sid][:, None]
            f = e * j0r                                        # integrand of H in X
            part = (f @ smat.T) * half                         # from the interval start
            whole = (f @ gw) * half[:, 0]
            first = np.flatnonzero(np.concatenate([[True], sid[1:] != sid[:-1]]))
            x0 = a[iid[first]] - dx[sid[first]]
            r0 = np.sqrt(np.maximum(x0 * x0 - y[sid[first]] ** 2, 0.0))
            head = _head_integrals(r0, y[sid[first]], w)
            csum = np.cumsum(whole)
            start = csum - whole                                # sum over earlier intervals
            start = start - start[first][np.searchsorted(first, np.arange(sid.size), "right") - 1]
            big_h = (head[np.searchsorted(first, np.arange(sid.size), "right") - 1]
                     + start)[:, None] + part
            vals = vals + c * np.conj(e) * big_h
    else:
        vals = pressure_kernel(x, ys, w)
    i1 = np.zeros((n_src, a.size), complex)
    i2 = np.zeros_like(i1)
    i1[sid, iid] = np.sum(wg * vals, axis=1)
    i2[sid, iid] = np.sum(wg * (b[iid][:, None] - ug) * vals, axis=1)
    np.cumsum(i1, axis=1, out=g1[:, 1:])
    np.cumsum(np.diff(u) * g1[:, :-1] + i2, axis=1, out=g2[:, 1:])
    return g1, g2
