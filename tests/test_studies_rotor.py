"""`detune-sim study ... --rotor FILE`: the file's rotor is the base the study perturbs (issue
18).  A paper case's file gives the case's own numbers; a rotor outside the paper (8 blades,
per-blade mass ratios, alternate spacing) runs every study.  In-process scheduler, coarse tables."""
import json

import numpy as np
import pandas as pd
import pytest

pytest.importorskip("distributed")

from detune_sim import cli  # noqa: E402
from detune_sim.rotor import Rotor  # noqa: E402

BASE = ["--k", "0.95:1.05:0.05", "--cells", "20", "--periods", "20", "--scheduler",
        "synchronous", "--json", "--no-plot"]
FILE = """name = "eight blades"
blades = 8
[flow]
mach = 1.2
[cascade]
stagger_deg = 58.0
gap = 0.8
elastic_axis = 0.35
spacing_detuning = 0.1
[structure]
mass_ratio = [150.0, 160.0, 150.0, 160.0, 150.0, 160.0, 150.0, 160.0]
r_alpha = 0.55
damping_g = 0.001
pattern = "alternate"
detuning = 0.04
high = "even"
"""


def _study(argv, capsys):
    assert cli.main(["study", *argv, *BASE]) == 0
    return json.loads(capsys.readouterr().out)


def test_a_paper_case_file_is_the_case(tmp_path, capsys):
    path = tmp_path / "c3.toml"
    path.write_text(Rotor.paper(3).to_toml())
    args = ["mistuning", "--sigma", "0.01", "--samples", "20"]
    by_file = _study(args + ["--rotor", str(path), "--out", str(tmp_path / "f")], capsys)
    by_case = _study(args + ["--case", "3", "--out", str(tmp_path / "c")], capsys)
    assert by_file["case"] == 3 and by_file["summary"] == by_case["summary"]
    assert by_file["case_least_damping"] == by_case["case_least_damping"]
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "f" / "samples"),
                                  pd.read_parquet(tmp_path / "c" / "samples"))


def test_every_study_on_a_rotor_outside_the_paper(tmp_path, capsys):
    path = tmp_path / "eight.toml"
    path.write_text(FILE)
    rotor = Rotor.from_toml(path)
    m = _study(["mistuning", "--rotor", str(path), "--sigma", "0.01", "--samples", "16",
                "--out", str(tmp_path / "m")], capsys)
    assert m["case"] is None and m["rotor"] == "eight blades" and m["summary"][0]["n"] == 16
    frame = pd.read_parquet(tmp_path / "m" / "samples")
    f = frame[[f"freq_{j:02d}" for j in range(8)]].to_numpy()
    # f = the rotor's own frequencies + sigma z: the alternate pattern is the mean
    assert abs(np.mean(f - rotor.structure.freq_ratio)) < 0.01
    p = _study(["map", "--rotor", str(path), "--vary", "mu=140,170", "--out",
                str(tmp_path / "p")], capsys)
    assert p["rotor"] == "eight blades"
    import xarray as xr
    ds = xr.open_zarr(tmp_path / "p" / "map.zarr")
    assert ds.least_damping.shape == (2,) and json.loads(ds.attrs["parameters_fixed"])["blades"] == 8
    o = _study(["optimise", "--rotor", str(path), "--pattern", "alternate", "--max-detuning",
                "0.05", "--popsize", "3", "--maxiter", "2", "--out", str(tmp_path / "o")], capsys)
    assert o["case"] is None and "rotor" in o["paper_cases"]
    assert len(o["best"]["freq_ratio"]) == 8 and o["best"]["spacing_detuning"] == 0.1


def test_rotor_and_case_are_exclusive(tmp_path, capsys):
    path = tmp_path / "eight.toml"
    path.write_text(FILE)
    assert cli.main(["study", "map", "--rotor", str(path), "--case", "2", "--out",
                     str(tmp_path / "x")]) == 2
    assert "not both" in capsys.readouterr().err
    assert cli.main(["study", "map", "--rotor", str(tmp_path / "nope.toml"), "--out",
                     str(tmp_path / "x")]) == 2
    assert "nope.toml: no such file" in capsys.readouterr().err
