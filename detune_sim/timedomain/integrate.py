"""Exact discretisation (zero-order hold on the inputs) and a block stepper.

x_{k+1} = Phi x_k + Gamma u_k,  y_{k+1} = C x_{k+1} + D u_k  (outputs at the end of each step,
with the step's input), Phi = expm(a dt), Gamma = int_0^dt expm(a t) dt b.  The free response is
exact at the samples for any dt; only the hold of the inputs depends on dt.  dt is still limited
(MAX_OMEGA_DT) so that records resolve the oscillations and held inputs follow them.

The stepper advances blocks of L steps at once: the block-start states follow one short
recursion x_{b+1} = Phi^L x_b + R U_b, and every output of every block is then
Y_b = O x_b + T U_b (O = [C Phi; ...; C Phi^L], T the block-Toeplitz matrix of the Markov
parameters), two matrix products over all blocks: numpy work, no per-step Python.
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
    powers: np.ndarray      # (L + 1, n, n): Phi^0 .. Phi^L
    observe: np.ndarray     # (L, p, n): C Phi^(i+1)
    toeplitz: np.ndarray    # (L p, L m): y_i from u_j, j <= i
    reach: np.ndarray       # (n, L m): [Phi^(L-1) Gamma, ..., Gamma]

    @classmethod
    def from_model(cls, model: StateSpaceModel, dt_tau: float, block: int = BLOCK) -> "Stepper":
        check_time_step(dt_tau, np.abs(np.linalg.eigvals(model.a).imag).max())
        n, m = model.b.shape
        aug = np.zeros((n + m, n + m))
        aug[:n, :n], aug[:n, n:] = model.a, model.b
        e = expm(aug * dt_tau)
        phi, gamma = e[:n, :n], e[:n, n:]
        powers = np.empty((block + 1, n, n))
        powers[0] = np.eye(n)
        for i in range(block):
            powers[i + 1] = phi @ powers[i]
        c, d = model.c, model.d
        p = c.shape[0]
        # Markov parameters H_0 = C Gamma + D, H_k = C Phi^k Gamma, k < L
        markov = np.concatenate([(c @ gamma + d)[None], c @ powers[1:block] @ gamma])
        toeplitz = np.zeros((block, p, block, m))
        for i in range(block):
            toeplitz[i, :, :i + 1] = markov[i::-1].transpose(1, 0, 2)
        reach = (powers[block - 1::-1] @ gamma).transpose(1, 0, 2).reshape(n, block * m)
        return cls(phi, gamma, c, d, float(dt_tau), powers, c @ powers[1:],
                   toeplitz.reshape(block * p, block * m), reach)

    @property
    def block(self) -> int:
        return self.observe.shape[0]

    def run(self, x0: np.ndarray, u: np.ndarray | None, n_steps: int):
        """Advance n_steps from state x0 with inputs u (n_steps, m) or None (free response).

        Returns (outputs (n_steps, p), final state (n,)).
        """
        n, p, m, big = self.phi.shape[0], self.c.shape[0], self.gamma.shape[1], self.block
        n_blocks = -(-n_steps // big)
        pad = n_blocks * big - n_steps
        if u is not None:
            ub = np.concatenate([u, np.zeros((pad, m))]).reshape(n_blocks, big * m)
            drive = ub @ self.reach.T
        starts = np.empty((n_blocks + 1, n))
        starts[0] = x0
        phi_block = self.powers[big]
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
        x_end = self.powers[tail] @ starts[-2]
        if u is not None:
            x_end += self.reach[:, (big - tail) * m:] @ ub[-1, :tail * m]
        return y, x_end
