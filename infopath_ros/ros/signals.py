# Copyright 2026 The infopath_ros authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
SIGINT/SIGTERM as this process's stop request (the handler of ``ros.spin``).

Its own module, on the standard library alone, because a node process installs it before
it imports anything heavy: ``infopath_ros.nodes`` does so when it is the package of the
``python -m`` target, so a signal while the node module still imports numpy, scipy and
rclpy (1 to 3 s here at a load of 4) ends the process too (see ``ros.spin``).
"""

import signal
import threading


class SignalStop(SystemExit):
    """SIGINT/SIGTERM while the process starts: unwinds the start-up, exit code 0."""

    def __init__(self, signum):
        super().__init__(0)
        self.signum = signum


class _Signals:
    """This process's SIGINT/SIGTERM handler (one per process: signals are per process)."""

    def __init__(self):
        self.count = 0          # signals received while installed
        self.starting = False   # raise SignalStop (the process has not reached spin())
        self._old = None

    def _on_signal(self, signum, frame):
        self.count += 1
        if self.starting:
            self.starting = False       # once: the start-up's finally clauses must run
            raise SignalStop(signum)

    def install(self):
        """Install the handler; return whether this call did (main thread only, once)."""
        if self._old is not None or threading.current_thread() is not threading.main_thread():
            return False
        self._old = {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT,
                                                                    signal.SIGTERM)}
        return True

    def restore(self):
        """Put back the handlers :meth:`install` replaced."""
        for s, h in (self._old or {}).items():
            signal.signal(s, h)
        self._old = None


_SIGNALS = _Signals()


def stop_process_on_signals():
    """
    Make SIGINT/SIGTERM stop this process from now on (its ``main()`` calls it first).

    Until ``ros.spin.spin`` starts, a signal raises :class:`SignalStop` (see ``ros.spin``);
    from then on it ends the spin. The handler stays for the process's life.
    Does nothing outside the main thread.
    """
    if _SIGNALS.install() or _SIGNALS._old is not None:
        _SIGNALS.starting = True
