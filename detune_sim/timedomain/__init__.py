"""Time-domain rotor model: per-group rational fits of A(s) (vector fitting), the real state
space in tau = U t / c, exact discretisation with dense and block steppers, excitations, a
Simulator.  Names are imported on first use (PEP 562), so that a light submodule such as
``excitation`` can be imported without scipy."""
import importlib

_EXPORTS = {
    "excitation": ("BladeState", "EngineOrderForcing", "Kick", "pluck", "random_state",
                   "travelling_wave", "white_noise", "EXCITATIONS"),
    "integrate": ("MAX_OMEGA_DT", "Stepper", "check_time_step"),
    "plan": ("fit_aero",),
    "rfa": ("GroupFit", "RotorFit", "band_for", "fit_rotor", "sample_points"),
    "simulator": ("Scales", "Simulator", "StateBlock", "simulate"),
    "statespace": ("Modes", "StateSpaceModel", "build_state_space"),
}
_WHERE = {name: module for module, names in _EXPORTS.items() for name in names}
__all__ = sorted(_WHERE)


def __getattr__(name):
    if name not in _WHERE:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
    globals()[name] = value
    return value
