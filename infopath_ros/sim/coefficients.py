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
Record every robot's basis-coefficient estimate over learning (``params.csv``).

The thesis draws each coefficient's error over the learning phase (fig. 7-4) and the
estimated field at learning iterations (figs. 2-4, 3-4, 4-5, 5-4); ``metrics.csv`` keeps
only scalars, so :class:`CoefficientRecorder` keeps ``a_hat_r`` of every robot at every
learning step (a copy of an ``(N, m)`` array a step) and writes them with their errors
``a_tilde_r = a_hat_r - a`` (SPEC §5: the ã of V (2.25), (4.19)).
"""

import csv
import os

import numpy as np

#: The file :meth:`CoefficientRecorder.write` writes.
PARAMS_FILE = 'params.csv'


def params_columns(n_coefficients):
    """
    Return the ``params.csv`` columns for ``n_coefficients`` basis functions.

    ``step``, ``t`` [s] and ``robot`` (1-based), then ``a_hat_1 .. a_hat_m`` and
    ``a_tilde_1 .. a_tilde_m`` (``a_hat_j - a_j``, signed, units of phi), ``j`` in the
    basis's index order (``summary.json``: ``basis.index_convention``).
    """
    m = range(1, n_coefficients + 1)
    return (['step', 't', 'robot'] + [f'a_hat_{j}' for j in m]
            + [f'a_tilde_{j}' for j in m])


class CoefficientRecorder:
    """
    The estimates ``a_hat_r`` of every robot at the recorded steps.

    Built on the initial team (it records step 0); the runner calls :meth:`record` after
    every learning step.

    Parameters
    ----------
    team : core.engine.Team
        Read for ``a_true`` ((m,)), ``a_hat`` ((N, m)) and ``t`` [s].

    """

    def __init__(self, team):
        self.a_true = np.array(team.a_true, dtype=float)
        self.steps = []
        self.times = []
        self._a_hat = []
        self.record(0, team)

    def record(self, step, team):
        """Keep a copy of ``team.a_hat`` as the estimate at ``step`` (time ``team.t``)."""
        self.steps.append(int(step))
        self.times.append(float(team.t))
        self._a_hat.append(np.array(team.a_hat, dtype=float))

    @property
    def estimates(self):
        """Return ``a_hat`` as a ``(steps, N, m)`` array, in recording order."""
        return np.stack(self._a_hat)

    @property
    def errors(self):
        """Return ``a_tilde = a_hat - a`` as a ``(steps, N, m)`` array (units of phi)."""
        return self.estimates - self.a_true

    def write(self, out_dir):
        """
        Write ``out_dir/params.csv``: a row per recorded step and robot; return its name.

        Floats are written as ``metrics.csv`` writes them (``repr``: they read back
        exactly).
        """
        est = self.estimates
        err = self.errors
        n_robots, m = est.shape[1], est.shape[2]
        with open(os.path.join(out_dir, PARAMS_FILE), 'w', newline='') as f:
            writer = csv.writer(f)
            writer.writerow(params_columns(m))
            for k, (step, t) in enumerate(zip(self.steps, self.times)):
                for r in range(n_robots):
                    writer.writerow([step, t, r + 1, *est[k, r].tolist(),
                                     *err[k, r].tolist()])
        return PARAMS_FILE
