"""Signals during a run: SIGINT / SIGTERM stop it cleanly, whatever it is doing."""
import signal
import threading
from contextlib import contextmanager

from ..interrupts import after_imports


class SignalGuard:
    """SIGINT / SIGTERM while installed: KeyboardInterrupt (set-up, analysis), or inside
    ``deferred()`` only noted (streaming, closing files): the loop stops after its block.
    ``signum`` is the first signal received; one that meets an import is taken when the import
    is done (interrupts.after_imports)."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.signum = None
        self._defer = False
        self._previous = {}

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                self._previous[sig] = signal.signal(sig, after_imports(self._handle))
        return self

    def __exit__(self, *exc):
        for sig, previous in self._previous.items():
            signal.signal(sig, previous)
        self._previous = {}

    def _handle(self, signum, frame):
        if self.signum is None:
            self.signum = signum
        if not self._defer:
            raise KeyboardInterrupt

    @property
    def stopped(self) -> bool:
        return self.signum is not None

    @property
    def signal_name(self) -> str | None:
        return None if self.signum is None else signal.Signals(self.signum).name

    @contextmanager
    def deferred(self):
        old, self._defer = self._defer, True
        try:
            yield
        finally:
            self._defer = old


class RunInterrupted(Exception):
    """Stopped by a signal before anything was simulated (nothing written)."""

    def __init__(self, message, signum):
        super().__init__(message)
        self.signum = signum
