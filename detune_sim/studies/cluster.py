"""Where a study's tasks run: an embedded Dask LocalCluster (default), an existing Dask scheduler
(``tcp://HOST:PORT``, or $DASK_SCHEDULER_ADDRESS), or Dask's in-process synchronous scheduler
("synchronous": the reference the distributed runs are compared with bit for bit).

``Runner`` is the small interface the studies use: ``submit`` (lazy task), ``scatter`` (data sent
to every worker once), ``as_completed`` (results in completion order, so that they are persisted
as they arrive) and ``close``.
"""
import os
import sys
import threading
import uuid

import dask
from distributed import Client, LocalCluster
from distributed import as_completed as _dask_as_completed

SCHEDULER_ENV = "DASK_SCHEDULER_ADDRESS"
SYNCHRONOUS = "synchronous"
CONNECT_TIMEOUT = "5s"
MAX_WORKERS = 256


class _Lazy:
    """A task of the synchronous runner: computed by dask's synchronous scheduler when asked."""

    def __init__(self, fn, args):
        self.fn, self.args = fn, args
        self._result, self._done = None, False

    def compute(self):
        if not self._done:
            self._result, self._done = self._compute(), True
        return self._result

    def _compute(self):
        args = [a.compute() if isinstance(a, _Lazy) else
                [x.compute() if isinstance(x, _Lazy) else x for x in a] if isinstance(a, list) else a
                for a in self.args]
        return dask.delayed(self.fn, pure=False)(*args).compute(scheduler="synchronous")


class Runner:
    """Tasks on a dask.distributed Client, or in-process (``client=None``: synchronous)."""

    def __init__(self, client=None, cluster=None, description=SYNCHRONOUS, progress=False):
        self.client, self.cluster, self.description = client, cluster, description
        self.progress = progress and client is not None
        self._token = uuid.uuid4().hex[:8]

    @property
    def dashboard(self) -> str | None:
        if self.client is None:
            return None
        import importlib.util
        try:
            link = self.client.dashboard_link
        except Exception:
            return None
        # without bokeh the scheduler's http server runs but serves no dashboard pages
        return link if importlib.util.find_spec("bokeh") else f"{link} (needs bokeh: pip install bokeh)"

    @property
    def n_workers(self) -> int:
        if self.client is None:
            return 1
        return len(self.client.scheduler_info(n_workers=-1)["workers"])

    def submit(self, fn, *args, name="task"):
        if self.client is None:
            return _Lazy(fn, args)
        return self.client.submit(fn, *args, key=f"{name}-{self._token}-{uuid.uuid4().hex[:8]}",
                                  pure=False)

    def scatter(self, data):
        """Data every task of the study needs: on every worker once (broadcast), never per task."""
        if self.client is None:
            return data
        return self.client.scatter(data, broadcast=True, hash=False)

    def as_completed(self, futures):
        """(future, result) pairs as they complete; a failed task raises its exception."""
        futures = list(futures)
        if self.client is None:
            for f in futures:
                yield f, f.compute()
            return
        if self.progress and futures:
            _progress_bar(futures, self.client)
        for f, result in _dask_as_completed(futures, loop=self.client.loop, with_results=True):
            yield f, result

    def results(self, futures):
        """Results in the order of `futures` (waits for all)."""
        if self.client is None:
            return [f.compute() for f in futures]
        return self.client.gather(list(futures))

    def close(self):
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def task_id(future):
    """A key identifying a submitted task (dask key, or the lazy task's id)."""
    return getattr(future, "key", None) or id(future)


def _progress_bar(futures, client):
    """Dask's text progress bar, in a thread of its own (the caller keeps persisting results)."""
    from distributed.diagnostics.progressbar import TextProgressBar

    def show():
        try:
            TextProgressBar(futures, scheduler=client.scheduler.address)
        except Exception:          # the bar is cosmetic: never let it break a study
            pass
    threading.Thread(target=show, daemon=True).start()


def resolve_address(scheduler):
    """The scheduler to use: the argument, else $DASK_SCHEDULER_ADDRESS, else None (local)."""
    if scheduler is None:
        scheduler = os.environ.get(SCHEDULER_ENV) or None
    return scheduler


def check_workers(workers):
    if workers is None:
        return None
    if isinstance(workers, bool) or int(workers) != workers or not 1 <= workers <= MAX_WORKERS:
        raise ValueError(f"--workers must be an integer in [1, {MAX_WORKERS}], got {workers}")
    return int(workers)


def connect(scheduler=None, workers=None, progress=None, quiet=False) -> Runner:
    """A Runner: 'synchronous', an existing scheduler's address, or (None) a new LocalCluster of
    `workers` single-threaded worker processes on 127.0.0.1 (default: one per core).

    ValueError (one line) for an unreachable or malformed scheduler address.
    """
    workers = check_workers(workers)
    scheduler = resolve_address(scheduler)
    progress = sys.stdout.isatty() if progress is None else progress
    if scheduler == SYNCHRONOUS:
        return Runner(description="dask synchronous scheduler (in-process)")
    if scheduler is not None:
        if workers is not None:
            raise ValueError("--workers applies to the local cluster only, not with --scheduler")
        text = str(scheduler)
        if "://" not in text or not text.split("://", 1)[1]:
            raise ValueError(f"--scheduler must be an address like tcp://HOST:8786, got '{text}'")
        try:
            client = Client(text, timeout=CONNECT_TIMEOUT, set_as_default=False)
        except Exception as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise ValueError(f"--scheduler: cannot reach the Dask scheduler at {text} ({first})") from None
        runner = Runner(client, None, f"Dask scheduler {text}", progress)
    else:
        n = workers or os.cpu_count() or 1
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                               scheduler_port=0, dashboard_address="127.0.0.1:0")
        client = Client(cluster, set_as_default=False)
        runner = Runner(client, cluster, f"Dask LocalCluster, {n} worker(s) at "
                                         f"{cluster.scheduler_address}", progress)
    if not quiet:
        dash = runner.dashboard
        print(f"# {runner.description}; dashboard: {dash or 'not served (install bokeh)'}",
              file=sys.stderr)
    return runner


def start_study(out, config, resume, scheduler, workers, progress, runner=None):
    """Check the study folder and the worker count before any expensive work, connect (unless a
    runner is given) and open the folder.  Returns (runner, own: whether to close it, out)."""
    from .store import open_study

    open_study(out, config, resume, create=False)
    check_workers(workers)
    own = runner is None
    runner = connect(scheduler, workers, progress) if own else runner
    try:
        return runner, own, open_study(out, config, resume)
    except BaseException:
        if own:
            runner.close()
        raise
