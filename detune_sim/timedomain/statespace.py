"""First-order state-space model of the aeroelastic rotor in nondimensional time tau = U t / c.

Per blade j (paper eq. 6 divided by pi rho b^4 (U/c)^2, b = c/2, ' = d/dtau):

    mu_j r_j^2 (alpha_j'' + 2 g_j kappa_j alpha_j' + kappa_j^2 alpha_j) = (8/pi) (M_aero_j + u_j)

with 8/pi = (1/2 rho U^2 c^2) / (pi rho b^4 (U/c)^2) (stability.AERO_FACTOR),
kappa_j = freq_ratio_j k_ref (omega_j c / U), M_aero = A(s) alpha from the Roger fit (C_M on
1/2 rho U^2 c^2) and u an external moment in the same units.  The structural damping of the paper
(stiffness times 1 + 2 i g) is replaced by the equivalent viscous damping 2 g kappa_j alpha'
(equal at the blade's own frequency; both shift d by -g freq_ratio_j to first order).

States: x = [alpha (N), alpha' (N), lag states w_1 .. w_L (N each)] in a chain (Newton form):
w_1' = alpha' - b_1 w_1, w_k' = w_(k-1) - b_k w_k, so that w_k = s / prod_(j<=k) (s + b_j) alpha.
The Roger lag terms are sum_l A_lag,l s/(s + b_l) = sum_k D_k w_k with
D_k = sum_(l>=k) A_lag,l prod_(j<k) (b_j - b_l): the same transfer function as the parallel
form x_l = s/(s + b_l) alpha, but well conditioned.  With clustered lag roots (fits of cascade
data give e.g. b = 1.216, 1.220, 1.267, 1.311) the A_lag,l are ~1e6 and cancel to an O(1) sum;
the parallel form's state matrix is then so non-normal (norm 3e5, ||expm(a dt)^32|| ~ 3e5) that
the rounding of the stepper's matrix powers moves the simulated poles by several % of d, while
the chain form keeps both norms O(10).  Outputs y = C x + D u: angle (rad), rate dalpha/dtau
(rad per unit tau) and aerodynamic moment C_M.  An eigenvalue s (1/tau) gives eq. (8) as
p = s / k_ref = d + i nu (i omega/omega_0; d > 0 unstable).
"""
from dataclasses import dataclass

import numpy as np

from ..identify import label_modes
from ..record import ModeEstimate
from ..rotor import RotorStructure
from ..stability import AERO_FACTOR
from ..checks import positive
from .rfa import RationalFit


@dataclass(frozen=True)
class Modes:
    """Structural modes of a model, sorted by label: eigenvalues s (1/tau), d + i nu = s/k_ref,
    angle parts of the eigenvectors (columns, unit norm) and travelling-wave labels."""

    s: np.ndarray
    shapes: np.ndarray
    labels: list
    k_ref: float

    @property
    def p(self) -> np.ndarray:
        return self.s / self.k_ref

    def estimates(self) -> list:
        return [ModeEstimate(lab, float(p.real), float(p.imag))
                for lab, p in zip(self.labels, self.p)]


@dataclass(frozen=True)
class StateSpaceModel:
    """x' = a x + b u, y = c x + d u (tau units); u: external moments C_M, (N,)."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray
    n_blades: int
    k_ref: float
    period: int

    def modes(self) -> Modes:
        """The N structural modes: Im s >= 0, largest share of the eigenvector in alpha and
        alpha'/|s| (lag modes barely move the blades); labelled as identify.ModalBasis
        .travelling_waves(N, period) labels them."""
        n = self.n_blades
        s, v = np.linalg.eig(self.a)
        angle = v[:n]
        motion = np.linalg.norm(angle, axis=0) * (1.0 + np.abs(s))
        share = motion / np.linalg.norm(v, axis=0)
        candidates = np.flatnonzero(s.imag >= -1e-12 * np.abs(s).max())
        pick = candidates[np.argsort(share[candidates])[::-1][:n]]
        shapes = angle[:, pick] / np.linalg.norm(angle[:, pick], axis=0)
        labels, order = label_modes(shapes, s[pick].imag, self.period)
        return Modes(s[pick][order], shapes[:, order], [labels[i] for i in order], self.k_ref)


def build_state_space(structure: RotorStructure, fit: RationalFit, k_ref: float) -> StateSpaceModel:
    """Assemble the model for a structure, a Roger fit with the same blade count, and k_ref > 0."""
    n = structure.n_blades
    if fit.n_blades != n:
        raise ValueError(f"aerodynamic fit has {fit.n_blades} blades, structure has {n}")
    k_ref = positive("k_ref", k_ref)
    inertia = structure.inertia
    kappa = structure.freq_ratio * k_ref
    a0, a1, a2, lags = fit.coeffs[0], fit.coeffs[1], fit.coeffs[2], fit.coeffs[3:]
    m_eff = np.diag(inertia) - AERO_FACTOR * a2
    if np.linalg.cond(m_eff) > 1e8 or np.any(np.linalg.eigvals(m_eff).real <= 0):
        raise ValueError("inertia minus aerodynamic mass (8/pi A2) is not positive definite: "
                         "refit A(k) on a band that does not produce a large A2")
    inv = np.linalg.inv(m_eff)
    n_lag = fit.n_lags
    dim = n * (2 + n_lag)
    eye = np.eye(n)
    a = np.zeros((dim, dim))
    a[:n, n:2 * n] = eye
    a[n:2 * n, :n] = inv @ (AERO_FACTOR * a0 - np.diag(inertia * kappa ** 2))
    a[n:2 * n, n:2 * n] = inv @ (AERO_FACTOR * a1
                                 - np.diag(inertia * 2 * structure.damping * kappa))
    chain = _chain_coefficients(fit.lag_roots, lags)
    for k in range(n_lag):
        sl = slice((2 + k) * n, (3 + k) * n)
        a[n:2 * n, sl] = AERO_FACTOR * inv @ chain[k]
        a[sl, (1 + k) * n:(2 + k) * n] = eye          # driven by alpha' (k = 0) or w_(k-1)
        a[sl, sl] = -fit.lag_roots[k] * eye
    b = np.zeros((dim, n))
    b[n:2 * n] = AERO_FACTOR * inv
    # moment = A0 alpha + A1 alpha' + sum D_k w_k + A2 alpha'', alpha'' = a[n:2n] x + b[n:2n] u
    c_moment = np.concatenate([a0, a1, *chain], axis=1) + a2 @ a[n:2 * n]
    c = np.concatenate([np.eye(2 * n, dim), c_moment])
    d = np.concatenate([np.zeros((2 * n, n)), a2 @ b[n:2 * n]])
    return StateSpaceModel(a, b, c, d, n, k_ref, _period(structure, fit))


def _chain_coefficients(roots: np.ndarray, lags: np.ndarray) -> np.ndarray:
    """D_k (L, N, N) with sum_l A_lag,l s/(s + b_l) = sum_k D_k s / prod_(j<=k) (s + b_j):
    s/(s + b_l) = sum_(k<=l) prod_(j<k) (b_j - b_l) s / prod_(j<=k) (s + b_j)."""
    n_lag = roots.size
    weight = np.zeros((n_lag, n_lag))              # [l, k] = prod_(j<k) (b_j - b_l), k <= l
    for l in range(n_lag):
        weight[l, :l + 1] = np.cumprod(np.concatenate([[1.0], roots[:l] - roots[l]]))
    return np.tensordot(weight.T, lags, 1)


def _period(structure: RotorStructure, fit: RationalFit) -> int:
    """Smallest P dividing N for which the rotor is unchanged when renumbered by P blades."""
    n = structure.n_blades
    props = np.stack([structure.mass_ratio, structure.r_alpha, structure.freq_ratio,
                      structure.damping])
    for p in range(1, n + 1):
        if n % p:
            continue
        shifted = np.roll(np.roll(fit.coeffs, p, axis=1), p, axis=2)
        scale = 1e-12 * np.abs(fit.coeffs).max()
        if (np.allclose(np.roll(props, p, axis=1), props, rtol=1e-12, atol=0)
                and np.allclose(shifted, fit.coeffs, rtol=1e-9, atol=scale)):
            return p
    return n
