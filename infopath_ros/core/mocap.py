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
A simulated motion-capture system: which true poses it samples, their noise, their delay.

Two places simulate the mocap with this one model: the ``mocap`` node (kinematic
backend: it reads the followers' ``vehicle/pose``) and the ``sitl`` process (``--backend
mavlink``: it samples its simulated vehicles directly, as a simulator's mocap plugin does,
which spares a ROS hop per pose).

* ``rate_hz`` - samples are taken on the grid ``t0 + i / rate_hz`` of capture times,
  ``t0`` a robot's first capture (0: every pose offered, i.e. the control rate);
* ``noise_std_m`` / ``noise_std_yaw_rad`` - Gaussian noise on position (all three axes)
  and yaw, from one generator per robot seeded ``[seed, j]`` (robot ``j`` 0-based), so the
  noise does not depend on the order in which robots' poses arrive; position noise is
  drawn before yaw noise;
* ``latency_s`` - a sample is released this long after its capture time (its stamp stays
  the capture time, as a mocap driver stamps it): :meth:`MocapModel.hold` and
  :meth:`MocapModel.due`.

With zero noise and latency and ``rate_hz = 0`` a sample *is* the true pose, which the
equivalence of the graph with the in-process simulator needs.
"""

import heapq
import itertools
import math

import numpy as np

from .errors import ConfigError

__all__ = ['MocapModel']


class MocapModel:
    """
    The sampling, noise and delay of a simulated mocap for ``n_robots`` robots.

    Parameters
    ----------
    n_robots : int
    rate_hz : float
        Sample rate [Hz], >= 0 (0: every pose).
    noise_std_m, noise_std_yaw_rad : float
        Noise standard deviations, >= 0.
    latency_s : float
        Delay between capture and release [s], >= 0.
    seed : int
        Seed of the noise generators, >= 0.

    Raises
    ------
    ConfigError
        A value out of range (it names the field and the value).

    """

    def __init__(self, n_robots, *, rate_hz=0.0, noise_std_m=0.0, noise_std_yaw_rad=0.0,
                 latency_s=0.0, seed=0):
        for name, value in (('rate_hz', rate_hz), ('noise_std_m', noise_std_m),
                            ('noise_std_yaw_rad', noise_std_yaw_rad),
                            ('latency_s', latency_s)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ConfigError(name, value, 'must be a finite number >= 0')
        if not (isinstance(n_robots, int) and n_robots >= 1):
            raise ConfigError('n_robots', n_robots, 'must be an integer >= 1')
        if not (isinstance(seed, int) and seed >= 0):
            raise ConfigError('seed', seed, 'must be an integer >= 0')
        self.rate_hz = float(rate_hz)
        self.noise_std_m = float(noise_std_m)
        self.noise_std_yaw_rad = float(noise_std_yaw_rad)
        self.latency_s = float(latency_s)
        self.rngs = [np.random.default_rng([seed, j]) for j in range(n_robots)]
        self.next_sample = [None] * n_robots
        self._queue = []
        self._counter = itertools.count()

    @property
    def exact(self):
        """True when a sample is the true pose itself (no rate grid, noise or delay)."""
        return not (self.rate_hz or self.noise_std_m or self.noise_std_yaw_rad
                    or self.latency_s)

    def capture(self, j, t, pos, yaw):
        """
        Return robot ``j``'s (0-based) sample of the true pose at capture time ``t``.

        Parameters
        ----------
        j : int
        t : float
            Capture time [s] (the pose's stamp).
        pos : (3,) array_like
            True position.
        yaw : float
            True yaw [rad].

        Returns
        -------
        tuple or None
            ``(position, yaw)`` (``pos`` itself without noise, else a new (3,) ndarray), or
            None when ``t`` is before robot ``j``'s next sample time on the rate grid.

        """
        if self.rate_hz > 0:
            nxt = self.next_sample[j]
            if nxt is not None and t + 1e-9 < nxt:
                return None
            period = 1.0 / self.rate_hz
            base = nxt if nxt is not None else t
            # The next sample time on the rate grid after t.
            self.next_sample[j] = base + period * (math.floor((t - base) / period + 1e-9) + 1)
        rng = self.rngs[j]
        if self.noise_std_m > 0:
            pos = np.asarray(pos, dtype=float) + rng.normal(scale=self.noise_std_m, size=3)
        if self.noise_std_yaw_rad > 0:
            yaw = yaw + rng.normal(scale=self.noise_std_yaw_rad)
        return pos, yaw

    def hold(self, t, item):
        """Keep ``item`` (a sample captured at ``t``) until :meth:`due` at ``t + latency_s``."""
        heapq.heappush(self._queue, (t + self.latency_s, next(self._counter), item))

    def due(self, now):
        """Return the held items released at ``now``, in release (then capture) order."""
        out = []
        while self._queue and self._queue[0][0] <= now + 1e-9:
            out.append(heapq.heappop(self._queue)[2])
        return out

    @property
    def held(self):
        """The number of samples waiting for their release."""
        return len(self._queue)
