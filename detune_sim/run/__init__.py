"""A time-domain run of a rotor: ``detune-sim run`` and ``simulate(rotor, k, ...)``.

config (RunConfig: rotor, operating point, excitation) -> setup (tables, fit, Simulator) ->
streaming (blocks into the sinks: parts, MCAP, Rerun; online identification) -> summary
(RunResult: every mode by every method, the verdict).  batch: the same in memory.
"""
from .batch import result_of, run, save, simulate
from .config import Excitation, RunConfig
from .online import OnlineIdentification, mode_band
from .outputs import (FORMATS, STREAM_FORMATS, check_outputs, check_space, describe_existing,
                      estimate_size, output_paths, writable_location)
from .parts import PartsWriter, load_parts
from .setup import WORKERS, Setup, prepare
from .signals import RunInterrupted, SignalGuard
from .streaming import stream
from .summary import ModeSummary, RunResult, Verdict, references

__all__ = ["Excitation", "FORMATS", "ModeSummary", "OnlineIdentification", "PartsWriter",
           "RunConfig", "RunInterrupted", "RunResult", "STREAM_FORMATS", "Setup", "SignalGuard",
           "Verdict", "WORKERS", "check_outputs", "check_space", "describe_existing",
           "estimate_size", "load_parts", "mode_band", "output_paths", "prepare", "references",
           "result_of", "run", "save", "simulate", "stream", "writable_location"]
