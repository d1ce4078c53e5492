"""Telemetry of detune_sim runs: MCAP (ROS 2 profile) and Rerun logs, and their replay.

Names are imported on first use, so the MCAP side does not pay for importing rerun.
"""
import importlib

_MODULES = {
    "mcap_writer": ["TOPICS", "DampingThresholds", "TelemetryWriter", "assess_damping",
                    "write_mcap"],
    "replay": ["NoTipTiming", "ReplayMessage", "ReplaySummary", "TelemetryFileError",
               "TelemetryFormatError", "read_tip_timing",
               "TelemetryRecoveryWarning", "iter_replay", "mcap_to_rerun", "replay_summary"],
    "rerun_log": ["RerunLogger", "RerunOptions", "dashboard", "log_record", "open_recording",
                  "write_rrd"],
}
_WHERE = {name: module for module, names in _MODULES.items() for name in names}
__all__ = list(_WHERE)


def __getattr__(name: str):
    if name not in _WHERE:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
