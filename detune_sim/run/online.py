"""Online identification: the damping track on a sliding window and the summary's modes,
identified in a worker process while the run goes on (never waited for by the simulation)."""
import time

import numpy as np

from ..workers import kill_pool, start_pool

MAX_IN_FLIGHT = 4           # track windows queued for the identification worker (bounded)
FINISH_WAIT_S = 2.0         # at the end, queued track windows are waited for up to about this
TRACK_DUTY = 0.75           # the track may keep the identification worker busy 3/4 of the time


def _warm():
    return True


def mode_band(structure) -> tuple:
    """Frequency ratios omega / omega_0 the structural modes lie in: the blade frequency range
    widened as the fit band (timedomain.rfa.band_for); what identify_decay takes for a mode."""
    from ..timedomain import band_for
    from ..timedomain.plan import band_frequencies      # bending and torsion: both motions
    return band_for(band_frequencies(structure), 1.0)


def modal_basis(structure, period, shapes, labels):
    """The coordinates the modes are identified in: the travelling waves of the aerodynamic
    period when the structure repeats with it (the state space is block-diagonal in its cells),
    else the model's own mode shapes (N, M) with their labels (a modal filter: a mistuned
    rotor's modes mix the waves; measured on case 1 with 12 random frequencies, std 0.02:
    2.9e-3 off in d by the waves)."""
    from ..identify import ModalBasis
    if structure.repeats(period):
        return ModalBasis.travelling_waves(structure.n_blades, period, structure.dofs)
    return ModalBasis.from_shapes(shapes, labels)


def _identify_job(angle, dt, k_ref, basis, method, expected, band=None):
    """In the identification worker: [(label, d, f, d_std, f_std)] of one window."""
    from ..identify import identify_decay, identify_noise
    if method == "noise":
        modes = identify_noise(angle, dt, k_ref, basis)
    else:
        modes = identify_decay(angle, dt, k_ref, basis, expected=expected, band=band)
    return [(m.label, m.damping, m.frequency, m.damping_std, m.frequency_std) for m in modes]


def _track_job(angle, dt, k_ref, basis, method, expected, band=None):
    """_identify_job and the worker's seconds for it (the cost that sets the track's stride)."""
    t0 = time.perf_counter()
    rows = _identify_job(angle, dt, k_ref, basis, method, expected, band)
    return time.perf_counter() - t0, rows


class OnlineIdentification:
    """Sliding-window identification fed block by block: windows of n_win samples ending every
    stride * n_step samples (stride 1: as damping_track), and the summary's identification on
    the first id_span samples, computed in one worker process.

    The stride is set from what a window costs: after each identified window it becomes the
    smallest power of two for which the worker is busy at most TRACK_DUTY of the time at the
    simulation's rate (measured), so the windows stay on the regular grid of n_step, evenly
    spaced, and the worker does not fall behind; a window due while MAX_IN_FLIGHT (once the
    cost is known: 2) are not finished is skipped (counted).  The simulation never waits for the analysis, and at the end at most
    the queued windows remain.  Memory: the last n_win samples and the summary record."""

    def __init__(self, n_blades, dt, k_ref, basis, method, window_tau, step_tau, id_samples,
                 expected, seconds_per_tau, track=True, band=None):
        self.dt, self.k_ref, self.basis, self.method = dt, k_ref, basis, method
        self.expected, self.to_s, self.band = expected, seconds_per_tau, band
        self.n_win = int(round(window_tau / dt))
        self.n_step = max(1, int(round(step_tau / dt)))
        self.track = track
        self.next_end = self.n_win
        self.total = 0
        self.hist = np.zeros((0, n_blades))
        self.id_samples = id_samples
        self.id_parts, self.id_count, self.id_future = [], 0, None
        # spawned (the run has threads), never re-running main; the worker imports while the
        # simulation runs
        self.pool, _ = start_pool(1, "spawn", [(_warm, ())])
        self.inflight = []                   # (time_s, future)
        self.windows = self.skipped = self.identified = 0
        self.failures = {}                   # reason -> count
        self.stride = self.max_stride = 1
        self.cost = None                     # worker seconds per window (running mean)
        self._clock = None                   # (wall time, samples) at the first feed

    def _submit(self, angle):
        return self.pool.submit(_track_job, np.ascontiguousarray(angle), self.dt, self.k_ref,
                                self.basis, self.method, self.expected, self.band)

    def _note_cost(self, seconds):
        """A window took `seconds` in the worker: the stride that keeps it under TRACK_DUTY."""
        self.cost = seconds if self.cost is None else 0.7 * self.cost + 0.3 * seconds
        if self._clock is None:
            return
        wall = time.perf_counter() - self._clock[0]
        fed = self.total - self._clock[1]
        if wall <= 0 or fed <= 0:
            return
        per_window = self.n_step * wall / fed            # wall seconds between windows, stride 1
        need = self.cost / (TRACK_DUTY * per_window)
        self._set_stride(1 << max(0, int(np.ceil(np.log2(max(need, 1.0))))))

    def _set_stride(self, stride):
        """Windows every stride * n_step samples (on the grid n_win + k stride n_step)."""
        if stride != self.stride:
            self.stride = stride
            self.max_stride = max(self.max_stride, stride)
            grid = self.stride * self.n_step           # the next due end: on the new grid
            self.next_end = self.n_win + -(-(self.next_end - self.n_win) // grid) * grid

    @property
    def stride_tau(self) -> float:
        return self.max_stride * self.n_step * self.dt

    def feed(self, angle):
        if self.id_count < self.id_samples:
            take = angle[:self.id_samples - self.id_count]
            self.id_parts.append(take.copy())
            self.id_count += take.shape[0]
            if self.id_count >= self.id_samples:
                self._submit_summary()
        before = self.total
        if self._clock is None:
            self._clock = (time.perf_counter(), before)
        self.total += angle.shape[0]
        if not self.track:
            return
        full = np.concatenate([self.hist, angle])
        origin = before - self.hist.shape[0]           # absolute index of full[0]
        while self.next_end <= self.total:
            start = self.next_end - self.n_win - origin
            self.windows += 1
            # until a window's cost is known MAX_IN_FLIGHT may wait (a short run's windows all
            # come in one block); then one running and one waiting: the stride does the rest
            limit = MAX_IN_FLIGHT if self.cost is None else 2
            if sum(not f.done() for _, f in self.inflight) < limit:
                t = (self.next_end - 1) * self.dt * self.to_s
                self.inflight.append((t, self._submit(full[start:start + self.n_win])))
            else:
                self.skipped += 1
                if self.cost is None:     # the worker is still starting: sparser meanwhile
                    self._set_stride(2 * self.stride)
            grid = self.stride * self.n_step           # the next end on the grid after this one
            self.next_end = self.n_win + ((self.next_end - self.n_win) // grid + 1) * grid
        self.hist = full[-self.n_win:].copy()

    def _submit_summary(self):
        if self.id_future is None and self.id_parts:
            record = np.concatenate(self.id_parts)
            self.id_parts = []
            self.id_future = self.pool.submit(_identify_job, record, self.dt, self.k_ref,
                                              self.basis, self.method, self.expected, self.band)

    def poll(self):
        """Finished track windows [(time_s, labels, d, f)] in time order."""
        out, keep = [], []
        for t, f in self.inflight:
            if not f.done():
                keep.append((t, f))
                continue
            try:
                seconds, rows = f.result()
            except Exception as exc:   # noqa: BLE001 - one window's failure is reported
                reason = " ".join(str(exc).split())[:120] or type(exc).__name__
                self.failures[reason] = self.failures.get(reason, 0) + 1
                continue
            self.identified += 1
            self._note_cost(seconds)
            labels, d, fr = zip(*[(r[0], r[1], r[2]) for r in rows])
            out.append((t, list(labels), np.array(d), np.array(fr)))
        self.inflight = keep
        return sorted(out, key=lambda r: r[0])

    def finish(self):
        """Wait (interruptibly) for the queued windows (those not started are dropped, and
        counted as skipped, if they would take more than FINISH_WAIT_S at the measured cost)
        and the summary identification; the
        summary's [(label, d, f, d_std, f_std)] (raises its failure)."""
        from concurrent.futures import wait
        self._submit_summary()
        waiting = sum(not f.done() for _, f in self.inflight)
        if self.cost is not None and self.cost * waiting > FINISH_WAIT_S:
            # the worker is behind: the windows not started are dropped
            keep = []
            for t, f in self.inflight:
                if f.cancel():
                    self.skipped += 1
                else:
                    keep.append((t, f))
            self.inflight = keep
        futures = [f for _, f in self.inflight] + ([self.id_future] if self.id_future else [])
        pending = set(futures)
        while pending:
            _, pending = wait(pending, timeout=0.1)
        return None if self.id_future is None else self.id_future.result()

    def close(self, kill=False):
        if kill:
            kill_pool(self.pool)
        else:
            self.pool.shutdown(wait=True, cancel_futures=True)
