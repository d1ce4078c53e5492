"""Unsteady aerodynamics of supersonic flat-plate cascades (see README, 'Aerodynamic method')."""
