"""Progress of long work, in one place: phases with their elapsed time, and a bar toward the target.

Every command that can run for more than a few seconds reports through a :class:`Progress`:

- on a terminal, a tqdm bar per phase: a phase without steps (``build``, ``ceiling``, ``raster``)
  shows its elapsed time, refreshed every second; the placement's bar fills toward the target
  coverage (percent of it reached, with the sensors placed so far), not toward a cap on sensors;
- in a log (stderr is not a terminal), a line every ``every`` seconds while a phase runs
  (``repro: placement: 41 sensors, order-3 coverage 63.2% of the 90.0% target, 12 s``) and, for a
  phase that printed one, a line when it ends, with its time (a phase shorter than ``every``
  seconds prints nothing);
- ``quiet``: nothing.

The placement methods report each sensor with :meth:`Progress.update` and
:meth:`Progress.set_postfix_str` (tqdm's calls, so a plain ``tqdm`` bar works as well) and the
coverage reached with :meth:`Progress.placed`. A background thread writes the heartbeat; it takes
the GIL between kernel calls, so a phase inside one long compiled call reports when it returns.
"""

from __future__ import annotations

import sys
import threading
import time
from contextlib import contextmanager

from tqdm import tqdm


class Progress:
    """Phases and a bar toward the target coverage.

    Parameters
    ----------
    prog : str
        The program's name, at the start of every log line (``repro``).
    quiet : bool
        Report nothing.
    stream : file, default ``sys.stderr``
    every : float
        Seconds between two log lines of a running phase (and between refreshes on a terminal: 1 s).
    tty : bool or None
        Force the terminal (True) or the log form (False); None asks ``stream.isatty()``.
    """

    def __init__(self, prog: str = "repro", quiet: bool = False, stream=None, every: float = 5.0,
                 tty: bool | None = None):
        self.prog, self.quiet, self.every = prog, bool(quiet), float(every)
        self.stream = sys.stderr if stream is None else stream
        if tty is None:
            try:
                tty = bool(self.stream.isatty())
            except (AttributeError, ValueError):
                tty = False
        self.tty = tty
        self.target = None  # the coverage fraction the placement aims at (None: a count of steps)
        self.order = None
        self.total, self.unit = None, "it"
        self._phase = None
        self._announced = False
        self._t0 = None
        self._bar = None
        self._steps = 0
        self._fraction = None
        self._lock = threading.Lock()
        self._stop = None
        self._thread = None
        self.phases: list[tuple[str, float]] = []  # (name, seconds) of the phases that ended

    # -- phases -------------------------------------------------------------------------------

    @contextmanager
    def phase(self, name: str, target: float | None = None, order: int | None = None, total: int | None = None,
              unit: str = "it"):
        """A phase of the work: reported while it runs and when it ends. ``target``: the coverage
        fraction a placement phase fills its bar toward (order ``order``); ``total``: the steps a
        counted phase makes (maps of a batch), in ``unit``."""
        self.start(name, target, order, total, unit)
        try:
            yield self
        except BaseException:
            self.end(failed=True)
            raise
        self.end()

    def start(self, name: str, target: float | None = None, order: int | None = None, total: int | None = None,
              unit: str = "it") -> None:
        self.end()
        self._phase, self._t0, self._steps, self._fraction = name, time.perf_counter(), 0, None
        self.target, self.order, self.total, self.unit = target, order, total, unit
        if self.quiet:
            return
        if self.tty:
            if target is not None:
                self._bar = tqdm(total=round(100 * target, 1), desc=name, file=self.stream, leave=False, unit="%",
                                 bar_format="{desc}: {n:.1f}% of {total:.1f}% |{bar}| {elapsed}<{remaining}{postfix}")
            elif total is not None:
                self._bar = tqdm(total=total, desc=name, file=self.stream, leave=False, unit=unit)
            else:
                self._bar = tqdm(desc=name, file=self.stream, leave=False, bar_format="{desc}: {elapsed}{postfix}")
        self._announced = False
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._beat, args=(self._stop,), daemon=True)
        self._thread.start()

    def end(self, failed: bool = False) -> None:
        """End the running phase (its line, in a log, unless it ``failed``: the error says why)."""
        if self._phase is None:
            return
        took = time.perf_counter() - self._t0
        self.phases.append((self._phase, took))
        if self._stop is not None:
            self._stop.set()
            self._thread.join()
            self._stop = self._thread = None
        if not self.quiet:
            if self._bar is not None:
                self._bar.close()
                self._bar = None
            if not self.tty and self._announced and not failed:
                self._line(f"{self._phase} done{self._status()} in {took:.1f} s")
        self._phase = None

    def close(self) -> None:
        self.end()

    # -- steps (tqdm's interface) -------------------------------------------------------------

    def update(self, n: int = 1) -> None:
        with self._lock:
            self._steps += n
            if self._bar is not None and self.target is None:
                self._bar.update(n)

    def set_postfix_str(self, s: str = "", refresh: bool = True) -> None:
        if self._bar is not None and self.target is None:
            self._bar.set_postfix_str(s, refresh)

    def placed(self, n_sensors: int, fraction: float) -> None:
        """The placement so far: ``n_sensors`` placed, order-k coverage ``fraction`` reached."""
        with self._lock:
            self._steps, self._fraction = int(n_sensors), float(fraction)
            if self._bar is not None and self.target is not None:
                pct = round(100 * min(self._fraction, self.target), 1)
                self._bar.n = pct
                self._bar.set_postfix_str(f"{self._steps} sensors", refresh=True)

    # -- output -------------------------------------------------------------------------------

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def _status(self) -> str:
        parts = []
        if self.total is not None:
            parts.append(f"{self._steps} of {self.total} {self.unit}")
        elif self._fraction is not None:
            parts.append(f"{self._steps} sensors")
        elif self._steps:
            parts.append(f"{self._steps} steps")
        if self._fraction is not None:
            order = f"order-{self.order} " if self.order is not None else ""
            tgt = f" of the {100 * self.target:.1f}% target" if self.target is not None else ""
            parts.append(f"{order}coverage {100 * self._fraction:.1f}%{tgt}")
        return ": " + ", ".join(parts) if parts else ""

    def _line(self, text: str) -> None:
        print(f"{self.prog}: {text}", file=self.stream, flush=True)

    def _beat(self, stop: threading.Event) -> None:
        wait = 1.0 if self.tty else self.every
        while not stop.wait(wait):
            with self._lock:
                if self._bar is not None:
                    self._bar.refresh()
                elif not self.tty:
                    self._announced = True
                    self._line(f"{self._phase}{self._status()}, {time.perf_counter() - self._t0:.0f} s")
