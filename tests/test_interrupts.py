"""interrupts.after_imports: a SIGINT that meets an import is taken once the import is done.

The control shows why: a program run with ``python -m`` (as ``python -m detune_sim.cli``) that
catches a KeyboardInterrupt which crossed an ``eval`` or ``exec`` of a string (numpy.f2py's
tables and every dataclass are built so while scipy and the run's modules load) and exits with
status 130 is ended by CPython with SIGINT instead (status -2)."""
import signal
import subprocess
import sys

import pytest

from detune_sim.interrupts import after_imports, interrupts_by_default

# a module whose body is interrupted inside an eval (the signal is sent from the eval'd code)
MODULE = ("import os, signal\n"
          "eval(\"os.kill(os.getpid(), signal.SIGINT) or [i for i in range(3_000_000)]\")\n"
          "LOADED = True\n")
PROGRAM = """import signal, sys, time
if {wrapped}:
    from detune_sim.interrupts import after_imports
    signal.signal(signal.SIGINT, after_imports(signal.default_int_handler))
try:
    import interrupted_in_eval
    time.sleep(30)                   # the signal, sent again, wakes and interrupts this
except KeyboardInterrupt:
    print("loaded", getattr(sys.modules.get("interrupted_in_eval"), "LOADED", False))
    sys.exit(130)
sys.exit(0)
"""


def _interrupted_import(tmp_path, wrapped):
    (tmp_path / "interrupted_in_eval.py").write_text(MODULE)
    (tmp_path / "program.py").write_text(PROGRAM.format(wrapped=wrapped))
    return subprocess.run([sys.executable, "-m", "program"], capture_output=True, text=True,
                          cwd=tmp_path, timeout=60)


def test_keyboard_interrupt_through_an_eval_kills_the_process_by_sigint(tmp_path):
    done = _interrupted_import(tmp_path, wrapped=False)
    assert done.returncode == -signal.SIGINT, (done.returncode, done.stderr)


def test_a_signal_meeting_an_import_is_taken_after_it(tmp_path):
    done = _interrupted_import(tmp_path, wrapped=True)
    assert done.returncode == 130, (done.returncode, done.stderr)
    assert done.stdout.split() == ["loaded", "True"]          # the module loaded whole


@pytest.mark.parametrize("handler, expected", [
    (signal.SIG_DFL, True), (signal.default_int_handler, True), (None, True),
    (after_imports(signal.default_int_handler), True), (signal.SIG_IGN, False),
    (after_imports(print), False)])
def test_interrupts_by_default(handler, expected):
    assert interrupts_by_default(handler) is expected


def test_a_signal_during_a_hold_is_taken_after_it():
    """interrupts.hold (workers.signals_blocked: worker processes starting): the handler waits
    for the step to end, then interrupts."""
    import os
    import time

    from detune_sim.interrupts import hold
    previous = signal.signal(signal.SIGINT, after_imports(signal.default_int_handler))
    try:
        try:
            with hold():
                os.kill(os.getpid(), signal.SIGINT)
                for _ in range(20):          # 0.2 s of bytecodes: the handler does not raise
                    time.sleep(0.01)
        except KeyboardInterrupt:
            pytest.fail("the signal interrupted the hold")
        with pytest.raises(KeyboardInterrupt):
            time.sleep(5)                    # sent again RETRY_S later, it wakes the sleep
    finally:
        signal.signal(signal.SIGINT, previous)
