"""Virtual blade tip timing: probes on the casing see each blade once per revolution.

* ``config``: the rig (``TipTimingConfig``, ``from_dict`` for a rotor file's ``[tip_timing]``
  table, ``parse_probes`` for ``--tip-timing 0,37,95,162``).
* ``probes``: synthesis: the time of arrival of every blade at every probe per revolution from a
  blade-motion record, and the tip deflection it implies (``synthesize`` -> ``TipTimingData``).
* ``analysis``: flutter from the probe data alone: frequency (aliasing resolved by the probes'
  unequal spacing), interblade phase (circumferential fit), damping (growth).
* ``cli``: ``detune-sim btt ...``.

The physics core does not import this package; it imports numpy/scipy only (telemetry is in
``detune_sim.telemetry``, bladesight only in the test that compares with it).
"""
