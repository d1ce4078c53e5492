"""Time-domain rotor model: Roger rational fit of A(k), state space in tau = U t / c, exact
discretisation with a block stepper, excitations, and a streaming Simulator."""
from .excitation import (BladeState, EngineOrderForcing, Kick, pluck, random_state,
                         travelling_wave, white_noise)
from .integrate import MAX_OMEGA_DT, Stepper, check_time_step
from .rfa import RationalFit, fit_rational, fit_rational_samples
from .simulator import Scales, Simulator, StateBlock, simulate
from .statespace import Modes, StateSpaceModel, build_state_space

__all__ = ["BladeState", "EngineOrderForcing", "Kick", "pluck", "random_state", "travelling_wave",
           "white_noise", "MAX_OMEGA_DT", "Stepper", "check_time_step", "RationalFit",
           "fit_rational", "fit_rational_samples", "Scales", "Simulator", "StateBlock", "simulate",
           "Modes", "StateSpaceModel", "build_state_space"]
