"""First-order state-space model of the aeroelastic rotor in nondimensional time tau = U t / c.

Per blade j (paper eq. 6 divided by pi rho b^4 (U/c)^2, b = c/2, ' = d/dtau):

    I_j (alpha_j'' + 2 g_j kappa_j alpha_j' + kappa_j^2 alpha_j) = (8/pi) (M_aero_j + u_j)

with I_j = mu_j r_j^2, 8/pi = (1/2 rho U^2 c^2) / (pi rho b^4 (U/c)^2) (stability.AERO_FACTOR),
kappa_j = freq_ratio_j k_ref (omega_j c / U), M_aero = A(s) alpha (C_M on 1/2 rho U^2 c^2) from
the per-group rational fit of timedomain.rfa, and u an external moment in the same units.  The
paper's structural damping (stiffness times 1 + 2 i g) is the equivalent viscous 2 g kappa alpha'
(equal at the blade's own frequency).

Aerodynamic states.  For each representative group q (rfa), a_q = (P/N) E_q^H alpha and
w_qj' = p_qj w_qj + a_q (P complex states per pole), G_q a_q = D_q a_q + L_q a_q' + sum_j R_qj w_qj;
the moment is M = sum_q c_q Re(E_q G_q a_q), c_q = 2 for a group with a distinct mirror (it
stands for both), 1 for a self-mirrored one.  The complex w are kept as real and imaginary parts,
so the model is real: x = [alpha (N), alpha' (N), Re w, Im w (per group)].  Outputs
y = C x: angle (rad), rate dalpha/dtau (rad per unit tau) and aerodynamic moment C_M; no
feedthrough.  An eigenvalue s (1/tau) gives eq. (8) as p = s / k_ref = d + i nu.

Blocks.  When the structure repeats every P blades too, the real cell-phase basis U (orthonormal:
E_q / sqrt(M) for self-mirrored q, sqrt 2 Re and Im of it otherwise) makes the model block
diagonal, one block per representative group: ``blocks`` returns them for the block stepper.

Bending and torsion (rotor.BendingTorsionStructure; q = (h_0 .. h_(N-1), alpha_0 ..
alpha_(N-1)), h on the chord): per blade the typical section (rotor.py),

    M_s q'' + diag(m 2 g kappa) q' + diag(m kappa^2) q = (8/pi) ([C_L; C_M]_aero + u),

m = (4 mu, mu r_alpha^2), kappa = f k_ref of each uncoupled frequency, u external lift and moment
on the same normalisations; the groups are 2P x 2P (rfa) with E_q[d N + P m + p, (d, p)] =
exp(i m beta_q), and the state is x = [q (2N), q' (2N), Re w, Im w]; outputs positions (h/c,
rad), rates and loads [C_L; C_M] (6N).  The cell-phase basis is that of the blades for each motion.
"""
from dataclasses import dataclass

import numpy as np

from ..checks import positive
from ..errors import BadNumbers
from ..identify import label_modes
from ..record import ModeEstimate
from ..rotor import RotorStructure, Structure
from ..stability import AERO_FACTOR, group_slots, p_k_iterate, pk_roots, structure_terms
from .rfa import RotorFit

BLOCK_CHECK = 1e-9      # largest off-block coupling (relative) accepted for the block form
NEWTON_STEPS = 50       # Newton iterations for a structural root (structural_roots)
SEED_MATCH = 1e-7       # a seed is the eigenvalue within this (relative) of it


@dataclass(frozen=True)
class Modes:
    """Structural modes of a model, sorted by label: eigenvalues s (1/tau), d + i nu = s/k_ref,
    angle parts of the eigenvectors (columns, unit norm) and travelling-wave labels."""

    s: np.ndarray
    shapes: np.ndarray
    labels: list
    k_ref: float
    selection: str = "roots"      # "roots" (StateSpaceModel.seeds) or "residue" (the fallback)

    @property
    def p(self) -> np.ndarray:
        return self.s / self.k_ref

    def estimates(self) -> list:
        return [ModeEstimate(lab, float(p.real), float(p.imag))
                for lab, p in zip(self.labels, self.p)]


@dataclass(frozen=True)
class Block:
    """One block of the model in the cell-phase basis: states `states` of the transformed model
    (x~ = S^T x), its coordinates `coords` among U's columns; a, b (inputs: U^T u at coords),
    c (outputs: angle, rate, moment at coords, 3 len(coords) rows)."""

    coords: np.ndarray
    states: np.ndarray
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray


@dataclass(frozen=True)
class StateSpaceModel:
    """x' = a x + b u, y = c x + d u (tau units); u: external moments C_M, (N,).

    basis: the real cell-phase basis U (N, N) when the model is block diagonal in it (structure
    and aerodynamics repeat every `period` blades), else None; group_of: the group index (0..M//2)
    of each column of U."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray
    n_blades: int
    k_ref: float
    period: int
    basis: np.ndarray | None = None
    group_states: tuple = ()      # per group: indices of its aerodynamic states in x
    group_of: np.ndarray | None = None
    seeds: np.ndarray | None = None   # the structural roots s of the model (structural_roots)
    dofs: int = 1                 # 2: bending and torsion (positions (h, alpha), 2N)

    @property
    def n_states(self) -> int:
        return self.a.shape[0]

    @property
    def n_dofs(self) -> int:
        """Positions in x (and inputs): N, or 2N for bending and torsion."""
        return self.dofs * self.n_blades

    def _once(self, name, build):
        """build() the first time, the same object after (the model is immutable)."""
        if name not in self.__dict__:
            self.__dict__[name] = build()
        return self.__dict__[name]

    def blocks(self) -> list:
        """The model as independent Blocks (requires basis); computed once."""
        return self._once("_blocks", self._blocks)

    def _blocks(self) -> list:
        if self.basis is None:
            raise ValueError("the structure does not repeat with the aerodynamics: no block form")
        n = self.n_dofs
        u = self.basis
        dim = self.n_states
        s = np.eye(dim)
        s[:n, :n] = u
        s[n:2 * n, n:2 * n] = u
        at = s.T @ self.a @ s
        bt = s.T @ self.b @ u
        ct = np.kron(np.eye(3), u.T) @ self.c @ s
        out, used = [], np.zeros(dim, bool)
        for g, aero in enumerate(self.group_states):
            coords = np.flatnonzero(self.group_of == g)
            states = np.concatenate([coords, n + coords, aero]).astype(int)
            used[states] = True
            rows = np.concatenate([coords, n + coords, 2 * n + coords])
            out.append(Block(coords, states, at[np.ix_(states, states)],
                             bt[np.ix_(states, coords)], ct[np.ix_(rows, states)]))
        mask = np.zeros((dim, dim), bool)
        for blk in out:
            mask[np.ix_(blk.states, blk.states)] = True
        leak = np.abs(np.where(mask, 0.0, at)).max()
        if not used.all() or leak > BLOCK_CHECK * max(np.abs(at).max(), 1.0):
            raise BadNumbers(f"model is not block diagonal in the cell-phase basis ({leak:.2e})")
        return out

    def modes(self) -> "Modes":
        """The N structural modes (Im s >= 0): the eigenvalues at the `seeds` (the model's own
        roots continued from its p-k roots, structural_roots) when every seed is one, else per
        block (or for the whole model) the eigenvalues with the largest residue from moment
        input to blade angle, as many as the block has angle coordinates; labelled as
        identify.ModalBasis.travelling_waves(N, period) labels them.  Computed once."""
        return self._once("_modes", self._modes)

    def _modes(self) -> "Modes":
        n = self.n_dofs
        if self.basis is not None:
            parts = [(blk.a, blk.b, blk.c[:blk.coords.size], self.basis[:, blk.coords])
                     for blk in self.blocks()]
        else:
            parts = [(self.a, self.b, self.c[:n], np.eye(n))]
        found, selection = _seeded(parts, self.seeds), "roots"
        if found is None:
            selection = "residue"
            found = [_structural(a, b, c, c.shape[0]) for a, b, c, _ in parts]
            found = (np.concatenate([f[0] for f in found]),
                     np.concatenate([u @ f[1] for (*_, u), f in zip(parts, found)], axis=1))
        s, shapes = found
        shapes = shapes / np.linalg.norm(shapes, axis=0)
        labels, order = label_modes(shapes, s.imag, self.period, self.dofs)
        return Modes(s[order], shapes[:, order], [labels[i] for i in order], self.k_ref,
                     selection)

    def eigenvalues(self) -> np.ndarray:
        """Every eigenvalue s (1/tau) of the model."""
        if self.basis is not None:
            return np.concatenate([np.linalg.eigvals(blk.a) for blk in self.blocks()])
        return np.linalg.eigvals(self.a)


def unstable_groups(model: StateSpaceModel) -> set:
    """Indices (into the fit's groups) of the groups owning an eigenvalue with Re s > 0 that is
    not a structural mode: an instability of the fit, not of the rotor.  Per block when the
    model has blocks, else by where the eigenvector's aerodynamic states are largest."""
    def spurious(ev):
        return _spurious(model, ev)

    if model.basis is not None:
        return {g for g, blk in enumerate(model.blocks())
                if spurious(np.linalg.eigvals(blk.a)).any()}
    ev, v = np.linalg.eig(model.a)
    return {int(np.argmax([np.linalg.norm(v[idx, i]) for idx in model.group_states]))
            for i in np.flatnonzero(spurious(ev))}


def spurious_growth(model: StateSpaceModel) -> complex | None:
    """The fastest-growing eigenvalue that is no structural mode, as p = s / k_ref (d + i nu),
    or None: what the fit left unstable after its refits (plan.MAX_REFITS)."""
    ev = model.eigenvalues()
    ev = ev[_spurious(model, ev)]
    return None if ev.size == 0 else complex(ev[np.argmax(ev.real)] / model.k_ref)


def _spurious(model: StateSpaceModel, ev) -> np.ndarray:
    """Mask of eigenvalues ev with Re s > 0, Im s >= 0 that are no structural mode (to 1e-9
    relative): what unstable_groups and spurious_growth look for."""
    structural = model.modes().s
    tol = 1e-9 * np.abs(structural).max()
    return (ev.real > 0) & (ev.imag >= 0) & (
        np.abs(ev[:, None] - structural[None, :]).min(axis=1) > tol)


def _seeded(parts, seeds):
    """(s, angle shapes) of the eigenvalues nearest the seeds, one each, if every seed is an
    eigenvalue (to SEED_MATCH relative) and no eigenvalue is taken twice; else None."""
    if seeds is None:
        return None
    values, shapes = [], []
    for a, _, c, u in parts:
        ev, v = np.linalg.eig(a)
        keep = ev.imag >= 0
        values.append(ev[keep])
        shapes.append(u @ (c @ v[:, keep]))
    values, shapes = np.concatenate(values), np.concatenate(shapes, axis=1)
    pick = np.array([np.argmin(np.abs(values - x)) for x in seeds])
    close = np.abs(values[pick] - seeds) <= SEED_MATCH * np.abs(seeds)
    if not close.all() or np.unique(pick).size != pick.size:
        return None
    return values[pick], shapes[:, pick]


def structural_roots(structure: Structure, fit: RotorFit, k_ref: float, memo: dict | None = None):
    """Roots s (1/tau) of the model's own characteristic matrix
    Z(s) = I (s^2 + 2 g kappa s + kappa^2) - (8/pi) A_fit(s), one per p-k root of the same
    fitted aerodynamics on the real axis: from it, Newton on the eigenvalue mu(s) of Z(s) that
    carries the mode (followed by its shape; mu' = u^H Z' v for the left and right eigenvectors,
    u^H v = 1), which leaves the other modes' roots out of the step.  The exact reference
    (continuation.py) defines a structural mode the same way.  A mode next to a resolved branch
    cut shares its residue with a root of the cut, so the residue alone can pick the wrong one.
    Where p-k does not converge, the roots with A at k_ref start Newton.  When the structure
    repeats with the fit's period, Z is block diagonal in the cell phases and each group's
    (P x P, 2P x 2P for bending and torsion) block is solved on its own: the same roots, at a
    cost linear in the blade count.  None if a Newton iteration does not converge.
    memo: {cell phase q: (its group's GroupFit, roots)} kept across calls on one structure and
    k_ref (plan.plan_model's refits): a group whose fit is the same object is not solved again."""
    if not structure.repeats(fit.period):
        return _block_roots(structure, np.arange(structure.n_dofs), fit, k_ref)
    slots = group_slots(structure.n_blades, fit.period, structure.dofs)
    m, memo = fit.n_cells, {} if memo is None else memo
    roots = []
    for q in range(m):
        group = fit.groups[q if q <= m // 2 else m - q]      # its representative (rfa.group)
        if q in memo and memo[q][0] is group:
            found = memo[q][1]
        else:
            found = _block_roots(structure, slots, lambda x, q=q: fit.group(q, x), k_ref)
            if found is None:
                return None
            memo[q] = (group, found)
        roots.append(found)
    return np.concatenate(roots)


class _OnAxis:
    """A fitted matrix function on the imaginary axis, k -> G(i k), for an array of k at once
    (stability's ``batched`` aerodynamics)."""

    batched = True

    def __init__(self, g):
        self.g = g

    def __call__(self, k):
        return self.g(1j * np.asarray(k, dtype=float))


def _block_roots(structure: Structure, dofs, aero, k_ref: float):
    """structural_roots on the degrees of freedom `dofs` (all, or a group's slots) with their
    fitted load matrix aero(s) (..., n, n): the n roots, or None."""
    inertia, stiffness = structure_terms(structure)
    if inertia.ndim == 1:
        inertia = inertia[dofs]
    else:
        inertia = inertia[np.ix_(dofs, dofs)]
    stiffness = stiffness[dofs]
    if structure.dofs == 1:
        kappa = structure.freq_ratio[dofs] * k_ref
        mass, m, damp = np.diag(inertia), inertia, 2 * structure.damping[dofs] * kappa
    else:           # M_s s^2 + diag(m (2 g kappa s + kappa^2)) - (8/pi) A_fit(s)
        kappa = structure.dof_freq[dofs] * k_ref
        mass, m, damp = inertia, structure.dof_mass[dofs], 2 * structure.dof_damping[dofs] * kappa

    def z(x):
        return mass * (x * x) + np.diag(m * (damp * x + kappa ** 2)) - AERO_FACTOR * aero(x)

    axis = _OnAxis(aero)
    try:
        p, shapes, _ = p_k_iterate(inertia, stiffness, axis, k_ref, tol=1e-10)
    except RuntimeError:    # p-k cycles next to a cusp (case 1, k_ref = 0.85): the roots with
        p, shapes = pk_roots(inertia, stiffness, axis, k_ref, np.ones(1))   # A at k_ref instead
        p, shapes = p[0], shapes[0]
    roots = []
    for x, shape in zip(k_ref * p, shapes.T):
        for _ in range(NEWTON_STEPS):
            mu, right = np.linalg.eig(z(x))
            left = np.linalg.inv(right)                  # rows: left eigenvectors, u^H v = 1
            mac = np.abs(shape.conj() @ right) / np.linalg.norm(right, axis=0)
            j = int(np.argmax(mac))
            h = 1e-6 * abs(x)
            slope = left[j] @ ((z(x + h) - z(x - h)) / (2 * h)) @ right[:, j]
            step = -mu[j] / slope
            x, shape = x + step, right[:, j]
            if abs(step) <= 1e-13 * abs(x):
                break
        else:
            return None
        roots.append(x)
    return np.array(roots)


def _structural(a, b, c_angle, count):
    """`count` eigenvalues with Im s >= 0 of largest |residue| ||C v|| ||w^H B|| / |w^H v|, and
    their angle shapes C v."""
    s, v = np.linalg.eig(a)
    w = np.linalg.inv(v)                         # rows: left eigenvectors, w v = I
    residue = np.linalg.norm(c_angle @ v, axis=0) * np.linalg.norm(w @ b, axis=1)
    candidates = np.flatnonzero(s.imag >= -1e-12 * np.abs(s).max())
    pick = candidates[np.argsort(residue[candidates])[::-1][:count]]
    return s[pick], c_angle @ v[:, pick]


def cell_basis(n_blades: int, period: int, dofs: int = 1):
    """Real orthonormal cell-phase basis U (N, N) and the representative group of each column.

    Columns for group q (beta_q = 2 pi q / M): the P columns E_q[:, p] / sqrt(M) if q is its own
    mirror, else sqrt(2/M) Re E_q[:, p] and sqrt(2/M) Im E_q[:, p].  dofs 2: the blades' basis
    for each motion, (2N, 2N) block diagonal (motion-major)."""
    if dofs != 1:
        u, group = cell_basis(n_blades, period)
        return np.kron(np.eye(dofs), u), np.tile(group, dofs)
    m = n_blades // period
    cells = np.arange(n_blades) // period
    slot = np.arange(n_blades) % period
    cols, group = [], []
    for q in range(m // 2 + 1):
        phase = np.exp(2j * np.pi * q * cells / m)
        mirror = (m - q) % m == q
        for p in range(period):
            e = np.where(slot == p, phase, 0.0)
            if mirror:
                cols.append(e.real / np.sqrt(m))
                group.append(q)
            else:
                cols += [np.sqrt(2.0 / m) * e.real, np.sqrt(2.0 / m) * e.imag]
                group += [q, q]
    return np.array(cols).T, np.array(group)


def build_state_space(structure: Structure, fit: RotorFit, k_ref: float,
                      memo: dict | None = None) -> StateSpaceModel:
    """Assemble the real model for a structure, a RotorFit with the same blade count (and
    degrees of freedom per blade), k_ref > 0; memo: structural_roots' (refits of one plan)."""
    if fit.n_blades != structure.n_blades:
        raise ValueError(f"aerodynamic fit has {fit.n_blades} blades, structure has "
                         f"{structure.n_blades}")
    if fit.dofs != structure.dofs:
        raise ValueError(f"aerodynamic fit has {fit.dofs} degree(s) of freedom per blade, the "
                         f"structure {structure.dofs}")
    k_ref = positive("k_ref", k_ref)
    dofs, nb = structure.dofs, structure.n_blades
    n = structure.n_dofs
    period, m = fit.period, fit.n_cells
    inertia = structure.inertia
    kappa = structure.freq_ratio * k_ref
    blade = np.arange(n) % nb
    cells = blade // period
    slot = (np.arange(n) // nb) * period + blade % period
    width = dofs * period
    aero_const = np.zeros((n, n))
    aero_rate = np.zeros((n, n))
    dyn, inp, out = [], [], []                  # per group: (A_w, B_w from alpha, C_w to moment)
    for gf in fit.groups:
        q, f = gf.q, gf.fit
        e = np.where(slot[:, None] == np.arange(width)[None, :],
                     np.exp(2j * np.pi * q * cells / m)[:, None], 0.0)      # E_q (N, P)
        t = (period / nb) * e.conj().T                                     # a_q = T alpha
        c_q = 1.0 if gf.self_conjugate else 2.0
        aero_const += c_q * (e @ f.const @ t).real
        aero_rate += c_q * (e @ f.linear @ t).real
        lam = np.repeat(f.poles, width)                                    # (n_w,)
        b_w = np.tile(t, (f.n_poles, 1))                                   # (n_w, N)
        c_w = c_q * e @ np.concatenate(list(f.residues), axis=1)           # (N, n_w)
        a_w = np.block([[np.diag(lam.real), -np.diag(lam.imag)],
                        [np.diag(lam.imag), np.diag(lam.real)]])
        dyn.append(a_w)
        inp.append(np.concatenate([b_w.real, b_w.imag]))
        out.append(np.concatenate([c_w.real, -c_w.imag], axis=1))
    n_aero = sum(x.shape[0] for x in dyn)
    dim = 2 * n + n_aero
    inv = AERO_FACTOR / inertia
    a = np.zeros((dim, dim))
    a[:n, n:2 * n] = np.eye(n)
    moment = np.zeros((n, dim))
    moment[:, :n] = aero_const
    moment[:, n:2 * n] = aero_rate
    groups, at = [], 2 * n
    for a_w, b_w, c_w in zip(dyn, inp, out):
        sl = slice(at, at + a_w.shape[0])
        a[sl, sl] = a_w
        a[sl, :n] = b_w
        moment[:, sl] = c_w
        groups.append(np.arange(sl.start, sl.stop))
        at = sl.stop
    b = np.zeros((dim, n))
    if dofs == 1:
        a[n:2 * n] = inv[:, None] * moment
        a[n:2 * n, :n] -= np.diag(kappa ** 2)
        a[n:2 * n, n:2 * n] -= np.diag(2 * structure.damping * kappa)
        b[n:2 * n] = np.diag(inv)
    else:               # q'' = M_s^-1 ((8/pi)(loads + u) - diag(m kappa^2) q - diag(2 g m kappa) q')
        m_inv = np.linalg.inv(structure.mass_matrix())
        um = structure.dof_mass
        kap = structure.dof_freq * k_ref
        a[n:2 * n] = AERO_FACTOR * (m_inv @ moment)
        a[n:2 * n, :n] -= m_inv * (um * kap ** 2)[None, :]
        a[n:2 * n, n:2 * n] -= m_inv * (2 * structure.dof_damping * um * kap)[None, :]
        b[n:2 * n] = AERO_FACTOR * m_inv
    c = np.concatenate([np.eye(2 * n, dim), moment])
    d = np.zeros((3 * n, n))
    basis, group_of = (cell_basis(nb, period, dofs) if structure.repeats(period)
                       else (None, None))
    return StateSpaceModel(a, b, c, d, nb, k_ref, period, basis, tuple(groups), group_of,
                           structural_roots(structure, fit, k_ref, memo), dofs)
