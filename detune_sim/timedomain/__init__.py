"""Time-domain rotor model: per-group rational fits of A(s) (vector fitting), the real state
space in tau = U t / c, exact discretisation with a block stepper, excitations, a Simulator."""
from .excitation import (BladeState, EngineOrderForcing, Kick, pluck, random_state,
                         travelling_wave, white_noise)
from .integrate import MAX_OMEGA_DT, Stepper, check_time_step
from .rfa import GroupFit, RotorFit, band_for, fit_rotor, sample_points
from .simulator import Scales, Simulator, StateBlock, simulate
from .statespace import Modes, StateSpaceModel, build_state_space

__all__ = ["BladeState", "EngineOrderForcing", "Kick", "pluck", "random_state", "travelling_wave",
           "white_noise", "MAX_OMEGA_DT", "Stepper", "check_time_step", "GroupFit", "RotorFit",
           "band_for", "fit_rotor", "sample_points", "Scales", "Simulator", "StateBlock",
           "simulate", "Modes", "StateSpaceModel", "build_state_space"]
