"""Eigenvalues of the time-domain model: the flutter equation with A(k) continued to complex k.

Three ways to get a damping d out of the same equation (rotor structure per blade j: inertia
I_j = mu r_alpha^2, frequency ratio f_j, damping g_j; A(k) the moment matrix, C_M per rad at REAL
reduced frequency k; c = (8/pi)/k_ref^2; p = i omega/omega_0 = d + i nu):

* k-method (paper eq. 8, stability.k_method): A at a real k, the eigenvalue gamma = omega_0^2/omega^2
  is complex, so omega is complex while k = omega c/U is real: the flow speed U = omega c/k that
  goes with the root is complex.  Its d is a frequency-domain "required damping", not a decay rate.
* p-k (stability.p_k_method): a real flow speed k_ref = omega_0 c/U, but A evaluated at the real
  k_ref nu, i.e. the decay part of the motion exp((d + i nu) omega_0 t) is ignored in the
  aerodynamics.  Its d is a decay rate only to first order in d.
* continued roots (this module): the time-domain model's eigenvalues s = k_ref p (1/tau) are the
  roots of its characteristic equation with the Laplace-domain aerodynamics A(s) = A(k = -i s):
      det( I_j (p^2 + 2 g_j f_j p + f_j^2) delta_jl - c A(k)[j, l] ) = 0,   k = -i k_ref p
                                                                              = k_ref (nu - i d),
  (viscous structural damping, as in the time-domain model).  A is known on the real axis only;
  it is continued analytically to k = k_ref (nu - i d), a distance k_ref |d| off the axis.

On the flutter boundary d = 0 all three evaluate A at the same real k = k_ref nu and (for g = 0,
where the hysteretic (1 + 2ig) f^2 and viscous 2 g f p structure terms coincide) have the same root
exactly: the neutral points, and so the flutter speeds, agree.  Off the boundary the continued root
differs from p-k to first order by, for one travelling wave r (scalar equation, g = 0),
    p - p_pk = -i c k_ref d C_r'(k0) / (2 I p) ~ -(4 d / (pi k_ref I nu)) C_r'(k0),  k0 = k_ref nu,
(the k-method differs from both by O(d) in the flow speed as well), typically 1e-5..3e-3 here.

Continuation (``continued_roots``).  The p-k roots (same iteration as stability.p_k_method, on the
fitted A) give per mode k0 = k_ref nu and delta = k_ref |d|.  The rotor is reduced by its period P
(P = 1: one scalar equation per wave sigma_r, A -> C_M(sigma_r); P = 2: one 2 x 2 problem per pair
phase beta_q, A -> G(beta_q); otherwise the full N x N problem), and each group's A is fitted from
real-k samples (cached; one aero(k) call gives every group) in one of two ways:
* 'taylor': a Chebyshev interpolant on [c - w, c + w] (first-kind nodes, n_nodes), evaluated at the
  complex k.  Windows are shared by the modes whose k0 lie within 0.75 w of c; a window is only
  used for a group if the group's own branch points (acoustic resonance crossings) are >= 2 w from
  c (Bernstein ellipse rho >= 3.7) and w >= 3 delta; w is halved (down to w/8) before giving up.
* 'puiseux': near a branch point k_cr of the mode's own group (Taylor infeasible, or Taylor not
  converged), a rational function of t = sqrt(s (k - k_cr)), s = sign(k0 - k_cr): least squares
  with a common denominator of degree 2 (_POLES) for the group's matrix, numerator degree in
  ``orders``, on 2 n_nodes samples on the side of k0 only (k = k_cr + s t^2, t Chebyshev points on
  [0.02 T, T], T = sqrt(H)).  Rational, not polynomial: the cascade's far-field tail sums
  Li_1/2(exp(i psi)) ~ psi^-1/2 ~ 1/t, so the solved A is meromorphic in t with a pole of small
  residue a few 1e-3 from t = 0 (on the other sheet); a polynomial in t converges only like
  ~1.15^-n there (coefficients plateau at ~1e-3), the 2-pole fit to ~1e-5 in A.  The first
  samples stay clear of k_cr, where aero.tail floors |psi| (a constant, discontinuous value).
  Sheet: A is analytic for Im k < 0 (Re s > 0, exp(+i omega t)), the real samples its boundary
  values: A(k) = F(tau), tau = sqrt(k - k_cr) in the fourth quadrant, so the k < k_cr samples are
  F(-i t) (checked on the cascade: a fit from k > k_cr reproduces them, the other sign fails by
  O(1)).  A decaying mode (Im k > 0) is reached across the real axis at Re k = k0: t = the
  principal sqrt(s (k - k_cr)), i.e. tau in the first quadrant for k0 > k_cr and the third for
  k0 < k_cr (the two differ by tau -> -tau and give different roots); with the cut taken
  vertically up from k_cr, the root's Re k must stay on that side, else the other side is taken.
  For growing modes (Im k < 0) both sides give the Laplace-domain value itself.
Newton on det M(p) (step -1/tr(M^-1 M')) from the p-k root, for each truncation degree in
``orders``; the estimate is |d(highest) - d(next)|, for Puiseux also the change with one more pole
and with every other sample (a different sample set); ``converged`` is estimate <= converged_tol.
Branch points given as resonance_crossings of a period-1 cascade (blade phases sigma, some odd
multiples of 360/N) for a period-2 rotor are mapped to the pair phase beta = 2 sigma.

Bending and torsion (rotor.BendingTorsionStructure, q = (h, alpha) motion-major, A the (2N, 2N)
load matrix): the same equation with the mass matrix,
    det( M_s p^2 + diag(m (2 g f p + f^2)) - c A(k) ) = 0,   m = (4 mu, mu r_alpha^2),
reduced by the blade period to groups of D P = 2 (waves) or 4 (pair phases) degrees of freedom
(stability.dof_group_coefficients); the windows, fits and Newton steps are those above, on the
group's 2 x 2 or 4 x 4 matrix.  Each mode's bending_share is its kinetic-energy fraction in h
(stability.py).

Defaults from a convergence study on the cascade solver (cells=50, periods=40, case 1 at k = 1):
the Chebyshev coefficients of C_M(sigma_r) on a half-width 0.02 window fall by ~5x per degree for
waves without a resonance nearby (1e-14 at degree 14), by ~3x for a crossing 0.01 outside, and
only algebraically (~n^-1.5) for a crossing on the window; hence w = 0.02, 14 nodes, and the
branch-point exclusion.  |dp| ~ c |dA| / (2 I nu) ~ 0.02 |dA| for mu = 200.
"""
from dataclasses import dataclass, field
from typing import Callable, Mapping, Sequence

import numpy as np
from numpy.polynomial import chebyshev as cheb

from .errors import BadNumbers, NotConverged
from .rotor import RotorStructure, Structure
from .stability import (AERO_FACTOR, _mass_solve, dof_group_coefficients, group_slots,
                        pair_phase_coefficients, traveling_wave_coefficients)

_INNER = 0.75         # Taylor targets within _INNER w of the window centre (real part)
_RATIO = 0.25         # rho(target) / rho(own branch point) <= _RATIO on a Taylor window
_SHRINK = (1.0, 0.5, 0.25, 0.125)
_T_LO = 0.02         # puiseux samples from t = _T_LO T (|k - k_cr| >= 4e-4 H)
_OVERSAMPLE = 2       # puiseux: samples per node (least-squares rational fit)
_POLES = 2            # puiseux: denominator degree
_POLE_PENALTY = 1e-9


# --------------------------------------------------------------------------- results

@dataclass(frozen=True)
class ContinuedMode:
    """One root of the continued characteristic equation.

    p = damping + i frequency (k_ref p = s in 1/tau); k = -i k_ref p the complex reduced frequency
    A was continued to; p_pk the p-k root it started from (hysteretic (1 + 2ig) f^2 structure, as
    stability.p_k_method).  group: wave r (P = 1), pair phase q (P = 2) or 0 (full problem);
    group_phase_deg: sigma_r or beta_q (None for the full problem).  orders: polynomial degrees,
    p_orders the root at each (NaN where Newton failed); estimate = |d(orders[-1]) - d(orders[-2])|.
    window: (lo, hi) k-range of the real samples used; branch_point: k_cr for 'puiseux'.
    """

    p: complex
    p_pk: complex
    k: complex
    shape: np.ndarray
    group: int
    group_phase_deg: float | None
    method: str
    orders: tuple
    p_orders: np.ndarray
    estimate: float
    converged: bool
    window: tuple
    branch_point: float | None = None
    bending_share: float | None = None

    @property
    def damping(self) -> float:
        return float(self.p.real)

    @property
    def frequency(self) -> float:
        return float(self.p.imag)

    @property
    def d_orders(self) -> np.ndarray:
        return self.p_orders.real


@dataclass(frozen=True)
class ContinuedRoots:
    """All modes at one k_ref, sorted by group then frequency; arrays are (n_modes,).

    period: 1 (tuned), 2 (block-circulant) or n_blades (full problem).  n_evaluations: distinct
    real k at which aero was called (sample_k, sorted).
    """

    k_ref: float
    period: int
    modes: tuple
    n_evaluations: int
    sample_k: np.ndarray = field(repr=False)

    def _get(self, name, dtype=float):
        return np.array([getattr(m, name) for m in self.modes], dtype=dtype)

    @property
    def n_modes(self) -> int:
        return len(self.modes)

    @property
    def p(self) -> np.ndarray:
        return self._get("p", complex)

    @property
    def damping(self) -> np.ndarray:
        return self.p.real

    @property
    def frequency(self) -> np.ndarray:
        return self.p.imag

    @property
    def p_pk(self) -> np.ndarray:
        return self._get("p_pk", complex)

    @property
    def k(self) -> np.ndarray:
        return self._get("k", complex)

    @property
    def shapes(self) -> np.ndarray:
        """(n_dofs, n_modes), unit norm, largest component real positive."""
        return np.stack([m.shape for m in self.modes], axis=1)

    @property
    def bending_share(self) -> np.ndarray | None:
        """(n_modes,) kinetic-energy fraction in bending; None for torsion-only structures."""
        if self.modes and self.modes[0].bending_share is None:
            return None
        return self._get("bending_share")

    @property
    def methods(self) -> tuple:
        return tuple(m.method for m in self.modes)

    @property
    def groups(self) -> np.ndarray:
        return self._get("group", int)

    @property
    def estimate(self) -> np.ndarray:
        return self._get("estimate")

    @property
    def converged(self) -> np.ndarray:
        return self._get("converged", bool)

    @property
    def all_converged(self) -> bool:
        return bool(np.all(self.converged))

    @property
    def p_orders(self) -> np.ndarray:
        """(n_modes, n_orders) roots per truncation degree (orders of each mode)."""
        return np.stack([m.p_orders for m in self.modes])

    def least_stable(self) -> ContinuedMode:
        return self.modes[int(np.argmax(self.damping))]


# --------------------------------------------------------------------------- sampling

class _Sampler:
    """aero samples at real k, cached by k; reduced to the groups on arrival."""

    def __init__(self, aero, aero_many, reduce):
        self.aero, self.aero_many, self.reduce = aero, aero_many, reduce
        self.cache = {}

    def __call__(self, ks) -> np.ndarray:
        ks = [float(k) for k in np.atleast_1d(ks)]
        new = sorted({k for k in ks if k not in self.cache})
        if new:
            if self.aero_many is not None:
                mats = np.asarray(self.aero_many(np.array(new)), dtype=complex)
            else:
                mats = np.stack([np.asarray(self.aero(k), dtype=complex) for k in new])
            if not np.all(np.isfinite(mats)):
                raise BadNumbers("aero returned non-finite values")
            for k, a in zip(new, mats):
                self.cache[k] = self.reduce(a)
        return np.stack([self.cache[k] for k in ks])        # (n_k, n_groups, m, m)


def _nodes(n):
    """Chebyshev points of the first kind on [-1, 1] (no endpoints), increasing."""
    return -np.cos(np.pi * (np.arange(n) + 0.5) / n)


@dataclass(frozen=True)
class _Window:
    kind: str                  # 'taylor' or 'puiseux'
    centre: float              # taylor: c; puiseux: k_cr
    scale: float               # taylor: w; puiseux: T = sqrt(H)
    side: int = 1              # puiseux: +1 (k > k_cr) or -1

    @property
    def t_lo(self):
        """puiseux: smallest sampled t (the samples avoid the solver's regularised k_cr)."""
        return _T_LO * self.scale

    def sample_k(self, n):
        x = _nodes(n)
        if self.kind == "taylor":
            return self.centre + self.scale * x
        t = self.t_lo + 0.5 * (self.scale - self.t_lo) * (x + 1.0)
        return self.centre + self.side * t ** 2

    @property
    def k_range(self):
        if self.kind == "taylor":
            return (self.centre - self.scale, self.centre + self.scale)
        ends = sorted((self.centre, self.centre + self.side * self.scale ** 2))
        return tuple(ends)

    def x_of(self, k):
        """Chebyshev variable of complex k and dx/dk."""
        k = complex(k)
        if self.kind == "taylor":
            return (k - self.centre) / self.scale, 1.0 / self.scale
        # principal sqrt of side (k - k_cr): the sheet reached from the real samples' side
        t = np.sqrt(complex(self.side * (k - self.centre)))
        span = self.scale - self.t_lo
        return 2.0 * (t - self.t_lo) / span - 1.0, (self.side / (2.0 * t)) * 2.0 / span


class _Fit:
    """Chebyshev interpolant of one group's (m, m) matrix on a Taylor window."""

    def __init__(self, window, values):
        self.window = window
        n = values.shape[0]
        v = cheb.chebvander(_nodes(n), n - 1)
        self.coef = np.linalg.solve(v, values.reshape(n, -1)).reshape(values.shape)

    def __call__(self, k, degree):
        x, dxdk = self.window.x_of(k)
        c = self.coef[:degree + 1]
        val = cheb.chebval(x, c)
        der = cheb.chebval(x, cheb.chebder(c)) * dxdk if degree > 0 else np.zeros_like(val)
        # chebval on an (n, m, m) array returns (m, m)
        return np.asarray(val, dtype=complex), np.asarray(der, dtype=complex)


class _RationalFit:
    """Least-squares rational fit N(x) / D(x) in the Puiseux variable (Chebyshev bases), with a
    common denominator D of degree ``poles`` for every entry of the group's (m, m) matrix.

    Linearised (Sanathanan-Koerner first step): D minimises sum_e ||(I - Pi_N) diag(y_e) V_D d||
    over ||d|| = 1, Pi_N the projector on degree-``degree`` numerators; then each N_e is the least-
    squares fit of D y_e.  A tiny penalty on D's non-constant coefficients makes D = 1 when the
    data are polynomial (otherwise D would be arbitrary: a spurious pole-zero pair).
    """

    def __init__(self, window, values, poles):
        self.window, self.poles = window, int(poles)
        n = values.shape[0]
        self.shape = values.shape[1:]
        self.x = _nodes(n)
        self.y = values.reshape(n, -1)
        self.cache = {}

    def every_other(self):
        """The same fit type on every other sample (an independent-ish sample set)."""
        out = _RationalFit.__new__(_RationalFit)
        out.window, out.poles, out.shape = self.window, self.poles, self.shape
        out.x, out.y, out.cache = self.x[1::2], self.y[1::2], {}
        return out

    def _coef(self, degree):
        if degree not in self.cache:
            x, y, m = self.x, self.y, self.poles
            vn = cheb.chebvander(x, degree)
            if m:
                vd = cheb.chebvander(x, m)
                q, _ = np.linalg.qr(vn)
                blocks = []
                for e in range(y.shape[1]):
                    b = y[:, e:e + 1] * vd
                    blocks.append(b - q @ (q.conj().T @ b))
                pen = _POLE_PENALTY * np.linalg.norm(y) * np.eye(m + 1)[1:]
                d = np.linalg.svd(np.vstack(blocks + [pen]), full_matrices=False)[2][-1].conj()
                d = d / d[np.argmax(np.abs(d))]
            else:
                d = np.ones(1, complex)
            den = cheb.chebval(x, d)
            num = np.linalg.lstsq(vn, y * den[:, None], rcond=None)[0]
            self.cache[degree] = (num, d)
        return self.cache[degree]

    def __call__(self, k, degree):
        x, dxdk = self.window.x_of(k)
        num, d = self._coef(degree)
        nv = cheb.chebval(x, num)
        nd = cheb.chebval(x, cheb.chebder(num)) if degree > 0 else np.zeros_like(nv)
        dv = cheb.chebval(x, d)
        dd = cheb.chebval(x, cheb.chebder(d)) if d.size > 1 else 0.0
        val = nv / dv
        der = (nd - val * dd) / dv * dxdk
        return (np.asarray(val, dtype=complex).reshape(self.shape),
                np.asarray(der, dtype=complex).reshape(self.shape))


# --------------------------------------------------------------------------- reduction by period

def _repeats(x, period):
    return x.size % period == 0 and np.allclose(x.reshape(-1, period), x[:period], rtol=1e-12,
                                                atol=0.0)


def _structure_repeats(structure, period):
    if structure.dofs != 1:
        return structure.n_blades % period == 0 and structure.repeats(period)
    return all(_repeats(x, period) for x in
               (structure.inertia, structure.freq_ratio, structure.damping))


def _reducer(period, n, dofs=1):
    if dofs != 1:
        if period in (1, 2):
            return lambda a: dof_group_coefficients(a, period, dofs)
        return lambda a: np.asarray(a, dtype=complex)[None]
    if period == 1:
        return lambda a: traveling_wave_coefficients(a)[:, None, None]
    if period == 2:
        return lambda a: pair_phase_coefficients(a)
    return lambda a: np.asarray(a, dtype=complex)[None]


def _detect_period(structure, a0, period):
    n, dofs = structure.n_blades, structure.dofs
    if period is not None:
        period = int(period)
        if period not in (1, 2, n) or n % period:
            raise ValueError(f"period must be 1, 2 or n_blades = {n}, got {period}")
        if not _structure_repeats(structure, period):
            raise ValueError(f"structure does not repeat every {period} blade(s)")
        _reducer(period, n, dofs)(a0)        # ValueError if A does not repeat
        return period
    for p in (1, 2):
        if n % p == 0 and _structure_repeats(structure, p):
            try:
                _reducer(p, n, dofs)(a0)
                return p
            except ValueError:
                pass
    return n


def _group_phases(period, n):
    m = n // period
    if period in (1, 2):
        return np.degrees(np.angle(np.exp(2j * np.pi * np.arange(m) / m)))
    return np.array([np.nan])


def _shape(period, n, group, vec, dofs=1):
    if dofs != 1:           # slots (d, p) of the group -> d N + P m + p, motion-major
        width = period if period in (1, 2) else n
        m = n // width
        v = (np.exp(2j * np.pi * group * np.arange(m) / m)[None, :, None]
             * vec.reshape(dofs, 1, width)).reshape(dofs * n)
    elif period == 1:
        v = np.exp(2j * np.pi * group * np.arange(n) / n)
    elif period == 2:
        m = n // 2
        v = (np.exp(2j * np.pi * group * np.arange(m) / m)[:, None] * vec[None, :]).reshape(n)
    else:
        v = vec
    v = v / np.linalg.norm(v)
    big = v[np.argmax(np.abs(v))]
    return v * (abs(big) / big)


def _branch_map(branch_points, period, n) -> dict:
    """{group: sorted array of k_cr} from resonance_crossings tuples, a mapping, or plain floats."""
    n_groups = n // period if period in (1, 2) else 1
    out = {g: [] for g in range(n_groups)}
    if branch_points is None:
        pass
    elif isinstance(branch_points, Mapping):
        for g, ks in branch_points.items():
            out[int(g)] = list(np.atleast_1d(np.asarray(ks, dtype=float)))
    else:
        items = list(branch_points)
        tuples = [it for it in items if np.ndim(it) != 0]
        # resonance_crossings of a period-1 cascade give blade phases sigma (multiples of 360/N);
        # a period-2 rotor's group is the pair phase beta = 2 sigma.  Recognised by a sigma off
        # the beta grid (an odd multiple of 360/N); otherwise the phases are taken as group phases.
        def off_grid(ph, step):
            r = ph / step
            return abs(r - round(r)) > 1e-6
        blade = (period == 2 and n_groups > 1 and
                 any(off_grid(float(it[1]), 360.0 / n_groups) for it in tuples) and
                 not any(off_grid(float(it[1]), 360.0 / n) for it in tuples))
        for item in items:
            if np.ndim(item) == 0:
                for g in out:
                    out[g].append(float(item))
                continue
            k, phase_deg = float(item[0]), float(item[1])
            if n_groups == 1:
                out[0].append(k)
            else:
                if blade:
                    phase_deg = 2.0 * phase_deg
                g = int(round(phase_deg / (360.0 / n_groups))) % n_groups
                out[g].append(k)
    return {g: np.array(sorted(v)) for g, v in out.items()}


# --------------------------------------------------------------------------- the two equations

def _newton(fun, p0, tol, max_iter):
    """Root of det M(p) from p0: (p, converged, M at the root)."""
    p = complex(p0)
    for _ in range(max_iter):
        m, dm = fun(p)
        try:
            step = -1.0 / np.trace(np.linalg.solve(m, dm))
        except np.linalg.LinAlgError:
            return p, True, m
        if not np.isfinite(step):
            return p, False, m
        p += step
        if abs(step) < tol:
            return p, True, fun(p)[0]
    return p, False, fun(p)[0]


_K_FLOOR = 0.8         # a Puiseux window below k_cr reaches down to (1 - _K_FLOOR) k_cr at most
PK_RELAXATION = (1.0, 0.5, 0.25, 0.1, 0.03)     # p-k frequency updates tried in turn on aero


def _pk_group(inertia, stiffness, g_of_k, k_ref, tol=1e-13, max_iter=200,
              relaxation=(1.0,)):
    """p-k (stability.p_k_method's iteration, MAC tracking) for one group: (p (m,), vec (m, m));
    inertia: (m,) or the group's mass matrix (m, m)."""
    c = AERO_FACTOR / k_ref ** 2

    def roots(nu):
        lam, vec = np.linalg.eig(_mass_solve(inertia, c * g_of_k(k_ref * nu) - np.diag(stiffness)))
        p = np.sqrt(lam)
        return np.where(p.imag < 0.0, -p, p), vec

    p, vec = roots(1.0)
    out_p, out_v = p.copy(), vec.copy()
    for i in range(p.size):
        for relax in relaxation:
            # next to a cusp the plain iteration (relax 1) can cycle: |d nu_new / d nu| > 1
            # where A has its square-root slope; under-relaxing the frequency at which A is
            # taken converges to the same fixed point (case 1, k_ref = 0.85)
            pi, vi, nu = p[i], vec[:, i], p[i].imag
            failure = f"p-k iteration did not converge at k_ref = {k_ref}"
            try:
                for _ in range(max_iter):
                    if not nu > 0.0:
                        raise NotConverged(f"p-k: a mode frequency reached {nu:.3g} <= 0")
                    pa, va = roots(nu)
                    mac = np.abs(vi.conj() @ va) / np.linalg.norm(va, axis=0)
                    j = int(np.argmax(mac))
                    pn, vi = pa[j], va[:, j]
                    done = abs(pn - pi) <= tol * abs(pn) and abs(pn.imag - nu) <= tol * abs(pn)
                    pi, nu = pn, nu + relax * (pn.imag - nu)
                    if done:
                        break
                else:
                    continue
            except (RuntimeError, np.linalg.LinAlgError) as e:
                failure = str(e)
                continue
            break
        else:
            raise NotConverged(failure)
        out_p[i], out_v[:, i] = pi, vi
    return out_p, out_v


# --------------------------------------------------------------------------- window planning

def _rho(z):
    """Bernstein-ellipse parameter of complex z for [-1, 1] (>= 1; 1 on the interval)."""
    z = complex(z)
    r = z + np.sqrt(z - 1.0) * np.sqrt(z + 1.0)
    return max(abs(r), 1.0 / abs(r))


def _taylor_ok(c, w, member, slack=1.0):
    """Member (target k, own branch points) fits the Taylor window (c, w)."""
    kt, br = member
    z = (kt - c) / w
    if abs(z.real) > _INNER * slack or abs(z.imag) > 1.0:
        return False
    rho_t = _rho(z)
    return all(rho_t / _rho((b - c) / w) <= _RATIO * slack for b in br)


def _taylor_window(members, w_max):
    """A shared Taylor window for members [(target k, own branch points)], or None."""
    lo, hi = min(m[0].real for m in members), max(m[0].real for m in members)
    w0 = max(w_max, max(abs(m[0].imag) for m in members))
    for s in _SHRINK:
        w = w0 * s
        if hi - lo > 2 * _INNER * w:
            continue
        cs = np.linspace(hi - _INNER * w, lo + _INNER * w, 101)
        cs = cs[np.argsort(np.abs(cs - 0.5 * (lo + hi)))]
        for c in cs:
            if all(_taylor_ok(c, w, m) for m in members):
                return _Window("taylor", float(c), float(w))
    return None


def _plan_taylor(items, w_max):
    """Greedy clustering of modes (sorted by Re k) into shared Taylor windows.

    items: {mode id: (target k, branch points)}; returns ({mode id: window}, [infeasible ids])."""
    order = sorted(items, key=lambda i: items[i][0].real)
    assign, failed, cluster, window = {}, [], [], None
    for i in order:
        trial = _taylor_window([items[j] for j in cluster + [i]], w_max) if cluster else None
        if trial is not None:
            cluster, window = cluster + [i], trial
            continue
        for j in cluster:
            assign[j] = window
        alone = _taylor_window([items[i]], w_max)
        if alone is None:
            failed.append(i)
            cluster, window = [], None
        else:
            cluster, window = [i], alone
    for j in cluster:
        assign[j] = window
    return assign, failed


def _puiseux_window(k0, delta, branches, width):
    """Window on the side of k0 of its nearest branch point."""
    b = float(branches[np.argmin(np.abs(branches - k0))])
    side = 1 if k0 >= b else -1
    need = abs(complex(k0 - b, delta)) / _INNER ** 2         # target t within 0.75 T
    beyond = [x for x in branches if side * (x - b) > 0]
    limit = 0.5 * min(abs(x - b) for x in beyond) if beyond else np.inf
    h = min(max(width, need), max(limit, need))
    if side < 0:            # below the branch point: the samples must stay at k > 0 (a target
        h = min(h, _K_FLOOR * b)        # that far off is then reported as not converged)
    return _Window("puiseux", b, float(np.sqrt(h)), side)


# --------------------------------------------------------------------------- the stages

ModeId = tuple          # (group, index within the group)


@dataclass
class Problem:
    """The reduced characteristic equation at k_ref, and what every stage shares: the groups
    (period P: waves, pair phases or the full rotor), their structure terms and branch points,
    the sampler of A and the fits made so far (one per window, group and pole count)."""

    k_ref: float
    period: int
    n_blades: int
    inertia: np.ndarray          # (width,) per blade of a group (per slot: uncoupled masses)
    freq: np.ndarray
    damp: np.ndarray
    phases: np.ndarray           # group phases (deg; NaN for the full problem)
    branches: dict               # group -> sorted k_cr
    sampler: _Sampler
    method: str = "auto"
    n_nodes: int = 14
    half_width: float = 0.02
    puiseux_width: float = 0.04
    orders: tuple = ()
    converged_tol: float = 1e-6
    tol: float = 1e-12
    max_iter: int = 60
    fits: dict = field(default_factory=dict)
    dofs: int = 1
    mass_matrix: np.ndarray | None = None     # bending-torsion: the group's (width, width) M_s

    @property
    def width(self) -> int:
        """Degrees of freedom of a group: P (or N) blades times dofs."""
        return self.dofs * (self.period if self.period in (1, 2) else self.n_blades)

    @property
    def n_groups(self) -> int:
        return self.dofs * self.n_blades // self.width

    @property
    def mass(self) -> np.ndarray:
        """What _pk_group takes: the inertias (torsion) or the group's mass matrix."""
        return self.inertia if self.mass_matrix is None else self.mass_matrix

    @property
    def stiff_h(self) -> np.ndarray:
        """p-k (hysteretic) stiffness (1 + 2 i g) I f^2 per blade of a group."""
        return (1.0 + 2j * self.damp) * self.inertia * self.freq ** 2

    @property
    def c(self) -> float:
        return AERO_FACTOR / self.k_ref ** 2

    def fit(self, window, g, poles=None):
        """The group's A on a window: Chebyshev (Taylor) or rational in t (Puiseux) with
        `poles` poles (default _POLES, read at the call)."""
        poles = _POLES if poles is None else poles
        key = (window, g, poles if window.kind == "puiseux" else None)
        if key not in self.fits:
            if window.kind == "taylor":
                self.fits[key] = _Fit(window, self.sampler(window.sample_k(self.n_nodes))[:, g])
            else:
                vals = self.sampler(window.sample_k(_OVERSAMPLE * self.n_nodes))[:, g]
                self.fits[key] = _RationalFit(window, vals, poles)
        return self.fits[key]

    def targets(self, pk, mids) -> dict:
        """{mode: (complex k its root continues A to, the group's branch points)}."""
        return {mid: (complex(self.k_ref * pk[mid][0].imag, -self.k_ref * pk[mid][0].real),
                      self.branches[mid[0]]) for mid in mids}


def setup_problem(structure: Structure, aero, k_ref: float, *, period=None,
                  branch_points=None, aero_many=None, **settings) -> Problem:
    """Stage 0: detect the period from the structure and A(k_ref), reduce, map branch points."""
    n, dofs = structure.n_blades, structure.dofs
    nd = structure.n_dofs
    first = np.asarray(aero_many(np.array([k_ref]))[0] if aero_many is not None else aero(k_ref),
                       dtype=complex)
    if first.shape != (nd, nd):
        raise ValueError(f"aero must return shape ({nd}, {nd}), got {first.shape}")
    period = _detect_period(structure, first, period)
    reduce = _reducer(period, n, dofs)
    sampler = _Sampler(aero, aero_many, reduce)
    sampler.cache[k_ref] = reduce(first)
    width = period if period in (1, 2) else n
    if dofs == 1:
        return Problem(k_ref, period, n, structure.inertia[:width], structure.freq_ratio[:width],
                       structure.damping[:width], _group_phases(period, n),
                       _branch_map(branch_points, period, n), sampler, **settings)
    slots = group_slots(n, width, dofs)
    return Problem(k_ref, period, n, structure.dof_mass[slots], structure.dof_freq[slots],
                   structure.dof_damping[slots], _group_phases(period, n),
                   _branch_map(branch_points, period, n), sampler, **settings, dofs=dofs,
                   mass_matrix=structure.mass_matrix()[np.ix_(slots, slots)])


def pk_seeds(problem: Problem) -> dict:
    """Stage 1: {mode: (p, vec)}, the p-k roots of each group on A(k_ref) (the starting guesses
    that decide where each mode's window goes)."""
    a_ref = problem.sampler.cache[problem.k_ref]
    pk = {}
    for g in range(problem.n_groups):
        p0, v0 = _pk_group(problem.mass, problem.stiff_h, lambda k, g=g: a_ref[g],
                           problem.k_ref, tol=1e-10)
        for i in range(problem.width):
            pk[(g, i)] = (p0[i], v0[:, i])
    return pk


def plan_windows(problem: Problem, pk, mids, forced=None) -> dict:
    """Stage 2: {mode: window}: shared Taylor windows where the group's branch points allow,
    else a Puiseux window on the mode's side of its nearest branch point."""
    items = problem.targets(pk, mids)
    kind = forced or problem.method
    assign, failed = ({}, list(items)) if kind == "puiseux" else _plan_taylor(items,
                                                                              problem.half_width)
    for mid in failed:
        kt, br = items[mid]
        if br.size and kind != "taylor":
            assign[mid] = _puiseux_window(kt.real, abs(kt.imag), br, problem.puiseux_width)
        elif kind == "puiseux":
            raise ValueError(f"method 'puiseux' needs a branch point for group {mid[0]}")
        else:          # forced Taylor next to a branch point: the widest window short of it
            gap = np.min(np.abs(br - kt.real)) if br.size else np.inf
            w = min(max(problem.half_width, abs(kt.imag)), 0.9 * gap)
            assign[mid] = _Window("taylor", kt.real, float(w))
    return assign


def _still_fits(problem: Problem, window, item) -> bool:
    kt, br = item
    if window.kind == "taylor":
        return _taylor_ok(window.centre, window.scale, item, slack=1.2) or \
            problem.method == "taylor"
    lo, hi = window.k_range
    return lo < kt.real < hi


def pk_on_windows(problem: Problem, pk, assign) -> dict:
    """The p-k root of each mode with its group's A from its window's fit (falling back to A
    itself, and to under-relaxed iterations where the plain one cycles next to a cusp)."""
    out = {}
    for mid in pk:
        g, _ = mid
        f = problem.fit(assign[mid], g)
        on_fit = (lambda k, f=f: f(k, problem.n_nodes - 1)[0])
        on_aero = (lambda k, g=g: problem.sampler([k])[0, g])
        # the window's fit first; where that iteration leaves the fit's validity, aero
        # itself; where the plain iteration cycles next to a cusp, under-relaxed, on aero
        # and then on the fit (not before: a fit can have a spurious relaxed fixed point
        # outside its window, which took case 5 at k_ref 0.9 to a wrong root)
        tries = [(on_fit, 1e-13, (1.0,)), (on_aero, 1e-12, (1.0,)),
                 (on_aero, 1e-12, PK_RELAXATION), (on_fit, 1e-13, PK_RELAXATION)]
        for g_of_k, tol_pk, relax in tries:
            try:
                with np.errstate(all="ignore"):
                    p, v = _pk_group(problem.mass, problem.stiff_h, g_of_k, problem.k_ref,
                                     tol=tol_pk, relaxation=relax)
                break
            except (np.linalg.LinAlgError, RuntimeError, ValueError):
                pass
        else:
            # no p-k on this window (e.g. case 5 at k_ref 0.85: a fit's iteration met NaN, aero
            # did not converge): the mode keeps its seed, from which the root's Newton either
            # converges (a root of the continued aerodynamics all the same) or the mode is
            # reported not converged, instead of failing every mode
            out[mid] = pk[mid]
            continue
        # the group's root on this window that tracks mode i
        j = int(np.argmax(np.abs(pk[mid][1].conj() @ v) - 1e-3 * np.abs(p - pk[mid][0])))
        out[mid] = (p[j], v[:, j])
    return out


def settle_windows(problem: Problem, pk, rounds: int = 4) -> tuple:
    """Stage 2, iterated: plan, p-k on the windows, re-plan the modes whose root left its
    window; (pk on the windows, {mode: window})."""
    assign = plan_windows(problem, pk, list(pk))
    for _ in range(rounds):
        pk = pk_on_windows(problem, pk, assign)
        items = problem.targets(pk, list(pk))
        moved = [mid for mid in pk if not _still_fits(problem, assign[mid], items[mid])]
        if not moved:
            break
        assign.update(plan_windows(problem, pk, moved))
    return pk, assign


@dataclass(frozen=True)
class RootSolve:
    """Stage 3's answer for one mode on one window: the root at each order, the estimate of
    its error, convergence and the characteristic matrix at the root (its null vector is the
    mode shape)."""

    window: _Window
    p_orders: np.ndarray
    estimate: float
    converged: bool
    matrix: np.ndarray


def _root(problem: Problem, f, deg, p_start):
    """Newton on det M(p) with A continued by the fit f at degree deg."""
    k_ref, c = problem.k_ref, problem.c
    inertia, damp, freq = problem.inertia, problem.damp, problem.freq

    mass = problem.mass_matrix

    def fun(p):
        kk = -1j * k_ref * p
        val, der = f(kk, deg)
        if mass is None:
            m = np.diag(inertia * (p * p + 2 * damp * freq * p + freq ** 2)) - c * val
            dm = np.diag(inertia * (2 * p + 2 * damp * freq)) + 1j * c * k_ref * der
        else:           # M_s p^2 + diag(m (2 g f p + f^2)) - c A
            m = mass * (p * p) + np.diag(inertia * (2 * damp * freq * p + freq ** 2)) - c * val
            dm = 2 * p * mass + np.diag(inertia * 2 * damp * freq) + 1j * c * k_ref * der
        return m, dm
    p, ok, mat = _newton(fun, p_start, problem.tol, problem.max_iter)
    return (p if ok else complex(np.nan, np.nan)), ok, mat


def solve_root(problem: Problem, mid, window, p_start) -> RootSolve:
    """Stage 3: the continued root of mode `mid` on `window` from p_start, at every order; for
    Puiseux the estimate also covers one more pole and every other sample."""
    g, _ = mid
    orders = problem.orders
    f = problem.fit(window, g)
    results = [_root(problem, f, deg, p_start) for deg in orders]
    p_orders = np.array([r[0] for r in results])
    est = abs(p_orders[-1].real - p_orders[-2].real)
    ok = results[-1][1] and results[-2][1]
    if window.kind == "puiseux":
        # the same samples with one more pole: the estimate covers the rational type too
        q, ok_q, _ = _root(problem, problem.fit(window, g, _POLES + 1), orders[-1], p_start)
        est = max(est, abs(q.real - p_orders[-1].real))
        ok = ok and ok_q
        # and every other sample (a different sample set at lower degree)
        half = problem.fit(window, g).every_other()
        q, ok_q, _ = _root(problem, half, min(orders[-1], half.x.size - _POLES - 3), p_start)
        est = max(est, abs(q.real - p_orders[-1].real))
        ok = ok and ok_q
    est = float(est) if np.isfinite(est) else np.inf
    return RootSolve(window, p_orders, est, bool(ok and est <= problem.converged_tol),
                     results[-1][2])


def _consistent(window, p, k_ref) -> bool:
    """A Puiseux root lies on the side of k_cr whose sheet it was computed on."""
    return window.kind != "puiseux" or window.side * (k_ref * p.imag - window.centre) >= 0


def settle_root(problem: Problem, mid, window, p_start) -> RootSolve:
    """Stage 3 with its fallbacks: a Taylor root that did not converge next to a branch point
    is tried on a Puiseux window; a Puiseux root that crossed k_cr on the other sheet."""
    best = solve_root(problem, mid, window, p_start)
    if (problem.method == "auto" and not best.converged and window.kind == "taylor"
            and problem.branches[mid[0]].size):
        alt = plan_windows(problem, {mid: (p_start, None)}, [mid], forced="puiseux")[mid]
        if alt.kind == "puiseux":
            other = solve_root(problem, mid, alt, p_start)
            if other.estimate < best.estimate:
                best = other
    if not _consistent(best.window, best.p_orders[-1], problem.k_ref):
        # the root crossed k_cr: the sheet continued across the real axis on its own side
        w = best.window
        other = solve_root(problem, mid, _Window("puiseux", w.centre, w.scale, -w.side),
                           p_start)
        if _consistent(other.window, other.p_orders[-1], problem.k_ref) and \
                np.isfinite(other.estimate):
            best = other
    return best


def _mode(problem: Problem, mid, pk, solved: RootSolve) -> ContinuedMode:
    g, width, win = mid[0], problem.width, solved.window
    p, mat = solved.p_orders[-1], solved.matrix
    if width == 1:
        vec = np.ones(1, complex)
    else:
        vec = np.linalg.svd(mat)[2][-1].conj() if np.all(np.isfinite(mat)) else \
            np.full(width, np.nan, complex)
    bending = None
    if problem.dofs != 1:
        energy = problem.inertia * np.abs(vec) ** 2
        bending = float(energy[:width // problem.dofs].sum() / energy.sum())
    return ContinuedMode(
        p=complex(p), p_pk=complex(pk[mid][0]), k=complex(-1j * problem.k_ref * p),
        shape=_shape(problem.period, problem.n_blades, g, vec, problem.dofs), group=g,
        group_phase_deg=None if problem.period not in (1, 2) else float(problem.phases[g]),
        method=win.kind, orders=problem.orders, p_orders=solved.p_orders,
        estimate=solved.estimate, converged=solved.converged, window=win.k_range,
        branch_point=win.centre if win.kind == "puiseux" else None, bending_share=bending)


# --------------------------------------------------------------------------- main entry

def continued_roots(structure: Structure, aero: Callable[[float], np.ndarray], k_ref: float, *,
                    period: int | None = None, branch_points=None,
                    aero_many: Callable[[np.ndarray], np.ndarray] | None = None,
                    method: str = "auto", n_nodes: int = 14, half_width: float = 0.02,
                    puiseux_width: float = 0.04, orders: Sequence[int] | None = None,
                    converged_tol: float = 1e-6, tol: float = 1e-12,
                    max_iter: int = 60) -> ContinuedRoots:
    """Roots p of the time-domain characteristic equation at k_ref, A continued off the real axis.

    aero(k) -> (N, N) complex at real k (or aero_many(ks) -> (n_k, N, N)); samples are cached;
    for a bending-torsion structure (2N, 2N) load matrices (conventions.MOTIONS order).
    period: 1, 2 or n_blades (full); None detects it from the structure and A(k_ref).
    branch_points: square-root branch points of A on the real axis: resonance_crossings output
    [(k, phase_deg, family), ...] (mapped to the group with that phase), a mapping
    {group: [k, ...]}, or plain floats (every group).
    method: 'auto' (Taylor, Puiseux near a known branch point or when Taylor does not converge),
    'taylor' or 'puiseux' (forced; 'puiseux' needs a branch point of the group).
    n_nodes: real samples per window (Chebyshev points); half_width: largest Taylor window
    half-width w (k units); puiseux_width: default one-sided Puiseux extent H (k units).
    orders: truncation degrees reported (default the last 5 up to n_nodes - 1; Puiseux: numerator
    degrees of the rational fit).
    Newton to |dp| < tol; converged = Newton converged at the two highest orders and the estimate
    (|d(highest) - d(next)|, for Puiseux the largest change also with one more pole and with every
    other sample) <= converged_tol.
    Stages: setup_problem, pk_seeds, settle_windows (plan_windows, pk_on_windows), settle_root
    (solve_root) per mode.
    """
    if not callable(aero) and aero_many is None:
        raise ValueError("aero must be a callable aero(k) -> (N, N) (or give aero_many)")
    if method not in ("auto", "taylor", "puiseux"):
        raise ValueError(f"method must be 'auto', 'taylor' or 'puiseux', got {method!r}")
    k_ref = float(k_ref)
    if not (np.isfinite(k_ref) and k_ref > 0):
        raise ValueError(f"k_ref must be > 0, got {k_ref}")
    n_nodes = int(n_nodes)
    if n_nodes < 4:
        raise ValueError(f"n_nodes must be >= 4, got {n_nodes}")
    orders = tuple(range(max(1, n_nodes - 5), n_nodes)) if orders is None else \
        tuple(sorted(int(o) for o in orders))
    if len(orders) < 2 or orders[0] < 0 or orders[-1] > n_nodes - 1:
        raise ValueError(f"orders must hold >= 2 degrees in [0, {n_nodes - 1}], got {orders}")
    problem = setup_problem(structure, aero, k_ref, period=period, branch_points=branch_points,
                            aero_many=aero_many, method=method, n_nodes=n_nodes,
                            half_width=half_width, puiseux_width=puiseux_width, orders=orders,
                            converged_tol=converged_tol, tol=tol, max_iter=max_iter)
    pk, assign = settle_windows(problem, pk_seeds(problem))
    modes = [_mode(problem, mid, pk, settle_root(problem, mid, assign[mid], pk[mid][0]))
             for mid in sorted(pk, key=lambda m: (m[0], pk[m][0].imag))]
    return ContinuedRoots(k_ref, problem.period, tuple(modes), len(problem.sampler.cache),
                          np.array(sorted(problem.sampler.cache)))
