"""bladesight (the [btt] extra) reads our times of arrival and gives our tip deflections.

bladesight 0.17.0: ``get_rotor_blade_AoAs(df_encoder, prox_probe_toas, probe_spacings, B)``
turns the once-per-revolution (OPR) times and each probe's arrival times into angles of arrival
AoA = (ToA - t_n) 2 pi / (t_{n+1} - t_n), bins them into blades (blade 1 = the first to arrive
after the OPR pulse at the first probe) and aligns the probes by their spacing (which is wrong
from 10 blades on: ``assemble_rotor_AoA_dfs`` orders its columns with ``sorted`` on their
names, and 'AoA_10' sorts before 'AoA_2'; test_bladesight_rotor_assembly_from_10_blades shows
it, strict xfail, and the 12-blade tests assemble the probes from bladesight's per-probe
``transform_ToAs_to_AoAs`` / ``transform_prox_AoAs_to_blade_AoAs`` themselves);
``get_blade_tip_deflections_from_AoAs(df, blade_radius)`` gives
x_p = R (mean(AoA_p) - AoA_p) minus a polynomial in the revolution's speed (order 0 here: the
mean).  At constant speed the AoA is exactly our phi_ref(t) - 2 pi n, so x_p must be our
deflection less its mean over the revolutions, to the rounding of the arrival times: an
absolute time t ~ 1 s holds 2.2e-16 s, 2.5e-13 rad at Omega = 1100 rad/s, 7.5e-8 um at
R = 0.3 m; the tolerance is 1e-6 um.

With a speed ramp bladesight's constant speed within a revolution errs by at most
(pi / 4) ramp (rad) at mid-revolution (the linear interpolation of phi = Omega t + a t^2 / 2,
a = ramp Omega^2 / 2 pi, over T = 2 pi / Omega: a T^2 / 8); at a fixed probe and blade that
error, (a T^2 / 2) f (1 - f) at the revolution fraction f, drifts only as T^2 does (by
-2 ramp per revolution), which the detrend removes up to its change over the record.
"""
import warnings

import numpy as np
import pytest
from numpy.testing import assert_allclose

from detune_sim.tiptiming.config import TipTimingConfig
from detune_sim.tiptiming.probes import BladeMotion, TipSection, synthesize

pytest.importorskip("bladesight.btt", reason="the [btt] extra (bladesight) is not installed")

OMEGA_0 = 8000.0       # rad/s: 7.3 cycles per revolution at 174 rev/s


def _data(ramp=0.0, revolutions=40, n_blades=12):
    """A growing forward wave (ND 1) of 50 um through our synthesis, 0.5 um of probe noise."""
    N_BLADES = n_blades
    t = np.linspace(0.0, (revolutions + 1) * 7.3 * 2 * np.pi / OMEGA_0,
                    int(20 * 7.3 * (revolutions + 1)))
    j = np.arange(N_BLADES)
    phase = OMEGA_0 * 1.004 * t[:, None] + 2 * np.pi * j / N_BLADES
    growth = np.exp(0.002 * OMEGA_0 * t)[:, None]
    angle = 1.2e-3 * growth * np.cos(phase)
    rate = 1.2e-3 * growth * OMEGA_0 * (0.002 * np.cos(phase) - 1.004 * np.sin(phase))
    config = TipTimingConfig(probes_deg=(0.0, 37.0, 95.0, 162.0), noise_um=0.5, seed=3,
                             ramp_per_rev=ramp)
    section = TipSection(0.05, 0.5, 59.53)
    return synthesize(BladeMotion(t, angle, rate), section, config, OMEGA_0)


def _inputs(data):
    import pandas as pd
    probes = np.radians(data.probes_deg)
    encoder = pd.DataFrame({"toa": data.once_per_rev_s})
    toas = [pd.DataFrame({"toa": np.sort(data.toa_s[:, p, :].ravel())})
            for p in range(probes.size)]
    return encoder, toas, list(probes[1:] - probes[0])


def _bladesight_rotor(data):
    """bladesight end to end: get_rotor_blade_AoAs, then the deflections of each blade."""
    from bladesight.btt import get_blade_tip_deflections_from_AoAs, get_rotor_blade_AoAs
    encoder, toas, spacings = _inputs(data)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")       # its numba / duckdb / pandas chatter
        blades = get_rotor_blade_AoAs(encoder, toas, spacings, data.n_blades)
        return [get_blade_tip_deflections_from_AoAs(df, data.radius_m * 1e6, poly_order=0)
                for df in blades]


def _bladesight_per_probe(data):
    """bladesight's arrival angles and blade binning per probe, its deflections per blade; the
    probes put together here by our blade labels (blade b of probe p = the b-th to arrive
    after the OPR pulse there)."""
    import pandas as pd
    from bladesight.btt import get_blade_tip_deflections_from_AoAs
    from bladesight.btt.align import pivot_blade_AoAs_along_revolutions
    from bladesight.btt.aoa import transform_prox_AoAs_to_blade_AoAs, transform_ToAs_to_AoAs
    encoder, toas, _ = _inputs(data)
    star = data.nominal_angle()[0]                     # (P, N): arrival angle in a revolution
    columns = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for p, toa in enumerate(toas):
            pivot = pivot_blade_AoAs_along_revolutions(transform_prox_AoAs_to_blade_AoAs(
                transform_ToAs_to_AoAs(encoder, toa), data.n_blades))
            for b, j in enumerate(np.argsort(star[p])):
                columns[(p, j)] = pivot[["n", "Omega", f"ToA_{b + 1}", f"AoA_{b + 1}"]]
        frames = []
        for j in range(data.n_blades):
            df = columns[(0, j)].rename(columns=lambda c: {"ToA_": "ToA_p1", "AoA_": "AoA_p1"}
                                        .get(c.rstrip("0123456789"), c))
            for p in range(1, len(toas)):
                other = columns[(p, j)].drop(columns="Omega")
                other.columns = ["n", f"ToA_p{p + 1}", f"AoA_p{p + 1}"]
                df = df.merge(other, on="n", how="inner")
            frames.append(get_blade_tip_deflections_from_AoAs(
                pd.DataFrame(df), data.radius_m * 1e6, poly_order=0))
        return frames


def _check_same(data, frames, order, atol):
    worst = 0.0
    for b, frame in enumerate(frames):
        j = order[b]
        assert_allclose(frame["n"].to_numpy(), np.arange(data.revolutions))
        for p in range(data.probes_deg.size):
            ours = data.deflection_um[:, p, j]
            assert_allclose(frame[f"ToA_p{p + 1}"].to_numpy(), data.toa_s[:, p, j], rtol=0,
                            atol=0)
            diff = frame[f"x_p{p + 1}"].to_numpy() - (ours - ours.mean())
            worst = max(worst, np.abs(diff).max())
    assert worst <= atol, worst
    return worst


def test_bladesight_gives_our_tip_deflections():
    """8 blades, bladesight end to end (its blade 1 is our blade 1: blade 0 arrives last in
    a revolution at the 0 deg probe, half a pitch before the OPR pulse)."""
    data = _data(n_blades=8)
    frames = _bladesight_rotor(data)
    assert len(frames) == 8
    _check_same(data, frames, np.argsort(data.nominal_angle()[0, 0]), 1e-6)


def test_bladesight_per_probe_gives_our_tip_deflections_12_blades():
    data = _data()
    _check_same(data, _bladesight_per_probe(data), np.arange(12), 1e-6)


@pytest.mark.xfail(strict=True, reason="bladesight 0.17.0 assemble_rotor_AoA_dfs orders its "
                   "AoA_<b> columns as strings: probes misaligned from 10 blades on")
def test_bladesight_rotor_assembly_from_10_blades():
    data = _data()
    _check_same(data, _bladesight_rotor(data), np.argsort(data.nominal_angle()[0, 0]), 1e-6)


def test_bladesight_with_a_speed_ramp_within_its_constant_speed_error():
    """bladesight takes the speed constant in each revolution: the ramp leaves an error at a
    fixed probe and blade that its mean removal takes out up to its drift over the record."""
    ramp = 2e-4
    data = _data(ramp=ramp)
    bound_um = 1e6 * data.radius_m * (np.pi / 4) * ramp * 2 * ramp * data.revolutions
    worst = _check_same(data, _bladesight_per_probe(data), np.arange(12), bound_um)
    offset_um = 1e6 * data.radius_m * (np.pi / 4) * ramp      # before the mean removal
    assert offset_um > 50 * bound_um and worst > 1e3 * 1e-6     # the ramp is what differs
