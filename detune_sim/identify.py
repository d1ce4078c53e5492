"""Modal damping and frequency from blade angles alone (paper eq. 8: i omega/omega_0 = d + i nu).

Blade angles alpha (n_t, N), sampled every dt_tau (tau = U t / c), are projected onto modal
coordinates: travelling waves ``q_m = (1/N) sum_n alpha_n exp(-i n sigma_m)``, sigma_m = 2 pi m/N
(alpha_n ~ exp(i n sigma), sigma > 0 forward), with the waves a rotor of period P couples
(sigma_m, sigma_m + 2 pi/P, ...; P = 2 gives the pair-phase groups of the paper) analysed
together; or onto given mode shapes (a modal filter, one coordinate per mode).  The coordinates
are decimated by block means to about SAMPLES_PER_PERIOD samples per reference period (an FIR
filter, which leaves the poles unchanged) and fitted as sums of complex exponentials with a
multichannel matrix pencil (shift invariance of the dominant row space of a block-Hankel
matrix).  In a group of G coordinates the G poles with positive frequency and the largest energy
are the modes (the conjugate modes appear at negative frequency; poles with |Re s| >= Im s are
not taken as modes), labelled in order of frequency; a mode's pole s (1/tau) gives
p = s / k_ref = d + i nu.

* ``identify_decay``: free decays (initial conditions, kicks); all the pencil's poles (modes,
  aerodynamic lag modes, the conjugate waves) are refined together by nonlinear least squares
  (Levenberg-Marquardt, amplitudes projected out) and damping_std is the modes' 1-sigma error
  from the fit's residual (linearisation at the optimum, white measurement noise).
* ``identify_noise``: responses to broadband (white-noise) moments; the pencil is applied to the
  correlation functions R(l) = <q(t + l) q(t)^H>, l >= 1, which decay like free responses with
  the same poles (covariance-driven identification).  damping_std is the standard error from the
  scatter over n_segments sub-records; the 95 % confidence band is
  d +- t_{0.975, n_segments - 1} damping_std (+- 2.36 damping_std for 8 segments).
* ``damping_track``: either method on sliding windows (DampingTrack).

Bending and torsion: records (n_t, 2N) of h (on the chord) and alpha (rad), motion-major
(rotor.BendingTorsionStructure); ``ModalBasis.travelling_waves(N, P, dofs=2)`` takes the DFT over
the blades of each motion, so a group holds both motions' waves (2 P coordinates, 2 P modes).
"""
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numpy.lib.stride_tricks import sliding_window_view
from scipy.fft import next_fast_len
from scipy.optimize import linear_sum_assignment

from .conventions import wrap_deg
from .errors import BadNumbers
from .record import DampingTrack, ModeEstimate

SAMPLES_PER_PERIOD = 10     # after decimation, per reference period 2 pi / k_ref (tau)
HANKEL_COLUMNS = 60         # target width (block rows x channels) of the pencil's Hankel matrix
DECAY_HANKEL_COLUMNS = 300  # the same for free decays (poles of a branch cut beside a mode):
                            # at 200 the heavily damped mode beside case 3's cut moved by up to
                            # 1.3e-5 when the record changed at rounding level (1e-15), at 300
                            # by 3e-7 (bench.verify_timedomain tables it against the width)
NOISE_FLOOR_FACTOR = 10.0   # free decays: singular values above this times the noise floor count
CLEAN_FLOOR = 1e-9          # a record whose noise floor is below this (relative) is clean
EXTRA_ORDER = 4             # poles beyond 2 per mode (white-noise method): aerodynamic states, noise
DECAY_EXTRA_ORDER = 40      # free decays: the oscillatory aerodynamic poles of the per-group fits
                            # (6-24 free and 8 per resolved cut) must not be taken for, or corrupt,
                            # the structural ones (bench.verify_timedomain tables it against order)
LAG_PERIODS = 24            # default correlation lags, reference periods (white-noise method)
REFINE_STEPS = 100          # Levenberg-Marquardt trials on the pencil's poles (free-decay method)
REFINE_XTOL = 1e-10         # stop when a step moves the modal poles less than this, relative
REFINE_FTOL = 1e-8          # or when an accepted step lowers the residual by less than this
LM_DAMPING = 1e-6           # initial Levenberg-Marquardt damping (relative to J^H J's diagonal)
MAX_GROWTH = 300.0          # largest Re(s) t over a record accepted in a refinement step


def ibpa_deg(n_blades: int) -> np.ndarray:
    """Interblade phase angles sigma_m = 360 m / N (deg) wrapped to (-180, 180], m = 0..N-1."""
    return wrap_deg(360.0 * np.arange(n_blades) / n_blades)


def wave_label(sigma_deg: float) -> str:
    return f"sigma={sigma_deg:+.4g}"


@dataclass(frozen=True)
class ModalBasis:
    """Coordinates q = transform @ alpha (M, N complex) analysed in groups (index arrays);
    labels: per group, the labels its modes take in order of increasing frequency."""

    transform: np.ndarray
    groups: tuple
    labels: tuple

    @property
    def all_labels(self) -> list:
        return [lab for group in self.labels for lab in group]

    @classmethod
    def travelling_waves(cls, n_blades: int, period: int = 1, dofs: int = 1) -> "ModalBasis":
        """DFT over the blades.  Period 1: one wave per group, label 'sigma=+30'.  Period P: the
        waves sigma_m, sigma_m + 2 pi/P, ... form the group of phase beta = P sigma_m between
        repeating cells of P blades (the paper's pair phase for P = 2), labels 'beta=+60/1' ..
        'beta=+60/P' by increasing frequency.  Groups sorted by beta.  dofs = 2 (bending and
        torsion, coordinates (n_t, 2N) motion-major): each motion's waves, 2 P per group,
        labels 'sigma=+30/1', 'sigma=+30/2' (P = 1) or 'beta=+60/1' .. '/4'."""
        if int(period) != period or period < 1 or n_blades % period:
            raise ValueError(f"period must be a positive divisor of n_blades = {n_blades}, "
                             f"got {period}")
        if dofs not in (1, 2):
            raise ValueError(f"dofs must be 1 or 2, got {dofs}")
        p, n_cells = int(period), n_blades // int(period)
        beta = wrap_deg(360.0 * np.arange(n_cells) / n_cells)
        rows, groups, labels = [], [], []
        size = p * dofs
        for r in np.argsort(beta, kind="stable"):
            members = r + n_cells * np.arange(p)
            groups.append(np.arange(len(rows), len(rows) + size))
            rows += [d * n_blades + m for d in range(dofs) for m in members]
            name = wave_label(beta[r]) if p == 1 else f"beta={beta[r]:+.4g}"
            labels.append((name,) if size == 1 else
                          tuple(f"{name}/{i + 1}" for i in range(size)))
        rows = np.array(rows)
        dft = np.exp(-2j * np.pi * np.outer(rows % n_blades, np.arange(n_blades)) / n_blades)
        if dofs == 1:
            transform = dft / n_blades
        else:
            transform = np.zeros((rows.size, dofs * n_blades), complex)
            for d in range(dofs):
                mine = rows // n_blades == d
                transform[mine, d * n_blades:(d + 1) * n_blades] = dft[mine] / n_blades
        return cls(transform, tuple(groups), tuple(labels))

    @classmethod
    def from_shapes(cls, shapes, labels) -> "ModalBasis":
        """Modal filter q = pinv(shapes) alpha for mode shapes (N, M) (e.g. Modes.shapes), one
        coordinate per group: its positive-frequency content is that mode alone."""
        shapes = np.asarray(shapes, dtype=complex)
        if shapes.ndim != 2 or len(labels) != shapes.shape[1]:
            raise ValueError(f"shapes must be (N, M) with M labels, got {shapes.shape} and "
                             f"{len(labels)} labels")
        return cls(np.linalg.pinv(shapes), tuple(np.arange(shapes.shape[1])[:, None]),
                   tuple((lab,) for lab in labels))


def label_modes(shapes: np.ndarray, frequency: np.ndarray, period: int = 1, dofs: int = 1):
    """Labels of ModalBasis.travelling_waves(N, period, dofs) for N dofs mode shapes (N dofs,
    N dofs) with their frequencies: modes are assigned to the groups (P dofs each) holding most
    of them, then ranked by frequency.  Returns (labels, order that sorts the modes as the
    basis does)."""
    basis = ModalBasis.travelling_waves(shapes.shape[0] // dofs, period, dofs)
    c = np.abs(basis.transform @ shapes) ** 2
    share = np.array([c[g].sum(axis=0) for g in basis.groups])          # (n_groups, n_modes)
    slot_group = np.repeat(np.arange(len(basis.groups)), len(basis.groups[0]))
    modes, slots = linear_sum_assignment(-np.log(share[slot_group] + 1e-300).T)
    group_of = slot_group[slots[np.argsort(modes)]]
    labels, rank = [None] * shapes.shape[1], {lab: j for j, lab in enumerate(basis.all_labels)}
    for g, names in enumerate(basis.labels):
        members = np.flatnonzero(group_of == g)
        for i, name in zip(members[np.argsort(frequency[members])], names):
            labels[i] = name
    return labels, np.argsort([rank[lab] for lab in labels])


def match_modes(p, shapes, p_ref, shapes_ref, dp_scale: float = 1e-2) -> np.ndarray:
    """For each mode (eigenvalue p, angle shape column) the index of the reference mode it is,
    by one assignment minimising (1 - MAC) + |p - p_ref| / dp_scale."""
    mac = np.abs(shapes.conj().T @ shapes_ref) ** 2 / (
        np.linalg.norm(shapes, axis=0)[:, None] ** 2 * np.linalg.norm(shapes_ref, axis=0)[None] ** 2)
    cost = (1.0 - mac) + np.abs(np.asarray(p)[:, None] - np.asarray(p_ref)[None, :]) / dp_scale
    rows, cols = linear_sum_assignment(cost)
    return cols[np.argsort(rows)]


@dataclass(frozen=True)
class _Poles:
    """Selected modal poles of one group: s (1/tau) and the variance of Re s (= of Im s)."""

    s: np.ndarray
    var: np.ndarray


def identify_decay(angle, dt_tau: float, k_ref: float, basis: ModalBasis | None = None,
                   extra_order: int = DECAY_EXTRA_ORDER, expected: dict | None = None,
                   band: tuple | None = None, columns: int | None = None) -> list:
    """Modes of a free decay (or growth) record alpha (n_t, N) -> [ModeEstimate] in basis order.

    band: (lo, hi) frequency ratios omega / omega_0 the modes lie in (e.g. the blade frequency
    range widened by the aerodynamic shift); poles outside are the record's other content and
    never taken for a mode.  Default: any frequency.  columns: width of the pencil's Hankel
    matrix on a clean record (default DECAY_HANKEL_COLUMNS).

    expected: optional {label: d + i nu} (e.g. the model's eigenvalues).  With it, a group in
    which fewer modes are visible than it holds (an unstable run: the growing mode outgrows its
    decaying partner by many orders of magnitude) gives the modes it resolves, matched to the
    nearest expected value, and NaN for the others instead of failing."""
    q, dt, basis = _coordinates(angle, dt_tau, k_ref, basis)
    if band is not None and not (0 <= band[0] < band[1]):
        raise ValueError(f"band must be (lo, hi) with 0 <= lo < hi, got {band}")
    window = None if band is None else (band[0] * k_ref, band[1] * k_ref)
    out = []
    for g, group in enumerate(basis.groups):
        poles = _fit_group(q[:, group], dt, len(group), extra_order, basis.labels[g], True,
                           allow_fewer=expected is not None,
                           columns=DECAY_HANKEL_COLUMNS if columns is None else int(columns),
                           window=window)
        out += _estimates(poles, g, basis, k_ref, expected)
    return _in_basis_order(out, basis)


def identify_noise(angle, dt_tau: float, k_ref: float, basis: ModalBasis | None = None,
                   max_lag_tau: float | None = None, n_segments: int = 8,
                   extra_order: int = EXTRA_ORDER) -> list:
    """Modes of a response to white-noise moments alpha (n_t, N) -> [ModeEstimate].

    max_lag_tau: correlation lags used, default LAG_PERIODS reference periods 2 pi / k_ref (at
    most record / (2 n_segments)); much longer windows add mostly estimation noise and bias d
    towards zero.  Std: scatter over n_segments sub-records.  Measured on the model rotors
    (120 estimates per case, 1e5-4e5 samples): the t band d +- 2.36 std covers the true d in
    88-94 % of cases (the std is ~15 % optimistic); rms error 2.9e-3 at 1e5 samples (5000 tau),
    1.5e-3 at 4e5.
    """
    q, dt, basis = _coordinates(angle, dt_tau, k_ref, basis)
    if int(n_segments) != n_segments or n_segments < 2:
        raise ValueError(f"n_segments must be an integer >= 2, got {n_segments}")
    n_seg = int(n_segments)
    n_max = q.shape[0] // (2 * n_seg)
    if max_lag_tau is None:
        max_lag_tau = min(LAG_PERIODS * 2 * np.pi / k_ref, n_max * dt)
    n_lag = int(round(max_lag_tau / dt))
    if not 4 * (2 + extra_order) <= n_lag <= n_max:
        raise ValueError(f"max_lag_tau = {n_lag * dt:g} must be in "
                         f"[{4 * (2 + extra_order) * dt:g}, record / (2 n_segments) = "
                         f"{n_max * dt:g}] tau")

    def modes(x):
        res = []
        for g, group in enumerate(basis.groups):
            poles = _fit_group(_correlations(x[:, group], n_lag), dt, len(group),
                               extra_order, basis.labels[g])
            res += _estimates(poles, g, basis, k_ref)
        return {m.label: m for m in res}

    full = modes(q)
    seg_len = q.shape[0] // n_seg
    segs = [modes(q[i * seg_len:(i + 1) * seg_len]) for i in range(n_seg)]
    for label, m in full.items():
        m.damping_std = float(np.std([s[label].damping for s in segs], ddof=1) / np.sqrt(n_seg))
        m.frequency_std = float(np.std([s[label].frequency for s in segs], ddof=1) / np.sqrt(n_seg))
    return _in_basis_order(list(full.values()), basis)


def damping_track(angle, dt_tau: float, k_ref: float, window_tau: float,
                  step_tau: float | None = None, method: str = "decay",
                  basis: ModalBasis | None = None, seconds_per_tau: float = 1.0, tau0: float = 0.0,
                  **options) -> DampingTrack:
    """Identify on windows of window_tau every step_tau (default window_tau / 2).

    time_s = (tau0 + tau at the window's last sample) * seconds_per_tau (c / U).  Columns follow
    basis.all_labels.  options go to the identification method.
    """
    methods = {"decay": identify_decay, "noise": identify_noise}
    if method not in methods:
        raise ValueError(f"method must be one of {sorted(methods)}, got {method!r}")
    angle = np.asarray(angle, dtype=float)
    step_tau = window_tau / 2.0 if step_tau is None else step_tau
    for name, v in (("window_tau", window_tau), ("step_tau", step_tau), ("dt_tau", dt_tau)):
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be finite and > 0, got {v}")
    n_win, n_step = int(round(window_tau / dt_tau)), max(1, int(round(step_tau / dt_tau)))
    if n_win > angle.shape[0]:
        raise ValueError(f"window_tau = {window_tau:g} exceeds the record "
                         f"({angle.shape[0] * dt_tau:g} tau)")
    basis = basis or ModalBasis.travelling_waves(angle.shape[1])
    starts = np.arange(0, angle.shape[0] - n_win + 1, n_step)
    found = [methods[method](angle[i0:i0 + n_win], dt_tau, k_ref, basis, **options)
             for i0 in starts]
    damping = np.array([[m.damping for m in modes] for modes in found])
    frequency = np.array([[m.frequency for m in modes] for modes in found])
    time_s = (tau0 + (starts + n_win - 1) * dt_tau) * seconds_per_tau
    return DampingTrack(time_s, basis.all_labels, damping, frequency)


def _coordinates(angle, dt_tau, k_ref, basis):
    """Modal coordinates decimated by block means: (n_d, M) complex, their step (tau), basis."""
    angle = np.asarray(angle, dtype=float)
    if angle.ndim != 2:
        raise ValueError(f"angle must be (n_t, n_blades), got shape {angle.shape}")
    if not np.all(np.isfinite(angle)):
        raise ValueError("angle contains NaN or inf")
    for name, v in (("dt_tau", dt_tau), ("k_ref", k_ref)):
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be finite and > 0, got {v}")
    basis = basis or ModalBasis.travelling_waves(angle.shape[1])
    if basis.transform.shape[1] != angle.shape[1]:
        raise ValueError(f"basis is for {basis.transform.shape[1]} blades, angle has "
                         f"{angle.shape[1]}")
    factor = max(1, int(round(2 * np.pi / (SAMPLES_PER_PERIOD * k_ref * dt_tau))))
    n_d = angle.shape[0] // factor
    means = angle[:n_d * factor].reshape(n_d, factor, -1).mean(axis=1)
    return means @ basis.transform.T, factor * dt_tau, basis


def _correlations(y, n_lag):
    """R(l)[a, b] = mean_t y_a(t + l) conj(y_b(t)), l = 1..n_lag, as (n_lag, G*G)."""
    y = y - y.mean(axis=0)
    n, g = y.shape
    f = np.fft.fft(y, next_fast_len(2 * n), axis=0)
    r = np.fft.ifft(f[:, :, None] * f[:, None, :].conj(), axis=0)[1:n_lag + 1]
    return (r / (n - np.arange(1, n_lag + 1))[:, None, None]).reshape(n_lag, g * g)


def _fit_group(y, dt, n_modes, extra_order, labels, refine=False, allow_fewer=False,
               columns=HANKEL_COLUMNS, window=None) -> _Poles:
    """_fit_exponentials for the coordinates of one group; a failure of the linear algebra
    (which only a record that is no sum of exponentials should cause) as a ValueError."""
    try:
        return _fit_exponentials(y, dt, n_modes, extra_order, refine, allow_fewer, columns,
                                 window)
    except np.linalg.LinAlgError as e:
        raise BadNumbers(f"identification of {', '.join(labels)} failed ({e}): the record is "
                         f"not a sum of {2 * n_modes + extra_order} exponentials") from e


def _hankel_svd(y, order, columns):
    """Singular values and right vectors of the block-Hankel matrix of y (n, ch), about
    `columns` wide: block rows [y_t, ..., y_{t+rows-1}] every `stride` samples (overlapping
    rows still use every sample while the QR, then an SVD of its small R, stays cheap)."""
    n, ch = y.shape
    rows = min(n // 2, max(-(-order // ch) + 2, -(-columns // ch)))
    stride = max(1, min(rows // 4, (n - rows + 1) // (rows * ch)))
    windows = sliding_window_view(y, rows, axis=0)[::stride]
    if (rows - 1) * ch < order or windows.shape[0] < order:
        raise ValueError(f"record too short: {n} decimated samples cannot resolve {order} poles")
    r = np.linalg.qr(windows.transpose(0, 2, 1).reshape(windows.shape[0], -1), mode="r")
    _, sv, vh = np.linalg.svd(r)
    return sv, vh


def _fit_exponentials(y, dt, n_modes, extra_order, refine=False, allow_fewer=False,
                      columns=HANKEL_COLUMNS, window=None) -> _Poles:
    """Matrix pencil on y (n, ch) ~ sum_i R_i exp(s_i dt t); keep the n_modes poles of largest
    energy among the oscillating ones of positive frequency (|Re s| < Im s), with Im s in
    `window` (1/tau) when given.

    refine: Levenberg-Marquardt steps on all the pencil's poles together (all amplitudes
    projected out: variable projection) while the residual falls; the final linearisation gives
    the kept poles' variance from the residual (white measurement noise).  The other poles are
    refined too: a mode's pole is only as good as the fit of what else the record holds (e.g.
    heavily damped aerodynamic lag modes, which the pencil resolves poorly), and the variance
    counts their uncertainty.
    """
    n, ch = y.shape
    order = 2 * n_modes + extra_order
    if refine:              # a short record (a track window) resolves fewer poles: no more
        order = max(min(order, (n // 2 - 1) * ch, n - n // 2 + 1), 2 * n_modes + EXTRA_ORDER)
    peak = np.abs(y).max()
    if peak > 0:
        y = y / peak                             # the poles do not depend on the scale
    sv, vh = _hankel_svd(y, order, columns)
    if not peak > 0:
        raise ValueError("the record is identically zero: no modes to identify")
    if refine and sv.size >= order + 8:
        # no more poles than the record resolves above its noise floor (the median singular
        # value beyond the order): on a clean record every pole there is, on a noisy one the
        # extra order would only fit the noise, and the wide Hankel matrix that separates a
        # heavily damped mode from a cut's poles on a clean record understates the variance
        # on a noisy one (measured: 6.6 sigma at width 200, 2.1 at 60)
        floor = np.median(sv[order:])
        if columns > HANKEL_COLUMNS and floor > CLEAN_FLOOR * sv[0]:
            sv, vh = _hankel_svd(y, order, HANKEL_COLUMNS)
            floor = np.median(sv[order:]) if sv.size >= order + 8 else 0.0
        order = int(np.clip(np.sum(sv > NOISE_FLOOR_FACTOR * floor), 2 * n_modes + EXTRA_ORDER,
                            order))
    w = vh[:order].T
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.log(np.linalg.eigvals(_lstsq(w[:-ch], w[ch:]))) / dt
    s = s[np.isfinite(s)]                        # a zero eigenvalue is no exponential
    t = np.arange(n) * dt
    v = _exponentials(t, s)
    gram_inv = np.linalg.pinv(v.conj().T @ v)
    # energy a pole explains alone: the rise of the residual if it were dropped from the fit
    with np.errstate(divide="ignore", invalid="ignore"):
        energy = (np.linalg.norm(gram_inv @ (v.conj().T @ y), axis=1) ** 2
                  / gram_inv.diagonal().real)
    energy[~np.isfinite(energy)] = -1.0          # a column the fit cannot use
    energy[np.abs(s.real) >= s.imag] = -1.0      # not an oscillating mode of positive frequency
    if window is not None:
        energy[(s.imag < window[0]) | (s.imag > window[1])] = -1.0
    pick = np.argsort(energy)[::-1][:n_modes]
    if allow_fewer:
        pick = pick[energy[pick] > 0]
        if pick.size == 0:
            raise BadNumbers(f"found no oscillating mode, expected {n_modes}")
    elif pick.size < n_modes or np.any(energy[pick] <= 0):
        raise BadNumbers(f"found {np.sum(energy[pick] > 0)} oscillating modes, expected {n_modes}")
    if not refine:
        return _Poles(s[pick], np.full(pick.size, np.nan))
    s, err, jac = _refine(y, t, s, pick)
    sigma2 = np.linalg.norm(err) ** 2 / max(n * ch - s.size * (ch + 1), 1)
    var = sigma2 * np.linalg.pinv(jac.conj().T @ jac).diagonal().real[pick] / 2.0
    return _Poles(s[pick], np.where(var >= 0, var, np.nan))   # rounding can make it < 0


def _refine(y, t, s, watch):
    """Levenberg-Marquardt on all poles s (Nielsen's damping update): steps are accepted when
    they lower the residual and keep every Re(s) t[-1] <= MAX_GROWTH.  Stops when an accepted
    step moves the watched (modal) poles by less than REFINE_XTOL of their size: the heavily
    damped nuisance poles are poorly determined and may keep wandering at no benefit to the
    modes.  Returns (poles, residual, Jacobian)."""
    err, jac = _linearise(y, t, s)
    cost, damping, raise_by = np.linalg.norm(err), LM_DAMPING, 2.0
    for _ in range(REFINE_STEPS):
        scale = np.sqrt(damping) * np.linalg.norm(jac, axis=0)
        step = _lstsq(np.concatenate([jac, np.diag(scale)]),
                      np.concatenate([err.ravel(), np.zeros(s.size)]))
        if not np.abs(step).max() > REFINE_XTOL * np.abs(s).max():
            break                                # converged (far below any stated tolerance)
        trial, accepted = s + step, False
        if np.all(np.isfinite(trial)) and np.all(trial.real * t[-1] <= MAX_GROWTH):
            try:
                err_t, jac_t = _linearise(y, t, trial)
                accepted = np.linalg.norm(err_t) < cost
            except np.linalg.LinAlgError:
                pass
        if accepted:
            gain = cost - np.linalg.norm(err_t)
            moved = np.abs(step[watch]).max() / np.abs(trial[watch]).max()
            s, err, jac, cost = trial, err_t, jac_t, np.linalg.norm(err_t)
            if moved <= REFINE_XTOL:
                break
            damping, raise_by = max(damping / 3.0, 1e-15), 2.0
            if gain <= REFINE_FTOL * cost:        # at the noise (or rounding) floor
                break
        else:
            damping, raise_by = damping * raise_by, raise_by * 2.0
            if damping > 1e8:                    # no descent direction left
                break
    return s, err, jac


def _exponentials(t, s):
    """exp(s (t - t_ref)) (n, len(s)), t_ref the first sample for decaying poles and the last
    for growing ones: every column peaks at modulus 1 (no overflow for any pole)."""
    ref = np.where(s.real > 0, t[-1], t[0])
    return np.exp((t[:, None] - ref) * s)


def _linearise(y, t, s):
    """Residual of the best amplitudes for poles s, and its Jacobian (n ch, len(s)) with
    respect to s with the amplitudes projected out (Kaufman's variable projection)."""
    v = _exponentials(t, s)
    amp = _lstsq(v, y)
    tv = t[:, None] * v
    tv -= v @ _lstsq(v, tv)
    jac = (tv[:, None, :] * amp.T[None, :, :]).reshape(-1, s.size)
    return y - v @ amp, jac


def _lstsq(a, b):
    """Least squares by pivoted QR (LAPACK gelsy): several times faster than the SVD for these
    tall, well-scaled systems (exponential columns normalised to peak 1)."""
    return scipy.linalg.lstsq(a, b, lapack_driver="gelsy", check_finite=False)[0]


def _estimates(poles: _Poles, g: int, basis: ModalBasis, k_ref: float,
               expected: dict | None = None) -> list:
    """ModeEstimates for group g's poles, labelled in order of increasing frequency; with fewer
    poles than labels, by the nearest expected value (NaN for the labels left over)."""
    p = poles.s / k_ref
    with np.errstate(invalid="ignore"):
        std = np.sqrt(poles.var) / k_ref
    labels = basis.labels[g]
    if p.size == len(labels):
        return [ModeEstimate(name, float(p[i].real), float(p[i].imag), float(std[i]),
                             float(std[i])) for i, name in zip(np.argsort(p.imag), labels)]
    nan = float("nan")
    out = {name: ModeEstimate(name, nan, nan) for name in labels}
    target = np.array([complex(expected.get(name, np.nan)) for name in labels])
    cost = np.abs(p[:, None] - target[None, :])
    cost[~np.isfinite(cost)] = 1e300
    for i, j in zip(*linear_sum_assignment(cost)):
        out[labels[j]] = ModeEstimate(labels[j], float(p[i].real), float(p[i].imag),
                                      float(std[i]), float(std[i]))
    return list(out.values())


def _in_basis_order(estimates, basis) -> list:
    rank = {lab: j for j, lab in enumerate(basis.all_labels)}
    return sorted(estimates, key=lambda m: rank[m.label])
