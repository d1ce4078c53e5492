"""Frequency-domain torsional flutter of an N-blade rotor: the paper's eqs. (6)-(8) as an N x N problem.

Structure (``RotorStructure``), per blade j: inertia I_j = mu_j r_alpha_j^2 (= I_alpha/(pi rho b^4),
b = c/2), frequency ratio f_j = omega_alpha_j/omega_0, structural damping g_j.
Aerodynamics: a complex (N, N) matrix A(k), moment on blade j = sum_l A[j, l] alpha_l as C_M on
1/2 rho U^2 c^2 (conventions.py: exp(+i omega t), k = omega c/U, leading edge up), given as a fixed
array or a callable ``aero(k) -> (N, N)`` (``tabulated_aero`` interpolates a table); a callable
with ``batched = True`` takes an array of k at once and returns (len(k), N, N) (a fitted model's
matrices on the axis, timedomain.statespace), which the methods evaluate once per iteration.

k-method (eqs. 7-8).  Dividing eq. (6), -omega^2 I alpha + (1 + 2ig) I omega_alpha^2 alpha = M, by
pi rho b^4 omega^2 (M = 2 rho U^2 b^2 A alpha and U/(omega b) = 2/k give the factor 8/(pi k^2)):
    (diag(I) + 8/(pi k^2) A(k)) alpha = gamma diag((1 + 2ig) I f^2) alpha,   gamma = omega_0^2/omega^2,
    p = i omega/omega_0 = i/sqrt(gamma) = d + i nu,
principal root, so nu = Re(gamma^-1/2) >= 0; d > 0 is unstable.  Each k-method mode implies its own
flow speed, k_ref = omega_0 c/U = k/nu (reported as ``k_ref``).

p-k method.  At a fixed flow speed k_ref = omega_0 c/U (reduced velocity U/(omega_0 c) = 1/k_ref),
dividing eq. (6) by pi rho b^4 omega_0^2 instead:
    p^2 diag(I) alpha = (8/(pi k_ref^2) A(k_ref nu) - diag((1 + 2ig) I f^2)) alpha,   Im p = nu > 0,
iterated per mode until the nu at which A was evaluated reproduces itself.
Relation: it is the same equation; the k-method evaluates A at a real k with complex omega (its flow
speed k omega_0/omega is complex), the p-k method at the real current frequency of a real flow
speed.  At d = 0 they coincide exactly (k = k_ref nu, same A, same root): every k-method neutral
point (k, nu) of a mode is a p-k neutral point of that mode at k_ref = k/nu.  Elsewhere their dampings
differ (only the p-k value is a decay rate at a given flow speed), so the least-stable boundaries
agree when one mode is critical in both; with several near-neutral modes of different nu the two
methods may rank them differently.
Small-aero limit of both: d = f (4 Im C_M/(pi k^2 mu r^2) - g) + O(A^2, g^2).

Mode shapes are decomposed over blades: harmonic r is alpha_n = exp(i n sigma_r), sigma_r = 2 pi r/N
(ibpa, deg in (-180, 180], > 0 forward); for even N also over pairs m = (blades 2m, 2m+1) moving as
exp(i m beta_q), beta_q = 2 pi q/(N/2) (pair phase).  Shapes are unit-norm with their largest
component real positive; modes are sorted by dominant IBPA, then frequency.

Bending and torsion (rotor.BendingTorsionStructure, 2 degrees of freedom per blade, motion-major
q = (h_0 .. h_(N-1), alpha_0 .. alpha_(N-1)), A the (2N, 2N) load matrix [[C_L,h, C_L,alpha],
[C_M,h, C_M,alpha]]): the same two methods with the mass matrix M_s (rotor.py) for diag(I) and
the uncoupled masses m = (4 mu, mu r_alpha^2) in the stiffness diag((1 + 2ig) m f^2),
    k-method:  (M_s + 8/(pi k^2) A(k)) q = gamma diag((1 + 2ig) m f^2) q,
    p-k:       p^2 M_s q = (8/(pi k_ref^2) A(k_ref nu) - diag((1 + 2ig) m f^2)) q,
2N modes.  Harmonics and pair phases are taken over the blades with both motions weighted by
sqrt(m) (their kinetic energy); ``bending_share`` is each mode's fraction sum_h m |q|^2 /
sum m |q|^2 in bending (None for torsion-only structures).
"""
from dataclasses import dataclass
from typing import Callable, Union

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.optimize import brentq, minimize_scalar

from .errors import NotConverged
from .conventions import wave_direction, wrap_deg
from .rotor import RotorStructure, Structure

AERO_FACTOR = 8.0 / np.pi
"""M/(pi rho b^4 omega^2) = (8/(pi k^2)) C_M."""

Aero = Union[np.ndarray, Callable[[float], np.ndarray]]


# --------------------------------------------------------------------------- result objects

@dataclass(frozen=True)
class Mode:
    """One aeroelastic mode: p = i omega/omega_0 = damping + i frequency (eq. 8), damping > 0 unstable.

    k: reduced frequency at which A was evaluated; k_ref = omega_0 c/U (k/frequency for the k-method).
    shape: (n_blades,) complex amplitudes.  *_share: fraction of the shape's energy in that harmonic.
    pair_phase_deg / pair_share: None for odd n_blades.
    """

    k: float
    k_ref: float
    damping: float
    frequency: float
    shape: np.ndarray
    ibpa_deg: float
    ibpa_share: float
    pair_phase_deg: float | None
    pair_share: float | None
    bending_share: float | None = None

    @property
    def p(self) -> complex:
        return complex(self.damping, self.frequency)

    @property
    def participation(self) -> str:
        """'bending 87 %' or 'torsion 99 %' (the larger share; '' for a torsion-only rotor)."""
        return participation(self.bending_share)

    @property
    def direction(self) -> str:
        """'forward', 'backward' or 'standing' for the dominant IBPA (conventions.wave_direction)."""
        return wave_direction(np.radians(self.ibpa_deg))

    @property
    def label(self) -> str:
        text = f"IBPA {self.ibpa_deg:+.1f} deg {self.direction}"
        text = text if self.pair_phase_deg is None else f"{text}, beta {self.pair_phase_deg:+.1f} deg"
        return text if self.bending_share is None else f"{text}, {self.participation}"


def participation(bending_share) -> str:
    """'bending 87 %' or 'torsion 99 %' from a mode's bending share ('' for None)."""
    if bending_share is None:
        return ""
    b = float(bending_share)
    return f"bending {100 * b:.0f} %" if b >= 0.5 else f"torsion {100 * (1 - b):.0f} %"


@dataclass(frozen=True)
class EigenResult:
    """Every mode at one operating point; arrays (n_modes,), shapes (n_blades, n_modes).

    method: 'k' (eqs. 7-8 at one k) or 'p-k' (one k_ref).
    """

    method: str
    k: np.ndarray
    k_ref: np.ndarray
    damping: np.ndarray
    frequency: np.ndarray
    shapes: np.ndarray
    ibpa_deg: np.ndarray
    ibpa_share: np.ndarray
    pair_phase_deg: np.ndarray | None
    pair_share: np.ndarray | None
    bending_share: np.ndarray | None = None

    @property
    def p(self) -> np.ndarray:
        """i omega/omega_0 per mode."""
        return self.damping + 1j * self.frequency

    @property
    def gamma(self) -> np.ndarray:
        """omega_0^2/omega^2 = -1/p^2 per mode (the paper's gamma)."""
        return -1.0 / self.p ** 2

    @property
    def n_modes(self) -> int:
        return self.damping.size

    @property
    def directions(self) -> tuple:
        return tuple(wave_direction(s) for s in np.radians(self.ibpa_deg))

    def mode(self, i: int) -> Mode:
        pair = self.pair_phase_deg is not None
        return Mode(float(self.k[i]), float(self.k_ref[i]), float(self.damping[i]),
                    float(self.frequency[i]), self.shapes[:, i], float(self.ibpa_deg[i]),
                    float(self.ibpa_share[i]), float(self.pair_phase_deg[i]) if pair else None,
                    float(self.pair_share[i]) if pair else None,
                    None if self.bending_share is None else float(self.bending_share[i]))

    @property
    def modes(self) -> tuple:
        return tuple(self.mode(i) for i in range(self.n_modes))

    @property
    def least_stable_index(self) -> int:
        return int(np.argmax(self.damping))

    def least_stable(self) -> Mode:
        """The mode with the largest damping d (the most unstable / least stable)."""
        return self.mode(self.least_stable_index)


@dataclass(frozen=True)
class Sweep:
    """Results over a swept parameter: 'k' (k-method) or 'k_ref' (p-k); arrays (n_points, n_modes)."""

    parameter: str
    values: np.ndarray
    results: tuple

    def _stack(self, name):
        return np.stack([getattr(r, name) for r in self.results])

    @property
    def damping(self) -> np.ndarray:
        return self._stack("damping")

    @property
    def frequency(self) -> np.ndarray:
        return self._stack("frequency")

    @property
    def ibpa_deg(self) -> np.ndarray:
        return self._stack("ibpa_deg")

    @property
    def least_stable_damping(self) -> np.ndarray:
        """(n_points,) largest damping over the modes."""
        return self.damping.max(axis=1)

    @property
    def least_stable_modes(self) -> tuple:
        return tuple(r.least_stable() for r in self.results)


@dataclass(frozen=True)
class RootLocus:
    """Phase plane at one k: each mode's (frequency, damping) point labelled by its dominant IBPA."""

    k: float
    frequency: np.ndarray
    damping: np.ndarray
    ibpa_deg: np.ndarray
    labels: tuple
    least_stable_index: int


@dataclass(frozen=True)
class Interval:
    """A closed range of the swept parameter where the least-stable damping is > 0."""

    lower: float
    upper: float


@dataclass(frozen=True)
class Crossing:
    """A neutral point (least-stable damping = 0, k = k_ref * frequency there).

    unstable_above: the rotor is unstable just above this value of the swept parameter.
    """

    k: float
    k_ref: float
    unstable_above: bool
    mode: Mode

    @property
    def reduced_velocity(self) -> float:
        """U/(omega_0 c) = 1/k_ref."""
        return 1.0 / self.k_ref


@dataclass(frozen=True)
class StabilityIntervals:
    """Unstable intervals of the least-stable damping over a range of ``parameter`` ('k' or 'k_ref').

    Edges (``crossings``) by brentq on the recomputed damping; max_damping is the largest
    least-stable damping over the range (the smallest stability margin) at max_at, min_damping the
    smallest at min_at, both refined by bounded minimisation around the best grid point.
    """

    parameter: str
    grid: np.ndarray
    grid_damping: np.ndarray
    intervals: tuple
    crossings: tuple
    max_damping: float
    max_at: float
    max_mode: Mode
    min_damping: float
    min_at: float

    @property
    def stable(self) -> bool:
        return not self.intervals


# --------------------------------------------------------------------------- validation helpers

def _positive(name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}") from None
    if not np.isfinite(v) or v <= 0.0:
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return v


def _grid(name: str, values) -> np.ndarray:
    v = np.atleast_1d(np.asarray(values, dtype=float))
    if v.ndim != 1 or v.size == 0:
        raise ValueError(f"{name} must be a non-empty 1-D array")
    if not np.all(np.isfinite(v)) or np.any(v <= 0.0):
        raise ValueError(f"{name} values must be finite and > 0")
    if np.any(np.diff(v) <= 0.0):
        raise ValueError(f"{name} must be strictly increasing")
    return v


def _range(name: str, lo, hi, n_grid) -> np.ndarray:
    lo, hi = _positive(f"{name}_min", lo), _positive(f"{name}_max", hi)
    if hi <= lo:
        raise ValueError(f"{name}_max must be > {name}_min, got [{lo}, {hi}]")
    if int(n_grid) != n_grid or n_grid < 2:
        raise ValueError(f"n_grid must be an integer >= 2, got {n_grid}")
    return np.linspace(lo, hi, int(n_grid))


def _aero_stack(aero: Aero, ks, shape, name="aero") -> np.ndarray:
    """Aerodynamic input at each k: (len(ks), *shape) complex, from a fixed array or a callable."""
    if callable(aero) and getattr(aero, "batched", False):
        a = np.asarray(aero(np.asarray(ks, dtype=float)), dtype=complex)
    elif callable(aero):
        a = np.stack([np.asarray(aero(float(k)), dtype=complex) for k in ks])
    else:
        fixed = np.asarray(aero, dtype=complex)
        a = np.broadcast_to(fixed, (len(ks),) + fixed.shape)
    if a.shape[1:] != tuple(shape):
        raise ValueError(f"{name} must have shape {tuple(shape)} (one k), got {a.shape[1:]}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite")
    return a


def _square(aero_matrix) -> np.ndarray:
    a = np.asarray(aero_matrix, dtype=complex)
    if a.ndim != 2 or a.shape[0] != a.shape[1] or a.shape[0] < 1:
        raise ValueError(f"aero matrix must be square (N, N), got shape {a.shape}")
    return a


def structure_terms(structure: Structure):
    """(I, (1 + 2ig) I f^2) per blade; bending-torsion: (M_s (2N, 2N), (1 + 2ig) m f^2 (2N,))."""
    if structure.dofs == 1:
        inertia = structure.inertia
        return inertia, (1.0 + 2j * structure.damping) * inertia * structure.freq_ratio ** 2
    return structure.mass_matrix(), ((1.0 + 2j * structure.dof_damping) * structure.dof_mass
                                     * structure.dof_freq ** 2)


def _mass(mass) -> np.ndarray:
    """The mass matrix of structure_terms' first term (diag(I) for torsion)."""
    return np.diag(mass) if mass.ndim == 1 else mass


def _mass_solve(mass, x) -> np.ndarray:
    """M^-1 x for structure_terms' first term (x (..., n, m)): I^-1 x, or M_s^-1 x."""
    return x / mass[:, None] if mass.ndim == 1 else np.linalg.solve(mass, x)


def _weights(structure: Structure):
    """dof_mass for a bending-torsion structure (shape analysis), None for torsion."""
    return None if structure.dofs == 1 else structure.dof_mass


def _periodic_terms(structure: RotorStructure, period: int):
    """Structure terms of one period (1 tuned, 2 alternate); ValueError if the blades do not repeat."""
    n = structure.n_blades
    if structure.dofs != 1:
        raise ValueError("the travelling-wave and pair-phase reductions are for torsion-only "
                         "structures; use k_method for a bending-torsion one")
    if n % period:
        raise ValueError(f"n_blades must be even for period-2 (alternate) inputs, got {n}")
    for name, x in zip(("I = mu r_alpha^2", "(1 + 2ig) I f^2"), structure_terms(structure)):
        if not np.allclose(x.reshape(-1, period), x[:period], rtol=1e-12, atol=0.0):
            raise ValueError(f"structure must repeat every {period} blade(s) for this reduction "
                             f"({name} does not)")
    return tuple(x[:period] for x in structure_terms(structure))


# --------------------------------------------------------------------------- modal post-processing

def _normalise(shapes: np.ndarray) -> np.ndarray:
    """Unit 2-norm columns, largest component real positive."""
    v = shapes / np.linalg.norm(shapes, axis=0)
    big = v[np.argmax(np.abs(v), axis=0), np.arange(v.shape[1])]
    return v * (np.abs(big) / big)


def _dominant_harmonic(x: np.ndarray):
    """x (M, ..., n_modes) over a periodic index m: dominant harmonic exp(+i m 2 pi q/M) as the
    angle 2 pi q/M in deg, and its share of the energy."""
    m, n_modes = x.shape[0], x.shape[-1]
    power = (np.abs(np.fft.fft(x, axis=0)) ** 2).reshape(m, -1, n_modes).sum(axis=1)
    q = np.argmax(power, axis=0)
    return wrap_deg(360.0 * q / m), power.max(axis=0) / power.sum(axis=0)


def _eigen_result(method, k, k_ref, p, shapes, weights=None) -> EigenResult:
    """Modes sorted and analysed; weights: dof_mass of a bending-torsion structure (shapes
    (2N, n_modes), motion-major), None for torsion (shapes (N, n_modes))."""
    shapes = _normalise(shapes)
    if weights is None:
        blades, bending = shapes, None
    else:
        energy = np.sqrt(weights)[:, None] * shapes
        n = shapes.shape[0] // 2
        blades = energy.reshape(2, n, -1).transpose(1, 0, 2)           # (blade, motion, mode)
        power = np.abs(energy) ** 2
        bending = power[:n].sum(axis=0) / power.sum(axis=0)
    n_blades = blades.shape[0]
    ibpa, ibpa_share = _dominant_harmonic(blades)
    pair, pair_share = (_dominant_harmonic(blades.reshape((n_blades // 2, -1) + blades.shape[-1:]))
                        if n_blades % 2 == 0 else (None, None))
    order = np.lexsort((p.imag, ibpa))
    take = (lambda a: None if a is None else a[..., order])
    return EigenResult(method, k[order], k_ref[order], p.real[order], p.imag[order], shapes[:, order],
                       ibpa[order], ibpa_share[order], take(pair), take(pair_share), take(bending))


def _k_result(k: float, gamma: np.ndarray, shapes: np.ndarray, weights=None) -> EigenResult:
    p = 1j / np.sqrt(gamma)
    with np.errstate(divide="ignore"):
        k_ref = k / p.imag
    return _eigen_result("k", np.full(p.size, k), k_ref, p, shapes, weights)


# --------------------------------------------------------------------------- k-method

def _k_method_batch(structure: RotorStructure, aero: Aero, ks: np.ndarray) -> tuple:
    """k-method at each k, one batched eigen-solve."""
    n = structure.n_dofs
    inertia, stiffness = structure_terms(structure)
    a = _aero_stack(aero, ks, (n, n))
    lhs = _mass(inertia) + (AERO_FACTOR / ks ** 2)[:, None, None] * a
    gamma, vec = np.linalg.eig(lhs / stiffness[:, None])
    w = _weights(structure)
    return tuple(_k_result(float(k), g, v, w) for k, g, v in zip(ks, gamma, vec))


def k_method(structure: RotorStructure, aero: Aero, k: float) -> EigenResult:
    """Eqs. (7)-(8) at reduced frequency k > 0: all N modes (damping d, frequency omega/omega_0)."""
    return _k_method_batch(structure, aero, np.array([_positive("k", k)]))[0]


def k_sweep(structure: RotorStructure, aero: Aero, k) -> Sweep:
    """k-method over an increasing array of k > 0 (one batched eigen-solve)."""
    ks = _grid("k", k)
    return Sweep("k", ks, _k_method_batch(structure, aero, ks))


def root_locus(structure: RotorStructure, aero: Aero, k: float) -> RootLocus:
    """Damping vs frequency of every mode at one k, labelled by dominant IBPA (and pair phase)."""
    r = k_method(structure, aero, k)
    return RootLocus(float(r.k[0]), r.frequency, r.damping, r.ibpa_deg,
                     tuple(m.label for m in r.modes), r.least_stable_index)


def unstable_intervals(structure: RotorStructure, aero: Aero, k_min: float, k_max: float,
                       n_grid: int = 41) -> StabilityIntervals:
    """Where the k-method least-stable damping is > 0 on [k_min, k_max].

    The grid (n_grid points) only brackets sign changes; edges come from brentq on the recomputed
    damping.  An interval narrower than the grid spacing is found only if it holds the global
    maximum (which is refined and added to the brackets).
    """
    grid = _range("k", k_min, k_max, n_grid)
    return _intervals("k", grid, _k_method_batch(structure, aero, grid),
                      lambda x: k_method(structure, aero, x))


# --------------------------------------------------------------------------- p-k method

def pk_roots(inertia, stiffness, aero, k_ref, nu):
    """All p (Im p >= 0) and shapes with A at k_ref * nu_i, one batch per nu_i (inertia: (N,)
    or the mass matrix M_s)."""
    n = stiffness.size
    a = _aero_stack(aero, k_ref * nu, (n, n))
    lam, vec = np.linalg.eig(_mass_solve(inertia, AERO_FACTOR / k_ref ** 2 * a - np.diag(stiffness)))
    p = np.sqrt(lam)
    return np.where(p.imag < 0.0, -p, p), vec


def p_k_method(structure: RotorStructure, aero: Aero, k_ref: float, tol: float = 1e-10,
               max_iter: int = 100, relaxation: float = 1.0) -> EigenResult:
    """p-k solution at k_ref = omega_0 c/U: each mode iterated until A(k_ref nu) is consistent.

    Starts from the roots with A(k_ref); each mode follows the root whose shape correlates best with
    its previous shape (MAC), until |dp| <= tol |p|, and stays there while the others go on.
    RuntimeError if it does not converge or a frequency reaches 0 (static divergence, outside
    harmonic aerodynamics).
    relaxation r < 1: the frequency at which A is taken moves by r times the change of the root
    (nu <- nu + r (Im p - nu)), converging to the same fixed point where the plain iteration
    (r = 1, the default) cycles next to a cusp (|d Im p / d nu| > 1); converged when also
    |Im p - nu| <= tol |p|.
    """
    k_ref = _positive("k_ref", k_ref)
    if not 0.0 < relaxation <= 1.0:
        raise ValueError(f"relaxation must be in (0, 1], got {relaxation}")
    inertia, stiffness = structure_terms(structure)
    p, vec, nu = p_k_iterate(inertia, stiffness, aero, k_ref, tol, max_iter, relaxation)
    return _eigen_result("p-k", k_ref * nu, np.full(p.size, k_ref), p, vec, _weights(structure))


def p_k_iterate(inertia, stiffness, aero: Aero, k_ref: float, tol: float = 1e-10,
                max_iter: int = 100, relaxation: float = 1.0) -> tuple:
    """p_k_method's iteration on structure terms (inertia (n,) or a mass matrix (n, n),
    stiffness (1 + 2ig) I f^2 (n,); aero k -> (n, n)): (p (n,), shapes (n, n) columns, nu (n,)),
    or NotConverged.  Also one group of a periodic rotor (timedomain.statespace)."""
    p_all, vec_all = pk_roots(inertia, stiffness, aero, k_ref, np.ones(1))
    p, vec = p_all[0], vec_all[0].T
    nu = p.imag.copy()
    active = np.arange(p.size)          # modes still iterating; a converged one stays where it is
    for _ in range(max_iter):
        if relaxation == 1.0:
            nu[active] = p[active].imag
        if np.any(nu[active] <= 0.0):
            raise NotConverged(f"p-k: a mode frequency reached {nu[active].min():.3g} <= 0 at "
                               f"k_ref = {k_ref}")
        p_all, vec_all = pk_roots(inertia, stiffness, aero, k_ref, nu[active])
        mac = np.abs(np.einsum("jb,jbi->ji", vec[active].conj(), vec_all))
        pick = np.argmax(mac / np.linalg.norm(vec_all, axis=1), axis=1)
        rows = np.arange(active.size)
        p_new = p_all[rows, pick]
        vec[active] = vec_all[rows, :, pick]
        done = np.abs(p_new - p[active]) <= tol * np.abs(p_new)
        if relaxation != 1.0:
            done &= np.abs(p_new.imag - nu[active]) <= tol * np.abs(p_new)
            go = active[~done]
            nu[go] += relaxation * (p_new[~done].imag - nu[go])
        p[active] = p_new
        active = active[~done]
        if active.size == 0:
            return p, vec.T, nu
    raise NotConverged(f"p-k iteration did not converge in {max_iter} iterations at k_ref = {k_ref}")


def p_k_sweep(structure: RotorStructure, aero: Aero, k_ref, tol: float = 1e-10) -> Sweep:
    """p-k solution over an increasing array of k_ref > 0."""
    ks = _grid("k_ref", k_ref)
    return Sweep("k_ref", ks, tuple(p_k_method(structure, aero, x, tol) for x in ks))


def p_k_flutter_boundary(structure: RotorStructure, aero: Aero, k_ref_min: float, k_ref_max: float,
                        n_grid: int = 21, tol: float = 1e-10) -> StabilityIntervals:
    """Where the p-k least-stable damping is > 0 on [k_ref_min, k_ref_max]; crossings are the
    flutter boundary (reduced velocity 1/k_ref).  Same edge finding as ``unstable_intervals``."""
    grid = _range("k_ref", k_ref_min, k_ref_max, n_grid)
    evaluate = (lambda x: p_k_method(structure, aero, x, tol))
    return _intervals("k_ref", grid, tuple(evaluate(x) for x in grid), evaluate)


# --------------------------------------------------------------------------- interval finding

def _refine(fun, grid, values):
    """Bounded minimisation of fun around the smallest grid value: (x, fun(x))."""
    i = int(np.argmin(values))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    res = minimize_scalar(fun, bounds=(lo, hi), method="bounded", options={"xatol": 1e-10 * hi})
    return (float(res.x), float(res.fun)) if res.fun < values[i] else (float(grid[i]), float(values[i]))


def _intervals(parameter, grid, results, evaluate) -> StabilityIntervals:
    def worst(x):
        return float(evaluate(x).damping.max())

    d_grid = np.array([r.damping.max() for r in results])
    x_max, neg_max = _refine(lambda x: -worst(x), grid, -d_grid)
    x_min, d_min = _refine(worst, grid, d_grid)
    xs, ds = grid, d_grid
    if -neg_max > d_grid.max():
        xs, ds = np.append(grid, x_max), np.append(d_grid, -neg_max)
        order = np.argsort(xs)
        xs, ds = xs[order], ds[order]
    unstable = ds > 0.0
    edges = np.flatnonzero(unstable[1:] != unstable[:-1])
    roots = [brentq(worst, xs[i], xs[i + 1], xtol=1e-13) for i in edges]
    bounds = [float(grid[0])] * bool(unstable[0]) + roots + [float(grid[-1])] * bool(unstable[-1])
    crossings = []
    for i, root in zip(edges, roots):
        mode = evaluate(root).least_stable()
        crossings.append(Crossing(mode.k, mode.k_ref, bool(unstable[i + 1]), mode))
    return StabilityIntervals(parameter, grid, d_grid,
                              tuple(Interval(a, b) for a, b in zip(bounds[::2], bounds[1::2])),
                              tuple(crossings), -neg_max, x_max, evaluate(x_max).least_stable(),
                              d_min, x_min)


# --------------------------------------------------------------------------- aerodynamic inputs

def tabulated_aero(k, matrices) -> Callable[[float], np.ndarray]:
    """Callable A(k) by cubic-spline interpolation of arrays tabulated on increasing k (>= 2 points).

    Any trailing shape ((N, N) matrices, (N,) C_M(sigma_r), (N/2, 2, 2) pair matrices).  The callable
    raises ValueError outside [k[0], k[-1]].
    """
    ks = _grid("k", k)
    m = np.asarray(matrices, dtype=complex)
    if ks.size < 2 or m.shape[:1] != ks.shape:
        raise ValueError(f"need >= 2 k values and one array per k, got {ks.size} k and {m.shape[:1]}")
    spline = CubicSpline(ks, m, axis=0)

    def aero(kk: float) -> np.ndarray:
        if not ks[0] <= kk <= ks[-1]:
            raise ValueError(f"k = {kk} is outside the tabulated range [{ks[0]}, {ks[-1]}]")
        return spline(kk)

    return aero


def ibpa_grid(n_blades: int) -> np.ndarray:
    """sigma_r = 2 pi r/N, r = 0..N-1 (rad, FFT order): the IBPAs an N-blade rotor admits."""
    return 2.0 * np.pi * np.arange(n_blades) / n_blades


def pair_phase_grid(n_pairs: int) -> np.ndarray:
    """beta_q = 2 pi q/(N/2), q = 0..N/2-1 (rad, FFT order): the pair phases of a period-2 rotor."""
    return 2.0 * np.pi * np.arange(n_pairs) / n_pairs


def circulant_aero(cm_sigma) -> np.ndarray:
    """(N, N) matrix of a uniform rotor from C_M(sigma_r) at ibpa_grid(N).

    A[j, l] = a_{(l-j) mod N}, the influence of the blade l-j positions further along the locus,
    so that A exp(i n sigma_r) = C_M(sigma_r) exp(i n sigma_r).
    """
    c = np.atleast_1d(np.asarray(cm_sigma, dtype=complex))
    n = c.size
    a = np.fft.fft(c) / n
    return a[(np.arange(n)[None, :] - np.arange(n)[:, None]) % n]


def traveling_wave_coefficients(aero_matrix) -> np.ndarray:
    """C_M(sigma_r) at ibpa_grid(N) of a circulant matrix; ValueError if it is not circulant."""
    a = _square(aero_matrix)
    cm = a.shape[0] * np.fft.ifft(a[0])
    _check_rebuild(a, circulant_aero(cm), "circulant (uniform rotor)")
    return cm


def block_circulant_aero(pair_matrices) -> np.ndarray:
    """(N, N) matrix of a period-2 rotor from the (N/2, 2, 2) pair matrices G(beta_q).

    G[q, p', p]: moment on blade p' of pair 0 per unit alpha of the blades p (0 even, 1 odd) of all
    pairs moving as exp(i m beta_q); A[2j+p', 2l+p] = B_{(l-j) mod N/2}[p', p].  Index order is the
    blade order (even, odd); aero.cascade's cm_matrix orders (odd, even): G = cm_matrix[:, ::-1, ::-1].
    """
    g = np.asarray(pair_matrices, dtype=complex)
    if g.ndim != 3 or g.shape[1:] != (2, 2):
        raise ValueError(f"pair_matrices must have shape (N/2, 2, 2), got {g.shape}")
    m = g.shape[0]
    blocks = np.fft.fft(g, axis=0) / m
    a4 = blocks[(np.arange(m)[None, :] - np.arange(m)[:, None]) % m]      # (j, l, p', p)
    return a4.transpose(0, 2, 1, 3).reshape(2 * m, 2 * m)


def pair_phase_coefficients(aero_matrix) -> np.ndarray:
    """(N/2, 2, 2) pair matrices G(beta_q) of a block-circulant matrix with 2 x 2 blocks.

    ValueError for odd N or a matrix that does not repeat every two blades.
    """
    a = _square(aero_matrix)
    n = a.shape[0]
    if n % 2:
        raise ValueError(f"n_blades must be even for period-2 (alternate) inputs, got {n}")
    blocks = a[:2].reshape(2, n // 2, 2).transpose(1, 0, 2)               # B_d[p', p] = A[p', 2d+p]
    g = (n // 2) * np.fft.ifft(blocks, axis=0)
    _check_rebuild(a, block_circulant_aero(g), "block-circulant with 2 x 2 blocks (period 2)")
    return g


def _check_rebuild(a, rebuilt, kind):
    dev = np.abs(a - rebuilt).max()
    if dev > 1e-9 * max(1.0, np.abs(a).max()):
        raise ValueError(f"aero matrix is not {kind}: max deviation {dev:.3g}")


# --------------------------------------------------------------------------- reduced problems

def solve_traveling_waves(structure: RotorStructure, cm_sigma: Aero, k: float) -> EigenResult:
    """Tuned rotor, k-method: one scalar problem per sigma_r,
    gamma_r = (I + 8/(pi k^2) C_M(sigma_r)) / ((1 + 2ig) I f^2).

    cm_sigma: (N,) C_M at ibpa_grid(N), or a callable k -> (N,).  ValueError if blades differ.
    """
    k = _positive("k", k)
    n = structure.n_blades
    (inertia,), (stiffness,) = _periodic_terms(structure, 1)
    cm = _aero_stack(cm_sigma, [k], (n,), "cm_sigma")[0]
    gamma = (inertia + AERO_FACTOR / k ** 2 * cm) / stiffness
    return _k_result(k, gamma, np.exp(1j * np.outer(np.arange(n), ibpa_grid(n))))


def solve_pair_phases(structure: RotorStructure, pair_matrices: Aero, k: float) -> EigenResult:
    """Period-2 rotor (alternate structure and/or spacing), k-method: one 2 x 2 problem per beta_q,
    (diag(I_e, I_o) + 8/(pi k^2) G(beta_q)) a = gamma diag((1 + 2ig) I f^2) a.

    pair_matrices: (N/2, 2, 2) at pair_phase_grid(N/2), or a callable k -> that.
    ValueError for odd N or a structure that does not repeat every two blades.
    """
    k = _positive("k", k)
    n = structure.n_blades
    inertia, stiffness = _periodic_terms(structure, 2)
    m = n // 2
    g = _aero_stack(pair_matrices, [k], (m, 2, 2), "pair_matrices")[0]
    gamma, vec = np.linalg.eig((np.diag(inertia) + AERO_FACTOR / k ** 2 * g) / stiffness[:, None])
    phase = np.exp(1j * np.outer(np.arange(m), pair_phase_grid(m)))       # (pair m, q)
    shapes = np.einsum("mq,qpi->mpqi", phase, vec).reshape(n, n)
    return _k_result(k, gamma.reshape(-1), shapes)


# --------------------------------------------------------------------------- groups of several degrees of freedom

def dof_group_coefficients(aero_matrix, period: int, dofs: int = 1,
                           check: bool = True) -> np.ndarray:
    """(..., M, D P, D P) group matrices G_q (cell phase beta_q = 2 pi q / M, M = N / P cells)
    of (..., D N, D N) matrices ordered motion-major (degree of freedom d of blade j at d N + j)
    that repeat every `period` blades: G_q[(d, p'), (e, p)] = sum_l A[d N + p', e N + P l + p]
    exp(i l beta_q), slots ordered d P + p.  For D = 1 this is traveling_wave_coefficients
    (P = 1) or pair_phase_coefficients (P = 2); E_q G_q = A E_q with E_q[d N + P m + p,
    (d, p)] = exp(i m beta_q).  ValueError if the matrix does not repeat (check=False: not
    checked)."""
    a = np.asarray(aero_matrix, dtype=complex)
    nd = a.shape[-1]
    if a.shape[-2] != nd or nd % dofs:
        raise ValueError(f"aero matrix must be square with {dofs} degrees of freedom per blade, "
                         f"got shape {a.shape[-2:]}")
    n = nd // dofs
    if n % period:
        raise ValueError(f"n_blades = {n} is not a multiple of the period {period}")
    m = n // period
    lead = a.shape[:-2]
    rows = a.reshape(lead + (dofs, n, dofs, n))[..., :period, :, :]          # (.., d, p', e, N)
    rows = rows.reshape(lead + (dofs, period, dofs, m, period))
    blocks = np.moveaxis(rows, -2, -5)                                        # (.., l, d, p', e, p)
    g = (m * np.fft.ifft(blocks, axis=-5)).reshape(lead + (m, dofs * period, dofs * period))
    if not check:
        return g
    dev = np.abs(dof_group_matrix(g, period, dofs) - a).max() if a.size else 0.0
    if dev > 1e-9 * max(1.0, np.abs(a).max()):
        raise ValueError(f"aero matrix does not repeat every {period} blade(s): max deviation "
                         f"{dev:.3g}")
    return g


def dof_group_matrix(g, period: int, dofs: int = 1) -> np.ndarray:
    """Inverse of dof_group_coefficients: (..., M, D P, D P) -> (..., D N, D N)."""
    g = np.asarray(g, dtype=complex)
    m, w = g.shape[-3], g.shape[-1]
    if w != dofs * period:
        raise ValueError(f"group matrices must be {dofs * period} x {dofs * period}, got {w}")
    lead = g.shape[:-3]
    blocks = (np.fft.fft(g, axis=-3) / m).reshape(lead + (m, dofs, period, dofs, period))
    idx = (np.arange(m)[None, :] - np.arange(m)[:, None]) % m
    a = blocks[..., idx, :, :, :, :]                        # (.., j, l, d, p', e, p)
    a = np.moveaxis(a, (-6, -5), (-5, -2))                  # (.., d, j, p', e, l, p)
    n = m * period
    return a.reshape(lead + (dofs * n, dofs * n))


def group_slots(n_blades: int, period: int, dofs: int = 1) -> np.ndarray:
    """Degree-of-freedom indices (motion-major) of the first cell's slots (d, p), in slot
    order d P + p: the structure terms of a group."""
    return (np.arange(dofs)[:, None] * n_blades + np.arange(period)[None, :]).ravel()
