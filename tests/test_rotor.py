"""The rotor file (issue 18): the shipped paper cases, round trips, and the bad-file catalog
through the command users run (`detune-sim rotor check FILE`)."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from detune_sim import cases, cli
from detune_sim.conventions import Scales
from detune_sim.errors import BadInput
from detune_sim.geometry import Cascade
from detune_sim.rotor import Rotor, RotorStructure, random_mistuning
from detune_sim.rotorfile import describe

ROOT = Path(__file__).resolve().parents[1]
GOOD = """name = "test rotor"
blades = 12

[flow]
mach = 1.3

[cascade]
stagger_deg = 60.0
gap = 0.75
elastic_axis = 0.4

[structure]
mass_ratio = 150.0
r_alpha = 0.5774
damping_g = 0.002
pattern = "tuned"
"""


@pytest.mark.parametrize("case", [1, 2, 3, 4, 5])
def test_shipped_case_files_are_the_calibrated_paper_cases(case):
    """The files are data: they must describe exactly the machine cases.build makes."""
    rotor = Rotor.paper(case)
    cascade, structure = cases.build(case, cases.CALIBRATED)
    assert rotor.cascade == cascade and rotor.structure == structure
    assert rotor.n_blades == 12 and rotor.k == 1.0 and rotor.paper_case() == case
    assert cases.paper_rotor(case).same_machine(rotor)
    assert not cases.paper_rotor(case, cases.DEFAULTS).same_machine(rotor)   # x0 = 0.5


ROTORS = {
    "template": lambda: Rotor.from_toml(ROOT / "detune_sim" / "rotors" / "template.toml"),
    "per-blade": lambda: Rotor(Cascade(1.25, 55.0, 0.9, 0.4), RotorStructure(
        np.linspace(90, 110, 12), np.full(12, 0.55), random_mistuning(12, 0.02, 7).freq_ratio,
        np.linspace(0.0, 0.003, 12)), name='odd "quoted" \\ name', k=0.8),
    "alternate both": lambda: Rotor(Cascade(1.15, 59.53, 0.7889, 0.3, -0.1),
                                    RotorStructure.alternate(24, 0.06, "even", 120.0, 0.6, 0.001),
                                    scales=Scales(0.05, 350.0)),
    "48 blades": lambda: Rotor(Cascade(1.3, 60.0, 0.75, 0.4), RotorStructure.tuned(48, 150.0)),
}


@pytest.mark.parametrize("name", sorted(ROTORS))
def test_rotor_file_round_trip(name, tmp_path):
    rotor = ROTORS[name]()
    assert Rotor.from_text(rotor.to_toml()) == rotor
    path = tmp_path / "r.toml"
    path.write_text(rotor.to_toml())
    again = Rotor.from_toml(path)
    assert again == rotor and again.to_toml() == rotor.to_toml()
    for n in (1, 2, 3, 4, 5):
        assert Rotor.from_text(Rotor.paper(n).to_toml()) == Rotor.paper(n)


def test_rotor_check_describes_the_rotor(tmp_path, capsys):
    path = tmp_path / "r.toml"
    path.write_text(GOOD)
    assert cli.main(["rotor", "check", str(path)]) == 0
    out = capsys.readouterr().out
    assert "blades 12" in out and "+30" in out and "spacing uniform" in out
    assert "paper case: none" in out and "acoustic-resonance crossings" in out
    info = describe(Rotor.paper(5))
    assert info["paper_case"] == 5 and info["spacing"].startswith("alternate, d = 0.133")
    assert info["frequencies"] == "alternate: even blades 1.04, odd blades 0.96"   # even high
    assert all(0.5 <= c["k"] <= 1.6 for c in info["crossings"]) and info["crossings"]


def test_rotor_new_writes_a_file_that_checks(tmp_path, capsys):
    for args in ([], ["--case", "4"]):
        path = tmp_path / f"new{len(args)}.toml"
        assert cli.main(["rotor", "new", str(path), *args]) == 0
        rotor = Rotor.from_toml(path)
        assert (rotor.paper_case() == 4) if args else rotor.n_blades == 24
    assert cli.main(["rotor", "new", str(path)]) == 2                  # exists
    assert "exists" in capsys.readouterr().err


def _edit(text, old, new):
    assert old in text
    return text.replace(old, new)


# (what is wrong, the file's text, words the one-line message must hold)
CATALOG = [
    ("unknown key", _edit(GOOD, "mach = 1.3", "mach_number = 1.3"),
     ["r.toml:5:", "[flow] mach_number", "unknown key", "did you mean mach"]),
    ("unknown table", _edit(GOOD, "[structure]", "[structur]"),
     ["structur", "unknown key", "did you mean structure"]),
    ("wrong type", _edit(GOOD, "blades = 12", 'blades = "twelve"'),
     ["r.toml:2:", "blades", "an integer in [2, 128]", "'twelve'"]),
    ("bool for a number", _edit(GOOD, "gap = 0.75", "gap = true"),
     ["[cascade] gap", "a number > 0", "True"]),
    ("list of the wrong length", _edit(GOOD, "mass_ratio = 150.0", "mass_ratio = [150.0, 151.0]"),
     ["r.toml:13:", "[structure] mass_ratio", "has 2 values for 12 blades"]),
    ("non-positive mass ratio", _edit(GOOD, "mass_ratio = 150.0", "mass_ratio = -1.0"),
     ["[structure] mass_ratio", "a number > 0", "-1.0"]),
    ("subsonic", _edit(GOOD, "mach = 1.3", "mach = 0.9"),
     ["r.toml:5:", "[flow] mach", "> 1", "0.9"]),
    ("supersonic axial component", _edit(GOOD, "mach = 1.3", "mach = 2.5"),
     ["[flow] mach", "axial Mach number", "1.2500", "must be < 1"]),
    ("odd blades, alternate frequencies",
     _edit(_edit(GOOD, "blades = 12", "blades = 11"), 'pattern = "tuned"',
           'pattern = "alternate"\ndetuning = 0.08'),
     ["[structure] pattern", "alternate needs an even blade count", "11"]),
    ("odd blades, alternate spacing",
     _edit(_edit(GOOD, "blades = 12", "blades = 13"), "elastic_axis = 0.4",
           "elastic_axis = 0.4\nspacing_detuning = 0.1"),
     ["[cascade] spacing_detuning", "even blade count", "13"]),
    ("frequencies and pattern", _edit(GOOD, 'pattern = "tuned"',
                                      'pattern = "tuned"\nfrequencies = [1.0]'),
     ["[structure] pattern", "either frequencies", "not both"]),
    ("pattern key of another pattern", _edit(GOOD, 'pattern = "tuned"', 'pattern = "tuned"\nstd = 0.02'),
     ["[structure] std", "pattern = \"random\""]),
    ("missing key", _edit(GOOD, "gap = 0.75\n", ""), ["missing [cascade] gap", "> 0"]),
    ("TOML syntax", _edit(GOOD, "gap = 0.75", "gap = = 0.75"),
     ["r.toml:9", "not valid TOML", "line 9"]),
]


@pytest.mark.parametrize("what, text, words", CATALOG, ids=[c[0] for c in CATALOG])
def test_bad_rotor_files(what, text, words, tmp_path, capsys):
    path = tmp_path / "r.toml"
    path.write_text(text)
    assert cli.main(["rotor", "check", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    for w in words:
        assert w in err, (w, err)
    with pytest.raises(BadInput):
        Rotor.from_toml(path)


def test_missing_rotor_file_before_any_work(tmp_path):
    """Through a fresh process, as a user meets it: exit 2, one line, nothing written."""
    for cmd in (["rotor", "check"], ["stability"], ["run", "--out", str(tmp_path / "x")]):
        done = subprocess.run([sys.executable, "-m", "detune_sim.cli", *cmd,
                               str(tmp_path / "nope.toml")], capture_output=True, text=True,
                              cwd=ROOT, timeout=120)
        assert done.returncode == 2 and "nope.toml: no such file" in done.stderr, done.stderr
        assert len(done.stderr.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def test_rotor_file_and_case_are_exclusive(tmp_path, capsys):
    path = tmp_path / "r.toml"
    path.write_text(GOOD)
    assert cli.main(["stability", str(path), "--case", "1"]) == 2
    assert "not both" in capsys.readouterr().err
    assert cli.main(["stability", str(path), "--defaults"]) == 2
    assert "--defaults applies to --case" in capsys.readouterr().err
    assert cli.main(["stability"]) == 2
    assert "give a rotor file" in capsys.readouterr().err
