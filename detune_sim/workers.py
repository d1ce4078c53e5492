"""Worker processes for the expensive parts (table samples, identification windows).

``process_pool(n)`` starts a ProcessPoolExecutor whose workers
* never re-run the user's script: a forked worker copies the process (used while it has one
  thread, so nothing can be held mid-fork); otherwise workers are spawned *without* the parent's
  ``__main__`` (multiprocessing's spawn would import the main script again, and a script without
  an ``if __name__ == "__main__":`` guard would start its own runs in every worker: measured, a
  runaway of 480 s at 8.4 GB).  The workers run detune_sim's functions only, which need
  nothing from the main script;
* start with SIGINT / SIGTERM blocked (a signal cannot hit them, or the fork, half-way) and then
  ignore Ctrl-C, which the terminal sends to the whole group: stopping them is the parent's job
  (``kill_pool``, by pid).
"""
import multiprocessing
import os
import signal
import threading
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from multiprocessing import context as _context, popen_spawn_posix, spawn

from .interrupts import hold

_MAIN_KEYS = ("init_main_from_path", "init_main_from_name")
_PREPARING = threading.Lock()


class _MainlessPopen(popen_spawn_posix.Popen):
    """spawn's Popen, without the parent's __main__ in what the child prepares."""

    def _launch(self, process_obj):
        with _PREPARING:
            full = spawn.get_preparation_data
            spawn.get_preparation_data = lambda name: {
                k: v for k, v in full(name).items() if k not in _MAIN_KEYS}
            try:
                super()._launch(process_obj)
            finally:
                spawn.get_preparation_data = full


class _MainlessProcess(_context.SpawnProcess):
    @staticmethod
    def _Popen(process_obj):
        return _MainlessPopen(process_obj)


class MainlessSpawnContext(_context.SpawnContext):
    """multiprocessing's spawn context whose children do not import the parent's __main__."""

    Process = _MainlessProcess


def start_method() -> str:
    """'fork' while this process has a single thread, else 'spawn' (without __main__)."""
    return "fork" if threading.active_count() == 1 else "spawn"


def _context_for(method: str):
    return multiprocessing.get_context("fork") if method == "fork" else MainlessSpawnContext()


def ignore_signals(parent: int | None = None):
    """In a worker: Ctrl-C (sent to the whole terminal group) is the parent's to handle;
    SIGTERM ends it quietly; and it dies with its parent (Linux PR_SET_PDEATHSIG: after a
    kill -9 of the run, a worker blocked on its task queue would otherwise live on)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})
    try:
        import ctypes
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)     # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass                            # not Linux: the pool's own shutdown only
    if parent is not None and os.getppid() != parent:
        os._exit(0)                     # the parent died before the line above


@contextmanager
def signals_blocked():
    """Hold SIGINT / SIGTERM while worker processes start (they inherit the mask), and the
    handlers of interrupts.after_imports (a signal taken just before); delivered after."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    with hold():
        old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
        try:
            yield
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)


def process_pool(workers: int, method: str | None = None) -> ProcessPoolExecutor:
    """A pool of `workers` processes (method 'fork' | 'spawn', default start_method()) that
    ignore Ctrl-C and never re-run the main script.  The workers start at the first submits:
    make those inside ``signals_blocked()`` (start_pool does)."""
    return ProcessPoolExecutor(int(workers), mp_context=_context_for(method or start_method()),
                               initializer=ignore_signals, initargs=(os.getpid(),))


def start_pool(workers: int, method: str | None, jobs) -> tuple:
    """process_pool(workers, method) with its first submits, jobs [(fn, args)], inside
    ``signals_blocked()``: (pool, futures).  A signal held meanwhile is delivered as the block
    ends; that KeyboardInterrupt, like any failure here, kills the pool before it propagates
    (left to the interpreter's exit, workers still reading their start-up data from the
    parent printed EOFError / FileNotFoundError tracebacks)."""
    pool = None
    try:
        with signals_blocked():
            pool = process_pool(workers, method)
            futures = [pool.submit(fn, *args) for fn, args in jobs]
    except BaseException:
        if pool is not None:
            kill_pool(pool)
        raise
    return pool, futures


def kill_pool(pool: ProcessPoolExecutor) -> None:
    """Stop the pool now: SIGKILL every worker by pid, then wait for the pool's manager thread
    (left running, it races the interpreter's exit hook: Python 3.11 prints 'OSError: Bad file
    descriptor')."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    for proc in processes:
        try:
            proc.kill()
        except (OSError, AttributeError):
            pass
    pool.shutdown(wait=True, cancel_futures=True)
