"""detune_sim's error classes and the exit status of each (every command; README 'Exit status').

* ``BadInput`` (a ValueError): an option, a parameter or a rotor file out of its valid range;
  raised before any expensive work, nothing written.  Exit 2.
* ``ComputationFailed`` (an ArithmeticError): a numerical method did not give a usable answer
  (non-finite aerodynamics, a fit that cannot be made stable, ...).  Exit 4.  Raised as
  ``NotConverged`` (also a RuntimeError) or ``BadNumbers`` (also a ValueError), so that the
  callers that caught those before still do; numpy's LinAlgError reaching the command line
  exits 4 too (it is a ValueError in numpy, not bad input).
* ``IOFault`` (an OSError): reading or writing failed (disk full, a file vanished); what was
  written before stays valid.  Exit 5.
* ``ClusterLost``: the Dask scheduler went away during a study (or a task's workers kept
  dying); the blocks already written are kept and ``--resume`` continues.  Exit 6.
* Any other OSError reaching the command line (a write that failed) is an I/O fault: exit 5.

A plain ValueError from the library is bad input too (the physics objects validate with it).
"""

EXIT_OK = 0
EXIT_FAILURE = 1            # an unexpected error (a bug): the traceback is printed
EXIT_BAD_INPUT = 2
EXIT_ANALYSIS = 3           # `run`: simulation and files complete, an analysis step failed
EXIT_COMPUTATION = 4
EXIT_IO = 5
EXIT_CLUSTER_LOST = 6
EXIT_SIGNAL_BASE = 128      # stopped by signal N: 128 + N (SIGINT 130, SIGTERM 143, SIGPIPE 141)


class DetuneSimError(Exception):
    """Base of detune_sim's own errors; ``exit_status`` is what the command line returns."""

    exit_status = EXIT_FAILURE


class BadInput(DetuneSimError, ValueError):
    """An input outside its valid range; the message names the option / key and the range."""

    exit_status = EXIT_BAD_INPUT


class ComputationFailed(DetuneSimError, ArithmeticError):
    """A computation that did not give a usable result."""

    exit_status = EXIT_COMPUTATION


class NotConverged(ComputationFailed, RuntimeError):
    """An iteration that did not converge (p-k); a RuntimeError too, as before: callers fall
    back to another method on it (plan.cut_leans, statespace, continuation)."""


class BadNumbers(ComputationFailed, ValueError):
    """A computation whose numbers are unusable (non-finite aerodynamics, a model that is not
    block diagonal, an identification that finds no modes); a ValueError too, as before: the
    callers that report an analysis step's failure and go on (run's analyses, the ROS nodes)
    catch it as one."""


class IOFault(DetuneSimError, OSError):
    """Reading or writing failed; what was written before is valid."""

    exit_status = EXIT_IO


class ClusterLost(DetuneSimError):
    """The Dask scheduler (or every worker) was lost mid-study; written blocks are kept."""

    exit_status = EXIT_CLUSTER_LOST


class Interrupted(KeyboardInterrupt):
    """Stopped by SIGINT / SIGTERM (a KeyboardInterrupt still, for callers that catch one);
    the message says what is kept.  Exit 128 + signum."""

    def __init__(self, message="interrupted", signum=2):
        super().__init__(message)
        self.signum = signum

    @property
    def exit_status(self) -> int:
        return EXIT_SIGNAL_BASE + self.signum


EXIT_STATUSES = {
    EXIT_OK: "done",
    EXIT_FAILURE: "unexpected error (a bug: please report the traceback)",
    EXIT_BAD_INPUT: "bad input: an option, parameter, rotor file, output place or --scheduler "
                    "address out of range or unusable; checked before any work, nothing done",
    EXIT_ANALYSIS: "run: simulation and files complete, an analysis step failed (warnings[])",
    EXIT_COMPUTATION: "a computation failed (non-finite aerodynamics, an iteration that did not "
                      "converge, linear algebra): the message says which",
    EXIT_IO: "an I/O fault (disk full, unwritable file); what was written before stays valid "
             "(study: --resume continues)",
    EXIT_CLUSTER_LOST: "study: the Dask scheduler was lost (or every worker, or a task's workers "
                       "kept dying); the results written are kept, --resume continues",
    130: "stopped by SIGINT (Ctrl-C); files kept and valid (study: --resume continues)",
    141: "output pipe closed (SIGPIPE): the output was piped into a program that stopped "
         "reading, e.g. head",
    143: "stopped by SIGTERM; files kept and valid (study: --resume continues)",
}

# the statuses each command can end with (README 'Exit status'; markdown_table renders it)
COMMAND_STATUSES = {
    "detune-sim aero": (0, 1, 2, 4, 130, 141, 143),
    "detune-sim reproduce": (0, 1, 2, 4, 5, 130, 141, 143),
    "detune-sim calibrate": (0, 1, 2, 4, 5, 130, 141, 143),
    "detune-sim run": (0, 1, 2, 3, 4, 5, 130, 141, 143),
    "detune-sim rotor new / check": (0, 1, 2, 5, 130, 141, 143),
    "detune-sim stability": (0, 1, 2, 4, 5, 130, 141, 143),
    "detune-sim replay": (0, 1, 2, 5, 130, 141, 143),
    "detune-sim repair": (0, 1, 2, 5, 130, 141, 143),
    "detune-sim btt analyse": (0, 1, 2, 4, 5, 130, 141, 143),
    "detune-sim logs": (0, 1, 2, 130, 141, 143),
    "detune-sim cache": (0, 1, 2, 5, 130, 141, 143),
    "detune-sim study mistuning / map / optimise": (0, 1, 2, 4, 5, 6, 130, 141, 143),
    "detune-sim ros list / echo / param / call": (0, 1, 2, 130, 141, 143),
    "detune-rotor-node, detune-monitor-node (python -m ros_node)": (0, 1, 2),
    "python -m ros_node.replay_ros": (0, 1, 2, 130, 143),
}

COMMAND_NOTES = {
    "detune-sim ros list / echo / param / call": "2 also: no such topic, node or service, a "
                                                "value the node rejects (its reason), or no "
                                                "answer within --timeout; Ctrl-C stops echo "
                                                "with 0",
    "detune-sim btt analyse": "4: no verdict from the probe data (the estimates are printed)",
    "detune-sim replay": "130 / 143: replay --ros stopped by SIGINT / SIGTERM",
    "detune-rotor-node, detune-monitor-node (python -m ros_node)":
        "0 also on Ctrl-C / SIGTERM (a clean stop); 2: bad start-up parameters or option",
    "python -m ros_node.replay_ros": "2: the log cannot be replayed",
}


def markdown_table() -> str:
    """The README's exit-status tables: what each status means, and which command gives which."""
    codes = sorted(EXIT_STATUSES)
    lines = ["| status | meaning |", "|---:|---|"]
    lines += [f"| {c} | {EXIT_STATUSES[c]} |" for c in codes]
    lines += ["", "| command | " + " | ".join(str(c) for c in codes) + " | notes |",
              "|---|" + "|".join(":-:" for _ in codes) + "|---|"]
    for cmd, have in COMMAND_STATUSES.items():
        marks = " | ".join("x" if c in have else "" for c in codes)
        lines.append(f"| `{cmd}` | {marks} | {COMMAND_NOTES.get(cmd, '')} |")
    return "\n".join(lines)
