"""Rational models of the rotor's aerodynamic moment matrix A(s), one per cell-phase group.

Cells of P blades (P = 1: single blades; P = 2: pairs 2m, 2m+1), M = N/P cells, cell phase
beta_q = 2 pi q / M (for P = 1 the interblade phase angle sigma).  A rotor whose aerodynamics
repeat every P blades has A[P m + p', P l + p] = B_(l-m)[p', p] (circulant, or block-circulant
with P x P blocks), so with E_q[P m + p, p'] = exp(i m beta_q) delta_(p p'):

    A E_q = E_q G_q,      G_q = sum_d B_d exp(i d beta_q)        (P x P; for P = 1 C_M(sigma_q)).

Each G_q(s), s = i k (1/tau; time factor exp(+i omega t)), is fitted by vector fitting
(timedomain.vectfit) with its own poles: G_q(s) ~ D_q + E_q s + sum_j R_qj / (s - p_qj).  A real
time-domain system needs A(-ik) = conj A(ik), i.e. G_q(-ik) = conj G_(M-q)(ik): group q is
fitted on the two-sided band, k in [k_lo, k_hi] with the data G_q(ik) and k in [-k_hi, -k_lo]
with conj G_(M-q)(i|k|), and the group M - q is its mirror (never fitted separately).  The
representatives are q = 0 .. M // 2; q = 0 and, for even M, q = M/2 are their own mirrors.

The band follows the blade frequencies: [BAND_LOW min f, BAND_HIGH max f] k_ref, sampled on a
fixed lattice of k (multiples of DK) so runs at neighbouring k_ref share cached samples.

Branch points.  Where an allowed phase of group q sits on an acoustic resonance (aero.resonance)
at k_cr, G_q has a square-root branch point at s = i k_cr, and its continuation into Re s < 0
(where the damped eigenvalues lie) needs a cut.  If the group's nearest mode is RESOLVE_WITHIN
or more from k_cr, the samples within NEEDLE are simply left out.  Nearer, the crossing is
resolved: the fit gets BRANCH_POLES fixed poles on a straight cut from i k_cr into Re s < 0 (distances
geometric from BRANCH_NEAR to BRANCH_FAR: the clustering of Trefethen's "lightning"
approximations), extra samples CLUSTER on both sides of k_cr, and leaves out only those within
NEEDLE_RESOLVED.  A rational model follows the continued function only away from its cut, and
the eigenvalue a mode must have is the root continued from its own side of k_cr
(continuation.py): so the cut leaves the axis at BRANCH_ANGLE, leaning away from the group's
nearest mode (plan.cut_leans); where modes lie on both sides of k_cr (random mistuning) and that
cut would leave one on the other sheet, it leaves halfway between their two rays (seed 9 of
case-1 geometry with 2 % scatter, k_ref 1.0: a mode 2.6e-4 off its exact root, 5.8e-5 so).
tests/test_timedomain.py checks this on sqrt(s - i k_cr) itself, tests/test_run.py on case 3
at k_ref = 0.9 (a mode 0.005 below k_cr with |Re s| = 0.008: 1.1e-3 from the exact root with
the needle left out, 8e-6 with the cut; a horizontal cut, measured once, only reached 2e-4 even
with 30 poles).  RESOLVE_WITHIN: with 0.015 (the needle) a heavily
damped mode 0.020 from its crossing (case 3, k_ref = 1.05, d = -0.016) was 4.2e-4 off; with
0.04 every mode of the five cases at k_ref 0.9 .. 1.2 in steps of 0.05 is within 3e-5
(bench.verify_timedomain).

The number of free poles is raised (ORDERS) until the error on held-out samples (every other
sample, the fit using the rest) is at most `tol` of max |G| over the rotor; the chosen order is
then refitted on every sample.

Bending and torsion (dofs = 2): A is the (2N, 2N) load matrix, motion-major, and each group G_q
is 2P x 2P (2 x 2 per wave, 4 x 4 per pair phase; stability.dof_group_coefficients, slots
ordered (motion, blade of the cell)).  The entries are fitted in the structure's mass-normalised
scale, W^-1/2 G W^-1/2 with W the slots' uncoupled masses relative to the torsion inertia
(``weights``): an error there moves the eigenvalues equally whichever entry it is in (the lift
on the bending mass 4 mu would otherwise dominate the common-pole least squares and the error
goal).
"""
from dataclasses import dataclass
import json

import numpy as np

from ..stability import dof_group_coefficients, dof_group_matrix
from .vectfit import PoleResidueFit, vector_fit

BAND_LOW, BAND_HIGH = 0.82, 1.18   # band edges on the lowest / highest blade frequency f k_ref
DK = 0.005                         # lattice of sample k
NEEDLE = 0.015                     # half-width (in k) left out around a crossing with no mode
RESOLVE_WITHIN = 0.04              # a crossing this near (in k) a mode of its group is resolved
NEEDLE_RESOLVED = 1e-3             # the same around a crossing resolved by a cut
CLUSTER = np.geomspace(NEEDLE_RESOLVED, DK, 8)   # extra samples at k_cr -/+ CLUSTER there
BRANCH_POLES = 8                   # fixed poles along each cut
BRANCH_NEAR, BRANCH_FAR = 2e-3, 0.1     # their distances from the branch point (1/tau)
BRANCH_ANGLE = 45.0                # the cut's angle from the -Re s direction (degrees)
ORDERS = (6, 8, 10, 12, 14, 16, 18, 20, 24)   # poles per group, tried in turn
TOL_TUNED, TOL_ALTERNATE = 1e-3, 1e-3         # held-out error goals, of max |G|


@dataclass(frozen=True)
class GroupFit:
    """Fit of group q: G_q(s) on the two-sided band; error relative to max |G| of the rotor."""

    q: int
    beta_deg: float
    self_conjugate: bool
    fit: PoleResidueFit
    max_error: float          # over every sample of the band but the needles
    held_out_error: float     # of the same order fitted on half the samples
    needles: tuple            # resonance crossings k (positive side) and -k (mirror side)
    n_branch: int = 0         # of the poles, fixed along the cuts at the needles

    @property
    def n_poles(self) -> int:
        return self.fit.n_poles


@dataclass(frozen=True)
class RotorFit:
    """Per-group rational model of an N-blade rotor's A(s); band in k (k_ref times f range)."""

    n_blades: int
    period: int
    band: tuple
    groups: tuple             # GroupFit for q = 0 .. M // 2
    tol: float
    n_samples: int
    dofs: int = 1             # 2: bending and torsion, (2N, 2N) load matrices

    @property
    def n_cells(self) -> int:
        return self.n_blades // self.period

    @property
    def max_error(self) -> float:
        return max(g.max_error for g in self.groups)

    @property
    def held_out_error(self) -> float:
        return max(g.held_out_error for g in self.groups)

    def group(self, q: int, s) -> np.ndarray:
        """G_q(s) for any q (mirrors from the representatives): (..., P, P)."""
        m = self.n_cells
        q = q % m
        if q <= m // 2:
            return self.groups[q].fit(s)
        return np.conj(self.groups[m - q].fit(np.conj(np.asarray(s, dtype=complex))))

    def __call__(self, s) -> np.ndarray:
        """A(s) (..., N, N) ((..., 2N, 2N) for dofs 2) rebuilt from the groups (s = i k on the
        imaginary axis)."""
        s = np.asarray(s, dtype=complex)
        g = np.stack([self.group(q, s) for q in range(self.n_cells)], axis=-3)
        return matrix_from_groups(g, self.period, self.dofs)

    def to_arrays(self) -> dict:
        """Every field as numpy arrays and one JSON string (for np.savez, no pickle)."""
        meta = {"n_blades": self.n_blades, "period": self.period, "band": list(self.band),
                "tol": self.tol, "n_samples": self.n_samples, "dofs": self.dofs,
                "groups": [{"q": g.q, "beta_deg": g.beta_deg, "self_conjugate": g.self_conjugate,
                            "max_error": g.max_error, "held_out_error": g.held_out_error,
                            "needles": list(g.needles), "n_branch": g.n_branch}
                           for g in self.groups]}
        out = {"meta": np.array(json.dumps(meta))}
        for i, g in enumerate(self.groups):
            for name in ("poles", "residues", "const", "linear"):
                out[f"g{i}_{name}"] = getattr(g.fit, name)
        return out

    @classmethod
    def from_arrays(cls, arrays) -> "RotorFit":
        """Inverse of to_arrays."""
        meta = json.loads(str(arrays["meta"]))
        groups = tuple(
            GroupFit(g["q"], g["beta_deg"], g["self_conjugate"],
                     PoleResidueFit(*(np.asarray(arrays[f"g{i}_{name}"]) for name in
                                      ("poles", "residues", "const", "linear"))),
                     g["max_error"], g["held_out_error"], tuple(g["needles"]), g["n_branch"])
            for i, g in enumerate(meta["groups"]))
        return cls(meta["n_blades"], meta["period"], tuple(meta["band"]), groups, meta["tol"],
                   meta["n_samples"], meta.get("dofs", 1))

    def as_json(self) -> dict:
        return {"band": list(self.band), "period": self.period, "dofs": self.dofs, "tol": self.tol,
                "n_samples": self.n_samples, "max_error": self.max_error,
                "held_out_error": self.held_out_error,
                "groups": [{"beta_deg": g.beta_deg, "poles": g.n_poles,
                            "branch_poles": g.n_branch,
                            "self_conjugate": g.self_conjugate, "max_error": g.max_error,
                            "needles": list(g.needles)} for g in self.groups]}


def group_matrices(a, period: int, dofs: int = 1) -> np.ndarray:
    """(..., N, N) matrices repeating every `period` blades -> G_q (..., M, P, P); dofs 2:
    (..., 2N, 2N) motion-major -> (..., M, 2P, 2P) (stability.dof_group_coefficients)."""
    if dofs != 1:
        return dof_group_coefficients(a, period, dofs, check=False)
    a = np.asarray(a, dtype=complex)
    n = a.shape[-1]
    if n % period:
        raise ValueError(f"n_blades = {n} is not a multiple of the period {period}")
    m = n // period
    blocks = a[..., :period, :].reshape(a.shape[:-2] + (period, m, period))
    blocks = np.moveaxis(blocks, -2, -3)                     # (..., l, p', p) = B_l[p', p]
    return m * np.fft.ifft(blocks, axis=-3)


def matrix_from_groups(g, period: int, dofs: int = 1) -> np.ndarray:
    """Inverse of group_matrices: G_q (..., M, P, P) -> (..., N, N) (dofs 2: 2P, 2N)."""
    if dofs != 1:
        return dof_group_matrix(g, period, dofs)
    g = np.asarray(g, dtype=complex)
    m = g.shape[-3]
    blocks = np.fft.fft(g, axis=-3) / m                      # B_d
    idx = (np.arange(m)[None, :] - np.arange(m)[:, None]) % m
    a4 = blocks[..., idx, :, :]                              # (..., j, l, p', p)
    a4 = np.moveaxis(a4, -2, -3)                             # (..., j, p', l, p)
    return a4.reshape(g.shape[:-3] + (m * period, m * period))


def band_for(freq_ratio, k_ref: float) -> tuple:
    """Fit band (k) for blade frequency ratios f: [BAND_LOW min f, BAND_HIGH max f] k_ref."""
    f = np.asarray(freq_ratio, dtype=float)
    return float(BAND_LOW * f.min() * k_ref), float(BAND_HIGH * f.max() * k_ref)


def sample_points(band) -> np.ndarray:
    """Lattice k (multiples of DK) covering band, one step beyond each edge."""
    lo = np.floor(band[0] / DK) - 1
    hi = np.ceil(band[1] / DK) + 1
    return np.round(np.arange(lo, hi + 1) * DK, 10)


def fit_rotor(k, a, period: int, crossings=(), tol: float | None = None,
              orders=ORDERS, cluster=None, skip=None, dofs: int = 1, weights=None,
              previous: "RotorFit | None" = None, only=None) -> RotorFit:
    """Fit samples a[i] = A(k[i]) (n_k, N, N), k > 0 increasing, repeating every `period` blades.

    crossings: (k, beta_deg) or (k, beta_deg, lean) where a group phase sits on an acoustic
    resonance (aero.tables.group_crossings).  lean 0 (default): the samples within NEEDLE are
    left out; +1 / -1: the crossing is resolved by fixed poles on a cut leaning towards higher /
    lower frequency and only NEEDLE_RESOLVED is left out (plan.cut_leans).
    tol: held-out error goal (default TOL_TUNED for P = 1, TOL_ALTERNATE for P = 2; 3e-3 for
    P = 2 left the least-stable mode of case 5 1e-4 from the exact root on coarse tables).
    skip: {q: orders} the numbers of free poles group q must not take (plan.fit_aero: the
    orders whose model had an unstable aerodynamic eigenvalue).
    cluster: (n_k,) bool, the samples added about resolved crossings (plan.fit_aero); a group fits
    only those about its own cuts, so the other groups' fits are those of the lattice alone
    (another group's cluster once gave a group without crossings an unstable coupled pole).
    dofs: 2 for (n_k, 2N, 2N) bending-torsion load matrices (groups 2P x 2P); weights: (2P,)
    relative uncoupled masses of a group's slots: the fit is of W^-1/2 G W^-1/2 (default 1).
    previous, only: a refit (plan.plan_model) fits only the groups in `only` and takes the others
    from `previous`, the fit of the same samples (what fitting them again would give).
    """
    k = np.asarray(k, dtype=float)
    a = np.asarray(a, dtype=complex)
    if k.ndim != 1 or a.shape[:1] != k.shape or a.ndim != 3 or a.shape[1] != a.shape[2]:
        raise ValueError(f"need k (n_k,) and a (n_k, N, N), got {k.shape} and {a.shape}")
    if np.any(np.diff(k) <= 0) or k[0] <= 0:
        raise ValueError("k must be positive and increasing")
    if period not in (1, 2):
        raise ValueError(f"period must be 1 or 2, got {period}")
    tol = (TOL_TUNED if period == 1 else TOL_ALTERNATE) if tol is None else float(tol)
    crossings = [(float(c[0]), float(c[1]), int(c[2]) if len(c) > 2 else 0) for c in crossings]
    cluster = np.zeros(k.size, bool) if cluster is None else np.asarray(cluster, bool)
    if cluster.shape != k.shape:
        raise ValueError(f"cluster must be a ({k.size},) mask, got {cluster.shape}")
    extra = np.concatenate([cluster, cluster[::-1]])         # on both sides of the band
    g = group_matrices(a, period, dofs)                      # (n_k, M, P, P)
    m = g.shape[1]
    root = None if weights is None else np.sqrt(np.asarray(weights, dtype=float))
    if root is not None:
        if root.shape != (g.shape[-1],):
            raise ValueError(f"weights must have {g.shape[-1]} values, got {root.shape}")
        g = g / np.outer(root, root)
    scale = np.abs(g).max()
    kk = np.concatenate([k, -k[::-1]])
    s = 1j * kk
    groups = []
    for q in range(m // 2 + 1):
        if previous is not None and only is not None and q not in only:
            groups.append(previous.groups[q])
            continue
        mirror = (m - q) % m
        h = np.concatenate([g[:, q], np.conj(g[::-1, mirror])])
        beta = 360.0 * q / m
        # the mirror side holds conj G_(M-q): its cut is the mirror image of that group's
        cuts = ([(kc, lean) for kc, ph, lean in crossings if _same_phase(ph, beta)]
                + [(-kc, -lean) for kc, ph, lean in crossings if _same_phase(ph, -beta)])
        own = np.zeros(kk.size, bool)
        for kc, lean in cuts:
            own |= bool(lean) & (np.abs(kk - kc) <= CLUSTER.max() * (1 + 1e-9))
        keep = ~extra | own
        for kc, lean in cuts:
            keep &= np.abs(kk - kc) >= (NEEDLE_RESOLVED if lean else NEEDLE) * (1 - 1e-9)
        fixed = np.concatenate([branch_poles(kc, lean) for kc, lean in cuts if lean]
                               or [np.zeros(0)])
        mine = tuple(n for n in orders if n not in (skip or {}).get(q, ()))
        gf = _fit_group(q, beta, mirror == q, s, h, keep, scale, tol, mine or orders,
                        tuple(kc for kc, _ in cuts), fixed)
        if root is not None:          # back to the loads' own scale
            f, w = gf.fit, np.outer(root, root)
            gf = GroupFit(gf.q, gf.beta_deg, gf.self_conjugate,
                          PoleResidueFit(f.poles, f.residues * w, f.const * w, f.linear * w),
                          gf.max_error, gf.held_out_error, gf.needles, gf.n_branch)
        groups.append(gf)
    return RotorFit(a.shape[1] // dofs, period, (float(k[0]), float(k[-1])), tuple(groups), tol,
                    k.size, dofs)


def branch_poles(k_cr: float, lean: float = 1) -> np.ndarray:
    """BRANCH_POLES fixed poles on the cut from s = i k_cr into Re s < 0, at lean x BRANCH_ANGLE
    from the -Re s direction, towards +Im s for lean > 0 (+1 / -1: away from a mode below /
    above k_cr; between them when modes lie on both sides, plan.cut_leans); k_cr < 0 on a
    mirror side."""
    d = np.geomspace(BRANCH_NEAR, BRANCH_FAR, BRANCH_POLES)
    return 1j * k_cr - d * np.exp(-1j * lean * np.deg2rad(BRANCH_ANGLE))


def _same_phase(phase_deg, beta_deg):
    return abs((phase_deg - beta_deg + 180.0) % 360.0 - 180.0) < 1e-6


def _fit_group(q, beta, self_conj, s, h, keep, scale, tol, orders, needles, fixed) -> GroupFit:
    idx = np.flatnonzero(keep)
    train = np.zeros(s.size, bool)
    train[idx[::2]] = True
    check = keep & ~train
    best = None
    for n in orders:
        if 2 * (n + fixed.size) + 2 > train.sum():
            break
        f = vector_fit(s[train], h[train], n, linear=True, fixed=fixed)
        err = _error(f, s[check], h[check], scale)
        if best is None or err < best[1]:
            best = (n, err)
        if err <= tol:
            break
    n, held = best
    f = vector_fit(s[keep], h[keep], n, linear=True, fixed=fixed)
    return GroupFit(q, beta, self_conj, f, _error(f, s[keep], h[keep], scale), held, needles,
                    fixed.size)


def _error(f, s, h, scale) -> float:
    return float(np.abs(f(s) - h).max() / scale) if s.size else 0.0


def aero_period(a, rtol: float = 1e-9, dofs: int = 1) -> int:
    """1 if the (…, N, N) samples are circulant, else 2 (block-circulant with 2 x 2 blocks);
    dofs 2: each N x N block of the (…, 2N, 2N) motion-major load matrices."""
    a = np.asarray(a, dtype=complex)
    if dofs != 1:
        n = a.shape[-1] // dofs
        a = a.reshape(a.shape[:-2] + (dofs, n, dofs, n))
        shifted = np.roll(np.roll(a, 1, axis=-1), 1, axis=-3)
        return 1 if np.allclose(shifted, a, rtol=0, atol=rtol * np.abs(a).max()) else 2
    shifted = np.roll(np.roll(a, 1, axis=-1), 1, axis=-2)
    return 1 if np.allclose(shifted, a, rtol=0, atol=rtol * np.abs(a).max()) else 2
