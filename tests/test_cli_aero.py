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
