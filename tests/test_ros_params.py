"""The rotor node's parameters without ROS: every paper case starts with its own defaults."""
from dataclasses import replace

import numpy as np
import pytest

from detune_sim.rotor import Rotor
from ros_node.params import RotorParams, rotor_defaults


@pytest.mark.parametrize("case", [1, 2, 3, 4, 5])
def test_paper_case_defaults_leave_the_rotor_as_it_is(case):
    """Case 5's stiffer set is the even blades: its defaults raised 'detuning must be in
    [0, 2)' (the odd set taken for the stiffer one), so `-p case:=5` did not start."""
    paper = Rotor.paper(case)
    params = replace(RotorParams(), case=case, **rotor_defaults(paper)).validate()
    rotor = params.rotor()
    assert np.array_equal(rotor.structure.freq_ratio, paper.structure.freq_ratio)
    assert rotor.cascade == paper.cascade
