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
Adaptation (per robot, Algorithms 1/4 layer 1): the robot's estimate ``a_hat_r``.

Step ``k`` (the order of ``core.engine.Team.step``, one robot's share):

1. the point measurement ``phi(p_r)`` of step ``k`` (``measurement``: where and what) adds
   ``w_r dt K K^T`` and ``w_r dt K phi`` to ``Lambda_r``, ``lambda_r`` (4.11)-(4.12);
   ``w_r = w`` while this robot has flown fewer than ``learning_laps`` laps, else 0:
   read from its own ``lap_status`` (the follower's held message, ``done`` 0 or 1 and
   the steps it holds for: ``follower_node.lap_status``), not from its ``progress``.
   Decision: ``done`` is exactly "laps >= learning_laps" of that step, and the held
   message covers the learning phase in a few dozen messages where ``progress`` costs
   one delivery (and one executor wake) per robot and step. The team's phase is not
   read either. Shaping begins only once every robot has flown its laps (SPEC §8,
   ``sim.runner``), so the simulator's "learning and fewer laps" is "fewer laps"
   alone, and the other robots' status would cost deliveries for nothing. Once this
   robot has flown its laps ``w_r`` is 0 for good (laps never decrease), so the node
   unsubscribes from its ``lap_status`` (:meth:`AdaptationNode._learned`): it is paced
   by ``measurement`` and ``adaptation_b`` (docs/graph.md, "Messages nobody needs", has
   the measured table);
2. the consensus weights ``l_rr'`` (4.16) from the robots' positions of step ``k`` (own:
   the measurement's position; others: their ``mocap/pose``), or ``l_const`` for every
   pair when ``D_max = 0`` (the thesis's "very large" D_max). With ``D_max = 0`` (a
   read-only parameter) no position is used, so the node does not subscribe to the
   others' ``mocap/pose``: on ch. 5 that is 9 deliveries per robot and step, 9000 a
   second for the team;
3. ``b_r`` (4.14) of step ``k`` from this robot's path controller (``adaptation_b``, a held
   message: the 0 of the steps that move nothing holds until the next move, ``ros.lockstep``).
   Decision: the path controller computes it, because it owns the cell moments of the
   joint partition and the waypoint velocities actually applied (capped and switched);
   recomputing them here would duplicate the partition;
4. ``core.engine.adaptation_step`` (the semi-implicit law (4.15)-(4.17) with
   projection) gives ``a_hat_r`` of step ``k + 1``, published on ``estimate``
   (PointCloud2, one point per basis function: its centre ``x, y`` and ``a_hat``).

Every step's estimate goes on ``estimate`` (the consensus partners, the arbiter's
coverage policies, the mission, a recorder). The same message goes on
``estimate/planning`` only on the steps its robot's planners may use it. That is
a step ``j`` that no ``b`` this node holds covers yet (its path controller has not
computed ``j``, so ``j`` may be a move step, the only steps it reads an estimate on),
and, with ``profile_every = Q > 0``, a step with ``j % Q == 0`` (the persistent node's
solve steps, ``core.rules.profile_solved``). Decision, and why: the planners
read it on one step in ``P`` and ``Q``, and a delivery costs about 300 us of CPU on
this machine, the publisher's share of it per reader. The two readers took 4 of the
7 ``estimate`` deliveries of a ch. 7 step at 5:5 (docs/graph.md, "Messages nobody
needs"). The rule needs nothing but what the node reads. The zero ``b`` of the steps
that move nothing holds up to the step before the next move step
(``core.rules.zero_b_held_until``), so a move step is never covered. A step that
moves nothing may be sent anyway when its ``b`` comes after the estimate. That costs
a delivery, never a step.

Only neighbours with ``l_rr' > 0`` are waited for. Inputs that do not arrive hold the
estimate (diagnostics STALE after ``stale_timeout_s``). Checkpoint (``ros.node``):
``a_hat``, ``Lambda``, ``lambda``, the parameter-error integral and whether this robot
has flown its learning laps.
"""

from geometry_msgs.msg import PoseStamped
import numpy as np
from sensor_msgs.msg import PointCloud2

from .basis import BASIS_PARAMS, make_basis
from ..core.engine import adaptation_step, consensus_weights
from ..core.rules import learning_weight, measurement_update, profile_solved
from ..ros import conversions as cv
from ..ros.lockstep import basis_values, PoseHistory, read_held, StepStore
from ..ros.node import InfopathNode
from ..ros.parameters import CHECKPOINT_PARAMS, floats, Param
from ..ros.qos import SENSOR, STATE, TRACK
from ..ros.spin import run_node

#: The topic of each store name a step waits for (what a wait names; the others are topics).
_TOPICS = {'b': 'adaptation_b', 'laps': 'lap_status'}

PARAMS = BASIS_PARAMS + CHECKPOINT_PARAMS + (
    Param('gamma', 1.0, 'Adaptation gain gamma (4.15)', lo=0.0, lo_open=True, hi=1e12),
    Param('Gamma', [1.0], 'Diagonal of Gamma, one entry per basis function (4.17)',
          check=floats(what='Gamma', lo=1e-300)),
    Param('w', 1.0, 'Data weight w while learning (4.11)', lo=0.0, lo_open=True, hi=1e12),
    Param('zeta', 0.0, 'Consensus gain zeta (4.15)', lo=0.0, hi=1e12),
    Param('D_max', 0.0, 'Consensus range D_max [m] (4.16); 0 = very large (use l_const)',
          lo=0.0, hi=1e9),
    Param('l_const', 0.0, 'Consensus weight of every pair when D_max = 0', lo=0.0, hi=1e12),
    Param('a_hat_init', [0.0], 'Initial estimate, one entry per basis function',
          check=floats(what='a_hat_init', lo=0.0)),
    Param('learning_laps', 1, 'Laps every robot learns on its initial path', lo=0, hi=100),
    Param('pose_qos', 'state', "QoS of mocap/pose: 'state' or 'sensor'",
          check=lambda v: None if v in ('state', 'sensor') else "must be 'state' or 'sensor'"),
    Param('profile_every', 0, "The persistent node's solve steps (persistent.profile_every): "
          'estimate/planning also carries every step j with j % profile_every == 0 (0: no '
          'persistent node)', lo=0, hi=100000),
)


class AdaptationNode(InfopathNode):
    """Run the adaptation law of one robot in lock step (see the module docstring)."""

    LOOP = 'planning'

    def __init__(self, **kwargs):
        super().__init__('adaptation', PARAMS, robot_scoped=True, **kwargs)
        c = self.cfg
        self.region, self.basis = make_basis(c)
        m = self.basis.size
        self.m = m
        self.r = c.robot
        self.a_hat = np.asarray(c.a_hat_init, dtype=float).copy()
        self.Lam = np.zeros((m, m))
        self.lam = np.zeros(m)
        self.param_err = 0.0
        self.k = 0
        self.learned = False               # this robot has flown its learning laps
        self.store = StepStore()
        # The neighbours' poses, only where the weights use positions (a finite D_max).
        self.poses = ({j: PoseHistory() for j in range(1, c.n_robots + 1) if j != self.r}
                      if np.isfinite(self._dmax()) else {})
        centres = self.basis.centres
        self._xy = {'x': centres[:, 0], 'y': centres[:, 1]}
        self.pub = self.create_publisher(PointCloud2, 'estimate', STATE)
        self.pub_planning = self.create_publisher(PointCloud2, 'estimate/planning', STATE)
        qos = STATE if c.pose_qos == 'state' else SENSOR
        # TRACK, the environment's depth (environment_node): the learning laps may be
        # flown before this node matches, and it needs every step's measurement.
        self.subscribe(PointCloud2, 'measurement', TRACK,
                       lambda msg: (self.step_of(msg), cv.cloud_from_msg(
                           msg, fields=('x', 'y', 'phi'), n=1, field='measurement')),
                       lambda msg, v: self._put('measurement', v))
        self.subscribe(PointCloud2, 'adaptation_b', STATE,
                       lambda msg: (self.step_of(msg), basis_values(
                           msg, self.basis.centres, 'b', 'adaptation_b',
                           k=self.step_of(msg))),
                       lambda msg, v: self._put_b(v))
        self._laps = self.subscribe(
            PointCloud2, 'lap_status', STATE,
            lambda msg: (self.step_of(msg), *read_held(
                msg, self.step_of(msg), ('done',), n=1, field='lap_status')),
            lambda msg, v: self._put_laps(v))
        for j in range(1, c.n_robots + 1):
            if j == self.r:
                continue
            self.subscribe(PointCloud2, self.robot_topic(j, 'estimate'), STATE,
                           lambda msg, j=j: (self.step_of(msg), basis_values(
                               msg, self.basis.centres, 'a_hat', f'robot{j}/estimate')),
                           lambda msg, v, j=j: self._put(f'estimate{j}', v))
            if j in self.poses:
                self.subscribe(PoseStamped, self.robot_topic(j, 'mocap/pose'), qos,
                               lambda msg: (cv.from_stamp(msg.header.stamp),
                                            cv.pose_from_msg(msg)[0][:2]),
                               lambda msg, v, j=j: self._on_pose(j, v))
        self.enable_checkpoints()
        self._publish()

    def checkpoint_state(self):
        """Return the estimate and the integrals of step ``k`` (``ros.node``)."""
        return {'a_hat': self.a_hat, 'Lam': self.Lam, 'lam': self.lam,
                'param_err': np.float64(self.param_err), 'learned': np.bool_(self.learned)}

    def restore_state(self, state):
        """Take back a checkpoint, republish its estimate and compute on."""
        self.k = int(state['k'])
        self.a_hat, self.Lam, self.lam = state['a_hat'], state['Lam'], state['lam']
        self.param_err = float(state['param_err'])
        self.learned = bool(state['learned'])
        if self.learned:
            self._learned()
        self._publish()
        self._try_step()

    def check_params(self, v):
        """Refuse per-basis arrays of the wrong size and a team without consensus."""
        m = v['basis_grid'][0] * v['basis_grid'][1]
        for key in ('Gamma', 'a_hat_init'):
            if len(v[key]) not in (1, m) or (key == 'a_hat_init' and len(v[key]) != m):
                return f'{key}: expected {m} entries (basis_grid), got {len(v[key])}'
        if len(v['Gamma']) != m:
            return f'Gamma: expected {m} entries (basis_grid), got {len(v["Gamma"])}'
        if v['robot'] > v['n_robots']:
            return f'robot: {v["robot"]} > n_robots {v["n_robots"]}'
        return None

    # -- inputs ---------------------------------------------------------------------------
    def _put(self, name, value):
        k, v = value
        self.store.put(name, k, v)
        self._try_step()

    def _put_b(self, value):
        """Take a ``b`` (a held message, ``ros.lockstep``: the 0 between moves holds)."""
        k, (b, until) = value
        self.store.put_held('b', k, b, until)
        self._try_step()

    def _put_laps(self, value):
        """Take a ``lap_status`` (held: whether the laps are flown, up to its hold's end)."""
        k, d, until = value
        self.store.put_held('laps', k, bool(d['done'][0]), until)
        self._try_step()

    def _on_pose(self, j, value):
        self.poses[j].add(*value)
        self._try_step()

    # -- the step -------------------------------------------------------------------------
    def _try_step(self):
        c = self.cfg
        while True:
            k = self.k
            names = ['measurement', 'b'] + ([] if self.learned else ['laps'])
            missing = self.store.missing(k, names)
            pos = None
            if not missing:
                pos = self._positions(k)
                if isinstance(pos, list):
                    missing = pos
            if not missing:
                lw = self._weights(pos)
                missing = [f'robot{j}/estimate' for j in range(1, c.n_robots + 1)
                           if j != self.r and lw[j - 1] > 0
                           and self.store.get(f'estimate{j}', k) is None]
            if missing:
                self.waiting(k, [_TOPICS.get(n, n) for n in missing])
                return
            self.waiting(k, [])
            self._step(k, pos, lw)

    def _positions(self, k):
        """Return every robot's position at step k, or the list of missing poses."""
        c = self.cfg
        meas = self.store.get('measurement', k)
        own = np.array([meas['x'][0], meas['y'][0]])
        if np.isinf(self._dmax()):
            return None
        t = self.step_time(k)
        out = np.zeros((c.n_robots, 2))
        missing = []
        for j in range(1, c.n_robots + 1):
            if j == self.r:
                out[j - 1] = own
                continue
            p = self.poses[j].at(t)
            if p is None:
                missing.append(f'robot{j}/mocap/pose')
            else:
                out[j - 1] = p
        return missing if missing else out

    def _dmax(self):
        return np.inf if self.cfg.D_max == 0 else self.cfg.D_max

    def _weights(self, pos):
        """Return row ``r`` of the consensus weights (4.16)."""
        return self._weight_matrix(pos)[self.r - 1]

    def _weight_matrix(self, pos):
        c = self.cfg
        if pos is None:
            pos = np.zeros((c.n_robots, 2))
        return consensus_weights(pos, D_max=self._dmax(), l_const=c.l_const)

    def _step(self, k, pos, lw):
        c = self.cfg
        r = self.r
        # A robot that has flown its laps counts them all (as the path controller's phase).
        w_r = np.zeros(1) if self.learned else learning_weight(
            [c.learning_laps if self.store.get('laps', k) else 0], w=c.w,
            learning_laps=c.learning_laps)
        if not self.learned and w_r[0] == 0.0:
            self.learned = True
            self._learned()
        meas = self.store.get('measurement', k)
        kv = self.basis.evaluate(np.array([[meas['x'][0], meas['y'][0]]]))
        phi = np.asarray(meas['phi'][:1], dtype=float)
        dt = c.dt
        Lam, lam, err = measurement_update(self.Lam[None], self.lam[None],
                                           np.array([self.param_err]), kv, phi,
                                           self.a_hat[None], w_r, dt)
        self.Lam, self.lam, self.param_err = Lam[0], lam[0], float(err[0])
        others = np.zeros((c.n_robots, self.m))
        for j in range(1, c.n_robots + 1):
            if j != r and lw[j - 1] > 0:
                others[j - 1] = self.store.get(f'estimate{j}', k)
        # The engine forms lw @ a_hat for the whole team, (N, N) @ (N, m); the same shapes
        # give the same rounding. Rows of robots out of range (weight 0) stay 0.
        others[r - 1] = self.a_hat
        nsum = (self._weight_matrix(pos) @ others)[r - 1]
        b = self.store.get('b', k)
        self.a_hat = adaptation_step(self.a_hat[None], self.Lam[None], self.lam[None],
                                     b[None], nsum[None], np.array([lw.sum()]), dt=dt,
                                     gamma=c.gamma, Gamma=np.asarray(c.Gamma, dtype=float),
                                     zeta=c.zeta)[0]
        self.k = k + 1
        self.store.prune(k)
        self._publish()
        self.checkpoint(self.k)

    def planners_read(self, j):
        """
        Return whether this robot's planners may read the estimate of step ``j``.

        True on a step that no ``b`` this node holds covers (``StepStore.covers``: a
        possible move step of the path controller) and on the persistent node's solve
        steps (module docstring). The follower's ``path_controller_reads`` is the same rule
        for its ``progress``.
        """
        q = self.cfg.profile_every
        return not self.store.covers(j, 'b') or (q > 0 and profile_solved(j, q))

    def _learned(self):
        """Unsubscribe from ``lap_status``: ``w_r`` is 0 from now on (module docstring, 1)."""
        if self._laps is not None:
            self.unsubscribe(self._laps)
            self._laps = None

    def _publish(self):
        c = self.cfg
        stamp = cv.stamp_of_step(self.k, epoch_s=c.epoch_s, dt=c.dt)
        msg = cv.cloud_to_bytes({'x': self._xy['x'], 'y': self._xy['y'], 'a_hat': self.a_hat},
                                stamp=stamp)
        self.pub.publish(msg)
        if self.planners_read(self.k):
            self.pub_planning.publish(msg)
        self.note('step', self.k)
        self.count_step(self.k - 1)     # step k - 1 computed: due at t_{k-1}
        self.note('phase', 'learned' if self.learned else 'learning')
        self.note('param_error_integral', f'{self.param_err:.6g}')


def main(args=None):
    """Run the adaptation node."""
    return run_node(AdaptationNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
