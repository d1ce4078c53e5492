"""Flutter from tip timing alone: modal frequency, interblade phase and damping from the probes.

Model.  Blade j's tip deflection seen at probe p in revolution n, at its arrival time t (what
the probes measure, so the samples' times are exact, ramps included):

    x_pjn = o_pj + Re sum_k c_k exp(omega_0 lambda_k (t - t_mid) + i j sigma_k) + noise,

one term per travelling wave sigma_k = 2 pi m_k / N (alpha_j ~ exp(i j sigma), sigma > 0
forward; blade j + 1 passes a probe after blade j), lambda = d + i nu (paper eq. 8:
i omega / omega_0 = d + i nu, d > 0 unstable), o_pj a static offset per probe and blade.  A
rotor of period 2 gives two terms of one wave (two modes of a pair group); a term is a
(wave, pole) pair and ``modes`` lists terms.

Aliasing.  Each blade is seen once per revolution by each probe.  With constant speed Omega the
arrival of blade j at probe p is t = (2 pi n + theta_p - beta_0 + 2 pi j / N) / Omega, so the
shift lambda -> lambda + i k Omega / omega_0 with sigma -> sigma - 2 pi k / N (an engine-order
shift k) changes sample (p, j, n) by exp(i k (theta_p - beta_0)) only: the blades and the
revolutions cannot see it, only the probes can, and only if exp(i k theta_p) is not the same
for every probe.  The conjugate term gives the mirror alias nu' = k Omega / omega_0 - nu,
sigma' = -sigma - 2 pi k / N with the same condition.  With the frequencies searched in
nu in [nu_lo, nu_hi], i.e. engine orders [E_lo, E_hi], the shifts that matter are
1 <= k <= E_hi - E_lo (direct) and 2 E_lo <= k <= 2 E_hi (mirror), and the layout resolves the
aliasing (and with it the nodal diameter) iff

    mu(k) = |(1/P) sum_p exp(i k theta_p)| < 1   for each of those k.

One probe never does; two probes Delta apart fail where k Delta is a multiple of 360 deg;
P equally spaced probes fail at k = P.  1 - max mu is the layout's margin (noise is amplified
by about 1 / sqrt(1 - mu^2) between aliases); near-degenerate layouts are caught by comparing
the fit of the least-stable term with its aliases (``ambiguous``).

Method.  Offsets are projected out (group means; Frisch-Waugh-Lovell), terms are found one at a
time (CLEAN): the least-squares power of one term over a grid of (sigma, nu) on a window of
DETECT_REVOLUTIONS revolutions, the strongest above DETECTION_THRESHOLD noise variances is
added and all terms are refitted together by variable projection (amplitudes linear,
Levenberg-Marquardt on the poles with Kaufman's Jacobian); the window then grows fourfold at a
time to the whole record (each stage starts from the last, so the frequency is never further
from the optimum than the window's resolution), and the other end of the record is searched
for terms it still lacks.  Standard errors from the Jacobian and the residual (white noise).

Verdict.  The least-stable term (largest d) is stable if d + 3 std < 0, unstable if
d - 3 std > 0, and undetermined otherwise (``stable`` None, with the reason): never a
verdict the data do not support.
"""
from dataclasses import asdict, dataclass, field

import numpy as np
import scipy.linalg

from ..conventions import wave_direction, wrap_deg
from ..errors import BadInput, ComputationFailed

MIN_REVOLUTIONS = 8          # see check_record
MAX_REVOLUTIONS = 1000       # analysed at most (the first ones): 6 s, 18 MB (120: 1.1 s)
DETECT_REVOLUTIONS = 16      # first detection window
NOISE_BLOCK = 4             # revolutions per block of the noise-floor estimate
OVERSAMPLE = 4               # frequency grid points per resolution 2 pi / (omega_0 T)
DETECTION_THRESHOLD = 40.0   # a term's LS power over the noise variance (chi^2_2: mean 2;
                             # the largest of ~1e4 noise-only cells ~ 2 ln 1e4 = 18)
DYNAMIC_RANGE = 1e-4         # terms below this power fraction of the strongest are not sought:
                             # the probes' geometric nonlinearity (alpha tan(xi) relative, 1.7 %
                             # at alpha = 0.01) and the motion's interpolation leave such terms
HARMONIC_RATIO = 10.0        # a product term is this much weaker than both its factors
AMBIGUITY_THRESHOLD = 25.0   # an alias within this many noise variances of RSS: ambiguous
DEGENERATE = 1.0 - 1e-6      # mu(k) at or above: the layout cannot resolve shift k
Z_VERDICT = 3.0
DEFAULT_BAND = (0.5, 1.5)    # omega / omega_0 searched
MAX_EXPONENT = 300.0


# ---------------------------------------------------------------- probe layout

def alias_shifts(eo_lo: float, eo_hi: float) -> np.ndarray:
    """Engine-order shifts k > 0 that alias a frequency in [eo_lo, eo_hi] onto another one
    there (direct 1..E_hi-E_lo, mirror 2 E_lo..2 E_hi)."""
    direct = np.arange(1, int(np.floor(eo_hi - eo_lo)) + 1)
    mirror = np.arange(int(np.ceil(2 * eo_lo)), int(np.floor(2 * eo_hi)) + 1)
    return np.union1d(direct, mirror[mirror > 0]).astype(int)


def alias_coherence(probes_deg, shifts) -> np.ndarray:
    """mu(k) = |mean_p exp(i k theta_p)| for each shift k (1: the probes cannot tell k)."""
    theta = np.radians(np.asarray(probes_deg, dtype=float))
    return np.abs(np.exp(1j * np.outer(shifts, theta)).mean(axis=1))


@dataclass(frozen=True)
class LayoutCheck:
    eo_band: tuple
    shifts: np.ndarray
    coherence: np.ndarray

    @property
    def margin(self) -> float:
        """1 - max mu(k): 0 for a layout that cannot resolve some alias."""
        return float(1.0 - self.coherence.max()) if self.coherence.size else 1.0

    @property
    def worst_shift(self) -> int | None:
        return int(self.shifts[np.argmax(self.coherence)]) if self.shifts.size else None


def check_layout(probes_deg, eo_lo: float, eo_hi: float) -> LayoutCheck:
    """BadInput if the probes cannot resolve the aliasing in engine orders [eo_lo, eo_hi]."""
    probes = np.asarray(probes_deg, dtype=float)
    if probes.size < 2:
        raise BadInput(f"one probe ({probes[0]:g} deg) cannot resolve the aliasing of an "
                       "asynchronous response: at least 2 probes at unequal spacing")
    shifts = alias_shifts(eo_lo, eo_hi)
    mu = alias_coherence(probes, shifts)
    check = LayoutCheck((float(eo_lo), float(eo_hi)), shifts, mu)
    if mu.size and mu.max() >= DEGENERATE:
        k = check.worst_shift
        raise BadInput(
            f"probes at {', '.join(f'{a:g}' for a in probes)} deg cannot resolve the nodal "
            f"diameter: an engine-order shift of {k} (engine orders {eo_lo:.3g}-{eo_hi:.3g}) "
            f"looks the same at every probe (k x spacing a multiple of 360 deg); move a probe")
    return check


# ---------------------------------------------------------------- samples

@dataclass(frozen=True)
class Samples:
    """Valid samples sorted by (probe, blade) group: t = omega_0 (toa - t_mid) (rad), blade
    index, group index, deflection x (um), revolution; groups' start indices and counts."""

    t: np.ndarray
    blade: np.ndarray
    group: np.ndarray
    x: np.ndarray
    rev: np.ndarray
    n_blades: int
    starts: np.ndarray = field(init=False)
    counts: np.ndarray = field(init=False)

    def __post_init__(self):
        _, starts, counts = np.unique(self.group, return_index=True, return_counts=True)
        object.__setattr__(self, "starts", starts)
        object.__setattr__(self, "counts", counts)

    @classmethod
    def of(cls, data, t_mid: float) -> "Samples":
        r, p, n = data.toa_s.shape
        ok = np.isfinite(data.toa_s) & np.isfinite(data.deflection_um)
        rev, probe, blade = np.nonzero(ok)
        order = np.lexsort((rev, blade, probe))
        rev, probe, blade = rev[order], probe[order], blade[order]
        t = data.omega_0_rad_s * (data.toa_s[rev, probe, blade] - t_mid)
        return cls(t, blade, probe * n + blade, data.deflection_um[rev, probe, blade], rev, n)

    @property
    def size(self) -> int:
        return self.t.size

    def window(self, lo: int, hi: int) -> "Samples":
        keep = (self.rev >= lo) & (self.rev < hi)
        return Samples(self.t[keep], self.blade[keep], self.group[keep], self.x[keep],
                       self.rev[keep], self.n_blades)

    def demean(self, m: np.ndarray) -> np.ndarray:
        """Remove each group's mean from the rows of m (samples on axis 0)."""
        sums = np.add.reduceat(m, self.starts, axis=0)
        shape = (-1,) + (1,) * (m.ndim - 1)
        return m - np.repeat(sums / self.counts.reshape(shape), self.counts, axis=0)

    @property
    def dof_offsets(self) -> int:
        return self.starts.size


# ---------------------------------------------------------------- variable projection

@dataclass
class Term:
    """One travelling-wave term: wave index m (sigma = 2 pi m / N), pole lam = d + i nu."""

    m: int
    lam: complex


@dataclass
class Fit:
    terms: list
    beta: np.ndarray        # complex amplitudes c_k (um at t = t_mid)
    rss: float
    dof: int
    jtj: np.ndarray         # J^T J of the residual's Jacobian in (d_k, nu_k), (2K, 2K)
    residual: np.ndarray

    @property
    def noise_var(self) -> float:
        return self.rss / max(self.dof, 1)

    def covariance(self) -> np.ndarray:
        return self.noise_var * np.linalg.pinv(self.jtj)


def _exponentials(s: Samples, ms, lam):
    sigma = 2 * np.pi * np.asarray(ms) / s.n_blades
    z = np.outer(s.t, lam) + 1j * np.outer(s.blade, sigma)
    return np.exp(np.clip(z.real, -MAX_EXPONENT, MAX_EXPONENT) + 1j * z.imag)


def _solve_gram(g: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Solve g y = rhs for a symmetric positive semi-definite Gram matrix (scaled; lstsq if
    it is singular)."""
    d = np.sqrt(np.maximum(np.diag(g), 1e-300))
    gs = g / np.outer(d, d)
    rs = rhs / (d[:, None] if rhs.ndim == 2 else d)
    try:
        y = scipy.linalg.solve(gs, rs, assume_a="pos")
    except (np.linalg.LinAlgError, ValueError):
        y = np.linalg.lstsq(gs, rs, rcond=None)[0]
    return y / (d[:, None] if rhs.ndim == 2 else d)


@dataclass
class _Projection:
    beta: np.ndarray        # complex amplitudes (K,)
    resid: np.ndarray       # (S,)
    jtj: np.ndarray         # J^T J of the residual's Jacobian (Kaufman), (2K, 2K)
    jtr: np.ndarray         # J^T r, (2K,)

    @property
    def rss(self) -> float:
        return float(self.resid @ self.resid)


def _project(s: Samples, xd: np.ndarray, ms, lam) -> _Projection:
    """Amplitudes, residual and the normal equations of the poles' Kaufman Jacobian
    J = -P_perp (dPhi/dtheta) beta, theta = (d_1, nu_1, d_2, ...), all from one Gram matrix
    (tall products are slow on this BLAS; the residual itself is formed exactly)."""
    e = _exponentials(s, ms, lam)
    k = e.shape[1]
    if k == 0:
        return _Projection(np.zeros(0, complex), xd, np.zeros((0, 0)), np.zeros(0))
    phi = s.demean(np.hstack([e.real, e.imag]))
    g = phi.T @ phi
    coef = _solve_gram(g, phi.T @ xd)
    resid = xd - phi @ coef
    a, b = coef[:k], coef[k:]
    # d Phi / d d_k beta = t (a Re e + b Im e); d Phi / d nu_k beta = t (-a Im e + b Re e)
    dd = s.t[:, None] * (a * e.real + b * e.imag)
    dn = s.t[:, None] * (-a * e.imag + b * e.real)
    deriv = s.demean(np.stack([dd, dn], axis=2).reshape(s.size, 2 * k))
    m = np.hstack([phi, deriv])
    gram = m.T @ m
    g_pd, g_dd = gram[:2 * k, 2 * k:], gram[2 * k:, 2 * k:]
    jtj = g_dd - g_pd.T @ _solve_gram(g, g_pd)
    return _Projection(a - 1j * b, resid, 0.5 * (jtj + jtj.T), -(deriv.T @ resid))


LM_STEPS = 200               # final fit
LM_STEPS_STAGE = 40          # detection and window stages (the next stage goes on from here)


def _levenberg_marquardt(evaluate, theta, tight: bool):
    """Minimise the residual's RSS over theta (Levenberg-Marquardt on the normal equations)."""
    tol = 1e-14 if tight else 1e-7
    cur = evaluate(theta)
    mu = 1e-3
    for _ in range(LM_STEPS if tight else LM_STEPS_STAGE):
        diag = np.maximum(np.diag(cur.jtj), 1e-300)
        step = -_solve_gram(cur.jtj + mu * np.diag(diag), cur.jtr)
        new_theta = theta + step
        new = evaluate(new_theta)
        if np.isfinite(new.rss) and new.rss <= cur.rss:
            gain = cur.rss - new.rss
            theta, cur, mu = new_theta, new, max(mu / 3.0, 1e-12)
            small = np.all(np.abs(step) <= tol * (np.abs(theta) + 1e-6))
            if small or gain <= tol * tol * max(cur.rss, 1e-300) or cur.rss == 0.0:
                break
        else:
            mu *= 4.0
            if mu > 1e12:
                break
    return theta, cur


def fit_terms(s: Samples, terms: list, *, tight: bool = False) -> Fit:
    """Refine all poles together (amplitudes projected out); returns the Fit."""
    xd = s.demean(s.x)
    ms = [t.m for t in terms]

    def evaluate(theta):
        return _project(s, xd, ms, theta[0::2] + 1j * theta[1::2])

    theta = np.ravel([[t.lam.real, t.lam.imag] for t in terms])
    theta, proj = _levenberg_marquardt(evaluate, theta, tight) if terms else \
        (theta, evaluate(theta))
    new = [Term(m, complex(theta[2 * i], theta[2 * i + 1])) for i, m in enumerate(ms)]
    dof = s.size - s.dof_offsets - 4 * len(terms)
    return Fit(new, proj.beta, proj.rss, dof, proj.jtj, proj.resid)


# ---------------------------------------------------------------- detection

def _periodograms(s: Samples, resid: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """Least-squares power of one term (wave m, frequency nu, no growth) in the residual, for
    every wave m at once (N, Q): exp(i (nu t + j sigma_m)) = exp(i nu t) exp(i j sigma_m), so
    sums over the samples are sums over (probe, blade) groups of sums of exp(i nu t)."""
    e = np.exp(1j * np.outer(nu, s.t))                          # (Q, S)
    a = np.add.reduceat(e * resid, s.starts, axis=1)            # (Q, G): sum r e^{i nu t}
    b = np.add.reduceat(e * e, s.starts, axis=1)                # sum e^{2 i nu t}
    c = np.add.reduceat(e, s.starts, axis=1)                    # sum e^{i nu t}
    blade = s.blade[s.starts]
    ph = np.exp(2j * np.pi * np.outer(blade, np.arange(s.n_blades)) / s.n_blades)   # (G, N)
    z = a @ ph                                                  # (Q, N): sum r e^{i theta}
    w = b @ (ph * ph)                                           # sum e^{2 i theta}
    g = c[:, :, None] * ph[None]                                # (Q, G, N) group sums
    inv = 1.0 / s.counts[None, :, None]
    gc, gs = g.real, g.imag
    cc = 0.5 * (s.size + w.real) - (gc * gc * inv).sum(axis=1)
    ss = 0.5 * (s.size - w.real) - (gs * gs * inv).sum(axis=1)
    cs = 0.5 * w.imag - (gc * gs * inv).sum(axis=1)
    xc, xs = z.real, z.imag
    det = cc * ss - cs * cs
    with np.errstate(divide="ignore", invalid="ignore"):
        power = (ss * xc * xc - 2 * cs * xc * xs + cc * xs * xs) / det
    return np.where(det > 1e-9 * np.maximum(cc * ss, 1e-300), power, 0.0).T


def _noise_floor(s: Samples, fit) -> float:
    """The noise variance: the smallest mean-square residual over blocks of NOISE_BLOCK
    revolutions (the residual of the whole window still holds the terms not yet found, which
    would raise the threshold above them: a decay's strongly damped modes, a flutter's early
    revolutions), never above the whole window's."""
    scale = s.size / max(fit.dof, 1)
    blocks = (s.rev - s.rev.min()) // NOISE_BLOCK
    sums = np.bincount(blocks, fit.residual ** 2)
    counts = np.bincount(blocks)
    full = counts >= 0.5 * counts.max()
    return float(min(fit.noise_var, scale * np.min(sums[full] / counts[full])))


def _grid(s: Samples, band) -> np.ndarray:
    span = s.t.max() - s.t.min()
    step = 2 * np.pi / (OVERSAMPLE * span)
    return np.arange(band[0], band[1] + step / 2, step)


def _detect(s: Samples, terms: list, band, max_terms: int) -> list:
    """Add terms one at a time (CLEAN) while the strongest is above the threshold."""
    grid = _grid(s, band)
    step = grid[1] - grid[0] if grid.size > 1 else 1.0
    fit = fit_terms(s, terms)
    strongest = 0.0
    while len(fit.terms) < max_terms and fit.dof > 0:
        noise = _noise_floor(s, fit)
        best = (0.0, None, None)
        powers = _periodograms(s, fit.residual, grid)
        for t in fit.terms:           # not again where a term of this wave already is
            powers[t.m, np.abs(grid - t.lam.imag) < 2 * step] = 0.0
        m, i = np.unravel_index(int(np.argmax(powers)), powers.shape)
        if powers[m, i] > 0:
            best = (powers[m, i], int(m), int(i))
        strongest = max(strongest, best[0])
        if best[1] is None or best[0] < max(DETECTION_THRESHOLD * noise,
                                            DYNAMIC_RANGE * strongest):
            break
        _, m, i = best
        power = powers[m, max(i - 1, 0):i + 2]
        nu = grid[i]
        if i > 0 and power.size == 3 and power[0] + power[2] - 2 * power[1] < 0:  # parabola
            nu += 0.5 * step * (power[0] - power[2]) / (power[0] + power[2] - 2 * power[1])
        fit = fit_terms(s, fit.terms + [Term(m, complex(0.0, nu))])
    return fit.terms


# ---------------------------------------------------------------- result

@dataclass(frozen=True)
class TipMode:
    """One identified term: interblade phase (deg), nodal diameter, omega/omega_0, d, 1-sigma
    errors, amplitude (um) at the record's start and end, signal-to-noise (energy / variance)."""

    ibpa_deg: float
    nodal_diameter: int
    frequency: float
    damping: float
    frequency_std: float
    damping_std: float
    amplitude_start_um: float
    amplitude_end_um: float
    snr: float
    direction: str
    harmonic: bool = False       # a product of two stronger terms (d = d_1 + d_2): not a mode


@dataclass
class TipTimingResult:
    modes: list
    least_stable: TipMode | None
    stable: bool | None
    reason: str
    revolutions: int
    n_blades: int
    probes_deg: list
    frequency_band: tuple
    engine_order_band: tuple
    layout_margin: float
    noise_um: float
    warnings: list = field(default_factory=list)
    alternatives: list = field(default_factory=list)

    def as_json(self) -> dict:
        least = None if self.least_stable is None else asdict(self.least_stable)
        return {
            "modes": [asdict(m) for m in self.modes],
            "verdict": {"stable": self.stable, "least_stable": least, "reason": self.reason,
                        "criterion": f"d +- {Z_VERDICT:g} damping_std against 0",
                        "alternatives": self.alternatives},
            "revolutions": self.revolutions, "n_blades": self.n_blades,
            "probes_deg": list(self.probes_deg), "frequency_band": list(self.frequency_band),
            "engine_order_band": list(self.engine_order_band),
            "layout_margin": self.layout_margin, "noise_um": self.noise_um,
            "warnings": list(self.warnings),
        }


def check_record(data, band=DEFAULT_BAND) -> LayoutCheck:
    """BadInput before any work: too few revolutions, probes that cannot resolve the aliasing,
    a band outside (0, inf)."""
    lo, hi = (float(b) for b in band)
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo < hi):
        raise BadInput(f"frequency band must be 0 < lo < hi (omega/omega_0), got {band}")
    r = data.revolutions
    if r < MIN_REVOLUTIONS:
        raise BadInput(f"{r} revolutions of tip-timing data: at least {MIN_REVOLUTIONS} needed "
                       "(a longer run, or a faster rotor)")
    valid = np.isfinite(data.deflection_um) & np.isfinite(data.toa_s)
    if valid.mean() < 0.5:
        raise BadInput(f"only {100 * valid.mean():.0f} % of the pulses are present "
                       "(at least 50 % needed)")
    speed = 2 * np.pi * data.rev_per_s          # rad/s
    eo_lo = lo * data.omega_0_rad_s / speed.max()
    eo_hi = hi * data.omega_0_rad_s / speed.min()
    return check_layout(data.probes_deg, eo_lo, eo_hi)


def _modes(s: Samples, fit: Fit) -> list:
    cov = fit.covariance() if fit.terms else np.zeros((0, 0))
    std = np.sqrt(np.maximum(np.diag(cov), 0.0))
    n = s.n_blades
    e = _exponentials(s, [t.m for t in fit.terms], np.array([t.lam for t in fit.terms]))
    t0, t1 = s.t.min(), s.t.max()
    out = []
    for k, (term, c) in enumerate(zip(fit.terms, fit.beta)):
        part = (c * e[:, k]).real
        ibpa = float(wrap_deg(360.0 * term.m / n))
        nd = int(round(ibpa * n / 360.0))
        a0, a1 = abs(c) * np.exp(np.clip(term.lam.real * np.array([t0, t1]), -MAX_EXPONENT,
                                         MAX_EXPONENT))
        out.append(TipMode(ibpa, nd, term.lam.imag, term.lam.real, float(std[2 * k + 1]),
                           float(std[2 * k]), float(a0), float(a1),
                           float(part @ part / fit.noise_var),
                           wave_direction(np.radians(ibpa))))
    return out


def _harmonics(modes: list, rho: float, n: int) -> list:
    """Flag terms that are products of two terms HARMONIC_RATIO times stronger (second-order
    distortion of the measurement: the pole lambda_1 + lambda_2 or lambda_1 + conj(lambda_2), wave m_1 +- m_2,
    up to the aliases (lambda + i q rho, m - q) and the conjugate)."""
    out = list(modes)
    size = [max(m.amplitude_start_um, m.amplitude_end_um) for m in modes]
    for k, mk in enumerate(modes):
        for i, mi in enumerate(modes):
            for j, mj in enumerate(modes):
                if j < i or min(size[i], size[j]) <= HARMONIC_RATIO * size[k] or k in (i, j):
                    continue
                tol_d = 5 * (mk.damping_std + mi.damping_std + mj.damping_std) + 1e-9
                if abs(mk.damping - mi.damping - mj.damping) > tol_d:
                    continue
                tol_nu = 5 * (mk.frequency_std + mi.frequency_std + mj.frequency_std) + 1e-9
                for sign in (1, -1):
                    nu_p = mi.frequency + sign * mj.frequency
                    m_p = mi.nodal_diameter + sign * mj.nodal_diameter
                    for conj in (1, -1):
                        q = round((mk.frequency - conj * nu_p) / rho)
                        if (abs(mk.frequency - conj * nu_p - q * rho) < tol_nu
                                and (mk.nodal_diameter - conj * m_p + q) % n == 0):
                            out[k] = TipMode(**{**asdict(mk), "harmonic": True})
    return out


def _alternatives(s: Samples, fit: Fit, k_least: int, rho: float, band) -> list:
    """Aliases of term k_least (engine-order shifts, direct and mirror) that fit within
    AMBIGUITY_THRESHOLD noise variances of the identified one."""
    n = s.n_blades
    xd = s.demean(s.x)
    term = fit.terms[k_least]
    lams = np.array([t.lam for t in fit.terms])
    ms = [t.m for t in fit.terms]
    out = []
    kmax = int(np.ceil(2 * band[1] / rho)) + 1
    for k in range(-kmax, kmax + 1):
        cands = [((term.m - k) % n, term.lam + 1j * k * rho)]
        if k > 0:
            cands.append(((-term.m - k) % n, complex(term.lam.real, k * rho - term.lam.imag)))
        for m_alt, lam_alt in cands:
            if k == 0 and m_alt == term.m or not band[0] <= lam_alt.imag <= band[1]:
                continue
            if any(m == m_alt and abs(l - lam_alt) < 1e-9 for m, l in zip(ms, lams)):
                continue
            ms2, lams2 = list(ms), lams.copy()
            ms2[k_least], lams2[k_least] = m_alt, lam_alt
            delta = _project(s, xd, ms2, lams2).rss - fit.rss
            if delta < AMBIGUITY_THRESHOLD * fit.noise_var:
                out.append({"ibpa_deg": float(wrap_deg(360.0 * m_alt / n)),
                            "frequency": lam_alt.imag, "delta_rss_over_noise":
                            delta / fit.noise_var})
    return out


def analyse(data, band=DEFAULT_BAND, max_terms: int | None = None) -> TipTimingResult:
    """Identify the travelling-wave terms of tip-timing data (tiptiming.TipTimingData) and
    give the stability verdict of the least-stable one.  band: omega/omega_0 searched."""
    band = (float(band[0]), float(band[1]))
    cut = []
    if data.revolutions > MAX_REVOLUTIONS:
        cut = [f"the first {MAX_REVOLUTIONS} of {data.revolutions} revolutions analysed"]
        data = data.head(MAX_REVOLUTIONS)
    data, cut_linear = _linear_span(data)
    cut += cut_linear
    layout = check_record(data, band)
    r, n = data.revolutions, data.n_blades
    max_terms = 2 * n if max_terms is None else max_terms
    t_mid = 0.5 * (np.nanmin(data.toa_s) + np.nanmax(data.toa_s))
    samples = Samples.of(data, t_mid)
    w = min(r, DETECT_REVOLUTIONS)
    ends = [(0, w), (r - w, r)]
    energy = [np.sum(samples.window(*e).demean(samples.window(*e).x) ** 2) for e in ends]
    first = ends[int(np.argmax(energy))]
    terms = _detect(samples.window(*first), [], band, max_terms)
    lo, hi = first
    while (lo, hi) != (0, r):               # grow the window fourfold around the first one
        grow = 3 * (hi - lo) // 2 + 1
        lo, hi = max(0, lo - grow), min(r, hi + grow)
        terms = fit_terms(samples.window(lo, hi), terms).terms
    other = ends[1 - int(np.argmax(energy))]
    if other != first:                      # terms that only the other end shows
        resid_terms = _detect(samples.window(*other), terms, band, max_terms)
        if len(resid_terms) > len(terms):
            terms = fit_terms(samples, resid_terms).terms
    fit = fit_terms(samples, terms, tight=True)
    fit = _prune(samples, fit)
    modes = _modes(samples, fit)
    result = _verdict(samples, fit, modes, data, band, layout)
    result.warnings[:0] = cut
    return result


def _prune(s: Samples, fit: Fit) -> Fit:
    """Drop terms below the detection threshold over the whole record and duplicates."""
    for _ in range(len(fit.terms)):
        modes = _modes(s, fit)
        weak = [i for i, m in enumerate(modes) if m.snr < DETECTION_THRESHOLD]
        if not weak:
            return fit
        drop = min(weak, key=lambda i: modes[i].snr)
        fit = fit_terms(s, [t for i, t in enumerate(fit.terms) if i != drop], tight=True)
    return fit


NONLINEAR_WARNING = 0.01     # relative second-order term of the probes' view
NONLINEAR_LIMIT = 0.05       # revolutions beyond it are not analysed when enough others remain:
                             # a flutter that grew to 0.19 rad (39 % here) gave d = +0.27 for
                             # +1.0e-3 (case 5, the default 0.01 rad pluck, 122 revolutions)


def _view_gain(data):
    """(|um of deflection per rad of twist| at the probes' station, tan(stagger)) from the
    record's rig description, or None if the log does not say the section."""
    from .probes import TipSection
    c = data.config
    try:
        section = TipSection(float(c["chord_m"]), float(c["x0"]), float(c["stagger_deg"]))
        gain = abs(section.gain(float(c["station"])))
    except (KeyError, TypeError, ValueError):
        return None
    return (1e6 * gain, float(np.tan(np.radians(section.stagger_deg)))) if gain > 0 else None


def _linear_span(data) -> tuple:
    """(the longest run of revolutions whose deflections keep the probes' view within
    NONLINEAR_LIMIT, a warning) when some revolutions exceed it and the run has at least
    MIN_REVOLUTIONS; else (data, [])."""
    view = _view_gain(data)
    if view is None or data.revolutions == 0:
        return data, []
    um_per_rad, tan_xi = view
    with np.errstate(invalid="ignore"):
        peak = np.nanmax(np.abs(data.deflection_um).reshape(data.revolutions, -1), axis=1)
    level = np.nan_to_num(peak, nan=0.0) / um_per_rad * tan_xi
    ok = level <= NONLINEAR_LIMIT
    if ok.all():
        return data, []
    best, start = (0, 0), None
    for i, good in enumerate(np.append(ok, False)):
        if good and start is None:
            start = i
        elif not good and start is not None:
            best, start = max(best, (start, i), key=lambda b: b[1] - b[0]), None
    if best[1] - best[0] < MIN_REVOLUTIONS:
        return data, []
    a, b = best
    first = data.first_revolution
    return data.span(a, b), [
        f"revolutions {first + a}..{first + b - 1} of {first}..{first + data.revolutions - 1} "
        f"analysed: in the others the deflections (up to {np.nanmax(peak):.4g} um, twist "
        f"{np.nanmax(peak) / um_per_rad:.3g} rad if torsion) make the probes' view nonlinear "
        f"by more than {100 * NONLINEAR_LIMIT:g} %"]


def _nonlinearity_warning(data) -> list:
    """A warning when the twist the deflections imply makes the probes' view nonlinear
    (second order alpha tan(xi), probes.TipSection), if the log says the section."""
    view = _view_gain(data)
    if view is None:
        return []
    um_per_rad, tan_xi = view
    alpha = np.nanmax(np.abs(data.deflection_um)) / um_per_rad
    level = alpha * tan_xi
    if level <= NONLINEAR_WARNING:
        return []
    return [f"deflections up to {np.nanmax(np.abs(data.deflection_um)):.4g} um (twist "
            f"{alpha:.3g} rad if torsion): the probes' view is nonlinear by ~{100 * level:.2g} % "
            "there; products of modes appear (flagged harmonic) and d may be biased"]


def _verdict(s, fit, modes, data, band, layout) -> TipTimingResult:
    rho = float(np.mean(2 * np.pi * data.rev_per_s) / data.omega_0_rad_s)
    common = dict(revolutions=data.revolutions, n_blades=data.n_blades,
                  probes_deg=[float(a) for a in data.probes_deg], frequency_band=band,
                  engine_order_band=layout.eo_band, layout_margin=layout.margin,
                  noise_um=float(np.sqrt(fit.noise_var)))
    modes = _harmonics(modes, rho, data.n_blades)
    sorted_modes = sorted(modes, key=lambda m: (m.ibpa_deg, m.frequency))
    real = [i for i, m in enumerate(modes) if not m.harmonic]
    if not real:
        return TipTimingResult([], None, None, "no mode above the noise "
                               f"({DETECTION_THRESHOLD:g} noise variances)", **common)
    k = max(real, key=lambda i: modes[i].damping)
    least = modes[k]
    warnings = _nonlinearity_warning(data)
    alternatives = _alternatives(s, fit, k, rho, band)
    if alternatives:
        alt = alternatives[0]
        warnings.append(
            f"the least-stable mode is ambiguous: ibpa {least.ibpa_deg:+.4g} deg at "
            f"{least.frequency:.5g} or ibpa {alt['ibpa_deg']:+.4g} deg at {alt['frequency']:.5g} "
            f"fit about equally (probe layout margin {layout.margin:.3g}); d is the same")
    d, sd = least.damping, least.damping_std
    if not np.isfinite(sd):
        stable, reason = None, "the damping's standard error is not finite"
    elif d + Z_VERDICT * sd < 0:
        stable, reason = True, f"d = {d:+.4g} +- {sd:.2g} < 0"
    elif d - Z_VERDICT * sd > 0:
        stable, reason = False, f"d = {d:+.4g} +- {sd:.2g} > 0: flutter"
    else:
        stable, reason = None, (f"d = {d:+.4g} +- {sd:.2g} cannot be told from 0 at "
                                f"{Z_VERDICT:g} standard errors (a longer record, less noise)")
    return TipTimingResult(sorted_modes, least, stable, reason, warnings=warnings,
                           alternatives=alternatives, **common)


# ---------------------------------------------------------------- against a model

def _label_phase(label: str):
    """('sigma' | 'beta', phase deg) of an identify.ModalBasis label, else None."""
    kind, sep, rest = str(label).partition("=")
    if not sep or kind not in ("sigma", "beta"):
        return None
    try:
        return kind, float(rest.split("/")[0])
    except ValueError:
        return None


def model_mode(mode: TipMode, labels, damping, frequency, period: int = 1) -> tuple:
    """Which of the model's modes (labels, d, nu) a tip-timing term is: among those whose
    label holds its interblade phase (sigma = ibpa, or pair phase beta = period x ibpa: a mode
    of a rotor of period 2 is the waves sigma and sigma + 180 deg together), the nearest in
    (nu, d).  Returns (index, True), or (the nearest of all, False) when no label holds it."""
    near = np.hypot(np.asarray(frequency) - mode.frequency, np.asarray(damping) - mode.damping)
    held = []
    for i, label in enumerate(labels):
        lp = _label_phase(label)
        if lp is not None:
            phase = mode.ibpa_deg * (period if lp[0] == "beta" else 1)
            if abs(float(wrap_deg(phase - lp[1]))) < 1e-6:
                held.append(i)
    if held:
        return min(held, key=lambda i: near[i]), True
    return int(np.argmin(near)), False
