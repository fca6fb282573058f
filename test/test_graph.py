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
The whole graph as separate processes, against the in-process simulator.

The lock step makes the graph compute exactly what ``infopath_ros.sim.runner.run``
computes: the tolerance on final paths, estimates, margins and the accumulation field is
1e-9 (absolute; the runs agree to the last bit today, the margin is for BLAS builds that
round a product differently). Timing differs between runs; the result does not.
"""

import functools
import json
import os
import signal
import subprocess
import sys
import time

from _fixtures import set_args
from infopath_ros.core.scenario import load_scenario
from infopath_ros.sim.runner import run as run_sim
import numpy as np
import pytest


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TOL = 1e-9


def launch(args, out, timeout):
    cmd = [sys.executable, '-m', 'infopath_ros.graph.launch', *args, '--out', str(out),
           '--timeout', str(timeout)]
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=timeout + 30)


def compare(summary, sim, persistent):
    assert summary['complete']
    assert not summary['phase_start_uncertain']
    assert summary['learning_steps'] == sim['learning_steps']
    for r, (g, s) in enumerate(zip(summary['robots'], sim['robots'])):
        np.testing.assert_allclose(g['final_path'], s['final_path'], atol=TOL, rtol=0,
                                   err_msg=f'robot {r + 1} path')
        np.testing.assert_allclose(g['a_hat'], s['a_hat'], atol=TOL, rtol=0,
                                   err_msg=f'robot {r + 1} estimate')
    if persistent:
        fm = sim['final_metrics']
        est = [fm[f'margin_est_r{r + 1}'] for r in range(len(sim['robots']))]
        np.testing.assert_allclose(summary['margins_est'], est, atol=TOL, rtol=0)
        np.testing.assert_allclose(summary['margin_true'], sim['margin_true_final'], atol=TOL)
        np.testing.assert_allclose(summary['Z'], sim['Z_final'], atol=TOL, rtol=0)


def check_loops(stderr, summary, *, n_robots, planning, nominal_hz, mocap=True):
    """
    Check the launcher's report of the loops (core.loops): a line each, as in the summary.

    Counts only, no timing: every follower flew every step up to the final one, every
    planning node of ``planning`` (per robot, and the team's ``collision_arbiter``)
    computed steps and has a rate.
    """
    rows = {r['node']: r for r in summary['loops']['rows']}
    want = [f'/robot{r}/follower' for r in range(1, n_robots + 1)] + \
        [f'/robot{r}/{p}' for r in range(1, n_robots + 1) for p in planning if p != 'arbiter']
    want += ['/collision_arbiter'] if 'arbiter' in planning else []
    want += ['/mocap'] if mocap else []
    assert sorted(rows) == sorted(want), sorted(rows)
    for node, row in rows.items():
        assert row['steps'] > 0 and row['achieved_hz'] is not None, row
        assert row['nominal_hz'] == pytest.approx(nominal_hz)
        kind = 'control loop' if node.endswith('follower') else \
            'mocap' if node == '/mocap' else 'planning'
        assert f'infopath launch: {kind} {node}: ' in stderr
    for r in range(1, n_robots + 1):
        ctrl = rows[f'/robot{r}/follower']
        # The followers advance to the final step and hold there (not a cycle).
        assert ctrl['steps'] == summary['final_step'], ctrl
        assert 0.0 <= ctrl['late_share'] <= 1.0
    hold = summary['loops']['longest_hold']
    assert (hold is None and 'infopath launch: longest hold: none' in stderr) or \
        (hold['node'] in rows and f'infopath launch: longest hold: {1e3 * hold["s"]:.0f} ms, '
         f'{hold["node"]} at step {hold["step"]}' in stderr)


def test_ch7_processes_agree_with_the_simulator(tmp_path):
    """ch. 7: learning, then persistent path shaping, margin guard, collision arbiter."""
    steps = 20
    res = launch(['config/ch7_hardware.yaml', '--set', f'phases.shaping_steps={steps}',
                  '--sim-time', '1.0'], tmp_path, timeout=240)
    assert res.returncode == 0, res.stderr[-3000:] + res.stdout[-3000:]
    # Every node ran in its own process and every log line carries its node's name.
    logs = sorted(os.listdir(tmp_path / 'logs'))
    assert 'robot1.persistent.log' in logs and 'robot2.path_controller.log' in logs
    assert '[mission] ' in res.stdout and 'mission complete' in res.stdout
    summary = json.loads((tmp_path / 'summary.json').read_text())
    sc = load_scenario(os.path.join(ROOT, 'config/ch7_hardware.yaml'),
                       overrides={'phases.shaping_steps': steps})
    compare(summary, run_sim(sc, None, quiet=True, figures=False), persistent=True)
    # Collision avoidance: at no step were two robots closer than their safety distance
    # (the mission checks the true vehicle poses of every step).
    rho = sc.collision.safety_radius
    assert summary['safety_violations'] == 0
    assert summary['min_distance_m'] > rho[0] + rho[1]
    # Held messages while learning (core.rules.shaping_no_earlier): the waypoints hold up
    # to the earliest step shaping could start at, not one step each; the followers took
    # every one and waited for no other.
    counts = _message_counts(tmp_path / 'logs')
    for r in (1, 2):
        sent = counts[f'/robot{r}/path_controller']['sent'][f'/robot{r}/waypoints']
        assert sent <= summary['learning_steps'] // 10 + steps, sent
        assert counts[f'/robot{r}/follower']['received']['waypoints'] == sent
    # At the end the launcher printed every loop's rate (100 Hz nominal: simulated time at
    # 1x), as the summary has them.
    check_loops(res.stderr, summary, n_robots=2, nominal_hz=100.0,
                planning=('path_controller', 'persistent', 'adaptation', 'arbiter'))


def test_ch7_consuming_with_the_robots_footprint_agrees_with_the_simulator(tmp_path):
    """
    ``persistent.rho_consume`` (thesis §7.2: 0.126 on the robots, 0.12 in the controller).

    The environment node consumes Z with it, the controllers keep ``rho``: the graph's Z is
    the simulator's with the same key, and not the one of the controller's footprint.
    """
    over = {'phases.learning_laps': 0, 'phases.shaping_steps': 30,
            'persistent.rho_consume': 0.126}
    res = launch(['config/ch7_hardware.yaml', *set_args(over), '--sim-time', '1.0'], tmp_path,
                 timeout=240)
    assert res.returncode == 0, res.stderr[-3000:] + res.stdout[-3000:]
    summary = json.loads((tmp_path / 'summary.json').read_text())
    path = os.path.join(ROOT, 'config/ch7_hardware.yaml')
    sim = run_sim(load_scenario(path, overrides=over), None, quiet=True, figures=False)
    compare(summary, sim, persistent=True)
    model = dict(over, **{'persistent.rho_consume': 0.12})
    narrow = run_sim(load_scenario(path, overrides=model), None, quiet=True, figures=False)
    assert np.sum(narrow['Z_final']) > np.sum(summary['Z']) + 1e-6


def test_ch7_with_the_shortest_period_rule_agrees_with_the_simulator(tmp_path):
    """
    ``persistent.shortest_period``: each node's warm-started LPs fly what the simulator's do.

    The rule leaves the solver no choice, so the graph (one warm store per node) equals
    the simulator (one store per robot) as with cold solves: shaping from step 0, the
    kill of ``robot1.persistent``'s checkpoint path is the restore test's business.
    """
    sets = ['phases.learning_laps=0', 'phases.shaping_steps=40', 'persistent.shortest_period=true']
    res = launch(['config/ch7_hardware.yaml', *sum((['--set', x] for x in sets), []),
                  '--sim-time', '1.0'], tmp_path, timeout=240)
    assert res.returncode == 0, res.stderr[-3000:] + res.stdout[-3000:]
    summary = json.loads((tmp_path / 'summary.json').read_text())
    sc = load_scenario(os.path.join(ROOT, 'config/ch7_hardware.yaml'), overrides={
        'phases.learning_laps': 0, 'phases.shaping_steps': 40,
        'persistent.shortest_period': True})
    assert sc.persistent.shortest_period
    compare(summary, run_sim(sc, None, quiet=True, figures=False), persistent=True)


def test_ch7_on_the_multi_rate_schedule_agrees_with_the_simulator(tmp_path):
    """
    ``phases.shaping_every`` and ``persistent.profile_every``: the graph runs the schedule.

    The path controllers move on every third shaping step (the held-cell block), the
    arbiter expects their requests on those steps only and the persistent nodes solve on
    every third step; the simulator runs the same schedule, so the two agree as at rate 1.
    """
    sets = {'phases.shaping_steps': 21, 'phases.shaping_every': 3,
            'persistent.profile_every': 3}
    res = launch(['config/ch7_hardware.yaml',
                  *set_args(sets),
                  '--sim-time', '1.0'], tmp_path, timeout=240)
    assert res.returncode == 0, res.stderr[-3000:] + res.stdout[-3000:]
    summary = json.loads((tmp_path / 'summary.json').read_text())
    sc = load_scenario(os.path.join(ROOT, 'config/ch7_hardware.yaml'), overrides=sets)
    sim = run_sim(sc, None, quiet=True, figures=False)
    compare(summary, sim, persistent=True)
    assert summary['safety_violations'] == 0
    # the schedule really ran: the paths moved, in blocks
    moved = [np.abs(np.subtract(r['final_path'], r['initial_path'])).max()
             for r in sim['robots']]
    assert max(moved) > 1e-3


def _message_counts(log_dir):
    """Return ``{node: {'received': ..., 'sent': ...}}`` from the nodes' ``message counts``."""
    from infopath_ros.core.loops import MESSAGE_COUNTS

    out = {}
    for name in os.listdir(log_dir):
        with open(os.path.join(log_dir, name), encoding='utf-8', errors='replace') as fh:
            for line in fh:
                _, sep, rest = line.partition(MESSAGE_COUNTS)
                if sep:
                    counts = json.loads(rest)
                    out[counts['node']] = counts
    return out


def test_ch7_on_the_multi_rate_schedule_publishes_what_changes_and_agrees(tmp_path):
    """
    Held messages (ros.lockstep): on a 4:3 schedule only what changed is published.

    Shaping from step 0, the waypoints move on the steps 0, 4, 8, ..., 40 of 41: each path
    controller publishes its ``waypoints`` at start-up and after each of those 11 moves
    (each holding up to the next move), its ``adaptation_b`` on the move steps and once
    after each (the 0 holding up to the next move; none after the last move, whose next
    step is the final one); the persistent nodes publish the profile on the solve steps
    (every third) and when the path changed, far fewer than once a step. The readers wait
    for none of the others, and the graph still equals the simulator exactly. The
    adaptation reads no laps once learned.
    """
    steps, P, Q = 41, 4, 3
    sets = {'phases.learning_laps': 0, 'phases.shaping_steps': steps,
            'phases.shaping_every': P, 'persistent.profile_every': Q}
    res = launch(['config/ch7_hardware.yaml',
                  *set_args(sets),
                  '--sim-time', '1.0'], tmp_path, timeout=240)
    assert res.returncode == 0, res.stderr[-3000:] + res.stdout[-3000:]
    summary = json.loads((tmp_path / 'summary.json').read_text())
    sc = load_scenario(os.path.join(ROOT, 'config/ch7_hardware.yaml'), overrides=sets)
    compare(summary, run_sim(sc, None, quiet=True, figures=False), persistent=True)
    assert summary['final_step'] == steps and not summary['steps_lost']
    counts = _message_counts(tmp_path / 'logs')
    moves = -(-steps // P)
    for r in (1, 2):
        sent = counts[f'/robot{r}/path_controller']['sent']
        assert sent[f'/robot{r}/waypoints'] == 1 + moves, sent
        assert sent[f'/robot{r}/adaptation_b'] == 2 * moves - 1, sent
        prof = counts[f'/robot{r}/persistent']['sent']
        solves = steps // Q + 1
        assert solves <= prof[f'/robot{r}/speed_profile'] <= solves + moves, prof
        assert prof[f'/robot{r}/margin_gradient'] == prof[f'/robot{r}/speed_profile']
        # what the follower took: the paths and profiles published, not one a step
        got = counts[f'/robot{r}/follower']['received']
        assert got['waypoints'] == 1 + moves, got
        assert got['speed_profile'] == prof[f'/robot{r}/speed_profile'], got
        # The adaptation takes its robot's lap_status of step 0 alone (learned at once,
        # then unsubscribed), and no progress.
        got = counts[f'/robot{r}/adaptation']['received']
        assert got['lap_status'] == 1 and 'progress' not in got, got


# The per-step schedule, as the agents (fixed paths) know no other: on ch. 7's default
# 5:10 the simulator's central arbiter sizes its reshaping zones for 5 steps' waypoint
# moves from the start, which lengthens the lap.
DISTRIBUTED = {'phases.shaping_steps': 0, 'phases.shaping_every': 1,
               'persistent.profile_every': 1}


@functools.lru_cache(maxsize=1)
def _distributed_reference():
    """Return the learning-lap scenario and its simulator run (run once per session)."""
    sc = load_scenario(os.path.join(ROOT, 'config/ch7_hardware.yaml'), overrides=DISTRIBUTED)
    return sc, run_sim(sc, None, quiet=True, figures=False)


def _check_distributed(tmp_path, agent_logs=None):
    """
    Check a ch. 7 learning lap under distributed arbitration; return the agents' logs.

    ``agent_logs``: ``{robot: log file}`` where the agents' lines are (default: their
    own logs in the run directory).

    The agents decide by message as answers arrive, the simulator's central arbiter at
    one instant, so a robot may stop a few steps earlier or later: the run is held to the
    safety distance at every step (the mission checks the true poses) and to the
    simulator within what those steps change (the lap's length within 2 %, estimates
    within 1e-3; measured: 3 steps, 2e-5).
    """
    summary = json.loads((tmp_path / 'summary.json').read_text())
    sc, sim = _distributed_reference()
    rho = sc.collision.safety_radius
    assert summary['complete'] and summary['safety_violations'] == 0
    assert summary['min_distance_m'] > rho[0] + rho[1]
    assert abs(summary['learning_steps'] - sim['learning_steps']) <= 0.02 * sim['learning_steps']
    for g, s in zip(summary['robots'], sim['robots']):
        np.testing.assert_allclose(g['a_hat'], s['a_hat'], atol=1e-3, rtol=0)
    logs = {}
    for r in (1, 2):
        path = (agent_logs or {}).get(r, tmp_path / 'logs' / f'robot{r}.arbiter_agent.log')
        logs[r] = path.read_text()
        line = [x for x in logs[r].splitlines() if 'arbiter agent:' in x][-1]
        assert ' 0 overruns' in line and "'request': 0" not in line, line
    return logs


def test_ch7_with_distributed_arbitration_is_safe_and_near_the_simulator(tmp_path):
    """ch. 7's learning lap (fixed paths), an arbiter agent per robot, no central arbiter."""
    res = launch(['config/ch7_hardware.yaml', *set_args(DISTRIBUTED),
                  '--arbiter', 'distributed', '--sim-time', '1.0', '--no-markers'], tmp_path,
                 timeout=240)
    assert res.returncode == 0, res.stderr[-3000:] + res.stdout[-3000:]
    logs = sorted(os.listdir(tmp_path / 'logs'))
    assert 'robot2.arbiter_agent.log' in logs and 'collision_arbiter.log' not in logs
    _check_distributed(tmp_path)


def test_a_killed_arbiter_agent_rejoins_and_the_run_stays_safe(tmp_path):
    """
    SIGKILL of robot 1's arbiter agent 2 s into the lap, ``--respawn 1``.

    Every robot holds while it is missing (the lock step); the new agent starts where
    its robot is, from the burst of its robot's places, and the lap completes safe.
    """
    _, out = _run_with_a_fault(tmp_path, 'robot1.arbiter_agent', _kill, sets=DISTRIBUTED,
                               delay_s=2.0, args=('--arbiter', 'distributed', '--respawn', '1'),
                               agree=False)
    assert 'node robot1/arbiter_agent died (exit code -9); restarting it' in out, out[-3000:]
    logs = _check_distributed(tmp_path)
    assert 'rejoined at step' in logs[1], logs[1][-2000:]


def test_distributed_arbitration_refuses_what_it_cannot_do(tmp_path):
    res = launch(['config/ch7_hardware.yaml', '--arbiter', 'distributed', '--fast'], tmp_path,
                 timeout=30)
    assert res.returncode == 1
    assert 'phases.shaping_steps: the distributed arbiter needs fixed paths' in res.stderr
    res = launch(['config/ch7_hardware.yaml', '--arbiter', 'distributed', '--set',
                  'phases.shaping_steps=0', '--set', 'collision.policy=all_time', '--fast'],
                 tmp_path, timeout=30)
    assert res.returncode == 1 and "supports 'greedy' and 'min_time'" in res.stderr
    res = launch(['config/ch7_hardware.yaml', '--arbiter', 'distributed', '--set',
                  'phases.shaping_steps=0', '--compose', 'robot', '--respawn', '1', '--fast'],
                 tmp_path, timeout=30)
    assert res.returncode == 1
    assert '--respawn: with --arbiter distributed only for one process per node' in res.stderr


@pytest.mark.parametrize('policy', ['all_time', 'time_window1'])
def test_ch7_coverage_policy_processes_agree_with_the_simulator(tmp_path, policy):
    """
    ch. 7 with All-Time / Time-Window: the arbiter ranks with the estimates at the POIs.

    Plumbing and bits: the arbiter gets the basis and POIs, waits for every robot's
    estimate of each profile step and forms phi as the simulator does. (In these 10
    shaping steps Min-Time would give the same numbers; test_nodes checks that the
    node's grants follow phi.)
    """
    sets = {'phases.shaping_steps': 10, 'collision.policy': policy}
    args = ['config/ch7_hardware.yaml', '--sim-time', '1.0', *set_args(sets)]
    res = launch(args, tmp_path, timeout=150)
    assert res.returncode == 0, res.stderr[-3000:] + res.stdout[-3000:]
    summary = json.loads((tmp_path / 'summary.json').read_text())
    sc = load_scenario(os.path.join(ROOT, 'config/ch7_hardware.yaml'), overrides=sets)
    assert sc.collision.policy == policy
    compare(summary, run_sim(sc, None, quiet=True, figures=False), persistent=True)
    assert summary['safety_violations'] == 0


def _pids_naming(text):
    """Return the pids of the processes whose command line contains ``text``."""
    needle = str(text).encode()
    pids = []
    for pid in os.listdir('/proc'):
        if pid.isdigit():
            try:
                with open(f'/proc/{pid}/cmdline', 'rb') as f:
                    if needle in f.read():
                        pids.append(int(pid))
            except OSError:
                pass
    return pids


def _pause(seconds):
    def fault(pid):
        os.kill(pid, signal.SIGSTOP)
        time.sleep(seconds)
        os.kill(pid, signal.SIGCONT)
    return fault


def _kill(pid):
    os.kill(pid, signal.SIGKILL)


def _kill_after_checkpoint(name, k_min=120, timeout_s=120.0):
    """
    Return a fault that SIGKILLs node ``name`` once it has checkpointed step >= ``k_min``.

    Well past step 100 its inputs' histories (100 steps) no longer hold step 0: the
    restarted node can only recover from the checkpoint (killed at step 100 itself, one
    restarted node still found step 0 in a history and computed from there, which is
    exact too, but not what this tests). Watched with a node of this process,
    created here, before the launch, so that discovery is done when the checkpoints
    come (under load a late watcher saw the checkpoint only after the run had ended).
    """
    import io

    import rclpy
    from std_msgs.msg import UInt8MultiArray

    from infopath_ros.ros.qos import LATCHED

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('fault_watch', context=ctx)
    seen = []

    def on(msg):
        with np.load(io.BytesIO(bytes(msg.data)), allow_pickle=False) as z:
            seen.append(int(z['k']))
    node.create_subscription(UInt8MultiArray, '/' + name.replace('.', '/') + '/checkpoint',
                             on, LATCHED)
    ex = rclpy.executors.SingleThreadedExecutor(context=ctx)
    ex.add_node(node)

    def fault(pid):
        try:
            end = time.monotonic() + timeout_s
            while not (seen and max(seen) >= k_min) and time.monotonic() < end:
                ex.spin_once(timeout_sec=0.01)
            assert seen and max(seen) >= k_min, f'{name}: checkpoints seen {seen}'
            os.kill(pid, signal.SIGKILL)
        finally:
            node.destroy_node()
            rclpy.try_shutdown(context=ctx)
    return fault


def _kill_when_the_mission_state_reaches(state_file, k_min, timeout_s=200.0):
    """Return a fault that SIGKILLs once the mission's state file says step >= ``k_min``."""
    def fault(pid):
        end = time.monotonic() + timeout_s
        k = -1
        while time.monotonic() < end:
            try:
                with np.load(state_file) as z:
                    k = int(z['kp'])
            except (OSError, ValueError, KeyError, EOFError):
                pass
            if k >= k_min:
                os.kill(pid, signal.SIGKILL)
                return
            time.sleep(0.05)
        raise AssertionError(f'the mission state never reached step {k_min} (last {k})')
    return fault


def _run_with_a_fault(tmp_path, name, fault, *, sets=None, delay_s=1.0, args=(), agree=True):
    """
    Run ch. 7 as separate processes and apply ``fault(pid)`` to node ``name``.

    The fault comes ``delay_s`` after the clock has started. Returns the summary and the
    output, after checking (with ``agree``) that the run agrees with the simulator and
    had no safety violation.
    """
    sets = sets or {'phases.shaping_steps': 20}
    cmd = [sys.executable, '-m', 'infopath_ros.graph.launch', 'config/ch7_hardware.yaml',
           '--sim-time', '1.0', '--no-markers', '--out', str(tmp_path), '--timeout', '240',
           *args, *set_args(sets)]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    lines = []
    try:
        for line in proc.stdout:
            lines.append(line)
            if 'clock started' in line:
                break
        time.sleep(delay_s)
        pids = _pids_naming(tmp_path / 'params' / f'{name}.yaml')
        assert len(pids) == 1, ''.join(lines)
        fault(pids[0])
        out, _ = proc.communicate(timeout=270)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    out = ''.join(lines) + out
    assert proc.returncode == 0, out[-3000:]
    summary = json.loads((tmp_path / 'summary.json').read_text())
    if agree:
        sc = load_scenario(os.path.join(ROOT, 'config/ch7_hardware.yaml'), overrides=sets)
        sim = run_sim(sc, None, quiet=True, figures=False)
        if agree == 'round-off':
            _within_the_round_off_band(summary, sim)
        else:
            compare(summary, sim, persistent=True)
        assert summary['safety_violations'] == 0
    return summary, out


def _within_the_round_off_band(summary, sim):
    """
    Hold a run that differs from the simulator's by round-off to the band, where it ends.

    Round-off can flip a yes/no decision of the switch or the guard, and then the run goes
    elsewhere (docs/speed_lp.md, "how far round-off alone carries a run"). The band of
    ch. 7's per-step schedule (docs/rates.json) bounds where a nanometre sends it: the
    final paths within its largest path gap, the true margin within its margin band.
    """
    from test_schedule_defaults import _band, _gap, _rates
    rows = [r for r in _rates()['rows'] if r['scenario'] == 'ch7_hardware']
    band = _band(rows, next(r for r in rows if r['schedule'] == '1:1' and r['perturb'] == 0))
    assert summary['complete'] and summary['learning_steps'] == sim['learning_steps']
    gap = _gap(*({'paths': [np.asarray(r['final_path']) for r in run['robots']]}
                 for run in (summary, sim)))
    assert gap <= band['gap'], (gap, band['gap'])
    assert abs(summary['margin_true'] - sim['margin_true_final']) <= band['margin']


def test_a_paused_observer_loses_no_step(tmp_path):
    """
    The mission paused (SIGSTOP) for 4 s mid-run: it catches up, loses nothing, agrees.

    Nothing throttles the team to an observer's pace; a starved mission once lost steps
    of a depth-100 history and waited for ever (a CI timeout). ``progress`` and
    ``vehicle/pose`` keep 1000 steps (qos.TRACK): 4 s of team progress fits.
    """
    summary, _ = _run_with_a_fault(tmp_path, 'mission', _pause(4.0))
    assert not {'progress', 'pose', 'final'} & set(summary['steps_lost']), summary['steps_lost']


@pytest.mark.parametrize('name', ['robot2.follower', 'mocap'])
def test_a_robot_that_stops_or_a_mocap_dropout_holds_the_team(tmp_path, name):
    """
    A robot that stops moving (its follower paused 3 s), or the mocap relay silent 3 s.

    The lock step holds every robot where it is until the missing step arrives (no
    motion, so no collision), the stalled inputs are named in the log, and the run then
    carries on to exactly the simulator's result.
    """
    _, out = _run_with_a_fault(tmp_path, name, _pause(3.0))
    assert 'waits' in out and 'holding' in out, out[-3000:]


@pytest.mark.parametrize('name', ['mocap', 'clock', 'environment'])
def test_a_killed_node_is_restarted_and_the_run_carries_on(tmp_path, name):
    """
    ``--respawn``: SIGKILL mid-run, restarted 1 s later, and the run equals the simulator.

    The mocap relay and the environment read the transient-local history of the poses
    (1000 steps) and serve the steps still wanted; the clock resumes from the simulated
    time of the nodes' diagnostics instead of going back to 0. Meanwhile the lock step
    holds every robot where it is.
    """
    _, out = _run_with_a_fault(tmp_path, name, _kill, args=['--respawn', '1'])
    assert f'node {name} died (exit code -9); restarting it' in out, out[-3000:]
    if name == 'clock':
        assert 'resuming the clock' in out, out[-3000:]
    if name == 'mocap':
        # Its loop line counts the restarted run only (the killed one logged nothing).
        line = [x for x in out.splitlines() if x.startswith('infopath launch: mocap /mocap: ')]
        assert len(line) == 1 and line[0].endswith('; its last run only, restarted 1x'), \
            out[-3000:]


# Shaping from step 0, so that the kill lands while the paths move; per step, ...
SHAPING = {'phases.learning_laps': 0, 'phases.shaping_steps': 300, 'phases.shaping_every': 1,
           'persistent.profile_every': 1}
# and on a 5:5 schedule: the readers restart amid held messages (ros.lockstep), which
# their writers' histories (100 messages) still hold
SCHEDULE = dict(SHAPING, **{'phases.shaping_every': 5, 'persistent.profile_every': 5})
# The planners of the 5:5 schedule read a held or planning message every few steps only
# (the waypoints every 5: 100 messages hold 500 steps), so they are killed later, once
# their histories no longer hold step 0 either.
SCHEDULE_LONG = dict(SCHEDULE, **{'phases.shaping_steps': 700})


@pytest.mark.parametrize('name, sets', [
    ('robot2.follower', None),
    ('robot2.adaptation', None),
    ('robot2.path_controller', SHAPING),
    ('robot1.persistent', SHAPING),
    ('collision_arbiter', SHAPING),
    ('robot2.follower', SCHEDULE),
    ('robot2.adaptation', SCHEDULE),
    ('robot2.path_controller', SCHEDULE_LONG),
    ('robot1.persistent', SCHEDULE_LONG),
], ids=['follower', 'adaptation', 'path_controller', 'persistent', 'collision_arbiter',
        'follower-5:5', 'adaptation-5:5', 'path_controller-5:5', 'persistent-5:5'])
def test_a_killed_robot_node_recovers_from_its_checkpoint(tmp_path, name, sets):
    """
    SIGKILL just after step 120, ``--respawn 1``: the node takes its state back, carries on.

    Its inputs' histories (100 messages: 100 steps of a per-step input) no longer hold
    step 0, so it cannot compute from the start (the planners of the 5:5 schedule,
    whose inputs come every few steps, after step 560 of 700): it takes the newest
    checkpoint from the mission (every 20 steps), computes the steps since from the
    histories, and the run equals the simulator (to 1e-9; the
    path controller rebuilds its partition, which agrees to round-off, and a round-off
    difference can flip a guard's decision, so its run is held to the per-step
    schedule's round-off band instead; the arbiter
    rejoins at the step the robots hold at with a fresh arbiter, which decides as the
    lost one did here because no robot was queued at an edge then).
    """
    # The path controller rebuilds its partition, whose moments agree to round-off only.
    agree = 'round-off' if name.endswith('path_controller') else True
    k_min = 560 if sets is SCHEDULE_LONG else 120
    _, out = _run_with_a_fault(tmp_path, name, _kill_after_checkpoint(name, k_min=k_min),
                               sets=sets, delay_s=0.0, args=['--respawn', '1'], agree=agree)
    restored = [line for line in out.splitlines() if 'restored from the checkpoint of step'
                in line and name.replace('.', '/') in line]
    assert restored, out[-3000:]
    assert int(restored[0].split('step ')[1].split(':')[0]) >= k_min - 20, restored


def test_the_team_process_killed_late_carries_on_from_the_missions_files(tmp_path):
    """
    ``--compose robot``: SIGKILL the team process after step 1100, ``--respawn 1``.

    The mission dies with the clock, the arbiter, the environment and the mocap relay,
    and with it every checkpoint it kept. By then the histories no longer hold steps
    0-99: without its files the mission would count them lost and start its tallies
    afresh, and the arbiter and environment would wait for ever. The new mission takes
    its tallies back from ``mission.npz``, serves the kept checkpoints from its files, and
    the run equals the simulator.
    """
    fault = _kill_when_the_mission_state_reaches(tmp_path / 'mission_state' / 'mission.npz',
                                                 1100)
    # The per-step schedule: on ch. 7's 5:10 a robot is often queued at a zone's edge, and
    # a restarted arbiter starts its queues afresh (collision_arbiter_node: safe, not bit
    # for bit), so the run would not equal the simulator for a reason that is not the
    # mission's.
    summary, out = _run_with_a_fault(tmp_path, 'mission', fault, delay_s=0.0,
                                     args=['--respawn', '1', '--compose', 'robot'],
                                     sets={'phases.shaping_steps': 600,
                                           'phases.shaping_every': 1,
                                           'persistent.profile_every': 1})
    assert 'took back the tallies of step' in out, out[-3000:]
    took = int(out.split('took back the tallies of step ')[1].split(' ')[0])
    assert took >= 1100 - 200, took          # its state was at most a period old
    assert not {'progress', 'pose', 'final'} & set(summary['steps_lost']), summary
    for name in ('collision_arbiter', 'environment'):
        assert any('restored from the checkpoint of step' in line and f'[{name}]' in line
                   for line in out.splitlines()), (name, out[-3000:])


def test_composed_graph_agrees_with_the_simulator(tmp_path):
    """All nodes in one process on one executor: the same numbers (ch. 4.6.1, reduced)."""
    sets = ['phases.shaping_steps=15', 'quadrature.resolution=48']
    args = ['config/ch4_6_1_wn_case1.yaml', '--compose', '--no-markers']
    for s in sets:
        args += ['--set', s]
    res = launch(args + ['--sim-time', '2.0'], tmp_path, timeout=120)
    assert res.returncode == 0, res.stderr[-3000:]
    summary = json.loads((tmp_path / 'summary.json').read_text())
    sc = load_scenario(os.path.join(ROOT, 'config/ch4_6_1_wn_case1.yaml'),
                       overrides={'phases.shaping_steps': 15, 'quadrature.resolution': 48})
    compare(summary, run_sim(sc, None, quiet=True, figures=False), persistent=False)
    # The composed nodes' loops are read from the nodes themselves (2x simulated time).
    check_loops(res.stderr, summary, n_robots=sc.n_robots, nominal_hz=2.0 / sc.dt,
                planning=('path_controller', 'adaptation'))


def test_a_dying_node_fails_the_run(tmp_path):
    res = launch(['config/ch4_6_1_wn_case1.yaml', '--resolution', '2', '--no-markers'],
                 tmp_path, timeout=60)
    assert res.returncode == 1
    assert 'died' in res.stderr and 'path_controller' in res.stderr
    assert 'quadrature.resolution' in res.stdout or 'resolution' in res.stdout


# A launcher that leaves one node of the plan out: its outputs never arrive.
_LEFT_OUT = (
    'import sys\n'
    'from infopath_ros.graph import launch as ln\n'
    'plan, drop = ln.plan, sys.argv.pop(1)\n'
    'def without(args, run_dir):\n'
    '    sc, specs, files, extra = plan(args, run_dir)\n'
    '    return sc, [s for s in specs if s.fqn != drop], files, extra\n'
    'ln.plan = without\n'
    'sys.exit(ln.main(sys.argv[1:]))\n')


@pytest.mark.parametrize('compose', [[], ['--compose']], ids=['processes', 'composed'])
def test_a_graph_that_stops_making_progress_says_why_and_exits_4(tmp_path, compose):
    """
    Robot 2's adaptation left out: nobody publishes ``robot2/estimate``, the lock step holds.

    The launcher ends the run after ``--stall-timeout`` with exit code 4 and prints the
    mission's report: the waiting nodes, the topic that never arrived, and the node never
    heard from. ``--fast``: the steps are due at once (no pacing, no start barrier).
    """
    from infopath_ros.core.errors import EXIT_STALLED

    cmd = [sys.executable, '-c', _LEFT_OUT, '/robot2/adaptation',
           'config/ch4_6_1_wn_case1.yaml', '--no-markers', '--fast', '--stall-timeout', '8',
           *compose, '--out', str(tmp_path), '--timeout', '150']
    t0 = time.monotonic()
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=200)
    wall = time.monotonic() - t0
    assert res.returncode == EXIT_STALLED, res.stderr[-3000:] + res.stdout[-3000:]
    err = res.stderr
    assert 'mission found that the graph stopped making progress; stopped the graph (exit ' \
           'code 4)' in err, err[-3000:]
    report = [line[len('infopath launch: '):] for line in err.splitlines()
              if line.startswith('infopath launch: ')]
    assert any(line.startswith('the graph stopped making progress') for line in report)
    # Robot 2's planners read its estimate on estimate/planning, robot 1's adaptation on
    # estimate: two topics that never came. (Robot 1's adaptation is named waiting for
    # it; whether the mission's view of the graph knows that topic yet is discovery's.)
    never = 'never arrived, no publisher in the graph: '
    assert any(line.startswith('  /robot1/adaptation at step 0 ') and 'robot2/estimate' in line
               for line in report), '\n'.join(report)
    assert any(line.startswith(never) and '/robot2/estimate/planning (waited for by ' in line
               and '/robot2/path_controller' in line for line in report), '\n'.join(report)
    assert any(line.startswith('  /robot2/path_controller at step ') and
               'estimate/planning (/robot2/estimate/planning: no publisher in the graph)' in line
               for line in report), '\n'.join(report)
    assert any(line.endswith('not discovered): /robot2/adaptation') for line in report)
    summary = json.loads((tmp_path / 'summary.json').read_text())
    stalled = summary['stalled']
    assert not summary['complete'] and stalled['held_s'] >= 8.0
    assert stalled['silent'] == ['/robot2/adaptation']
    assert '/robot2/path_controller' in stalled['unpublished']['/robot2/estimate/planning']
    assert stalled['step'] == summary['steps_seen'] and wall < 150


def test_a_run_that_reaches_its_duration_while_progressing_exits_0(tmp_path):
    """``--duration`` ends a run that progresses with exit 0, as before the watchdog."""
    res = launch(['config/ch4_6_1_wn_case1.yaml', '--no-markers', '--sim-time', '1.0',
                  '--duration', '1.0', '--stall-timeout', '30'], tmp_path, timeout=120)
    assert res.returncode == 0, res.stderr[-3000:] + res.stdout[-3000:]
    summary = json.loads((tmp_path / 'summary.json').read_text())
    assert not summary['complete'] and summary['stalled'] is None
    assert summary['steps_seen'] >= 50, summary['steps_seen']
    assert 'stopped making progress' not in res.stderr + res.stdout


def test_the_stall_timeout_is_checked(tmp_path):
    for bad in ('-1', 'nan', 'inf'):
        res = launch(['config/ch4_6_1_wn_case1.yaml', '--stall-timeout', bad], tmp_path,
                     timeout=30)
        assert res.returncode == 1
        assert '--stall-timeout: expected seconds in [0, 86400] (0: never), got' in res.stderr


def test_ctrl_c_stops_every_node(tmp_path):
    cmd = [sys.executable, '-m', 'infopath_ros.graph.launch', 'config/ch4_6_1_wn_case1.yaml',
           '--set', 'phases.shaping_steps=100000', '--no-markers', '--sim-time', '0.5',
           '--out', str(tmp_path)]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    lines = []
    end = time.monotonic() + 60
    while time.monotonic() < end:
        line = proc.stdout.readline()
        lines.append(line)
        if 'phase: learning' in line:
            break
    else:
        proc.kill()
        pytest.fail('the graph did not start: ' + ''.join(lines[-20:]))
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 0, out[-2000:]
    assert 'SIGINT: stopped the graph' in out
    # The mission still wrote its summary, marked incomplete.
    summary = json.loads((tmp_path / 'summary.json').read_text())
    assert summary['complete'] is False and summary['steps_seen'] >= 0
    # No process of this run is left (their command lines name its params directory).
    assert not _pids_naming(tmp_path / 'params')


def test_record_and_sitl_fail_clearly_until_their_hooks_exist(tmp_path, monkeypatch):
    from infopath_ros.graph import launch as ln

    monkeypatch.setitem(ln.HOOKS, 'record', ln.HOOKS['record']._replace(
        target='infopath_ros.no_such_module:hook'))
    with pytest.raises(RuntimeError, match='--record is not yet available'):
        ln._hook('record', None, [], str(tmp_path))
    monkeypatch.setitem(ln.HOOKS, 'sitl', ln.HOOKS['sitl']._replace(
        target='infopath_ros.graph.launch:no_such_function'))
    with pytest.raises(RuntimeError, match='--backend mavlink is not yet available'):
        ln._hook('sitl', None, [], str(tmp_path))


def test_one_launcher_per_robot_agrees_with_the_simulator(tmp_path):
    """``--only``: the team and every robot from launchers of their own, as on 3 computers."""
    sets = ['--set', 'phases.shaping_steps=10', '--set', 'quadrature.resolution=48']
    base = [sys.executable, '-m', 'infopath_ros.graph.launch', 'config/ch4_6_1_wn_case1.yaml',
            '--no-markers', '--sim-time', '2.0', *sets]
    robots = []
    try:
        for r in (1, 2):
            robots.append(subprocess.Popen(
                base + ['--only', f'robot{r}', '--out', str(tmp_path / f'robot{r}')],
                cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True))
        res = launch(['config/ch4_6_1_wn_case1.yaml', '--no-markers', '--sim-time', '2.0',
                      *sets, '--only', 'team'], tmp_path / 'team', timeout=150)
        assert res.returncode == 0, res.stderr[-3000:]
    finally:
        outs = []
        for p in robots:
            p.send_signal(signal.SIGINT)
            outs.append(p.communicate(timeout=30)[0])
    for p, out in zip(robots, outs):
        assert p.returncode == 0, out[-2000:]
        assert 'SIGINT: stopped the graph' in out
    summary = json.loads((tmp_path / 'team' / 'summary.json').read_text())
    sc = load_scenario(os.path.join(ROOT, 'config/ch4_6_1_wn_case1.yaml'),
                       overrides={'phases.shaping_steps': 10, 'quadrature.resolution': 48})
    compare(summary, run_sim(sc, None, quiet=True, figures=False), persistent=False)


def test_only_names_unknown_groups_and_epoch_conflicts(tmp_path):
    from infopath_ros.graph import launch as ln

    procs = [ln.Process('team', ['a'], ends_run=True), ln.Process('robot1', ['b'])]
    with pytest.raises(ValueError, match='unknown group robot9 .groups: robot1, team'):
        ln.select_groups(procs, 'robot9')
    chosen = ln.select_groups(procs, 'robot1')
    assert [p.name for p in chosen] == ['robot1'] and chosen[0].ends_run
    assert [p.ends_run for p in ln.select_groups(procs, 'team,robot1')] == [True, False]
    res = launch(['config/ch7_hardware.yaml', '--fast', '--epoch', '5'], tmp_path, timeout=30)
    assert res.returncode == 1 and '--epoch: cannot be combined' in res.stderr


def test_respawn_restarts_up_to_n_times_then_fails_the_run(tmp_path, capsys):
    """The supervisor starts a dying process N more times, then stops with exit 1."""
    import io

    from infopath_ros.graph import launch as ln

    starts = tmp_path / 'starts'
    code = ('import sys; open(sys.argv[1], "a").write("x"); print("up"); sys.exit(2)')
    dying = ln.Process('dying', [sys.executable, '-c', code, str(starts)])
    steady = ln.Process('steady', [sys.executable, '-c', 'import time; time.sleep(60)'])
    out = io.StringIO()
    t0 = time.monotonic()
    rc = ln.supervise([dying, steady], log_dir=str(tmp_path / 'logs'), out=out, respawn=2,
                      respawn_delay_s=0.2, grace_s=2.0)
    assert rc == 1 and time.monotonic() - t0 < 30
    assert starts.read_text() == 'xxx'                  # the first start and 2 restarts
    err = capsys.readouterr().err
    assert err.count('restarting it in 0.2 s') == 2 and '(2 of 2)' in err
    assert 'node dying died (exit code 2); stopped the graph' in err
    # One log file per process, the restarts appended to it.
    assert (tmp_path / 'logs' / 'dying.log').read_text().count('up') == 3
    # A node that found the run unrecoverable is never restarted.
    from infopath_ros.core.errors import EXIT_UNRECOVERABLE

    starts.unlink()
    code = f'import sys; open(sys.argv[1], "a").write("x"); sys.exit({EXIT_UNRECOVERABLE})'
    dying = ln.Process('dying', [sys.executable, '-c', code, str(starts)])
    rc = ln.supervise([dying, steady], log_dir=str(tmp_path / 'logs'), out=out, respawn=2,
                      respawn_delay_s=0.2, grace_s=2.0)
    assert rc == 1 and starts.read_text() == 'x'
    assert f'node dying died (exit code {EXIT_UNRECOVERABLE}); stopped' in capsys.readouterr().err


def test_a_killed_node_has_a_loop_row_saying_so_and_stats_stay_off_the_console(
        tmp_path, capsys):
    """
    A node killed with SIGKILL logs no loop stats: the report names it and how it ended.

    The loop stats a node logs go to its log, where the launcher reads them, and not to
    the console among the user-facing lines.
    """
    import io
    import json as js
    import threading
    from types import SimpleNamespace

    from infopath_ros.graph import launch as ln

    stats = {'node': '/robot1/follower', 'loop': 'control', 'n': 11, 'late': 1, 'timed': 10,
             'first': 1.0, 'last': 2.0, 'streams': 1}
    clean = ('import json, signal, sys, time\n'
             'signal.signal(signal.SIGINT, lambda *a: sys.exit(0))\n'
             f'print("[INFO] [robot1.follower]: loop stats: " + json.dumps({stats!r}))\n'
             'print("[INFO] [robot1.follower]: message counts: {}")\n'
             'print("up", flush=True)\n'
             'time.sleep(60)\n')
    pid_file = tmp_path / 'victim.pid'
    victim = ln.Process('robot2/follower', [
        sys.executable, '-c', 'import os, sys, time; open(sys.argv[1], "w").write(str('
        'os.getpid())); time.sleep(60)', str(pid_file)])
    steady = ln.Process('robot1/follower', [sys.executable, '-c', clean])
    out, ends = io.StringIO(), {}
    logs = tmp_path / 'logs'

    def kill_the_victim():
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline:
            steady_log = logs / 'robot1.follower.log'
            if pid_file.exists() and pid_file.read_text() and steady_log.exists() and \
                    'up' in steady_log.read_text():
                os.kill(int(pid_file.read_text()), signal.SIGKILL)
                return
            time.sleep(0.05)

    t = threading.Thread(target=kill_the_victim, daemon=True)
    t.start()
    rc = ln.supervise([steady, victim], log_dir=str(logs), out=out, grace_s=5.0, ends=ends)
    t.join(timeout=5.0)
    assert rc == 1, capsys.readouterr().err
    assert ends == {'robot2/follower': [-signal.SIGKILL], 'robot1/follower': [0]}, ends
    # The stats line is in the log, not on the console.
    assert 'loop stats: ' in (logs / 'robot1.follower.log').read_text()
    assert 'message counts: ' in (logs / 'robot1.follower.log').read_text()
    assert '[robot1/follower] up' in out.getvalue() and 'loop stats' not in out.getvalue()
    assert 'message counts' not in out.getvalue()
    specs = [SimpleNamespace(fqn=f'/robot{r}/follower', namespace=f'robot{r}',
                             executable='follower') for r in (1, 2)]
    expected, node_ends = ln.loop_nodes(specs, [steady, victim], ends)
    assert expected == {'/robot1/follower': 'control', '/robot2/follower': 'control'}
    summary = tmp_path / 'summary.json'
    summary.write_text('{}')
    ln.report_loops(ln.stats_of_logs(str(logs)), dt=0.01, clock_rate=1.0,
                    summary_path=str(summary), expected=expected, ends=node_ends)
    err = capsys.readouterr().err
    assert 'infopath launch: control loop /robot1/follower: 10.0 Hz (nominal 100.0 Hz, 11 ' \
        'steps), late 10.0 % of the cycles' in err, err
    assert 'infopath launch: control loop /robot2/follower: no stats (killed by SIGKILL' in err
    rows = {r['node']: r for r in js.loads(summary.read_text())['loops']['rows']}
    assert rows['/robot2/follower']['no_stats'] == 'killed by SIGKILL'
    assert rows['/robot2/follower']['steps'] is None and 'no_stats' not in rows[
        '/robot1/follower']
