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


def test_live_rotor_substeps_in_chunks_give_the_one_call_sample():
    """LiveRotor steps in calls of at most model.CHUNK (below the stepper's block): the sample
    is the one a single call of all the substeps gives, to rounding."""
    from ros_node.model import CHUNK, LiveRotor, Planner, model_spec
    params = replace(RotorParams(), aero_model="synthetic", real_time_factor=1000.0).validate()
    planner = Planner()
    try:
        fit = planner.fit(model_spec(params))
    finally:
        planner.close()
    live, ref = LiveRotor(params, fit), LiveRotor(params, fit)
    assert live.substeps > 2 * CHUNK
    for _ in range(3):
        sample = live.advance()
        whole = ref.sim.step(ref.substeps)
        np.testing.assert_allclose(sample.angle[0], whole.angle[-1], rtol=1e-12, atol=1e-15)
