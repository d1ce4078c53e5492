"""Infinite flat-plate cascade in supersonic flow with a subsonic leading-edge locus.

Method (README, 'Aerodynamic method'): every blade carries a pressure-jump layer D (transformed
variable, kernels.py); the blades' fields superpose exactly, and the phase condition makes the
layer of blade n the reference blade's, times exp(i m phi) (phi = sigma for a uniform cascade, the
pair phase beta for alternate spacing).  Tangency on the reference blade(s) gives a second-kind
integral equation on the chord,
    sum_n c_n [ D(x - s_n) + int G_n(x - xi) D(xi) d xi ] = (2/beta) V(x) exp(i mu x),
with the Mach-line shifts s_n (exact delta terms) and smooth kernels G_n.  Only the nearest blade
above and every blade below reach the reference blade; the sum over blades below is carried
explicitly for ``periods`` periods and its remainder is estimated by a geometric tail
(``Discretisation.tail``).  The chord is cut into cells whose edges include the points where D
jumps (Mach waves from neighbours' edges and their reflections, up to
``Discretisation.reflections``), D is constant per cell and the equation is averaged over each
cell (Galerkin).  The kernels of all sources are computed in one vectorised pass
(kernels.velocity_antiderivatives) and all phases are assembled and solved as one batch.
The motion enters through V only: pitch about x0 (V = -[1 + i k (x - x0)] per rad) or plunge
(V = i k per unit h/c, conventions.normal_velocity); ``motions()`` solves both with one
factorisation per phase (two right-hand sides) for the two-degree-of-freedom load matrix.
Accuracy presets: ``Discretisation.preset('fast' | 'default' | 'fine')``.
"""
from dataclasses import dataclass, replace
import warnings

import numpy as np

from ..checks import finite
from ..conventions import MOTIONS, PITCH, check_motion, normal_velocity
from ..geometry import Cascade, validate_k
from .tail import GeometricTail, WaveTail
from .kernels import (UGrid, Wavenumbers, hydrodynamic_antiderivatives, pressure_antiderivatives,
                      velocity_antiderivatives)

ODD, EVEN = 0, 1   # index order of the 2x2 matrices: rows = reference blade, columns = set


@dataclass(frozen=True)
class Discretisation:
    """cells: uniform cells on the chord (jump points are added); du: kernel node spacing;
    periods: geometric periods summed explicitly below the reference blade; tail: add the
    geometric estimate of the remainder; max_jumps: cap on tracked jump points; reflections:
    Mach-wave jump points are tracked up to this many reflections from the blade edges (None:
    the whole closure under the shifts, up to max_jumps); hydrodynamic: the kernels' hydrodynamic
    part exp(-i k x - k |y|) is summed exactly in the tail and the cylindrical waves are fitted
    to the rest (tail.py).  False is the cylindrical-wave fit of the whole kernel, which the
    hydrodynamic part leaks into: 2.4e-2 of max |C_M| at k = 0.52 with the tables' 50 cells and
    40 periods (2.5e-3 with it), 1.2e-3 for the default preset at k = 0.32 (1.1e-4).

    Jump points are chosen by reflection order: the first reflections are the jumps that
    matter.  The whole closure of the default geometry (nearly commensurate) has 179 points,
    176 of them beyond 3 reflections, in clusters 1.6e-3 apart; they act as local refinement
    rather than as jumps that must be resolved: at the same cells the whole closure is at most
    1.7x more accurate (k = 0.6; at k = 1 it is 1.5x less accurate), twice the cells with 3
    reflections (fewer unknowns) beat it, and adding the points with the largest signed
    path counts (the exact jump amplitudes relative to the edges') does not help.  Convergence
    stays second order (tests/test_speed_presets.py)."""

    cells: int = 200
    du: float = 1.0 / 25.0
    periods: int = 80
    tail: bool = True
    tail_window: int = 30
    max_jumps: int = 400
    reflections: int | None = 3
    hydrodynamic: bool = True

    def __post_init__(self):
        if self.cells < 4:
            raise ValueError(f"cells must be >= 4, got {self.cells}")
        if not 0.0 < self.du <= 0.1:
            raise ValueError(f"du must be in (0, 0.1], got {self.du}")
        if self.periods < 4:
            raise ValueError(f"periods must be >= 4, got {self.periods}")
        if self.reflections is not None and self.reflections < 1:
            raise ValueError(f"reflections must be >= 1 or None, got {self.reflections}")

    @classmethod
    def preset(cls, name: str, k: float | None = None) -> "Discretisation":
        """'fast', 'default' or 'fine' (PRESETS; error bounds in PRESET_ERROR) for reduced
        frequency k: above k = 1 the cells grow as HIGH_K_CELLS k, since the error is set by
        the cells per wavelength; below LOW_K the periods and the tail window grow as LOW_K / k
        (up to LOW_K_MAX_SCALE) with the hydrodynamic tail, since the far field's scales in
        periods (its decay exp(-k j dy), its phase per period nu sqrt(da^2 - db^2)) grow as 1/k."""
        try:
            disc = PRESETS[name]
        except KeyError:
            raise ValueError(f"accuracy preset must be one of {sorted(PRESETS)}, got {name!r}") \
                from None
        if k is not None and k > 1.0:
            disc = replace(disc, cells=int(np.ceil(disc.cells * HIGH_K_CELLS * k)))
        if k is not None and 0.0 < k < LOW_K:
            scale = min(LOW_K / k, LOW_K_MAX_SCALE)
            disc = replace(disc, periods=int(np.ceil(disc.periods * scale)),
                           tail_window=int(np.ceil(disc.tail_window * scale)), hydrodynamic=True)
        return disc

    def resolution(self, mach: float, k: float) -> "Resolution":
        """How finely this discretisation resolves the waves of a flow at (mach, k)."""
        w = Wavenumbers.of(mach, validate_k(k))
        cells = np.inf if w.mu == 0 else self.cells * 2.0 * np.pi / w.mu
        return Resolution(float(cells), float(self.du * (w.nu + w.kappa)), k, mach, self.du)


# Resolution.  The pressure jump D (transformed variables) carries the wave exp(i mu x) of the
# right-hand side, mu = k M^2 / beta^2, the fastest on the chord (its other waves are the
# kernels' nu < mu); D is constant per cell, so the error grows as (cells per 2 pi / mu)^-2:
# measured 4 / n^2 of max |C_M| (20 cells at k = 2 and 4: n = 15 and 7.7, 9.9e-3 and 9.5e-2;
# 25 cells at k = 1: n = 38, 2.7e-3).  Below MIN_CELLS_PER_WAVELENGTH (error above ~1.5e-2, the
# fast preset's level) the chord is under-resolved.  The kernels' shortest wave in u is
# exp(i (nu + kappa) u), nu + kappa = k / (M - 1); their antiderivatives are interpolated on the
# du grid (cubic Hermite) and integrated per node interval: at du (nu + kappa) = 1.07 rad
# (default preset, k = 4) du adds 6e-5, at 1.6 rad (k = 6) 2.2e-3 of max |C_M| (du / 2: 2.5e-4).
MIN_CELLS_PER_WAVELENGTH = 16.0
MAX_KERNEL_STEP_RAD = 1.2


@dataclass(frozen=True)
class Resolution:
    """cells_per_wavelength: uniform cells per 2 pi / mu (mu = k M^2 / beta^2); kernel_step_rad:
    phase of the kernels' shortest wave per kernel node interval, du k / (M - 1)."""

    cells_per_wavelength: float
    kernel_step_rad: float
    k: float
    mach: float
    du: float

    def warnings(self) -> list:
        """One message per criterion that fails (empty when resolved)."""
        out = []
        if self.cells_per_wavelength < MIN_CELLS_PER_WAVELENGTH:
            need = int(np.ceil(MIN_CELLS_PER_WAVELENGTH * self.k * self.mach ** 2
                               / (self.mach ** 2 - 1.0) / (2.0 * np.pi)))
            out.append(f"the chord is under-resolved at k = {self.k:g}: "
                       f"{self.cells_per_wavelength:.3g} cells per wavelength 2 pi beta^2/(k M^2) "
                       f"of the pressure jump (need >= {MIN_CELLS_PER_WAVELENGTH:g}, i.e. "
                       f">= {need} cells; errors grow as 4/n^2 of max |C_M|)")
        if self.kernel_step_rad > MAX_KERNEL_STEP_RAD:
            need = self.du * MAX_KERNEL_STEP_RAD / self.kernel_step_rad
            out.append(f"the kernels are under-resolved at k = {self.k:g}: node spacing du = "
                       f"{self.du:.3g} is {self.kernel_step_rad:.3g} rad of their shortest wave "
                       f"2 pi (M - 1)/k (need <= {MAX_KERNEL_STEP_RAD:g} rad, du <= {need:.2g}; "
                       f"errors above 1e-3 of max |C_M|; --accuracy fine has du = 0.02)")
        return out


# Accuracy presets.  PRESET_ERROR: the bound on max |C_M - C_M(reference)| / max |C_M| that
# tests/test_speed_presets.py checks at M = 1.15, default geometry, k = 1, the 12 phases of a
# 12-blade rotor, reference 800 cells / 160 periods with the whole jump closure (measured
# values: bench/results/aero.json; fast 2.7e-3, default 1.3e-4, fine 3.5e-5).  du = 1/25
# changes C_M by <= 5e-6 against 1/100 (k = 0.6-1.4, four geometries).
PRESETS = {
    "fast": Discretisation(cells=25, periods=45, du=1.0 / 20.0),
    "default": Discretisation(cells=100, periods=80),
    "fine": Discretisation(cells=250, periods=160, du=1.0 / 50.0),
}
PRESET_ERROR = {"fast": 4e-3, "default": 3e-4, "fine": 6e-5}
# Above k = 1 the presets' cells grow as HIGH_K_CELLS k (Discretisation.preset(name, k)).  With
# 100 cells at every k the default was 3.3e-4 at k = 1.2, 5.7e-4 at 1.4 and 7.8e-4 at 1.7
# (uniform; alternate spacing 13.3 %: up to 7.5e-4 at 2.0); the periods do not matter there
# (80 and 160 agree to 2 digits).  PRESET_ERROR_K: the bounds tests/test_speed_presets.py
# checks at k = 0.3-2.0 on both geometries (measured: default <= 2.0e-4 at k = 0.3-2.5, fine
# <= 4.1e-5; fast, whose jump points sit on few cells, 2e-3-7e-3).
HIGH_K_CELLS = 1.2
PRESET_ERROR_K = {"fast": 1e-2, "default": 3e-4, "fine": 6e-5}
# Below LOW_K the presets' periods and tail window grow as LOW_K / k (at most LOW_K_MAX_SCALE
# times, reached at k = 0.01) and the hydrodynamic part of the kernels is summed apart
# (Discretisation.hydrodynamic).  The far field's scales in periods grow as 1/k: the
# hydrodynamic part decays as exp(-k j dy) (dy = 0.40 chords per period at the default
# geometry) and the cylindrical waves advance nu sqrt(da^2 - db^2) = 2.3 k rad per period, so
# with periods and window ~ 1/k the truncated sum looks the same at every k.  With 80 periods
# the default was 3.0e-2 of max |C_M| at k = 0.1 (sigma = -30 deg, 0.9 deg from a resonance;
# 8e-4 at sigma = 0) and 3.1e-4 at k = 0.22 with the periods grown but the plain tail; now
# <= 9.1e-5 at k = 0.01-0.26 (uniform; alternate <= 4.0e-5 at 0.05-0.2), fine <= 2.2e-5,
# against 400 cells and 320 LOW_K / k periods (tests/test_speed_presets.py, bench/results/
# aero.json).  The cost at and above LOW_K is unchanged; below, it grows with the periods
# (default at k = 0.1: 240 periods).
LOW_K = 0.3
LOW_K_MAX_SCALE = 30.0


_LAYOUTS = {}          # geometry-only parts of recent solvers (CascadeSolver._layout)
_LAYOUT_CACHE = 8
_PHASE_BATCH = 16      # phases assembled and solved together ...
_BATCH_ENTRIES = 4e6   # ... up to this many matrix entries at once
_GAUSS6 = np.polynomial.legendre.leggauss(6)


@dataclass(frozen=True)
class _Source:
    target: int      # reference-blade type of the target (0 for P = 1)
    kind: int        # type of the source blade
    pair: int        # period index m of the source (phase exp(i m phi))
    dx: float        # x offset of the source leading edge (chords)
    y: float         # |Y| offset (beta * |dy|)
    y_signed: float  # Y of target minus source
    shift: float     # Mach-line shift s = dx + |Y|


@dataclass
class TunedResult:
    """Uniform cascade: per interblade phase angle sigma (rad), C_M (about x0) and C_L of one
    motion, per rad of pitch or per unit h/c of plunge (conventions.py)."""

    sigma: np.ndarray
    cm: np.ndarray
    cl: np.ndarray
    motion: str = PITCH


@dataclass
class PairResult:
    """Alternate spacing: per pair phase beta (rad) the 2x2 moment and lift matrices of one
    motion, rows = reference blade (odd, even), columns = moving set (odd, even)."""

    beta: np.ndarray
    cm_matrix: np.ndarray
    cl_matrix: np.ndarray
    motion: str = PITCH


@dataclass
class MotionResult:
    """Both motions from one solve (CascadeSolver.motions), per phase: interblade phase sigma
    (period 1) or pair phase beta (period 2), rad.

    cl, cm: (n_phase, P, P, 2): rows = reference blade, columns = moving set (odd, even for
    P = 2), last axis the motion in conventions.MOTIONS order (plunge per unit h/c, pitch per
    rad); C_L on 1/2 rho U^2 c, +y; C_M on 1/2 rho U^2 c^2 about x0, LE up."""

    phase: np.ndarray
    period: int
    cl: np.ndarray
    cm: np.ndarray

    def of(self, motion: str):
        """The TunedResult (period 1) or PairResult (period 2) of one motion."""
        m = MOTIONS.index(check_motion(motion))
        if self.period == 1:
            return TunedResult(self.phase, self.cm[:, 0, 0, m], self.cl[:, 0, 0, m], motion)
        return PairResult(self.phase, self.cm[..., m], self.cl[..., m], motion)

    def matrix(self) -> np.ndarray:
        """(n_phase, 2P, 2P) load matrix [[C_L,h, C_L,alpha], [C_M,h, C_M,alpha]]: rows the
        lift then the moment on the reference blade(s), columns h then alpha of the moving
        set(s); for P = 2 each block is the 2x2 (odd, even) pair matrix."""
        n, p = self.phase.size, self.period
        out = np.empty((n, 2 * p, 2 * p), complex)
        for a, load in enumerate((self.cl, self.cm)):
            for b in range(len(MOTIONS)):
                out[:, a * p:(a + 1) * p, b * p:(b + 1) * p] = load[..., b]
        return out


@dataclass
class SurfacePressure:
    """Chordwise distributions on one reference blade for one phase, per radian of the motion.

    x: cell edges (chords); values are cell averages: cp_upper, cp_lower, dcp = lower - upper."""

    x: np.ndarray
    cp_upper: np.ndarray
    cp_lower: np.ndarray
    dcp: np.ndarray


class CascadeSolver:
    """Aerodynamic operator of one cascade at one reduced frequency.

    Precomputes the blade kernels once; each phase then costs one dense solve."""

    def __init__(self, cascade: Cascade, k: float, disc: Discretisation = Discretisation(),
                 interference: bool = True, period: int | None = None):
        """interference=False keeps only each reference blade's own field: the isolated plate
        solved by the same discretisation (a check against aero.isolated).  period=2 forces the
        two-blade (alternate spacing) formulation even for d = 0 (a consistency check)."""
        self.cascade = cascade
        self.interference = interference
        self.k = validate_k(k)
        self.disc = disc
        self.waves = Wavenumbers.of(cascade.mach, self.k)
        self.types = cascade.period if period is None else int(period)
        if self.types not in (1, 2) or self.types < cascade.period:
            raise ValueError(f"period must be {cascade.period} or 2 for this cascade, got {period}")
        key = (cascade.mach, cascade.stagger_deg, cascade.gap, cascade.spacing_detuning, disc,
               interference, self.types)
        if key not in _LAYOUTS:
            if len(_LAYOUTS) >= _LAYOUT_CACHE:
                _LAYOUTS.pop(next(iter(_LAYOUTS)))
            _LAYOUTS[key] = self._layout()
        (self.sources, self.edges, self.jump_points, self.grid, self._galerkin,
         self._shift_mats) = _LAYOUTS[key]
        self._src = _SourceArrays.of(self.sources)
        self._g1, self._g2 = self._src.unique_call(velocity_antiderivatives, self.grid,
                                                   self._src.y, self.waves)
        self._pressure = None
        self._pressure_tails = None
        self._rhs = self._motion_rhs()
        self._groups = self._group_sources()
        self._tails = self._fit_tails(self._g1, self._g2) if disc.tail else {}

    # ----------------------------------------------------------------- geometry of the sum
    def _layout(self):
        """What depends on the geometry and discretisation only (not on k): the sources, cell
        edges, jump points, kernel grid, Galerkin map and shift matrices (cached in _LAYOUTS)."""
        sources = self._enumerate_sources()
        edges, jumps = self._cell_edges(sources)
        grid = UGrid.build(self.disc.du, sorted({s.shift for s in sources}))
        shift_mats = {i: _overlap_matrix(edges, s.shift) for i, s in enumerate(sources)
                      if abs(s.shift) < 1.0}
        return sources, edges, jumps, grid, _GalerkinMap(grid, edges), shift_mats

    def _enumerate_sources(self):
        c = self.cascade
        beta = c.beta
        out = []
        for target in range(self.types):
            t_ref = 1 if (self.types == 2 and target == ODD) else 0   # odd reference = blade 1
            lo = -self.types * self.disc.periods - t_ref
            for n in range(lo, 3 + t_ref):
                dx, dy = c.offset(c.locus_position(n) - c.locus_position(t_ref))
                ys = -beta * float(dy)
                shift = float(dx) + abs(ys)
                if shift >= 1.0 or (not self.interference and n != t_ref):
                    continue
                kind = 0 if self.types == 1 else (ODD if n % 2 else EVEN)
                pair = n if self.types == 1 else n // 2
                out.append(_Source(target, kind, pair, float(dx), abs(ys), ys, shift))
        return out

    def _cell_edges(self, sources):
        """Cell edges (uniform cells plus every jump point of D) and the jump points."""
        shifts = [(s.target, s.kind, s.shift) for s in sources if 0 < abs(s.shift) < 1.0]
        jumps = {(t, 0.0) for t in range(self.types)} | {(t, 1.0) for t in range(self.types)}
        frontier = set(jumps)
        found = set()
        order, last = 0, self.disc.reflections
        while frontier and len(found) < self.disc.max_jumps and (last is None or order < last):
            order += 1
            new = set()
            for target, kind, sh in shifts:
                for (t, y) in frontier:
                    if t == kind:
                        x = round(y + sh, 12)
                        if 0.0 < x < 1.0 and (target, x) not in found:
                            new.add((target, x))
            found |= new
            frontier = new
        if frontier and len(found) >= self.disc.max_jumps:
            warnings.warn(f"{len(found)} Mach-wave jump points tracked (max_jumps); the rest are "
                          "smeared over cells: convergence may drop to first order", RuntimeWarning)
        jumps = _merge_close(np.array(sorted({x for _, x in found})))
        base = np.linspace(0.0, 1.0, self.disc.cells + 1)
        return _merge_close(np.concatenate([base, jumps])), jumps

    # ----------------------------------------------------------------- assembly and solve
    def _motion_rhs(self, x0=None, motion=PITCH):
        """Cell averages of (2/beta) V exp(i mu x) per unit motion (conventions.normal_velocity:
        pitch about x0 V = -[1 + i k (x - x0)] per rad, plunge V = i k per unit h/c)."""
        x0 = self.cascade.x0 if x0 is None else x0
        gx, gw = _GAUSS6
        a, b = self.edges[:-1, None], self.edges[1:, None]
        x = a + 0.5 * (b - a) * (gx + 1.0)
        v = normal_velocity(motion, self.k, x0, x) * np.exp(1j * self.waves.mu * x)
        return (2.0 / self.waves.beta) * np.sum(0.5 * gw * v, axis=1)

    def _rhs_for(self, x0, motion):
        """The right-hand side of one motion (the cached pitch one at the cascade's x0)."""
        if check_motion(motion) == PITCH and x0 is None:
            return self._rhs
        return self._motion_rhs(None if x0 is None else finite("x0", x0), motion)

    def _phases(self, phi):
        """c_n = exp(i m phi) exp(i mu dx) per source, for each phase (n_phi, n_src)."""
        m = np.array([s.pair for s in self.sources])
        dx = np.array([s.dx for s in self.sources])
        return np.exp(1j * (np.outer(phi, m) + self.waves.mu * dx))

    def _group_sources(self):
        """Source indices per (target, kind), ordered by period."""
        out = {}
        for i, s in enumerate(self.sources):
            out.setdefault((s.target, s.kind), []).append(i)
        return {key: sorted(v, key=lambda i: self.sources[i].pair) for key, v in out.items()}

    def _fit_tails(self, g1, g2, velocity=True):
        """WaveTail per (target, kind) from the last periods of the explicit sum (with the
        hydrodynamic part of the velocity kernels summed apart if disc.hydrodynamic; the
        pressure kernels, velocity=False, have none)."""
        c, w = self.cascade, self.waves
        da, dy = c.offset(self.types)
        theta = w.nu * np.sqrt(da ** 2 - (w.beta * dy) ** 2)
        window = min(self.disc.tail_window, self.disc.periods // 2)
        hydro = velocity and self.disc.hydrodynamic and self.k > 0.0
        # exp(i mu dx_j) G_hyd,j per period further down: exp(-i (mu - kappa) da - q beta dy)
        ratio = np.exp(-1j * (w.mu - w.kappa) * da - np.sqrt(max(w.nu ** 2 - w.kappa ** 2, 0.0))
                       * w.beta * dy)
        tails = {}
        for key, sel in self._groups.items():
            below = [i for i in sel if self.sources[i].pair < 0][:window]
            if len(below) < window:
                continue
            js = -np.array([self.sources[i].pair for i in below], dtype=float)
            vals = np.concatenate([g1[below], g2[below]], axis=1)
            dx_ref = self.sources[below[0]].dx + js[0] * da
            geometric = None
            if hydro and np.all(self._src.shift[below] <= -1.0):   # active on the whole chord
                h1, h2 = hydrodynamic_antiderivatives(self.grid, self._src.dx[below],
                                                      self._src.y[below], w)
                vals = vals - np.concatenate([h1, h2], axis=1)
                far = int(np.argmax(js))                        # the last explicit period
                values = np.exp(1j * w.mu * self._src.dx[below[far]]) * np.concatenate(
                    [h1[far], h2[far]])
                geometric = GeometricTail(int(js[far]), values, complex(ratio))
            tail = WaveTail.fit(js, vals, theta, float(da), float(dx_ref))
            tails[key] = _SplitTail(tail, g1.shape[1], geometric)
        return tails

    def _kernel_sums(self, phi, g1, g2, tails):
        """Phase-weighted sums of the blade antiderivatives per (target, kind), with tails:
        {key: (S1, S2)}, each (n_phi, n_nodes) for the phases phi (n_phi,)."""
        phi = np.atleast_1d(np.asarray(phi, dtype=float))
        ph = self._phases(phi)
        out = {}
        for key, sel in self._groups.items():
            c = ph[:, sel]
            s1, s2 = c @ g1[sel], c @ g2[sel]
            if key in tails:
                t1, t2 = tails[key].sum(phi, self.waves.mu)
                s1, s2 = s1 + t1, s2 + t2
            out[key] = (s1, s2)
        return out

    def _matrices(self, phi):
        """System matrices (n_phi, types*Nc, types*Nc) for the phases phi."""
        phi = np.atleast_1d(np.asarray(phi, dtype=float))
        nc = self.edges.size - 1
        a = np.empty((phi.size, self.types * nc, self.types * nc), complex)
        ph = self._phases(phi)
        for key, (g1, g2) in self._kernel_sums(phi, self._g1, self._g2, self._tails).items():
            target, kind = key
            block = a[:, target * nc:(target + 1) * nc, kind * nc:(kind + 1) * nc]
            self._galerkin.apply_many(g2, g1, out=block)       # written in place
            shifted = [i for i in self._groups[key] if i in self._shift_mats]
            pattern = self._galerkin.shifts(key, [self._shift_mats[i] for i in shifted])
            if pattern is not None:
                rows, cols = np.divmod(pattern[0], nc)
                block[:, rows, cols] += ph[:, shifted] @ pattern[1]
        missing = {(t, k) for t in range(self.types) for k in range(self.types)} - set(self._groups)
        for target, kind in missing:                               # no source of that kind
            a[:, target * nc:(target + 1) * nc, kind * nc:(kind + 1) * nc] = 0.0
        return a

    def _matrix(self, phi):
        """System matrix (types*Nc, types*Nc) for one phase."""
        return self._matrices([phi])[0]

    def _solve(self, phi, rhs_cols):
        """Cell averages of D for each phase: (n_phi, types*Nc, n_rhs)."""
        phi = np.atleast_1d(np.asarray(phi, dtype=float))
        out = []
        n = self.types * (self.edges.size - 1)
        batch = max(1, min(_PHASE_BATCH, int(_BATCH_ENTRIES // n ** 2)))   # bounded memory
        for i in range(0, phi.size, batch):
            a = self._matrices(phi[i:i + batch])
            rhs = np.broadcast_to(rhs_cols, (a.shape[0],) + rhs_cols.shape)
            out.append(np.linalg.solve(a, rhs))
        return np.concatenate(out)

    def _loads(self, d, x0=None):
        """(C_L, C_M about x0) from cell averages of D on one blade (last axis = cells)."""
        x0 = self.cascade.x0 if x0 is None else x0
        gx, gw = _GAUSS6
        a, b = self.edges[:-1, None], self.edges[1:, None]
        x = a + 0.5 * (b - a) * (gx + 1.0)
        w = 0.5 * (b - a) * gw * np.exp(-1j * self.waves.mu * x)
        wl = np.sum(w, axis=1)
        wm = np.sum(w * (x0 - x), axis=1)
        # dCp = Cp_lower - Cp_upper = -2 D exp(-i mu x)
        return -2.0 * d @ wl, -2.0 * d @ wm

    def tuned(self, sigma, x0=None, motion=PITCH) -> TunedResult:
        """C_M, C_L of the uniform cascade for interblade phase angles sigma (rad), per rad of
        pitch about x0 or per unit h/c of plunge (motion 'pitch' or 'plunge').

        x0: elastic axis and moment centre override (chords); the kernels do not depend on it."""
        if self.types != 1:
            raise ValueError("tuned() needs spacing_detuning = 0; use pair() for alternate spacing")
        sigma = np.atleast_1d(np.asarray(sigma, dtype=float))
        rhs = self._rhs_for(x0, motion)
        d = self._solve(sigma, rhs[:, None])[:, :, 0]
        cl, cm = self._loads(d, x0)
        return TunedResult(sigma, cm, cl, motion)

    def pair(self, beta, x0=None, motion=PITCH) -> PairResult:
        """2x2 moment/lift matrices per pair phase beta (rad) of one motion ('pitch' per rad,
        'plunge' per unit h/c); works for d = 0 too.

        x0: elastic axis and moment centre override (chords)."""
        beta = np.atleast_1d(np.asarray(beta, dtype=float))
        if self.types == 1:
            return _pair_from_tuned(self, beta, x0, motion)
        nc = self.edges.size - 1
        rhs_m = self._rhs_for(x0, motion)
        rhs = np.zeros((2 * nc, 2), complex)
        rhs[ODD * nc:(ODD + 1) * nc, ODD] = rhs_m
        rhs[EVEN * nc:(EVEN + 1) * nc, EVEN] = rhs_m
        d = self._solve(beta, rhs)                     # (nb, 2nc, 2)
        cm = np.zeros((beta.size, 2, 2), complex)
        cl = np.zeros_like(cm)
        for t in (ODD, EVEN):
            dt = np.swapaxes(d[:, t * nc:(t + 1) * nc, :], 1, 2)   # (nb, set, nc)
            cl[:, t, :], cm[:, t, :] = self._loads(dt, x0)
        return PairResult(beta, cm, cl, motion)

    def motions(self, phases, x0=None) -> MotionResult:
        """Plunge and pitch together: one system matrix and factorisation per phase, solved for
        both motions' right-hand sides (sigma for period 1, pair phase beta for period 2, rad).

        x0: elastic axis and moment centre override (chords)."""
        phases = np.atleast_1d(np.asarray(phases, dtype=float))
        nc, p = self.edges.size - 1, self.types
        rhs = np.zeros((p * nc, len(MOTIONS) * p), complex)     # column = motion * P + set
        for m, motion in enumerate(MOTIONS):
            col = self._rhs_for(x0, motion)
            for t in range(p):
                rhs[t * nc:(t + 1) * nc, m * p + t] = col
        d = self._solve(phases, rhs)                            # (n, P nc, 2P)
        shape = (phases.size, p, p, len(MOTIONS))
        cl, cm = np.zeros(shape, complex), np.zeros(shape, complex)
        for t in range(p):
            dt = np.swapaxes(d[:, t * nc:(t + 1) * nc, :], 1, 2)  # (n, 2P, nc)
            lift, moment = self._loads(dt, x0)                    # (n, 2P): motion-major
            cl[:, t] = lift.reshape(-1, len(MOTIONS), p).transpose(0, 2, 1)
            cm[:, t] = moment.reshape(-1, len(MOTIONS), p).transpose(0, 2, 1)
        return MotionResult(phases, p, cl, cm)

    def finite_stack(self, moving: int, above: int = 12, motion=PITCH) -> dict:
        """Uniform cascade, no periodicity: blade ``moving`` oscillates with unit amplitude (of
        ``motion``, pitch or plunge), every other blade is fixed.  Blades moving-1 ..
        max(moving, 0)+above are solved together (blades further below are not reached; the
        truncation above decays geometrically with ``above``).
        Returns {blade n: C_M on blade n}; C_M on blade 0 is the influence coefficient I_moving."""
        if self.types != 1:
            raise ValueError("finite_stack() is for the uniform cascade")
        blades = list(range(moving - 1, max(moving, 0) + above + 1))
        if len(blades) > self.disc.periods:
            raise ValueError(f"stack of {len(blades)} blades needs periods >= {len(blades)}")
        nc = self.edges.size - 1
        by_offset = {s.pair: i for i, s in enumerate(self.sources)}
        a = np.zeros((len(blades) * nc, len(blades) * nc), complex)
        for ti, t in enumerate(blades):
            for si, n in enumerate(blades):
                i = by_offset.get(n - t)
                if i is None:
                    continue
                c = np.exp(1j * self.waves.mu * self.sources[i].dx)
                block = self._galerkin.apply(c * self._g2[i], c * self._g1[i])
                if i in self._shift_mats:
                    block = block + c * self._shift_mats[i]
                a[ti * nc:(ti + 1) * nc, si * nc:(si + 1) * nc] = block
        rhs = np.zeros(len(blades) * nc, complex)
        j = blades.index(moving)
        rhs[j * nc:(j + 1) * nc] = self._rhs_for(None, motion)
        d = np.linalg.solve(a, rhs).reshape(len(blades), nc)
        _, cm = self._loads(d)
        return dict(zip(blades, cm))

    # ----------------------------------------------------------------- surface pressures
    def surface_pressure(self, phi: float, moving=None, motion=PITCH,
                         incident_tail: bool = False) -> list:
        """Upper/lower Cp on each reference blade for phase phi (rad), per rad of pitch or per
        unit h/c of plunge (motion).

        moving: for alternate spacing, which set moves with unit amplitude ('odd', 'even') or a
        complex pair (a_odd, a_even); default: both sets with unit amplitude.
        incident_tail: add the far-field tail (tail.WaveTail, fitted to the pressure kernels) to
        the incident pressure of the blades below; without it (the default, as before) the
        pressure on each surface is the sum over ``periods`` periods only, whose truncation
        error falls as periods^-1/2 (3.2e-2 of max |Cp_upper| at 80 periods, k = 1, sigma = 0;
        the jump dCp, hence the loads, is not affected)."""
        nc = self.edges.size - 1
        if self.types == 1:
            amp = np.array([1.0])
        elif moving is None:
            amp = np.array([1.0, 1.0])
        elif isinstance(moving, str):
            amp = np.array([moving == "odd", moving == "even"], dtype=complex)
        else:
            amp = np.asarray(moving, dtype=complex)
        one = self._rhs_for(None, motion)
        rhs = np.concatenate([a * one for a in amp])
        d = self._solve(np.array([phi]), rhs[:, None])[0, :, 0]
        ph = self._phases(np.array([phi]))[0]
        pg1, pg2 = self._pressure_antiderivatives()
        shift_p = self._pressure_shifts()
        tails = {}
        if incident_tail and self.disc.tail:
            if self._pressure_tails is None:
                self._pressure_tails = self._fit_tails(pg1, pg2, velocity=False)
            tails = self._pressure_tails
        out = []
        emu = _cell_avg_exp(self.edges, -self.waves.mu)
        for t in range(self.types):
            pinc = np.zeros(nc, complex)
            for kind in range(self.types):
                # every blade of this kind except the target itself (pair 0 of its own kind)
                sel = [i for i in self._groups.get((t, kind), [])
                       if not (kind == t and self.sources[i].pair == 0)]
                if not sel:
                    continue
                c = ph[sel]
                dk = d[kind * nc:(kind + 1) * nc]
                s1, s2 = c @ pg1[sel], c @ pg2[sel]
                if (t, kind) in tails:
                    t1, t2 = tails[(t, kind)].sum(np.array([phi]), self.waves.mu)
                    s1, s2 = s1 + t1[0], s2 + t2[0]
                pinc += self._galerkin.apply(s2, s1) @ dk
                for i in sel:
                    if i in shift_p:
                        pinc += ph[i] * shift_p[i] @ dk
            dt = d[t * nc:(t + 1) * nc]
            # back to physical pressure: multiply by exp(-i mu x) (cell-averaged weight)
            pu = (0.5 * dt + pinc) * emu
            pl = (-0.5 * dt + pinc) * emu
            out.append(SurfacePressure(self.edges.copy(), 2 * pu, 2 * pl, 2 * (pl - pu)))
        return out

    def _pressure_antiderivatives(self):
        if self._pressure is None:
            self._pressure = self._src.unique_call(pressure_antiderivatives, self.grid,
                                                   self._src.y_signed, self.waves)
        return self._pressure

    def _pressure_shifts(self):
        """0.5 sgn(Y) D(x - s) terms of the incident pressure (blades other than the target)."""
        out = {}
        for i, s in enumerate(self.sources):
            if s.y > 0 and abs(s.shift) < 1.0:
                out[i] = 0.5 * np.sign(s.y_signed) * _overlap_matrix(self.edges, s.shift)
        return out


@dataclass(frozen=True)
class _SourceArrays:
    shift: np.ndarray
    dx: np.ndarray
    y: np.ndarray
    y_signed: np.ndarray

    @classmethod
    def of(cls, sources):
        return cls(*(np.array([getattr(s, f) for s in sources], dtype=float)
                     for f in ("shift", "dx", "y", "y_signed")))

    def unique_call(self, fn, grid, y, waves):
        """fn(grid, shift, dx, y, waves) -> (G1, G2) per source, evaluated once per distinct
        (shift, dx, y): with alternate spacing the odd reference blade sees the odd set where
        the even one sees the even set, so half the kernels repeat."""
        key = np.round(np.stack([self.shift, self.dx, y], axis=1), 12)
        _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
        g1, g2 = fn(grid, self.shift[first], self.dx[first], y[first], waves)
        inverse = inverse.ravel()
        return g1[inverse], g2[inverse]


@dataclass
class _SplitTail:
    """A WaveTail fitted on [G1, G2] side by side, and the geometric (hydrodynamic) part if it
    was summed apart; sum() returns G1 and G2 apart."""

    tail: WaveTail
    n: int
    geometric: GeometricTail | None = None

    def sum(self, phi, mu):
        v = self.tail.sum(phi, mu)
        if self.geometric is not None:
            v = v + self.geometric.sum(phi)
        return v[..., :self.n], v[..., self.n:]


class _GalerkinMap:
    """Cell-averaged double integrals int_ci int_cm G(x - xi) / |ci| from the node values of
    (G2, G1): every corner term is G2 at a difference of two cell edges, e_a - e_b, so G2 is
    interpolated (cubic Hermite, G1 as its derivative) once per edge pair and the blocks are
    second differences of that table:
        block[i, m] = (V[i+1, m] - V[i, m] - V[i+1, m+1] + V[i, m+1]) / |c_i|,
        V[a, b] = G2(e_a - e_b)."""

    def __init__(self, grid: UGrid, edges):
        u = grid.nodes
        n = u.size
        x = np.clip(edges[:, None] - edges[None, :], -1.0, 1.0).ravel()
        # the differences repeat (uniform cells): interpolate at the distinct ones only
        x, self.inverse = np.unique(np.round(x, 13), return_inverse=True)
        idx = np.clip(np.searchsorted(u, x, side="right") - 1, 0, n - 2)
        h = u[idx + 1] - u[idx]
        t = (x - u[idx]) / h
        self.ne = edges.size
        self.shape = (edges.size - 1, edges.size - 1)
        self.idx = idx
        self.basis = np.array([2 * t ** 3 - 3 * t ** 2 + 1, (t ** 3 - 2 * t ** 2 + t) * h,
                               -2 * t ** 3 + 3 * t ** 2, (t ** 3 - t ** 2) * h])
        self.width = np.diff(edges)
        self.inv_width = 1.0 / self.width

    def apply_many(self, g2, g1, out=None):
        """Blocks (n, *shape) for stacks g2, g1 of node values (n, n_nodes), into out if given
        (a view of the system matrices: no temporary block)."""
        i, b = self.idx, self.basis
        v = g2[:, i] * b[0] + g1[:, i] * b[1] + g2[:, i + 1] * b[2] + g1[:, i + 1] * b[3]
        v = np.take(v, self.inverse, axis=1).reshape(-1, self.ne, self.ne)
        if out is None:
            out = np.empty((g2.shape[0],) + self.shape, complex)
        np.subtract(v[:, 1:, :-1], v[:, :-1, :-1], out=out)
        out -= v[:, 1:, 1:]
        out += v[:, :-1, 1:]
        out *= self.inv_width[:, None]
        return out

    def apply(self, g2, g1):
        return self.apply_many(g2[None, :], g1[None, :])[0]

    def shifts(self, key, shift_mats):
        """sum_i c_i W_i for the shift (overlap) matrices W_i of one group, as a sparse map of
        the weights c onto the matrices' common non-zero pattern (cached per group key)."""
        cache = self.__dict__.setdefault("_shifts", {})
        if key not in cache:
            if not shift_mats:
                cache[key] = None
            else:
                stack = np.array(shift_mats)
                pattern = np.flatnonzero(np.any(stack != 0.0, axis=0))
                cache[key] = (pattern, stack.reshape(len(shift_mats), -1)[:, pattern])
        return cache[key]


def _merge_close(points, tol=1e-9):
    """Sorted points with those within tol of the previous kept one dropped (jump points that
    coincide up to rounding would otherwise make cells of width 1e-12)."""
    points = np.sort(points)
    if points.size == 0:
        return points
    keep = np.concatenate([[True], np.diff(points) > tol])
    out = points[keep]
    out[-1] = points[-1]          # the trailing edge stays exactly 1
    return out


def _overlap_matrix(edges, shift):
    """W[i, m] = |(cell i - shift) intersect cell m| / |cell i|."""
    p, q = edges[:-1, None] - shift, edges[1:, None] - shift
    c, d = edges[None, :-1], edges[None, 1:]
    ov = np.clip(np.minimum(q, d) - np.maximum(p, c), 0.0, None)
    return ov / (q - p)


def _cell_avg_exp(edges, a):
    """Cell averages of exp(i a x)."""
    p, q = edges[:-1], edges[1:]
    if a == 0.0:
        return np.ones(p.size, complex)
    return (np.exp(1j * a * q) - np.exp(1j * a * p)) / (1j * a * (q - p))


def _pair_from_tuned(solver: CascadeSolver, beta, x0=None, motion=PITCH):
    """For d = 0: the 2x2 matrices from C_M at sigma and sigma + pi, 2 sigma = beta."""
    sig = 0.5 * beta
    r0, r1 = solver.tuned(sig, x0, motion), solver.tuned(sig + np.pi, x0, motion)
    # eigenvectors: (a_odd, a_even) = (exp(i sigma), 1) with C_M(sigma), (-exp(i sigma), 1) with C_M(sigma+pi)
    cm = np.zeros((beta.size, 2, 2), complex)
    cl = np.zeros_like(cm)
    e = np.exp(1j * sig)
    for out, a, b in ((cm, r0.cm, r1.cm), (cl, r0.cl, r1.cl)):
        out[:, ODD, ODD] = out[:, EVEN, EVEN] = 0.5 * (a + b)
        out[:, ODD, EVEN] = 0.5 * e * (a - b)
        out[:, EVEN, ODD] = 0.5 * (a - b) / e
    return PairResult(beta, cm, cl, motion)
