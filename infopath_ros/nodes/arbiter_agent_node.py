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
Arbiter agent (per robot): distributed collision arbitration, no central arbiter.

A thin node over ``core.distributed_arbiter.LockStepAgent`` (the robot's
``ArbiterAgent``: zone locks, stopping policy and yields, thesis §6.6.2). It replaces the
team's ``collision_arbiter`` with one agent per robot (``infopath launch --arbiter
distributed``); the follower is the same and obeys the same ``grant``.

Per step ``k``, when the robot's ``progress`` of step ``k`` (and, with persistent
sensing, its ``speed_profile`` of step ``k``) is in: the agent takes the robot's place,
sends what the protocol sends (releases, requests, retransmissions), and publishes the
follower's ``grant`` of step ``k`` (``flight_s``, the seconds it may fly: ``dt``, less to
stop short of an entering edge it holds no lock for, 0 to hold). If that flight is cut
while the agent awaits an answer, the grant waits for the answers up to ``answer_wait_s``
(steady time) and is then sent as things stand; the answers of a zero-delay exchange
then count as in ``core.distributed_arbiter.simulate_distributed``, which delivers in
rounds until quiet before it moves anyone. No answer means stop: waiting longer is never
needed for safety.

Messages go on the team topic ``arbiter/messages`` (std_msgs/Float64MultiArray, rows of
``core.distributed_arbiter.MESSAGE_COLUMNS``, dimensions ``message`` x ``field``; reliable,
volatile: a message that is late for a restarted peer is resent by the protocol). Every
agent reads every batch and handles the rows addressed to it at once, in the callback; a
batch that does not decode (a NaN, an index out of range, a wrong layout) is dropped
whole, counted and logged. ``drop_prob`` loses outgoing messages on purpose (fault
injection: safety never depends on delivery, only progress does).

Fixed paths (``LockStepAgent``): a ``progress`` off the robot's initial path is refused
and counted, and the step waits (the follower holds). The launcher refuses shaping steps
and the coverage policies with this arbiter. Robot 1's agent publishes the team's zones
once (``zones``, LATCHED, as the central arbiter does) for the markers and viewers.

Start and restart (``infopath launch --respawn``). Nothing is checkpointed. The node
first collects ``progress`` until none has come for ``settle_s`` (a restarted node gets
the history of the robot's places in one burst: up to 1000 steps, the follower's
``TRACK`` depth; the follower holds at the newest, whose grant it waits for), takes every
message already received but not yet handled (an executor runs a ready timer before
ready subscriptions, so a loaded agent could settle on the first steps of its burst:
what a CI run showed, a restarted agent waiting at step 1 with the team at 121, for a
speed profile of step 1 long gone from its 100-step history), and starts
at the newest step: at step 0 as built, later with the agent built afresh at the
robot's place (``LockStepAgent.rejoin``; safe, see there).
Replaying the history instead would be unsafe: the agent would believe its robot
outside a zone it is inside, and grant it. Until then it answers no message (the peers
resend) and publishes no grant, so every robot holds (the lock step).

A follower restarted *with* its agent (one process, or both killed) starts again from
its checkpoint, steps behind the team, and would fly those steps again with grants the
new agent decides afresh by message, unlike the lost ones: its past would change under
the other robots' fixed pasts. The agent tells this case by the other robots'
``progress`` (read while it settles; the lock step keeps the team within
``REPLAY_LAG`` steps): its robot more than that behind, it logs FATAL and exits with
``core.errors.EXIT_UNRECOVERABLE``, which the launcher never restarts (and the launcher
refuses ``--respawn`` with ``--compose`` in this mode).
"""

import numpy as np
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Float64MultiArray

from ..core.collision.distributed_arbiter import (DISTRIBUTED_POLICIES, LockStepAgent,
                                                  MESSAGE_COLUMNS, MESSAGE_KINDS,
                                                  messages_from_array, messages_to_array)
from ..core.errors import ConfigError, EXIT_UNRECOVERABLE
from ..ros import conversions as cv
from ..ros.lockstep import positive_speeds, StepStore
from ..ros.node import InfopathNode, OK, WARN
from ..ros.parameters import floats, Param
from ..ros.polled import take_waiting
from ..ros.qos import LATCHED, PROTOCOL, STATE
from ..ros.spin import run_node

#: Dimension labels of a message batch.
MESSAGE_LABELS = ('message', 'field')
#: Steps a robot may be behind the newest of the team in the lock step (its pipeline).
REPLAY_LAG = 3

PARAMS = (
    Param('paths', [0.0, 0.0, 1.0, 0.0, 1.0, 1.0], "Every robot's path, robot after robot, "
          'x0, y0, x1, y1, ... [m, ENU map]', check=floats(what='paths', even=True)),
    Param('path_sizes', [3], 'Waypoints of each robot in paths'),
    Param('starts', [0], "Every robot's start waypoint index"),
    Param('safety_radius', [0.1], 'Safety radius rho_safe of each robot [m]',
          check=floats(what='safety_radius', lo=0.0)),
    Param('speed_bound', 1.0, 'Largest speed any robot flies [m/s]', lo=0.0, lo_open=True,
          hi=100.0),
    Param('policy', 'greedy', 'Stopping policy: ' + ', '.join(DISTRIBUTED_POLICIES),
          check=lambda v: None if v in DISTRIBUTED_POLICIES
          else f'must be one of {", ".join(DISTRIBUTED_POLICIES)}'),
    Param('continue_cost', 'sum', "Min-Time's rule for 'continue': 'sum', 'max' or 'min'",
          check=lambda v: None if v in ('sum', 'max', 'min') else 'must be sum, max or min'),
    Param('use_speed_profile', False, 'The robot flies speed_profile (else speeds)'),
    Param('speeds', [1.0], "This robot's constant speed per segment without speed "
          'profiles [m/s] (one value: every segment)', check=floats(what='speeds', lo=0.0)),
    Param('lookahead_s', 0.05, 'Request a zone this long [s] of travel before its edge '
          '(hides message latency)', lo=0.0, hi=60.0),
    Param('retry_s', 0.1, 'Resend unanswered requests and yields this often [s]',
          lo=1e-3, hi=60.0),
    Param('ack_timeout_s', 0.5, 'A yield unanswered this long [s] counts as refused',
          lo=1e-3, hi=60.0),
    Param('lease_s', 2.0, 'Forget an accepted yield not polled for this long [s]',
          lo=1e-3, hi=600.0),
    Param('answer_wait_s', 0.01, "Hold a cut grant this long [steady s] for the peers' "
          'answers (the period of a timer made at start: read-only)', lo=0.0, hi=1.0),
    Param('drop_prob', 0.0, 'Fault injection: lose each outgoing message with this '
          'probability', lo=0.0, hi=1.0, read_only=False),
    Param('seed', 0, 'Seed of drop_prob', lo=0),
    Param('zone_sample_m', 0.01, 'Spacing of the published zone points [m] (robot 1)',
          lo=1e-4, hi=10.0),
    Param('settle_s', 0.3, 'At start, take the newest progress once none has come for '
          'this long [steady s] (a restart: its history comes in a burst)',
          lo=0.01, hi=10.0),
)


class ArbiterAgentNode(InfopathNode):
    """Run this robot's arbiter agent in lock step (see the module docstring)."""

    LOOP = 'planning'

    def __init__(self, **kwargs):
        super().__init__('arbiter_agent', PARAMS, robot_scoped=True, **kwargs)
        c = self.cfg
        self.r = c.robot - 1
        xy = np.asarray(c.paths, dtype=float).reshape(-1, 2)
        cuts = np.cumsum([0] + list(c.path_sizes))
        paths = [xy[a:b] for a, b in zip(cuts[:-1], cuts[1:])]
        own = len(paths[self.r])
        speeds = c.speeds * own if len(c.speeds) == 1 else c.speeds
        try:
            self.lsa = LockStepAgent(
                self.r, paths, c.starts, safety_radii=np.asarray(c.safety_radius, dtype=float),
                speeds=speeds, dt=c.dt, speed_bound=c.speed_bound, policy=c.policy,
                continue_cost=c.continue_cost, lookahead_s=c.lookahead_s, retry_s=c.retry_s,
                ack_timeout_s=c.ack_timeout_s, lease_s=c.lease_s)
        except ValueError as exc:
            # The core names its argument first ('speed_bound: ...', 'starts[1]: ...');
            # what it says of the zones ('robot 0: its whole path lies inside ...') comes
            # from the paths and the radii together.
            head = str(exc).split(':')[0].split('[')[0]
            key = head if head in self._specs else 'safety_radius'
            raise ConfigError(f'{self.get_fully_qualified_name()}.{key}', getattr(c, key),
                              str(exc) if key == head else f'with these paths: {exc}') from exc
        self.n_zones = self.lsa.zones.n_zones
        if c.robot == 1:
            # The zones are the team's (every agent has them); one agent shows them, in
            # the central arbiter's format, for the markers and viewers.
            self.pub_zones = self.create_publisher(PointCloud2, self.team_topic('zones'),
                                                   LATCHED)
            self.pub_zones.publish(cv.zones_to_msg(
                self.lsa.zones, sample_m=c.zone_sample_m,
                stamp=cv.stamp_of_step(0, epoch_s=c.epoch_s, dt=c.dt)))
        self.rng = np.random.default_rng(c.seed)
        self.k = None                # the step to grant next; None until settled
        self.newest = None           # newest progress step while settling
        self.store = StepStore()
        self.pending = None          # the step whose grant awaits answers
        self.sent = dict.fromkeys(MESSAGE_KINDS, 0)
        self.received = dict.fromkeys(MESSAGE_KINDS, 0)
        self.lost = 0
        self.held_steps = 0
        self.pub_grant = self.create_publisher(PointCloud2, 'grant', STATE)
        topic = self.team_topic('arbiter/messages')
        self.pub_msgs = self.create_publisher(Float64MultiArray, topic, PROTOCOL)
        self.subscribe(Float64MultiArray, topic, PROTOCOL,
                       lambda m: messages_from_array(
                           cv.multiarray_to_array(m, labels=MESSAGE_LABELS,
                                                  shape=(None, len(MESSAGE_COLUMNS)),
                                                  field='arbiter/messages'),
                           n_robots=self.lsa.zones.n_robots, n_zones=self.n_zones),
                       self._on_messages)
        self._progress_sub = self.subscribe(
            PointCloud2, 'progress', STATE,
            lambda m: (self.step_of(m), cv.cloud_from_msg(
                m, fields=('x', 'y', 'target', 'reached'), n=1, field='progress')),
            lambda m, v: self._put('progress', v))
        if c.use_speed_profile:
            self.subscribe(PointCloud2, 'speed_profile', STATE,
                           lambda m: (self.step_of(m), positive_speeds(cv.cloud_from_msg(
                               m, fields=('speed',), n=own, field='speed_profile')['speed'])),
                           lambda m, v: self._put('speed_profile', v))
        self.timer = self.create_timer(max(c.answer_wait_s, 1e-3), self._on_deadline,
                                       clock=self._steady)
        self.timer.cancel()
        self.settle_timer = self.create_timer(c.settle_s, self._settled,
                                              clock=self._steady)
        self.settle_timer.cancel()
        # The team's newest steps, while settling only (module docstring).
        self.team_newest = {}
        self._team_subs = [self.subscribe(
            PointCloud2, self.robot_topic(j, 'progress'), STATE,
            lambda m: self.step_of(m), lambda m, k, j=j: self._on_team(j, k))
            for j in range(1, c.n_robots + 1) if j != c.robot]

    def check_params(self, v):
        """Refuse per-robot arrays of the wrong size."""
        n = v['n_robots']
        if v['robot'] > n:
            return f'robot: {v["robot"]} is not one of the {n} robots'
        for key in ('path_sizes', 'starts', 'safety_radius'):
            if len(v[key]) != n:
                return f'{key}: expected {n} entries (one per robot)'
        if min(v['path_sizes']) < 3:
            return 'path_sizes: every path needs >= 3 waypoints'
        if 2 * sum(v['path_sizes']) != len(v['paths']):
            return (f'paths: {len(v["paths"]) // 2} waypoints, path_sizes sum to '
                    f'{sum(v["path_sizes"])}')
        if min(v['safety_radius']) <= 0:
            return 'safety_radius: must be > 0'
        own = v['path_sizes'][v['robot'] - 1]
        if not v['use_speed_profile'] and len(v['speeds']) not in (1, own):
            return f"speeds: expected 1 or {own} entries (this robot's segments)"
        return None

    # -- inputs ---------------------------------------------------------------------------
    def _put(self, name, value):
        k, v = value
        if self.k is None:
            self.store.put(name, k, v)
            if name == 'progress':
                self.settle_timer.reset()
                self.newest = k if self.newest is None else max(self.newest, k)
            return
        if k >= self.k:
            self.store.put(name, k, v)
        self._try_step()

    def _on_team(self, j, k):
        self.team_newest[j] = max(k, self.team_newest.get(j, k))

    def _settled(self):
        """Start at the newest progress collected (module docstring)."""
        for sub in [self._progress_sub] + self._team_subs:
            take_waiting(sub)
        self.settle_timer.cancel()          # after the messages taken: they reset it
        k = self.newest
        team = max(self.team_newest.values(), default=k)
        if k < team - REPLAY_LAG:
            self.get_logger().fatal(
                f'robot {self.cfg.robot} is at step {k}, the team at step {team}: its '
                'follower restarted from a checkpoint, and the grants of the steps it flies '
                'again died with the previous agent (decided by message, they cannot be '
                'decided again); the run cannot go on safely')
            self.finish(EXIT_UNRECOVERABLE)
            return
        for sub in self._team_subs:
            self.unsubscribe(sub)
        self._team_subs = []
        prog = self.store.get('progress', k)
        if k > 0:
            try:
                self.lsa.rejoin(k * self.cfg.dt, int(prog['reached'][0]),
                                int(prog['target'][0]), (prog['x'][0], prog['y'][0]))
            except ValueError as exc:
                self.reject('progress', exc)
                self.newest = None          # wait for a good place
                self.store.discard('progress', k)
                return
            self.get_logger().warning(
                f'rejoined at step {k}: the agent starts afresh where the robot is '
                f'(holding zones {sorted(self.lsa.agent.held)})')
            self.note('rejoined_at_step', k)
        self.k = k
        self.store.prune(k)
        self._try_step()

    def _on_messages(self, msg, msgs):
        if self.k is None:
            return                          # not started: the peers resend
        out = []
        for m in msgs:
            if m.dst == self.r:
                self.received[m.kind] += 1
                out += self.lsa.receive(m)
        self._send(out)
        if self.pending is not None and not self.lsa.waiting:
            self._grant()

    def _send(self, msgs):
        p = self.cfg.drop_prob
        if p > 0:
            keep = [m for m in msgs if not (p >= 1 or self.rng.random() < p)]
            self.lost += len(msgs) - len(keep)
            msgs = keep
        if not msgs:
            return
        for m in msgs:
            self.sent[m.kind] += 1
        self.pub_msgs.publish(cv.array_to_multiarray(messages_to_array(msgs), MESSAGE_LABELS))

    # -- the step -------------------------------------------------------------------------
    def _try_step(self):
        c = self.cfg
        while self.pending is None:
            k = self.k
            names = ['progress'] + (['speed_profile'] if c.use_speed_profile else [])
            missing = self.store.missing(k, names)
            if missing:
                self.waiting(k, missing)
                return
            self.waiting(k, [])
            prog = self.store.get('progress', k)
            try:
                if c.use_speed_profile:
                    self.lsa.set_speeds(self.store.get('speed_profile', k))
                flight, out = self.lsa.step(k * c.dt, int(prog['reached'][0]),
                                            int(prog['target'][0]),
                                            (prog['x'][0], prog['y'][0]))
            except ValueError as exc:
                # A place off the fixed path: the follower holds on this step until a
                # good one comes (the agent took nothing of it; the profile is kept).
                self.store.discard('progress', k)
                self.reject('progress', exc)
                return
            self._send(out)
            self.pending = k
            if flight < c.dt and self.lsa.waiting and c.answer_wait_s > 0:
                self.timer.reset()          # the grant goes at the first answer or then
                return
            self._grant()

    def _on_deadline(self):
        self.timer.cancel()
        if self.pending is not None:
            self._grant()

    def _grant(self):
        c = self.cfg
        k = self.pending
        self.timer.cancel()
        flight = self.lsa.flight()
        if flight < c.dt:
            self.held_steps += 1
        self.pub_grant.publish(cv.cloud_to_bytes(
            {'flight_s': [flight]}, stamp=cv.stamp_of_step(k, epoch_s=c.epoch_s, dt=c.dt)))
        self.pending = None
        self.store.prune(k + 1)
        self.k = k + 1
        self.note('step', k)
        self.count_step(k)
        self.note('stops', self.lsa.agent.stops)
        self.note('overruns', self.lsa.agent.overruns)
        self.note('messages_sent', sum(self.sent.values()))
        self.note('messages_received', sum(self.received.values()))
        self._try_step()

    def summary(self):
        """Return the protocol counts (also the last log line)."""
        a = self.lsa.agent
        return {'steps': self.k or 0, 'stops': a.stops, 'decisions': a.decisions,
                'overruns': a.overruns, 'cut_steps': self.held_steps, 'sent': dict(self.sent),
                'received': dict(self.received), 'lost_on_purpose': self.lost}

    def health(self):
        """Report an overrun (the follower passed an edge it had no lock for) as WARN."""
        a = self.lsa.agent
        if a.overruns:
            return WARN, f'step {self.k}: {a.overruns} overruns (motion disobeyed the grant)'
        state = ('waiting for an answer' if self.lsa.waiting else
                 f'holding zones {sorted(a.held)}' if a.held else 'no zone')
        if self.k is None:
            return OK, 'starting: collecting progress'
        return OK, f'step {self.k}, {state}'

    def on_shutdown(self):
        """Log the protocol counts (tests and the soak read them)."""
        s = self.summary()
        self.get_logger().info(
            f"arbiter agent: {s['steps']} steps, {s['stops']} stops, {s['cut_steps']} cut "
            f"steps, {s['decisions']} decisions, {s['overruns']} overruns; sent "
            f"{sum(s['sent'].values())} {s['sent']}, received {sum(s['received'].values())}, "
            f"lost on purpose {s['lost_on_purpose']}")
        super().on_shutdown()


def main(args=None):
    """Run the arbiter agent node."""
    return run_node(ArbiterAgentNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
