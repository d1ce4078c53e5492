"""Exact discretisation (zero-order hold on the inputs) and a block stepper.

x_{k+1} = Phi x_k + Gamma u_k,  y_{k+1} = C x_{k+1} + D u_k  (outputs at the end of each step,
with the step's input), Phi = expm(a dt), Gamma = int_0^dt expm(a t) dt b.  The free response is
exact at the samples for any dt; only the hold of the inputs depends on dt.  dt is still limited
(MAX_OMEGA_DT) so that records resolve the oscillations and held inputs follow them.

The stepper advances L steps at a time: the block-start states follow one short
recursion x_{b+1} = Phi^L x_b + R U_b, and every output of every block is then
Y_b = O x_b + T U_b (O = [C Phi; ...; C Phi^L], T the block-Toeplitz matrix of the Markov
parameters), two matrix products over all blocks: numpy work, no per-step Python.

``BlockStepper`` does the same for a model that is block diagonal in the cell-phase basis
(statespace.Block): the blocks, padded to one size, are stepped together by batched products
(cost per step ~ sum of block sizes times their outputs instead of the full state times 3N);
inputs and outputs are mapped between blades and cell coordinates by the orthonormal basis.
"""
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from ..checks import positive
from .statespace import StateSpaceModel

MAX_OMEGA_DT = 0.5    # rad per step for the highest modal frequency: >= 12.6 samples per period
BLOCK = 32            # steps per block


def check_time_step(dt_tau: float, omega_max: float, what: str = "highest mode") -> None:
    """ValueError unless dt_tau > 0 and omega_max dt_tau <= MAX_OMEGA_DT (omega in rad/tau)."""
    positive("dt_tau", dt_tau)
    if omega_max * dt_tau > MAX_OMEGA_DT:
        raise ValueError(
            f"dt_tau = {dt_tau:g} is too coarse for the {what}: omega dt = {omega_max * dt_tau:.3g}"
            f" rad (omega = {omega_max:.4g} per unit tau) exceeds {MAX_OMEGA_DT} "
            f"({2 * np.pi / MAX_OMEGA_DT:.3g} samples per period); use dt_tau <= "
            f"{MAX_OMEGA_DT / omega_max:.4g}")


@dataclass(frozen=True)
class Stepper:
    """Discrete model of a StateSpaceModel at step dt (tau) with precomputed block matrices."""

    phi: np.ndarray
    gamma: np.ndarray
    c: np.ndarray
    d: np.ndarray
    dt: float
    phi_block: np.ndarray   # (n, n): Phi^L
    observe: np.ndarray     # (L, p, n): C Phi^(i+1)
    toeplitz: np.ndarray    # (L p, L m): y_i from u_j, j <= i
    reach: np.ndarray       # (n, L m): [Phi^(L-1) Gamma, ..., Gamma]

    @classmethod
    def from_model(cls, model: StateSpaceModel, dt_tau: float, block: int = BLOCK) -> "Stepper":
        check_time_step(dt_tau, _omega_max(model.modes().s))
        return cls.from_matrices(model.a, model.b, model.c, model.d, dt_tau, block)

    @classmethod
    def from_matrices(cls, a, b, c, d, dt_tau: float, block: int = BLOCK) -> "Stepper":
        """The block matrices by products with the p outputs and m inputs only (C Phi^k,
        Phi^k Gamma: (p + m) n^2 per power) and Phi^L by squaring, not the L powers of Phi
        (L n^3: 60 ms of a 304-state model's set-up, measured)."""
        n, m = b.shape
        aug = np.zeros((n + m, n + m), dtype=np.result_type(a, b))
        aug[:n, :n], aug[:n, n:] = a, b
        e = expm(aug * dt_tau)
        phi, gamma = e[:n, :n], e[:n, n:]
        p = c.shape[0]
        observe = np.empty((block, p, n))          # C Phi^(i+1)
        observe[0] = c @ phi
        drives = np.empty((block, n, m))           # Phi^i Gamma
        drives[0] = gamma
        for i in range(1, block):
            observe[i] = observe[i - 1] @ phi
            drives[i] = phi @ drives[i - 1]
        # Markov parameters H_0 = C Gamma + D, H_k = C Phi^k Gamma, k < L
        markov = np.concatenate([(c @ gamma + d)[None], observe[:block - 1] @ gamma])
        toeplitz = np.zeros((block, p, block, m), dtype=markov.dtype)
        for i in range(block):
            toeplitz[i, :, :i + 1] = markov[i::-1].transpose(1, 0, 2)
        reach = drives[::-1].transpose(1, 0, 2).reshape(n, block * m)
        return cls(phi, gamma, c, d, float(dt_tau), np.linalg.matrix_power(phi, block),
                   observe, toeplitz.reshape(block * p, block * m), reach)

    @property
    def block(self) -> int:
        return self.observe.shape[0]

    def run(self, x0: np.ndarray, u: np.ndarray | None, n_steps: int):
        """Advance n_steps from state x0 with inputs u (n_steps, m) or None (free response).

        Returns (outputs (n_steps, p), final state (n,)).
        """
        if n_steps < self.block:                 # short calls (live use): only what is asked
            return self._short(x0, u, n_steps)
        n, p, m, big = self.phi.shape[0], self.c.shape[0], self.gamma.shape[1], self.block
        n_blocks = -(-n_steps // big)
        pad = n_blocks * big - n_steps
        if u is not None:
            ub = np.concatenate([u, np.zeros((pad, m))]).reshape(n_blocks, big * m)
            drive = ub @ self.reach.T
        starts = np.empty((n_blocks + 1, n))
        starts[0] = x0
        phi_block = self.phi_block
        for b in range(n_blocks):
            starts[b + 1] = phi_block @ starts[b]
            if u is not None:
                starts[b + 1] += drive[b]
        y = starts[:-1] @ self.observe.reshape(big * p, n).T
        if u is not None:
            y += ub @ self.toeplitz.T
        y = y.reshape(n_blocks * big, p)[:n_steps]
        # the padded tail of the last block received zero input: back up to the true end
        tail = big - pad
        x_end = self.advance(starts[-2], tail)
        if u is not None:
            x_end += self.reach[:, (big - tail) * m:] @ ub[-1, :tail * m]
        return y, x_end

    def advance(self, x, n_steps: int):
        """Phi^n_steps x (free), n_steps <= L: as many products as the outputs cost."""
        for _ in range(n_steps):
            x = self.phi @ x
        return x

    def _short(self, x0, u, n_steps):
        """Stepper.run for n_steps < block: y_i = C Phi^(i+1) x0 + sum_(j<=i) H_(i-j) u_j."""
        p, m = self.c.shape[0], self.gamma.shape[1]
        y = (self.observe[:n_steps] @ x0).reshape(n_steps, p)
        x_end = self.advance(x0, n_steps)
        if u is not None:
            t = self.toeplitz.reshape(self.block, p, self.block, m)[:n_steps, :, :n_steps]
            y += np.einsum("ipjm,jm->ip", t, u)
            x_end += self.reach[:, (self.block - n_steps) * m:] @ u.reshape(-1)
        return y, x_end


def _omega_max(s) -> float:
    """Highest structural frequency (rad per unit tau) of modal eigenvalues s."""
    return float(np.abs(np.asarray(s).imag).max())


@dataclass(frozen=True)
class BlockStepper:
    """Exact discretisation of a block-diagonal model (StateSpaceModel.blocks()), blocks padded
    to n states and stepped together.  State: (G, n) per block; outputs in blade coordinates."""

    basis: np.ndarray         # U (N, N)
    coords: np.ndarray        # (G, c) column indices of U per block (padded with 0, masked)
    mask: np.ndarray          # (G, c) valid coordinates
    b: np.ndarray             # (G, n, c) continuous input matrices (kicks)
    c: np.ndarray             # (G, 3c, n) outputs: angle, rate, moment per coordinate
    phi: np.ndarray           # (G, n, n) Phi
    phi_block: np.ndarray     # (G, n, n) Phi^L
    observe: np.ndarray       # (G, L 3c, n)
    toeplitz: np.ndarray      # (G, L 3c, L c)
    reach: np.ndarray         # (G, n, L c)
    states: tuple             # per block: indices of its states in the full model's x~
    dt: float

    @classmethod
    def from_model(cls, model: StateSpaceModel, dt_tau: float, block: int = BLOCK) -> "BlockStepper":
        check_time_step(dt_tau, _omega_max(model.modes().s))
        blocks = model.blocks()
        g = len(blocks)
        n = max(blk.a.shape[0] for blk in blocks)
        c = max(blk.coords.size for blk in blocks)
        coords, mask = np.zeros((g, c), int), np.zeros((g, c), bool)
        b = np.zeros((g, n, c))
        out = np.zeros((g, 3 * c, n))
        arrays = {k: [] for k in ("phi", "phi_block", "observe", "toeplitz", "reach")}
        for i, blk in enumerate(blocks):
            nb, cb = blk.a.shape[0], blk.coords.size
            coords[i, :cb], mask[i, :cb] = blk.coords, True
            a = np.zeros((n, n))
            a[:nb, :nb] = blk.a
            b[i, :nb, :cb] = blk.b
            for j in range(3):
                out[i, j * c:j * c + cb, :nb] = blk.c[j * cb:(j + 1) * cb]
            s = Stepper.from_matrices(a, b[i], out[i], np.zeros((3 * c, c)), dt_tau, block)
            arrays["phi"].append(s.phi)
            arrays["phi_block"].append(s.phi_block)
            arrays["observe"].append(s.observe.reshape(block * 3 * c, n))
            arrays["toeplitz"].append(s.toeplitz)
            arrays["reach"].append(s.reach)
        return cls(model.basis, coords, mask, b, out, dt=float(dt_tau),
                   states=tuple(blk.states for blk in blocks),
                   **{k: np.array(v) for k, v in arrays.items()})

    @property
    def block(self) -> int:
        return self.observe.shape[1] // self.c.shape[1]

    @property
    def cell_map(self) -> np.ndarray:
        """(G c, N): padded cell coordinates from blade values, W^T maps back (zero rows pad)."""
        return (self.basis[:, self.coords] * self.mask).reshape(self.basis.shape[0], -1).T

    def to_cells(self, blade_values: np.ndarray) -> np.ndarray:
        """(..., N) blade values -> (..., G, c) cell coordinates (0 where padded)."""
        return (blade_values @ self._w.T).reshape(blade_values.shape[:-1] + self.coords.shape)

    def to_blades(self, cell_values: np.ndarray) -> np.ndarray:
        """(..., G, c) -> (..., N)."""
        flat = cell_values.reshape(cell_values.shape[:-2] + (-1,))
        return flat @ self._w

    @property
    def _w(self) -> np.ndarray:
        w = self.__dict__.get("_w_cache")
        if w is None:
            w = self.cell_map
            object.__setattr__(self, "_w_cache", w)
        return w

    def initial_state(self, angle, rate) -> np.ndarray:
        """(G, n) state with blade angles and rates, aerodynamic states at rest."""
        x = np.zeros(self.phi_block.shape[:2])
        c = self.coords.shape[1]
        x[:, :c] = self.to_cells(np.asarray(angle, float))
        x[:, c:2 * c] = self.to_cells(np.asarray(rate, float))
        return self._pack(x)

    def _pack(self, x):
        """Place angle/rate coordinates at the blocks' own state positions (first 2 cb)."""
        out = np.zeros_like(x)
        c = self.coords.shape[1]
        for i, cb in enumerate(self.mask.sum(axis=1)):
            out[i, :cb] = x[i, :cb]
            out[i, cb:2 * cb] = x[i, c:c + cb]
        return out

    def impulse(self, blade_moment) -> np.ndarray:
        """State jump (G, n) of a moment impulse int u dtau (N,)."""
        return np.einsum("gnc,gc->gn", self.b, self.to_cells(np.asarray(blade_moment, float)))

    def output(self, x) -> np.ndarray:
        """Angle, rate and aerodynamic moment (3N,) of state x (G, n)."""
        y = np.einsum("gpn,gn->gp", self.c, x)
        c = self.coords.shape[1]
        return np.concatenate([self.to_blades(y[:, j * c:(j + 1) * c]) for j in range(3)])

    def run(self, x0: np.ndarray, u: np.ndarray | None, n_steps: int):
        """Advance n_steps from x0 (G, n) with blade moments u (n_steps, N) or None.

        Returns (outputs (n_steps, 3N) in blade coordinates, final state (G, n))."""
        g, n = self.phi_block.shape[:2]
        c, big = self.coords.shape[1], self.block
        n_blocks = -(-n_steps // big)
        pad = n_blocks * big - n_steps
        if u is not None:
            v = self.to_cells(np.concatenate([u, np.zeros((pad, u.shape[1]))]))   # (T, G, c)
            ub = v.reshape(n_blocks, big, g, c).transpose(2, 0, 1, 3).reshape(g, n_blocks, big * c)
            drive = ub @ self.reach.transpose(0, 2, 1)                            # (G, B, n)
        starts = np.empty((n_blocks + 1, g, n))
        starts[0] = x0
        phi = self.phi_block
        for i in range(n_blocks):
            starts[i + 1] = (phi @ starts[i][:, :, None])[:, :, 0]
            if u is not None:
                starts[i + 1] += drive[:, i]
        st = starts[:-1].transpose(1, 0, 2)                                         # (G, B, n)
        y = st @ self.observe.transpose(0, 2, 1)                                    # (G, B, L 3c)
        if u is not None:
            y += ub @ self.toeplitz.transpose(0, 2, 1)
        y = y.reshape(g, n_blocks * big, 3, c)[:, :n_steps].transpose(1, 2, 0, 3)  # (T, 3, G, c)
        blades = self.to_blades(y)                                                  # (T, 3, N)
        tail = big - pad
        x_end = starts[-2]
        for _ in range(tail):
            x_end = np.einsum("gij,gj->gi", self.phi, x_end)
        if u is not None:
            x_end += np.einsum("gij,gj->gi", self.reach[:, :, (big - tail) * c:],
                               ub[:, -1, :tail * c])
        return blades.reshape(n_steps, -1), x_end
