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
