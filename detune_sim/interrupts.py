"""Signal handlers that wait for a module being imported to finish loading (stdlib only).

A KeyboardInterrupt raised while a module loads can cross an ``eval`` or ``exec`` of a string
(numpy.f2py builds its tables so while scipy loads, and so is every dataclass); CPython then
counts the interrupt as unhandled, and a program run with ``python -m`` ends by SIGINT at exit
however it caught it: status -2 instead of the command's 130, seen with Ctrl-C 0.4-0.5 s after
``python -m detune_sim.cli run`` started.  A half-loaded module is no state to stop in either.
``after_imports`` delivers such a signal again RETRY_S later, until no import (nor a ``hold``,
a step that must not stop half-way) is under way.
"""
import signal
import threading
from contextlib import contextmanager

RETRY_S = 0.02          # s between deliveries of a signal that met an import
RUN_STARTING = "interrupted while starting: nothing simulated, no files written"   # `run`'s


def importing(frame) -> bool:
    """True when the interrupted code runs inside an import (importlib's frames on its stack)."""
    while frame is not None:
        if frame.f_code.co_filename.startswith("<frozen importlib._bootstrap"):
            return True
        frame = frame.f_back
    return False


_held = 0                # depth of hold()


@contextmanager
def hold():
    """While entered (main thread), after_imports' handlers wait as they do for an import: for
    a step that must not stop half-way (starting worker processes: workers.signals_blocked).
    Blocking the signal alone is not enough: one the process took just before still runs its
    Python handler at the next bytecode, inside the step."""
    global _held
    _held += 1
    try:
        yield
    finally:
        _held -= 1


def after_imports(handler):
    """A signal handler that calls handler(signum, frame) at once, or, when the signal meets an
    import or a hold(), sends the signal again RETRY_S later (to whatever handler is installed
    then)."""
    def deliver(signum, frame):
        if _held or importing(frame):
            again = threading.Timer(RETRY_S, signal.pthread_kill,   # to the main thread, which
                                    (threading.main_thread().ident, signum))   # it wakes
            again.daemon = True
            again.start()
            return
        handler(signum, frame)
    deliver.__wrapped__ = handler
    return deliver


def interrupts_by_default(handler) -> bool:
    """Whether a handler of signal.getsignal is Python's own (default action or
    KeyboardInterrupt), also when wrapped by after_imports."""
    handler = getattr(handler, "__wrapped__", handler)
    return handler in (signal.SIG_DFL, signal.default_int_handler, None)
