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
Simulated environment (team, simulation only): the true field, the point sensor, Z.

* Point sensor: for every ``robot<j>/mocap/pose`` it publishes ``robot<j>/measurement``
  (PointCloud2, one point ``x, y, phi``, same stamp): ``phi = K(p)^T a`` (SPEC §1) at the
  robot's mocap position, plus optional Gaussian noise (``noise_std``; 0 reproduces the
  simulator).
* Accumulation field (persistent sensing, ``persistent: true``): once the true vehicle
  poses ``robot<j>/vehicle/pose`` of every robot at step ``k`` are in, it advances ``Z``
  at the POIs over ``[t_k, t_{k+1})`` with the footprints ``||q - p_r|| <= rho_r`` held
  for the step, exactly (the Lindley form of ``core.accumulation.simulate_accumulation``,
  (6.1)), and publishes ``accumulation`` (PointCloud2 ``x, y, phi, Z`` at the POIs,
  stamp ``t_{k+1}``) every ``accumulation_every`` steps. Checkpoint (``ros.node``):
  ``Z``, its step and the noise generator's state.
* The truth, for reports: ``field_truth`` (PointCloud2 at the basis centres, fields
  ``x, y, a``: the true parameters ``a`` of ``phi = K^T a``, stamp ``t_0``), once at start,
  latched, so a recorder or report that joins later still gets it. Decision: the truth
  is a topic of the environment (which alone knows it) rather than a parameter of the
  mission, so ``infopath report`` computes the estimate errors from a bag alone (the
  recorded ``robot<r>/estimate`` of every step against this), and the mission keeps
  reading estimates only near the end.
"""

import json

from geometry_msgs.msg import PoseStamped
import numpy as np
from sensor_msgs.msg import PointCloud2

from .basis import BASIS_PARAMS, make_basis
from ..core.accumulation import coverage_indicators, simulate_accumulation
from ..ros import conversions as cv
from ..ros.lockstep import StepStore
from ..ros.node import InfopathNode
from ..ros.parameters import CHECKPOINT_PARAMS, floats, Param
from ..ros.qos import LATCHED, SENSOR, STATE, TRACK
from ..ros.spin import run_node


PARAMS = BASIS_PARAMS + CHECKPOINT_PARAMS + (
    Param('n_robots', 1, 'Robots in the team', lo=1, hi=200),
    Param('a_true', [1.0], 'True parameters a of phi = K^T a, one per basis function',
          check=floats(what='a_true', lo=0.0)),
    Param('noise_std', 0.0, 'Standard deviation of the point-sensor noise [field units]',
          lo=0.0, hi=1e9, read_only=False),
    Param('seed', 0, 'Seed of the sensor noise', lo=0),
    Param('pose_qos', 'state', "QoS of mocap/pose: 'state' or 'sensor'",
          check=lambda v: None if v in ('state', 'sensor') else "must be 'state' or 'sensor'"),
    Param('persistent', False, 'Simulate the accumulation field Z at the POIs'),
    Param('pois', [0.5, 0.5], 'Points of interest x0, y0, ... [m]',
          check=floats(what='pois', even=True)),
    Param('rho', [0.1], 'Footprint radius with which each robot consumes Z [m] '
          "(the scenario's persistent.rho_consume)", check=floats(what='rho', lo=0.0)),
    Param('c', [1.0], 'Consumption rate of each robot [field units / s]',
          check=floats(what='c', lo=0.0)),
    Param('accumulation_every', 1, 'Publish Z every this many steps', lo=1, hi=100000),
)


class EnvironmentNode(InfopathNode):
    """Measure the true field at mocap poses and integrate the accumulation field."""

    def __init__(self, **kwargs):
        super().__init__('environment', PARAMS, **kwargs)
        c = self.cfg
        self.region, self.basis = make_basis(c)
        self.a_true = np.asarray(c.a_true, dtype=float)
        self.rng = np.random.default_rng(c.seed)
        qos = STATE if c.pose_qos == 'state' else SENSOR
        self.pubs = []
        for j in range(1, c.n_robots + 1):
            # TRACK (1000 steps): nothing in the learning phase waits for an adaptation, so
            # with --fast (no start barrier) the robots can fly their learning laps before
            # a slow-to-discover adaptation matches; it must still find step 0 here (a CI
            # run: ch. 4's 180 learning steps outran a depth of 100).
            self.pubs.append(self.create_publisher(PointCloud2,
                                                   self.robot_topic(j, 'measurement'), TRACK))
            self.subscribe(PoseStamped, self.robot_topic(j, 'mocap/pose'), qos,
                           lambda m, j=j: cv.pose_from_msg(m, field=f'robot{j}/mocap/pose'),
                           lambda m, v, j=j: self._on_pose(j, m, v))
        self.measured = 0
        centres = self.basis.centres
        self.pub_truth = self.create_publisher(PointCloud2, 'field_truth', LATCHED)
        self.pub_truth.publish(cv.cloud_to_bytes(
            {'x': centres[:, 0], 'y': centres[:, 1], 'a': self.a_true},
            stamp=cv.stamp_of_step(0, epoch_s=c.epoch_s, dt=c.dt)))
        if c.persistent:
            self.pois = np.asarray(c.pois, dtype=float).reshape(-1, 2)
            self.phi_pois = self.basis.evaluate(self.pois) @ self.a_true
            self.Z = np.zeros(len(self.pois))
            self.kz = 0
            self.store = StepStore()
            self.pub_z = self.create_publisher(PointCloud2, 'accumulation', STATE)
            # TRACK, the followers' depth: a restarted environment restores Z from its
            # checkpoint and needs every pose since. Its measurements let the robots run on
            # before the checkpoint comes back (seconds under load), and a depth-100
            # reader kept only the newest 100 poses of the history it joined, so a
            # restart more than 100 steps behind waited for ever (a CI failure).
            for j in range(1, c.n_robots + 1):
                self.subscribe(PoseStamped, self.robot_topic(j, 'vehicle/pose'), TRACK,
                               lambda m: (self.step_of(m),
                                          cv.pose_from_msg(m, field='vehicle/pose')[0][:2]),
                               lambda m, v, j=j: self._on_vehicle(j, v))
            self.enable_checkpoints()
            self._publish_z()

    @property
    def k(self):
        """The accumulation's next step (what a checkpoint is compared with)."""
        return self.kz

    def checkpoint_state(self):
        """Return Z of step ``kz`` and the noise generator's state (``ros.node``)."""
        return {'Z': self.Z, 'measured': np.int64(self.measured),
                'rng': np.array(json.dumps(self.rng.bit_generator.state))}

    def restore_state(self, state):
        """Take back a checkpoint, republish its Z and integrate on."""
        self.kz = int(state['k'])
        self.Z = state['Z'].copy()
        self.measured = int(state['measured'])
        self.rng.bit_generator.state = json.loads(str(state['rng']))
        self.store.prune(self.kz)
        self._publish_z()
        self._integrate()

    def check_params(self, v):
        """Refuse a parameter set whose sizes disagree."""
        m = v['basis_grid'][0] * v['basis_grid'][1]
        if len(v['a_true']) != m:
            return f'a_true: expected {m} entries (basis_grid), got {len(v["a_true"])}'
        if v['persistent']:
            for key in ('rho', 'c'):
                if len(v[key]) != v['n_robots']:
                    return f'{key}: expected {v["n_robots"]} entries (one per robot)'
            if min(v['rho']) <= 0:
                return 'rho: footprint radii must be > 0'
        return None

    def true_field(self, points):
        """Return ``phi`` at ``(k, 2)`` points."""
        return self.basis.evaluate(points) @ self.a_true

    def _on_pose(self, j, msg, value):
        pos = value[0][:2]
        # The simulator measures the whole team at once, (N, m) @ (m,); the same shapes
        # give the same rounding, so the lock step stays bit-for-bit equal to it.
        phi = float(self.true_field(np.tile(pos, (self.cfg.n_robots, 1)))[j - 1])
        if self.cfg.noise_std > 0:
            phi += float(self.rng.normal(scale=self.cfg.noise_std))
        self.pubs[j - 1].publish(cv.cloud_to_bytes({'x': [pos[0]], 'y': [pos[1]], 'phi': [phi]},
                                                   stamp=msg.header.stamp))
        self.measured += 1
        self.note('measurements', self.measured)

    def _on_vehicle(self, j, value):
        k, pos = value
        self.store.put(f'robot{j}', k, pos)
        self._integrate()

    def _integrate(self):
        names = [f'robot{i}' for i in range(1, self.cfg.n_robots + 1)]
        while True:
            missing = self.store.missing(self.kz, names)
            if missing:
                self.waiting(self.kz, [f'{n}/vehicle/pose' for n in missing])
                return
            self.waiting(self.kz, [])
            pos = np.array([self.store.get(n, self.kz) for n in names])
            covered = coverage_indicators(pos[None], self.pois, np.asarray(self.cfg.rho))
            self.Z = simulate_accumulation(self.phi_pois, np.asarray(self.cfg.c), covered,
                                           self.cfg.dt, z0=self.Z)[1]
            self.store.prune(self.kz)
            self.kz += 1
            if self.kz % self.cfg.accumulation_every == 0:
                self._publish_z()
            self.checkpoint(self.kz)

    def _publish_z(self):
        stamp = cv.stamp_of_step(self.kz, epoch_s=self.cfg.epoch_s, dt=self.cfg.dt)
        self.pub_z.publish(cv.cloud_to_bytes({'x': self.pois[:, 0], 'y': self.pois[:, 1],
                                              'phi': self.phi_pois, 'Z': self.Z}, stamp=stamp))
        self.note('Z_max', f'{float(self.Z.max()):.6g}')
        self.note('accumulation_step', self.kz)


def main(args=None):
    """Run the environment node."""
    return run_node(EnvironmentNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
