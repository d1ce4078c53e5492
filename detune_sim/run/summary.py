"""What a run found: every mode's damping by every method (RunResult), and how it is computed
at the end of a run: the frequency-domain references and the root locus, each built once.

For every mode of the time-domain model (its eigenvalue ``damping_eig``): the value identified
from the simulated blade angles, and the frequency-domain references computed from the same
tables: the exact root of the continued aerodynamics (continuation.py, what the model's
eigenvalues converge to), the p-k root it starts from and the k-method (paper eq. 8 at
k = k_ref).  README "Three numbers per mode" says why they differ and where they agree.
"""
from dataclasses import asdict, dataclass, field, fields

import numpy as np

from ..aero.resonance import resonance_crossings
from ..identify import match_modes
from ..stability import k_method, participation, root_locus


IDENT_AGREEMENT = 1e-5   # |d identified - d model| of a free decay where the record determines
                         # the mode: met on every verified rotor but for modes beside a crossing
NEIGHBOURHOOD = 0.02     # |dp| within which other model eigenvalues ring down with a mode, and
                         # |d nu| (in k / k_ref) of an acoustic-resonance crossing that sets them


@dataclass(frozen=True)
class ModeSummary:
    """One structural mode: d and nu = omega / omega_0 by each method (None: not computed)."""

    label: str
    damping_eig: float
    frequency_eig: float
    damping_identified: float | None = None
    damping_identified_std: float | None = None
    frequency_identified: float | None = None
    damping_exact: float | None = None
    frequency_exact: float | None = None
    exact_converged: bool | None = None
    exact_estimate: float | None = None
    damping_pk: float | None = None
    frequency_pk: float | None = None
    damping_k_method: float | None = None
    frequency_k_method: float | None = None
    bending_share: float | None = None  # bending-torsion: the mode's kinetic energy in bending

    def as_json(self) -> dict:
        """The mode's JSON (bending_share only for a bending-torsion rotor)."""
        return {k: v for k, v in asdict(self).items()
                if not (k == "bending_share" and v is None)}


@dataclass(frozen=True)
class Verdict:
    """STABLE when the model's least-stable mode decays (d < 0)."""

    stable: bool
    least_stable: str
    damping_eig: float
    damping_exact: float | None = None
    damping_pk: float | None = None
    exact_converged: bool | None = None

    def line(self) -> str:
        exact = "" if self.damping_exact is None else f", exact root {self.damping_exact:+.3e}"
        if exact and self.exact_converged is False:
            exact += ", not converged"
        return (f"{'STABLE' if self.stable else 'UNSTABLE'}: least-stable mode "
                f"{self.least_stable}, d = {self.damping_eig:+.3e} (time-domain model{exact})")


@dataclass
class RunResult:
    """The outcome of one run: modes, verdict, fit, files and what happened on the way.

    ``as_json()`` is the JSON of ``detune-sim run --json``."""

    modes: list
    verdict: Verdict
    fit: dict | None
    files: list = field(default_factory=list)
    rotor: dict | None = None
    span_tau: list | None = None
    duration_tau_requested: float | None = None
    samples: int | None = None
    interrupted: bool = False
    signal: str | None = None
    io_fault: str | None = None      # a failed write that ended the run (a full disk)
    warnings: list = field(default_factory=list)
    analysis_failed: bool = False
    elapsed_s: float | None = None
    blade_steps_per_s: float | None = None
    rrd_decimation: int | None = None
    damping_track: dict | None = None
    root_locus: dict | None = None
    record: object = None            # the SimulationRecord of an in-memory run
    tip_timing: dict | None = None   # the identification from the probes alone (btt analyse's)

    def mode(self, label: str) -> ModeSummary:
        return next(m for m in self.modes if m.label == label)

    def verdict_line(self) -> str:
        return self.verdict.line()

    def as_json(self) -> dict:
        out = {"outputs": list(self.files), "modes": [m.as_json() for m in self.modes],
               "fit": self.fit, "verdict": asdict(self.verdict)}
        for f in fields(self):
            if f.name not in ("modes", "verdict", "fit", "record", "root_locus"):
                out[f.name] = getattr(self, f.name)
        for name in ("damping_track", "tip_timing"):
            if out[name] is None:
                del out[name]
        return out


def mode_summaries(eig, identified=(), refs=None, shares=None) -> list:
    """[ModeSummary] of the model's modes, with the identified ones and references by label.
    shares: each mode's bending share (bending_shares; None for torsion): the label then
    carries the participation as analyses.stability's ('beta=+60/1 (bending 97 %)')."""
    ident = {m.label: m for m in identified}
    refs = refs or {}
    out = []
    for j, m in enumerate(eig):
        i = ident.get(m.label)
        b = None if shares is None else float(shares[j])
        out.append(ModeSummary(
            m.label if b is None else f"{m.label} ({participation(b)})", m.damping, m.frequency,
            None if i is None else i.damping, None if i is None else i.damping_std,
            None if i is None else i.frequency, **refs.get(m.label, {}), bending_share=b))
    return out


def identification_doubts(modes, model, cascade, n_blades: int, k_ref: float,
                          record_tau: float) -> list:
    """Warnings for the modes of a free decay (ModeSummary) identified from a record of
    record_tau more than IDENT_AGREEMENT off the time-domain model's eigenvalue: how far, and
    for a model that mixes every phase in every mode (no block basis: mistuned) the
    acoustic-resonance crossing within NEIGHBOURHOOD, if any, with the count of the model's
    eigenvalues (its branch cut's poles) within NEIGHBOURHOOD of the mode.  Measured on two
    randomly mistuned rotors (bench.verify_timedomain --rotors): a sum of exponentials whose
    pole is 1.5e-4 off fits the record within a few times the record's own accuracy (1e-12),
    so no identification separates the mode from them."""
    mixed = model.basis is None
    p = model.eigenvalues() / k_ref
    nu = [m.frequency_eig for m in modes]
    crossings = resonance_crossings(cascade, n_blades, (min(nu) - NEIGHBOURHOOD) * k_ref,
                                    (max(nu) + NEIGHBOURHOOD) * k_ref) if mixed else []
    out = []
    for m in modes:
        if m.damping_identified is None or not np.isfinite(m.damping_identified):
            continue
        off = m.damping_identified - m.damping_eig
        if abs(off) <= IDENT_AGREEMENT:
            continue
        why = (f"the record ({record_tau:.4g} tau) does not determine it better (400 tau "
               f"did on the verified rotors)")
        near = [c for c in crossings if abs(c[0] / k_ref - m.frequency_eig) < NEIGHBOURHOOD]
        if near:
            kc, phase, _ = min(near, key=lambda c: abs(c[0] / k_ref - m.frequency_eig))
            others = int(np.sum(np.abs(p - complex(m.damping_eig, m.frequency_eig))
                                < NEIGHBOURHOOD)) - 1
            why = (f"it lies {abs(kc / k_ref - m.frequency_eig):.1e} in omega/omega_0 from the "
                   f"acoustic-resonance crossing at k = {kc:.4g} (sigma {phase:+.0f} deg), "
                   f"whose branch-cut poles ring down with it ({others} other model "
                   f"eigenvalues within {NEIGHBOURHOOD} of it): the record ({record_tau:.4g} "
                   f"tau) does not separate them")
        out.append(f"identification: {m.label}'s d from the record ({m.damping_identified:+.3e}) "
                   f"is {abs(off):.1e} off the model's ({m.damping_eig:+.3e}); {why}; the "
                   f"model's d is the mode's")
    return out


def bending_shares(structure, shapes):
    """Each model mode's kinetic-energy fraction in bending, sum_h m |q|^2 / sum m |q|^2 with
    m = dof_mass (stability.participation's share) from the (2N, M) mode shapes; None for a
    torsion structure."""
    if structure.dofs == 1 or shapes is None:
        return None
    e = structure.dof_mass[:, None] * np.abs(np.asarray(shapes)) ** 2
    n = structure.n_blades
    return (e[:n].sum(axis=0) / e.sum(axis=0)).tolist()


def verdict(modes) -> Verdict:
    least = max(modes, key=lambda m: m.damping_eig)
    return Verdict(bool(least.damping_eig < 0), least.label, least.damping_eig,
                   least.damping_exact, least.damping_pk, least.exact_converged)


def references(structure, aero, k_ref, modes_eig, shapes) -> dict:
    """{label: {damping_exact, frequency_exact, exact_converged, exact_estimate, damping_pk,
    frequency_pk, damping_k_method, frequency_k_method}} of the frequency-domain references,
    matched to the model's modes by shape and frequency (identify.match_modes).  The p-k root is
    the one the continuation starts from (continuation.py, on the same table samples)."""
    from ..continuation import continued_roots

    km = k_method(structure, aero, k_ref)
    exact = continued_roots(structure, aero, k_ref, branch_points=resonance_crossings(
        aero.cascade, structure.n_blades, 0.5 * k_ref, 1.6 * k_ref), aero_many=aero.many)
    p_model = np.array([complex(m.damping, m.frequency) for m in modes_eig])
    je = match_modes(p_model, shapes, exact.p, exact.shapes)
    jk = match_modes(p_model, shapes, km.p, km.shapes)
    return {m.label: {"damping_exact": float(exact.p[e].real),
                      "frequency_exact": float(exact.p[e].imag),
                      "exact_converged": bool(exact.converged[e]),
                      "exact_estimate": float(exact.estimate[e]),
                      "damping_pk": float(exact.p_pk[e].real),
                      "frequency_pk": float(exact.p_pk[e].imag),
                      "damping_k_method": float(km.p[k].real),
                      "frequency_k_method": float(km.p[k].imag)}
            for m, e, k in zip(modes_eig, je, jk)}


def locus_json(structure, aero, k_ref) -> dict:
    """The root locus at k_ref (stability.root_locus) as JSON: what MCAP, Rerun and the
    summary carry."""
    loc = root_locus(structure, aero, k_ref)
    return {"k": float(loc.k), "ibpa_deg": np.asarray(loc.ibpa_deg).tolist(),
            "damping": np.asarray(loc.damping).tolist(),
            "frequency": np.asarray(loc.frequency).tolist(), "labels": list(loc.labels)}
