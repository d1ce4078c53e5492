"""detune-sim aero: JSON layout, ranges, isolated and alternate spacing, bad input (exit 2)."""
import json
import subprocess
import sys

import numpy as np
import pytest
from numpy.testing import assert_allclose

from detune_sim import cli
from detune_sim.aero.isolated import isolated_coefficients
from detune_sim.ranges import parse_values

FAST = ["--cells", "20", "--periods", "20"]


def _json(argv, capsys):
    assert cli.main(["aero", "--json"] + FAST + argv) == 0
    return json.loads(capsys.readouterr().out)


def test_ranges_include_stop_and_lists():
    assert_allclose(parse_values("-180:180:30", "x"), np.arange(-180, 181, 30))
    assert_allclose(parse_values("0,45,90", "x"), [0, 45, 90])
    assert_allclose(parse_values("12.5", "x"), [12.5])
    for bad in ("1:2", "a:b:c", "5:1:1", "0:1:0", "nan", "1,,2"):
        with pytest.raises(ValueError, match="x"):
            parse_values(bad, "x")


def test_uniform_json_fields(capsys):
    out = _json(["--mach", "1.15", "--stagger", "59.53", "--gap", "0.7889", "--x0", "0.5", "--k", "1.0",
                 "--ibpa", "-180:180:30"], capsys)
    assert "conventions" in out and "time_factor" in out["conventions"]
    res = out["results"]
    assert [r["ibpa_deg"] for r in res] == list(range(-180, 181, 30))
    for r in res:
        for key in ("mach", "stagger_deg", "gap", "x0", "k", "ibpa_deg", "cm", "cl"):
            assert key in r
        assert len(r["cm"]) == 2 and len(r["cl"]) == 2
    assert_allclose(res[0]["cm"], res[-1]["cm"])          # -180 and 180 are the same wave
    assert len(out["resonance_deg"]) == 2
    assert any("-30.00 deg" in w for w in out["warnings"])  # 1.2 deg from a resonance


def test_isolated_json_matches_the_analytic_function(capsys):
    out = _json(["--isolated", "--mach", "1.3", "--k", "0.4", "--x0", "0.25", "--ibpa", "0,90"], capsys)
    cl, cm = isolated_coefficients(1.3, 0.4, 0.25)
    for r in out["results"]:
        assert_allclose(r["cm"], [cm.real, cm.imag])
        assert_allclose(r["cl"], [cl.real, cl.imag])


def test_alternate_spacing_json(capsys):
    out = _json(["--spacing-detuning", "0.133", "--pair-phase", "0:300:60", "--influence", "12"], capsys)
    assert [r["pair_phase_deg"] for r in out["results"]] == [0, 60, 120, 180, 240, 300]
    m = np.array(out["results"][1]["cm_matrix"])
    assert m.shape == (2, 2, 2)
    assert len(out["influence"]["offsets"]) == 6


@pytest.mark.parametrize("argv,word", [
    (["--mach", "1.0"], "mach"), (["--mach", "1.15", "--stagger", "20"], "leading-edge locus"),
    (["--gap", "0"], "gap"), (["--spacing-detuning", "1.0"], "spacing_detuning"),
    (["--x0", "nan"], "x0"), (["--k", "-1"], "k"), (["--k", "inf"], "k"),
    (["--ibpa", "1:0:1"], "--ibpa"), (["--ibpa", "x"], "--ibpa"), (["--mach", "abc"], "mach")])
def test_bad_input_exit_2_one_line(argv, word):
    p = subprocess.run([sys.executable, "-m", "detune_sim.cli", "aero"] + FAST + argv,
                       capture_output=True, text=True)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and word in lines[0] and "Traceback" not in p.stderr
    assert p.stdout == ""


def test_negative_range_after_a_flag(capsys):
    out = _json(["--k", "0.8", "--ibpa", "-90:90:90"], capsys)
    assert [r["ibpa_deg"] for r in out["results"]] == [-90, 0, 90]


def test_accuracy_presets(capsys):
    """--accuracy default is the CLI default; fast is within its stated bound (4e-3 of max |C_M|,
    aero.cascade.PRESET_ERROR) of fine."""
    import json as _json

    from detune_sim.aero.cascade import PRESET_ERROR

    def cm(*extra):
        assert cli.main(["aero", "--k", "1.0", "--ibpa", "-180:180:30", "--json", *extra]) == 0
        rows = _json.loads(capsys.readouterr().out)["results"]
        return np.array([complex(r["cm"][0], r["cm"][1]) for r in rows])

    default, fast, fine = cm(), cm("--accuracy", "fast"), cm("--accuracy", "fine")
    np.testing.assert_array_equal(cm("--accuracy", "default"), default)
    assert np.abs(fast - fine).max() <= PRESET_ERROR["fast"] * np.abs(fine).max()
    assert np.abs(default - fine).max() <= PRESET_ERROR["default"] * np.abs(fine).max()


# ---------------------------------------------------------------- motion, tables, warnings
def _solver(spacing=0.0, k=1.0, period=None):
    from detune_sim.aero.cascade import CascadeSolver, Discretisation
    from detune_sim.geometry import Cascade
    return CascadeSolver(Cascade(spacing_detuning=spacing), k,
                         Discretisation(cells=20, periods=20), period=period)


def _run(argv):
    """(stdout, stderr) of the command in a fresh process (exit 0)."""
    p = subprocess.run([sys.executable, "-m", "detune_sim.cli", "aero"] + FAST + argv,
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    return p.stdout, p.stderr


@pytest.mark.parametrize("motion", ["pitch", "plunge"])
def test_motion_json_is_the_solver_in_the_stated_conventions(motion, capsys):
    out = _json(["--k", "0.8", "--ibpa", "-90:90:45"] + (["--motion", motion] if motion == "plunge"
                                                          else []), capsys)
    assert out["motion"] == motion
    assert "plunge" in out["conventions"]["cl"] and "per rad" in out["conventions"]["cm"]
    r = _solver(k=0.8).tuned(np.radians([-90, -45, 0, 45, 90]), motion=motion)
    assert_allclose([x["cm"] for x in out["results"]], np.stack([r.cm.real, r.cm.imag], 1),
                    rtol=1e-13)
    assert_allclose([x["cl"] for x in out["results"]], np.stack([r.cl.real, r.cl.imag], 1),
                    rtol=1e-13)


def test_plunge_pair_json(capsys):
    out = _json(["--spacing-detuning", "0.133", "--pair-phase", "0,120", "--motion", "plunge"],
                capsys)
    r = _solver(0.133).pair(np.radians([0.0, 120.0]), motion="plunge")
    got = np.array([x["cl_matrix"] for x in out["results"]])
    assert_allclose(got[..., 0] + 1j * got[..., 1], r.cl_matrix, rtol=1e-13)


def test_pitch_table_keeps_its_layout_and_warnings_go_to_stderr():
    """The pitch table as before (header, rows), the resonance warning on stderr only."""
    out, err = _run(["--k", "1.0", "--ibpa", "-60:0:30"])
    lines = out.splitlines()
    assert lines[1] == ("# C_M on 1/2 rho U^2 c^2 about x0, LE up, per rad; time factor "
                        "exp(+i omega t); Im C_M > 0 destabilising")
    assert lines[3].split() == ["ibpa_deg", "Re", "C_M", "Im", "C_M", "Re", "C_L", "Im", "C_L",
                                "wave"]
    rows = [l.split() for l in lines[4:]]
    r = _solver().tuned(np.radians([-60.0, -30.0, 0.0]))
    assert_allclose([[float(v) for v in row[1:5]] for row in rows],
                    np.stack([r.cm.real, r.cm.imag, r.cl.real, r.cl.imag], 1), atol=6e-6)
    assert "warning" not in out
    assert "warning: phase -30.00 deg" in err and len(err.strip().splitlines()) == 1


def test_plunge_table_states_its_units():
    out, _ = _run(["--k", "1.0", "--ibpa", "0", "--motion", "plunge"])
    assert "plunge h normal to the chord, +y" in out and "per unit h/c" in out
    r = _solver().tuned([0.0], motion="plunge")
    row = [float(v) for v in out.splitlines()[4].split()[1:5]]
    assert_allclose(row, [r.cm[0].real, r.cm[0].imag, r.cl[0].real, r.cl[0].imag], atol=6e-6)


def _table(text, start):
    """Rows of numbers after the line that starts with `start` up to a blank or comment line."""
    lines = text.splitlines()
    i = next(j for j, l in enumerate(lines) if l.startswith(start))
    rows = []
    for line in lines[i + 1:]:
        if not line.strip() or line.startswith("#"):
            break
        rows.append(line)
    return rows


@pytest.mark.parametrize("motion", ["pitch", "plunge"])
def test_pressure_table(motion):
    """--pressure without --json: per phase an aligned table x, Re/Im Cp upper and lower, the
    values of the JSON (which has the cell edges) to its 5 decimals."""
    args = ["--k", "1.0", "--ibpa", "0,60", "--pressure", "--motion", motion]
    out, _ = _run(args)
    js, _ = _run(args + ["--json"])
    blocks = json.loads(js)["pressure"]
    assert "use --json" not in out
    for block in blocks:
        rows = _table(out, f"# phase {block['phase_deg']:.2f} deg, reference blade")
        assert rows[0].split() == ["x", "Re", "Cp_up", "Im", "Cp_up", "Re", "Cp_lo", "Im", "Cp_lo"]
        body = rows[1:]
        assert len({len(r) for r in rows}) == 1                    # aligned columns
        blade = block["blades"][0]
        x = np.array(blade["x_edges"])
        assert len(body) == x.size - 1
        vals = np.array([[float(v) for v in r.split()] for r in body])
        assert_allclose(vals[:, 0], 0.5 * (x[1:] + x[:-1]), atol=6e-6)
        assert_allclose(vals[:, 1:3], blade["cp_upper"], atol=6e-6)
        assert_allclose(vals[:, 3:5], blade["cp_lower"], atol=6e-6)


def test_pressure_json_has_the_incident_tail():
    from detune_sim.aero.cascade import CascadeSolver, Discretisation
    from detune_sim.geometry import Cascade
    js, _ = _run(["--k", "1.0", "--ibpa", "0", "--pressure", "--json"])
    blade = json.loads(js)["pressure"][0]["blades"][0]
    sp = CascadeSolver(Cascade(), 1.0, Discretisation(cells=20, periods=20)).surface_pressure(
        0.0, incident_tail=True)[0]
    assert_allclose(np.array(blade["cp_upper"]) @ [1, 1j], sp.cp_upper, rtol=1e-12)


def test_influence_table_uniform_and_alternate():
    """--influence N: an aligned table (m, Re, Im C_M), pair rows (odd, even reference blade)
    for alternate spacing, no Python lists; the values of the JSON to 4 significant digits."""
    for argv, n_rows in ((["--ibpa", "0", "--influence", "6"], 6),
                         (["--spacing-detuning", "0.133", "--pair-phase", "0", "--influence",
                           "8"], 8)):
        out, _ = _run(argv + ["--motion", "plunge"])
        js, _ = _run(argv + ["--motion", "plunge", "--json"])
        inf = json.loads(js)["influence"]
        assert "[" not in out.split("# influence")[1]
        head = "   m       Re C_M" if n_rows == 6 else "   m blade"
        rows = _table(out, head)
        assert len(rows) == n_rows and len({len(r) for r in rows}) == 1
        vals = np.array([[float(v) for v in r.split() if v not in ("odd", "even")] for r in rows])
        assert_allclose(vals[:, 0], np.repeat(inf["offsets"], 1 if n_rows == 6 else 2))
        cm = np.array(inf["cm"])
        want = cm.reshape(len(rows), -1) if n_rows == 6 else cm.reshape(len(rows), 4)
        assert_allclose(vals[:, 1:], want, rtol=1e-4, atol=1e-12)
        assert "plunge" in out.split("# influence")[1].splitlines()[0]


def test_isolated_prints_one_row():
    from detune_sim.aero.isolated import isolated_coefficients
    out, _ = _run(["--isolated", "--mach", "1.3", "--k", "0.4", "--x0", "0.25", "--motion",
                   "plunge"])
    lines = [l for l in out.splitlines() if not l.startswith("#")]
    assert len(lines) == 2 and lines[0].split() == ["Re", "C_M", "Im", "C_M", "Re", "C_L", "Im",
                                                    "C_L"]
    cl, cm = isolated_coefficients(1.3, 0.4, 0.25, "plunge")
    assert_allclose([float(v) for v in lines[1].split()], [cm.real, cm.imag, cl.real, cl.imag],
                    atol=6e-6)
    assert "independent of the interblade phase" in out


def test_under_resolved_chord_warns_on_stderr():
    """k = 1000 with 20 cells: 0.03 cells per wavelength 2 pi beta^2 / (k M^2) of the pressure
    jump (the criterion: 16, aero.cascade.MIN_CELLS_PER_WAVELENGTH); k = 1 with 20 cells (31 per
    wavelength, 0.27 rad per kernel node interval) is resolved: no warning."""
    _, err = _run(["--k", "1000", "--cells", "20", "--periods", "10", "--ibpa", "0"])
    assert "under-resolved at k = 1000" in err and ">= 10443 cells" in err
    _, err = _run(["--k", "1", "--cells", "20", "--ibpa", "0"])
    assert "under-resolved" not in err


@pytest.mark.parametrize("argv,word", [(["--motion", "bend"], "--motion"),
                                       (["--motion", "plunge", "--influence", "1"], "--influence")])
def test_bad_motion_input_exit_2_one_line(argv, word):
    p = subprocess.run([sys.executable, "-m", "detune_sim.cli", "aero"] + FAST + argv,
                       capture_output=True, text=True)
    assert p.returncode == 2 and p.stdout == ""
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and word in lines[0] and "Traceback" not in p.stderr
