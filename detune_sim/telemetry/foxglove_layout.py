"""The Foxglove layout shipped as docs/foxglove/detune_sim.json, in the format Foxglove's
"Export layout" writes and "Import from file" reads (configById, layout, globalVariables,
userNodes, playbackConfig; panels "Type!id").  It reads the same topics live (run --foxglove,
the rotor node's foxglove_port) and from an MCAP log:

* blade angles: /blade_states.position[j], one series per blade, named blade_00 ...
* modal damping d: /modal_damping.data[j] (identified, sliding window) and /modal_damping_eig
  .data[j] (the model, dotted), with the d = 0 boundary drawn from the eigenvalue messages'
  layout.data_offset, which is 0 in every detune_sim message;
* diagnostics: the summary of /diagnostics and the detail of the model's flutter margin;
* the rotor config: /rotor_config (JSON text).

``python -m detune_sim.telemetry.foxglove_layout > docs/foxglove/detune_sim.json`` regenerates
the file (tests/test_foxglove.py holds them equal); ``... --bending >
docs/foxglove/detune_sim_bending.json`` the bending-torsion rotor's (the torsion angles from
/blade_states.position[N + j], the bending h from position[j], 2N modes;
tests/test_bending_run.py).
"""
import json

from .mcap_writer import HARDWARE_ID, blade_names

PALETTE = ("#4e98e2", "#f5774d", "#f7df71", "#5cd6a9", "#a395e2", "#f0a7c8",
           "#6ab04c", "#e056fd", "#22a6b3", "#be2edd", "#eb4d4b", "#95afc0")
WINDOW_S = 400.0          # sliding time window: a default run (400 tau = 400 s simulated)


def _series(value, label, color, **style):
    return {"value": value, "enabled": True, "timestampMethod": "receiveTime", "label": label,
            "color": color, **style}


def _plot(title, paths, y_label):
    return {"foxglovePanelTitle": title, "paths": paths, "showLegend": True,
            "legendDisplay": "left", "showPlotValuesInLegend": True, "showXAxisLabels": True,
            "showYAxisLabels": True, "isSynced": True, "xAxisVal": "timestamp",
            "timeWindowMode": "sliding", "followingViewWidth": WINDOW_S,
            "xAxisLabel": "simulated time [s] (tau with the default scales)",
            "yAxisLabel": y_label}


def layout(n_blades: int = 12, bending: bool = False) -> dict:
    """The layout for a rotor of n_blades (the modes are as many as the blades); bending: a
    bending-torsion rotor's (joints blade_NN/bending then blade_NN/torsion, 2N modes; the
    bending in h/c, m with [scales])."""
    n_modes = 2 * n_blades if bending else n_blades
    color = [PALETTE[j % len(PALETTE)] for j in range(n_modes)]
    first = n_blades if bending else 0          # the torsion joints' index
    angles = [_series(f"/blade_states.position[{first + j}]", name, color[j])
              for j, name in enumerate(blade_names(n_blades))]
    damping = [_series(f"/modal_damping.data[{j}]", f"mode {j} (identified)", color[j])
               for j in range(n_modes)]
    damping += [_series(f"/modal_damping_eig.data[{j}]", f"mode {j} (model)", color[j],
                        lineStyle="dotted") for j in range(n_modes)]
    damping.append(_series("/modal_damping_eig.layout.data_offset",
                           "d = 0: flutter boundary (d > 0 unstable)", "#000000",
                           lineStyle="dashed", lineSize=2))
    config = {
        "Plot!bladeangles": _plot("Blade torsion angles", angles, "angle [rad], LE up"),
        "Plot!modaldamping": _plot("Modal damping d (mode j: layout.dim[1].label; d > 0 "
                                   "flutters)", damping, "d"),
        "DiagnosticSummary!rotor": {"foxglovePanelTitle": "Diagnostics", "topicToRender":
                                    "/diagnostics", "pinnedIds": [], "hardwareIdFilter": "",
                                    "sortByLevel": True},
        "DiagnosticStatusPanel!margin": {"foxglovePanelTitle": "Flutter margin (model)",
                                         "topicToRender": "/diagnostics",
                                         "selectedHardwareId": HARDWARE_ID,
                                         "selectedName": f"{HARDWARE_ID}: modal damping (eigen)",
                                         "numericPrecision": 6},
        "RawMessages!rotorconfig": {"foxglovePanelTitle": "Rotor config", "topicPath":
                                    "/rotor_config", "diffEnabled": False,
                                    "diffMethod": "custom", "diffTopicPath": "",
                                    "showFullMessageForDiff": False, "expansion": "all"},
    }
    plots = {"direction": "column", "first": "Plot!bladeangles", "second": "Plot!modaldamping"}
    if bending:
        config["Plot!bladebending"] = _plot(
            "Blade bending h", [_series(f"/blade_states.position[{j}]", name, color[j])
                                for j, name in enumerate(blade_names(n_blades))],
            "h [h/c, or m with [scales]], +y towards the next blade")
        plots = {"direction": "column", "splitPercentage": 33, "first": "Plot!bladeangles",
                 "second": {"direction": "column", "first": "Plot!bladebending",
                            "second": "Plot!modaldamping"}}
    tree = {"direction": "row", "splitPercentage": 62,
            "first": plots,
            "second": {"direction": "column", "splitPercentage": 40,
                       "first": "DiagnosticSummary!rotor",
                       "second": {"direction": "column", "first": "DiagnosticStatusPanel!margin",
                                  "second": "RawMessages!rotorconfig"}}}
    return {"configById": config, "globalVariables": {}, "userNodes": {},
            "playbackConfig": {"speed": 1}, "layout": tree}


def layout_json(n_blades: int = 12, bending: bool = False) -> str:
    return json.dumps(layout(n_blades, bending), indent=2) + "\n"


if __name__ == "__main__":
    import sys
    sys.stdout.write(layout_json(bending="--bending" in sys.argv[1:]))
