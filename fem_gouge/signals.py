"""SIGINT and SIGTERM: a request to stop the run at the next safe point.

The handler only records the signal.  The runner looks at the request where stopping is safe:
before the first step and at the end of every batch of steps (it then writes a checkpoint and
stops), and after its last step, when it finishes writing the results first.  A second signal
while steps are computed stops at once (KeyboardInterrupt); while the results are written
(`finishing()`) it is only recorded, so a finished run is never left half-written.
"""
from __future__ import annotations

import contextlib
import signal

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class StopRequest:
    def __init__(self):
        self.signum = None            # the first signal received, or None
        self._finishing = False
        self._installed = 0
        self._old = {}

    def _handler(self, signum, frame):
        if self.signum is not None and not self._finishing:
            raise KeyboardInterrupt
        if self.signum is None:
            self.signum = signum

    def requested(self, comm) -> bool:
        """Whether a stop was requested on any rank of comm (collective)."""
        if comm.size > 1:
            return bool(comm.allreduce(int(self.signum is not None)))
        return self.signum is not None

    @property
    def exit_code(self) -> int:
        return exit_code(self.signum)

    @contextlib.contextmanager
    def handled(self):
        """Install the handlers (nested calls share them); restore the old ones on exit."""
        if self._installed == 0:
            self.signum = None
            for sig in SIGNALS:
                try:
                    self._old[sig] = signal.signal(sig, self._handler)
                except ValueError:     # not the main thread: no signal handling
                    pass
        self._installed += 1
        try:
            yield self
        finally:
            self._installed -= 1
            if self._installed == 0:
                for sig, old in self._old.items():
                    signal.signal(sig, old)
                self._old = {}

    @contextlib.contextmanager
    def finishing(self):
        """While the results are written, signals are recorded, never raised."""
        self._finishing = True
        try:
            yield
        finally:
            self._finishing = False


def exit_code(signum) -> int:
    """The shell's code for death by the signal: 130 for SIGINT (also when signum is None: a
    KeyboardInterrupt from elsewhere), 143 for SIGTERM."""
    return 128 + int(signum or signal.SIGINT)


STOP = StopRequest()
