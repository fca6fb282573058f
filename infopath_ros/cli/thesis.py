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
``infopath thesis``: run the thesis's scenarios and compare them with the thesis (issue #20).

Each chapter's scenarios run with the thesis's iteration counts and snapshot iterations
(:data:`RUNS`, each count cited; where ``config/`` differs, the override is listed in
``comparison.md``). The thesis's stated values and claims are the rows of
:data:`THESIS_TABLE`, each with its figure, section, page and the exact OCR words it rests
on; ours are computed from the run's ``metrics.csv``, ``summary.json`` and ``params.csv``
by the named :data:`MEASURES`, and :func:`verdict` decides matches / differs / not
comparable.
"""

import argparse
import bisect
import csv
import dataclasses
import json
import math
import os
import re
import subprocess
import sys
import time

import numpy as np

from ..core.scenario import load_scenario
from ..resources import config_path, provenance
from ..sim.coefficients import PARAMS_FILE
from ..sim.runner import run

#: Where the thesis's OCR text is (Soltero 2012); citations are checked against it.
REFERENCE_TEXT = os.environ.get('INFOPATH_THESIS_TEXT',
                                '/work/shared/reference/soltero2012_thesis.txt')

CHAPTERS = ('ch2', 'ch3', 'ch4', 'ch5', 'ch6', 'ch7')

#: Iterations the ``--quick`` mode shapes for (the learning lap always runs in full).
QUICK_SHAPING_STEPS = 20


@dataclasses.dataclass(frozen=True)
class ThesisRun:
    """
    One scenario as the thesis ran it.

    ``shaping_steps`` and the snapshot lists are the thesis's, each with the figure it is
    read from; ``None`` keeps the config's value (the thesis gives none). ``count_quote``
    is the OCR text stating ``shaping_steps``, on page ``count_page`` (checked by the tests);
    where the text states no count (§4.6), it is empty and ``shaping_steps`` is the config's.
    """

    name: str
    chapter: str
    config: str
    shaping_steps: int
    shaping_cite: str
    learning_snapshots: tuple = None
    shaping_snapshots: tuple = None
    snapshot_cite: str = ''
    count_quote: str = ''
    count_page: int = 0


RUNS = (
    ThesisRun('ch2_single_ipc', 'ch2', 'ch2_single_ipc.yaml', 1000, 'fig. 2-7f, p. 44',
              (1, 40), (1, 15, 60, 200, 300, 1000), 'figs. 2-4a-b, 2-7a-f, pp. 42, 44',
              count_quote='(f) Iteration: 1000', count_page=44),
    # The simulation's last snapshot is 300 (fig. 3-7f) and the axes of figs. 3-5, 3-6 and
    # 3-8 end there; the 375 of §3.4.3 (and of config/) is the hardware run's count.
    ThesisRun('ch3_single_pic', 'ch3', 'ch3_single_pic.yaml', 300, 'fig. 3-7f, p. 56',
              (1, 70), (1, 5, 20, 30, 80, 300), 'figs. 3-4a-b, 3-7a-f, pp. 54, 56',
              count_quote='(f) Iteration: 300', count_page=56),
    ThesisRun('ch4_multi_ipc', 'ch4', 'ch4_multi_ipc.yaml', 1360, 'fig. 4-8f, p. 74',
              (1, 20), (1, 10, 55, 110, 220, 1360), 'figs. 4-5a-b, 4-8a-f, pp. 72, 74',
              count_quote='(f) Iteration: 1360', count_page=74),
    ThesisRun('ch4_6_1_wn_case1', 'ch4', 'ch4_6_1_wn_case1.yaml', 800,
              ''),
    ThesisRun('ch4_6_1_wn_case2', 'ch4', 'ch4_6_1_wn_case2.yaml', 800,
              ''),
    ThesisRun('ch4_6_2_initial_case1', 'ch4', 'ch4_6_2_initial_case1.yaml', 800,
              ''),
    ThesisRun('ch4_6_2_initial_case2', 'ch4', 'ch4_6_2_initial_case2.yaml', 800,
              ''),
    ThesisRun('ch5_multi_pic', 'ch5', 'ch5_multi_pic.yaml', 400, 'fig. 5-8f, p. 88',
              (1, 25), (1, 3, 15, 30, 80, 400), 'figs. 5-4a-b, 5-8a-f, pp. 86, 88',
              count_quote='(f) Iteration: 400', count_page=88),
    ThesisRun('ch7_hardware', 'ch7', 'ch7_hardware.yaml', 1130,
              'fig. 7-13f, p. 117',
              None, (1, 10, 30, 120, 210, 1130), 'fig. 7-13a-f, p. 117',
              count_quote='(f) Iteration: 1130', count_page=117),
)

#: The chapter 6 policy study: ``infopath collision-study`` (10,000 iterations, §6.6.1).
STUDY = 'ch6_policy_study'


# Thesis values. ``kind``: 'value' (thesis number, relative tolerance ``tol``), 'range'
# (ours within [lo, hi], ``tol`` relative widening), 'at_most' / 'at_least' (a bound, e.g.
# 0 for "V never rises"), 'equals' (a name), 'none' (not comparable; ``reason`` says why).
# ``quote``: the OCR words (whitespace collapsed) the value rests on; the page is checked
# against the OCR's page numbers by the tests.


def _row(**fields):
    """Return one row of the thesis value table (a plain mapping, see :func:`load_table`)."""
    return fields


_V_RISE = 'the largest one-step rise of V over V at the phase start'
_TO_ZERO = 'the last value over the largest in the phase'

THESIS_TABLE = (
    # Chapter 2: single robot, informative path controller.
    _row(id='ch2.learning_lap', runs='ch2_single_ipc', figure='fig. 2-4c', section='§2.5.2',
         page=42, quote='(c) Learning iteration: 165', kind='value', thesis=165, tol=0.02,
         measure='learning_steps', statement='iterations of the learning lap',
         files='paths_learning.png'),
    _row(id='ch2.V_learning_start', runs='ch2_single_ipc', figure='fig. 2-3',
         section='§2.5.2', page=41, quote='r 8000', kind='value', thesis=8000, tol=0.10,
         measure='V_start', statement='V at the start of learning (top tick of the axis)',
         files='lyapunov.png'),
    _row(id='ch2.V_learning_monotone', runs='ch2_single_ipc', figure='fig. 2-3',
         section='§2.5.2', page=41, quote='V, is monotonically non-increasing',
         kind='at_most', thesis=0.0, tol=1e-9, measure='V_rise_learning',
         statement=f'V non-increasing in learning ({_V_RISE})', files='lyapunov.png'),
    _row(id='ch2.param_error', runs='ch2_single_ipc', figure='fig. 2-2', section='§2.5.2',
         page=41, quote='" 40', kind='value', thesis=40, tol=0.15,
         measure='param_error_after_learning',
         statement='integral parameter error at the end of learning (its top tick, where '
                   'the curve levels off)', files='errors.png'),
    _row(id='ch2.field_converged', runs='ch2_single_ipc', figure='fig. 2-4c',
         section='§2.5.2', page=41, quote='converges to the real environment description',
         kind='at_most', thesis=0.05, tol=0.0, measure='field_error_after_learning',
         statement='estimate converged for all of the space after learning (largest '
                   'relative L2 field error over the robots, whole region)',
         files='field_learning.png'),
    _row(id='ch2.V_shaping_level', runs='ch2_single_ipc', figure='fig. 2-6',
         section='§2.5.2', page=43, quote='r- 876', kind='range', thesis=(872, 876),
         tol=0.01, measure='V_shaping_span',
         statement='V over path shaping within the axis ticks', files='lyapunov.png'),
    _row(id='ch2.V_shaping_monotone', runs='ch2_single_ipc', figure='fig. 2-6',
         section='§2.5.2', page=43, quote='V1 monotonically non-increasing during the path',
         kind='at_most', thesis=0.0, tol=1e-9, measure='V_rise_shaping',
         statement=f'V non-increasing in shaping ({_V_RISE})', files='lyapunov.png'),
    _row(id='ch2.V_limit_900', runs='ch2_single_ipc', figure='fig. 2-6', section='§2.5.2',
         page=43, quote='approaching a limit near 900 iterations', kind='at_most',
         thesis=0.05, tol=0.0, measure='V_drop_after_900',
         statement="V has reached its limit by iteration 900 (the share of shaping's "
                   'drop of V left after it)', files='lyapunov.png'),
    _row(id='ch2.waypoint_error', runs='ch2_single_ipc', figure='fig. 2-5',
         section='§2.5.2', page=43, quote='in accordance to (i) from Theorem 1',
         kind='at_most', thesis=0.05, tol=0.0, measure='waypoint_error_est_to_zero',
         statement=f'estimated waypoint error ||M e + a|| goes to 0 ({_TO_ZERO})',
         files='errors.png'),
    _row(id='ch2.final_path_dynamic', runs='ch2_single_ipc', figure='fig. 2-7f',
         section='§2.5.2', page=43, quote='the path clearly only goes through the dynamic',
         kind='at_least', thesis=0.95, tol=0.0, measure='final_waypoints_dynamic',
         statement='final path only through the dynamic regions (share of final '
                   'waypoints where the true field is positive)', files='paths_shaping.png'),
    # Chapter 3: single robot, persistent.
    _row(id='ch3.learning_lap', runs='ch3_single_pic', figure='fig. 3-4c', section='§3.4.2',
         page=54, quote='(c) Learning iteration: 210', kind='value', thesis=210, tol=0.02,
         measure='learning_steps', statement='iterations of the learning lap',
         files='paths_learning.png'),
    _row(id='ch3.V_learning_monotone', runs='ch3_single_pic', figure='fig. 3-3',
         section='§3.4.2', page=53, quote='V2 is monotonically non-increasing',
         kind='at_most', thesis=0.0, tol=1e-9, measure='V_rise_learning',
         statement=f'V non-increasing in learning ({_V_RISE})', files='lyapunov.png'),
    _row(id='ch3.field_converged', runs='ch3_single_pic', figure='fig. 3-4c',
         section='§3.4.2', page=53, quote='converges to the real environment description for'
         ' all of the space', kind='at_most', thesis=0.05, tol=0.0,
         measure='field_error_after_learning',
         statement='estimate converged for all of the space after learning (largest '
                   'relative L2 field error, whole region)', files='field_learning.png'),
    _row(id='ch3.V_shaping_level', runs='ch3_single_pic', figure='fig. 3-6',
         section='§3.4.2', page=55, quote='45.5', kind='range', thesis=(43.5, 46.0),
         tol=0.01, measure='V_shaping_span',
         statement='V over path shaping within the axis ticks', files='lyapunov.png'),
    _row(id='ch3.V_shaping_monotone', runs='ch3_single_pic', figure='fig. 3-6',
         section='§3.4.2', page=55, quote='V 2 monotonically non-increasing during',
         kind='at_most', thesis=0.0, tol=1e-9, measure='V_rise_shaping',
         statement=f'V non-increasing in shaping ({_V_RISE})', files='lyapunov.png'),
    _row(id='ch3.waypoint_error', runs='ch3_single_pic', figure='fig. 3-5', section='§3.4.2',
         page=55, quote='in accordance to (i) from Theorem 2', kind='at_most', thesis=0.05,
         tol=0.0, measure='waypoint_error_moving_est_to_zero',
         statement='estimated waypoint error of the moving waypoints, mean of '
                   f'I ||M e + a||, goes to 0 ({_TO_ZERO})', files='errors.png'),
    _row(id='ch3.margin_starts_negative', runs='ch3_single_pic', figure='fig. 3-8',
         section='§3.4.2', page=55, quote='The stability margin starts off with a negative',
         kind='at_most', thesis=0.0, tol=0.0, measure='margin_true_shaping_start',
         statement='true stability margin negative when shaping starts',
         files='margins.png'),
    _row(id='ch3.margin_ends_positive', runs='ch3_single_pic', figure='fig. 3-8',
         section='§3.4.2', page=55, quote='the stability margin is positive', kind='at_least',
         thesis=0.0, tol=0.0, measure='margin_true_final',
         statement='true stability margin positive at the end', files='margins.png'),
    # Chapter 4: ten robots, informative path controller; §4.6 variations.
    _row(id='ch4.learning_lap', runs='ch4_multi_ipc', figure='fig. 4-5c', section='§4.5.2',
         page=72, quote='(c) Learning iteration: 135', kind='value', thesis=135, tol=0.02,
         measure='learning_steps', statement='iterations of the learning lap',
         files='paths_learning.png'),
    _row(id='ch4.V_learning_monotone', runs='ch4_multi_ipc', figure='fig. 4-3',
         section='§4.5.2', page=71, quote='V3 is monotonically non-increasing',
         kind='at_most', thesis=0.0, tol=1e-9, measure='V_rise_learning',
         statement=f'V non-increasing in learning ({_V_RISE})', files='lyapunov.png'),
    _row(id='ch4.consensus', runs='ch4_multi_ipc', figure='fig. 4-4', section='§4.5.2',
         page=71, quote='converges to zero, in accordance with (iii) from The-',
         kind='at_most', thesis=1e-3, tol=0.0, measure='consensus_to_zero_learning',
         statement='consensus error converged at the end of learning (its value over '
                   'its peak in learning)', files='errors.png'),
    _row(id='ch4.field_converged', runs='ch4_multi_ipc', figure='fig. 4-5c',
         section='§4.5.2', page=71, quote='the estimated environments converge to',
         kind='at_most', thesis=0.05, tol=0.0, measure='field_error_after_learning',
         statement='estimates converged after learning (largest relative L2 field error '
                   'over the robots, whole region)', files='field_learning.png'),
    _row(id='ch4.V_shaping_level', runs='ch4_multi_ipc', figure='fig. 4-7', section='§4.5.2',
         page=73, quote='i 1.36', kind='range', thesis=(1.30e4, 1.36e4), tol=0.01,
         measure='V_shaping_span',
         statement='V over path shaping within the axis ticks', files='lyapunov.png'),
    _row(id='ch4.V_shaping_monotone', runs='ch4_multi_ipc', figure='fig. 4-7',
         section='§4.5.2', page=73, quote='V3 monotonically non-increasing during the path',
         kind='at_most', thesis=0.0, tol=1e-9, measure='V_rise_shaping',
         statement=f'V non-increasing in shaping ({_V_RISE})', files='lyapunov.png'),
    _row(id='ch4.waypoint_error', runs='ch4_multi_ipc', figure='fig. 4-6', section='§4.5.2',
         page=73, quote='in accordance to (i) from Theorem 3. Figure 4-7', kind='at_most',
         thesis=0.05, tol=0.0, measure='waypoint_error_est_to_zero',
         statement=f'estimated waypoint error goes to 0 ({_TO_ZERO})', files='errors.png'),
    _row(id='ch4.wn_short_paths', runs='ch4_6_1_wn_case1,ch4_6_1_wn_case2', figure='fig. 4-10',
         section='§4.6.1', page=77, quote='This causes the paths to tend to be short',
         kind='at_most', thesis=1.0, tol=0.0, measure='path_length_ratio',
         statement='high W_n (case 1) gives shorter final paths than low W_n (case 2): '
                   'total final path length of case 1 over case 2', files='paths_shaping.png'),
    _row(id='ch4.wn_consensus', runs='ch4_6_1_wn_case1,ch4_6_1_wn_case2', figure='fig. 4-12',
         section='§4.6.1', page=77, quote='Figure 4-12 shows the consensus error for both',
         kind='at_most', thesis=1e-3, tol=0.0, measure='consensus_to_zero_learning',
         statement='consensus error converged at the end of learning, both cases (worse '
                   'case)', files='errors.png'),
    _row(id='ch4.wn_V_monotone', runs='ch4_6_1_wn_case1,ch4_6_1_wn_case2',
         figure='figs. 4-13, 4-14', section='§4.6.1', page=77,
         quote='In both phases, the function is monotonically non-increasing', kind='at_most',
         thesis=0.0, tol=1e-9, measure='V_rise_both',
         statement=f'V non-increasing in both phases, both cases ({_V_RISE})',
         files='lyapunov.png'),
    _row(id='ch4.wn_waypoint_error', runs='ch4_6_1_wn_case1,ch4_6_1_wn_case2',
         figure='fig. 4-15', section='§4.6.1', page=77,
         quote='show the mean waypoint position error and the mean integral', kind='at_most',
         thesis=0.05, tol=0.0, measure='waypoint_error_est_to_zero',
         statement=f'estimated waypoint error goes to 0, both cases ({_TO_ZERO})',
         files='errors.png'),
    _row(id='ch4.initial_consensus', runs='ch4_6_2_initial_case1,ch4_6_2_initial_case2',
         figure='fig. 4-20', section='§4.6.2', page=78,
         quote='Figure 4-20 shows the consensus error for both', kind='at_most', thesis=1e-3,
         tol=0.0, measure='consensus_to_zero_learning',
         statement='consensus error converged at the end of learning, both cases',
         files='errors.png'),
    _row(id='ch4.initial_V_monotone', runs='ch4_6_2_initial_case1,ch4_6_2_initial_case2',
         figure='figs. 4-21, 4-22', section='§4.6.2', page=78,
         quote='function monotonically non-increasing in the learning phase', kind='at_most',
         thesis=0.0, tol=1e-9, measure='V_rise_both',
         statement=f'V non-increasing in both phases, both cases ({_V_RISE})',
         files='lyapunov.png'),
    _row(id='ch4.initial_paths', runs='ch4_6_2_initial_case1,ch4_6_2_initial_case2',
         figure='fig. 4-17', section='§4.6.2', page=78, quote='Figure 4-17: Initial paths',
         kind='none', reason='the OCR text gives no coordinates of the initial paths; ours '
                             'are our own (config/ch4_6_2_*.yaml)',
         statement='the two cases end in different local minima', files='paths_shaping.png'),
    # Chapter 5: ten robots, persistent.
    _row(id='ch5.learning_lap', runs='ch5_multi_pic', figure='fig. 5-4c', section='§5.3.2',
         page=86, quote='(c) Learning iteration: 100', kind='value', thesis=100, tol=0.02,
         measure='learning_steps', statement='iterations of the learning lap',
         files='paths_learning.png'),
    _row(id='ch5.V_learning_monotone', runs='ch5_multi_pic', figure='fig. 5-2',
         section='§5.3.2', page=85, quote='V4 is monotonically nonincreasing',
         kind='at_most', thesis=0.0, tol=1e-9, measure='V_rise_learning',
         statement=f'V non-increasing in learning ({_V_RISE})', files='lyapunov.png'),
    _row(id='ch5.consensus', runs='ch5_multi_pic', figure='fig. 5-3', section='§5.3.2',
         page=85, quote='all robots end up with the same estimate', kind='at_most',
         thesis=1e-3, tol=0.0, measure='consensus_to_zero_learning',
         statement='consensus error converged when shaping starts (its value over its '
                   'peak in learning)', files='errors.png'),
    _row(id='ch5.field_converged', runs='ch5_multi_pic', figure='fig. 5-4c',
         section='§5.3.2', page=85, quote='rich enough to generate accurate estimates for all'
         ' of the environment. shows', kind='at_most', thesis=0.05, tol=0.0,
         measure='field_error_after_learning',
         statement='estimates converged after learning (largest relative L2 field error '
                   'over the robots, whole region)', files='field_learning.png'),
    _row(id='ch5.V_shaping_level', runs='ch5_multi_pic', figure='fig. 5-6', section='§5.3.2',
         page=87, quote='r 5400', kind='range', thesis=(5100, 5400), tol=0.01,
         measure='V_shaping_span',
         statement='V over path shaping within the axis ticks', files='lyapunov.png'),
    _row(id='ch5.V_shaping_monotone', runs='ch5_multi_pic', figure='fig. 5-6',
         section='§5.3.2', page=87, quote='V monotonically non-increasing and reaching a',
         kind='at_most', thesis=0.0, tol=1e-9, measure='V_rise_shaping',
         statement=f'V non-increasing in shaping ({_V_RISE})', files='lyapunov.png'),
    _row(id='ch5.waypoint_error', runs='ch5_multi_pic', figure='fig. 5-5', section='§5.3.2',
         page=87, quote='in accordance to (i) from Theorem 4. Figure 5-6', kind='at_most',
         thesis=0.05, tol=0.0, measure='waypoint_error_moving_est_to_zero',
         statement='estimated waypoint error of the moving waypoints, mean of '
                   f'I ||M e + a||, goes to 0 ({_TO_ZERO})', files='errors.png'),
    _row(id='ch5.margin_rises', runs='ch5_multi_pic', figure='fig. 5-7', section='§5.3.2',
         page=87, quote='stability margin in- creasing through time', kind='at_least',
         thesis=0.0, tol=0.0, measure='margin_true_gain_shaping',
         statement='true stability margin rises over shaping (final minus start)',
         files='margins.png'),
    # Chapter 6: the stopping-policy study (infopath collision-study).
    _row(id='ch6.first', runs=STUDY, figure='fig. 6-6', section='§6.6.1', page=106,
         quote='the most effective policy is the All-Time policy', kind='equals',
         thesis='all_time', tol=0.0, measure='study_first',
         statement='policy with the most first places', files='ranking.png'),
    _row(id='ch6.second', runs=STUDY, figure='fig. 6-6', section='§6.6.1', page=106,
         quote='followed by the Min- Time policy', kind='equals', thesis='min_time', tol=0.0,
         measure='study_second', statement='policy with the second most first places',
         files='ranking.png'),
    _row(id='ch6.head_to_head', runs=STUDY, figure='fig. 6-7', section='§6.6.1', page=106,
         quote='there is one trajectory where the Min- Time policy outperforms it',
         kind='value', thesis=5, tol=0.0, measure='study_all_time_set_wins',
         statement='trajectory sets (of 6) where All-Time beats Min-Time head to head',
         files='head_to_head.png'),
    _row(id='ch6.safe', runs=STUDY, figure='§6.6.1', section='§6.6.1', page=106,
         quote='All test cases were collision-free and deadlock-free', kind='at_most',
         thesis=0, tol=0.0, measure='study_unsafe_instances',
         statement='instances with a collision or a deadlock', files=''),
    _row(id='ch6.sets', runs=STUDY, figure='fig. 6-5', section='§6.6.1', page=105,
         quote='We generated six sets of test trajectories shown in Figure 6-5',
         kind='none', reason='fig. 6-5 has no coordinates in the OCR text: our six sets are '
                             'our own (config/collision_sets.yaml)',
         statement='the six trajectory sets', files=''),
    # Chapter 7: two robots, persistent, collision avoidance (the simulated part).
    _row(id='ch7.learning_lap', runs='ch7_hardware', figure='figs. 7-4 - 7-7',
         section='ch. 7 Results', page=114, quote='200 400 600 Learning Iterations',
         kind='range', thesis=(400, 600), tol=0.0, measure='learning_steps',
         statement='iterations of the learning lap (between the last two ticks of the '
                   'learning axes, taking the axes to end at their last tick)',
         files='lyapunov.png'),
    _row(id='ch7.coefficient_error', runs='ch7_hardware', figure='fig. 7-4',
         section='ch. 7 Results', page=114, quote='can see from Figure 7-4 that',
         kind='at_most', thesis=0.05, tol=0.0, measure='coefficient_error_to_zero',
         statement="robot 1's basis coefficient errors go to 0 over learning (the largest "
                   '|a_hat_j - a_j| at the end of learning over its largest in learning; '
                   'fig. 7-4 shows one robot)', files='coefficients.png'),
    _row(id='ch7.consensus', runs='ch7_hardware', figure='fig. 7-5', section='ch. 7 Results',
         page=114, quote='consensus error converges to zero in accordance with (iii)',
         kind='at_most', thesis=1e-3, tol=0.0, measure='consensus_to_zero_learning',
         statement='consensus error converged at the end of learning (over its peak)',
         files='errors.png'),
    _row(id='ch7.V_learning_monotone', runs='ch7_hardware', figure='fig. 7-7',
         section='ch. 7 Results', page=114, quote='V4 is monotonically non-increasing.',
         kind='at_most', thesis=0.0, tol=1e-9, measure='V_rise_learning',
         statement=f'V non-increasing in learning ({_V_RISE})', files='lyapunov.png'),
    _row(id='ch7.V_shaping_level', runs='ch7_hardware', figure='fig. 7-9',
         section='ch. 7 Results', page=115, quote='3995', kind='range', thesis=(3985, 3995),
         tol=0.01, measure='V_shaping_span',
         statement='V over path shaping within the axis ticks', files='lyapunov.png'),
    _row(id='ch7.V_shaping_monotone', runs='ch7_hardware', figure='fig. 7-9',
         section='ch. 7 Results', page=115, quote='V4 monotonically non-increasing and',
         kind='at_most', thesis=0.0, tol=1e-9, measure='V_rise_shaping',
         statement=f'V non-increasing in shaping ({_V_RISE})', files='lyapunov.png'),
    _row(id='ch7.waypoint_error', runs='ch7_hardware', figure='fig. 7-8',
         section='ch. 7 Results', page=115, quote='converging to zero, Vi, r in accordance to'
         ' (i) from Theorem 4. Figure 7-9', kind='at_most', thesis=0.05, tol=0.0,
         measure='waypoint_error_moving_est_to_zero',
         statement='estimated waypoint error of the moving waypoints, mean of '
                   f'I ||M e + a||, goes to 0 ({_TO_ZERO})', files='errors.png'),
    _row(id='ch7.margin_rises', runs='ch7_hardware', figure='fig. 7-10',
         section='ch. 7 Results', page=115, quote='stability margin increasing through time',
         kind='at_least', thesis=0.0, tol=0.0, measure='margin_true_gain_shaping',
         statement='true stability margin rises over shaping (final minus start)',
         files='margins.png'),
    _row(id='ch7.Z_peak_early', runs='ch7_hardware', figure='fig. 7-11',
         section='ch. 7 Results', page=115, quote='this value initially increases on average',
         kind='at_most', thesis=0.5, tol=0.0, measure='Z_mean_peak_position',
         statement='mean Z rises first, then falls: where in shaping its peak lies (0 = '
                   'start, 1 = end)', files='accumulation.png'),
    _row(id='ch7.Z_falls', runs='ch7_hardware', figure='fig. 7-11', section='ch. 7 Results',
         page=115, quote='Later, it starts to decrease and reaches', kind='at_most',
         thesis=0.9, tol=0.0, measure='Z_mean_final_over_peak',
         statement='mean Z falls from its peak to a steady state: final over peak',
         files='accumulation.png'),
    _row(id='ch7.no_collision', runs='ch7_hardware', figure='ch. 7 Results',
         section='ch. 7 Results', page=118, quote='without any collision or deadlock',
         kind='at_most', thesis=0, tol=0.0, measure='collision_steps',
         statement='steps with the safety disks overlapping', files='paths_shaping.png'),
    _row(id='ch7.rho_hardware', runs='ch7_hardware', figure='ch. 7 Results',
         section='ch. 7 Results', page=113, quote='a value of p = 0.126 (5%increase) was used',
         kind='none', reason='the physical robots consumed the field with a 5 % wider '
                             "footprint than the controller's; the simulator consumes with "
                             "the controller's by default (persistent.rho_consume = rho), "
                             'bench/thesis_ch7.py runs 0.126',
         statement='footprint radius the robots consumed the field with', files=''),
    _row(id='ch7.hardware_paths', runs='ch7_hardware', figure='fig. 7-13f',
         section='ch. 7 Results', page=118, quote='practically identical to the simulated',
         kind='none', reason='the thesis shows no simulated ch. 7 paths to compare against, '
                             'and no path coordinates', statement='final paths',
         files='paths_shaping.png'),
)

KINDS = ('value', 'range', 'at_most', 'at_least', 'equals', 'none')
_REQUIRED = ('id', 'runs', 'figure', 'section', 'page', 'quote', 'kind', 'statement')


@dataclasses.dataclass(frozen=True)
class ThesisValue:
    """One row of :data:`THESIS_TABLE`, validated (:func:`load_table`)."""

    key: str
    runs: tuple
    figure: str
    section: str
    page: int
    quote: str
    kind: str
    statement: str
    thesis: object = None
    tol: float = 0.0
    measure: str = ''
    reason: str = ''
    files: tuple = ()

    @property
    def chapter(self):
        """Return the chapter key (``'ch2'`` ...) the row belongs to."""
        return self.key.split('.')[0]

    @property
    def citation(self):
        """Return the citation, e.g. ``fig. 2-2, §2.5.2, p. 41``."""
        if self.figure == self.section:
            return f'{self.section}, p. {self.page}'
        return f'{self.figure}, {self.section}, p. {self.page}'


#: The section of ``docs/thesis.md`` (kept after :data:`KEPT_MARK`, written from a bench
#: script's output) whose computation explains a row that differs, by row id. A row
#: that differs is shown with its section named, so no "differs" stands without the
#: computation beside it (``test_thesis``: every differing row of docs/thesis.md names
#: one of its kept sections).
EXPLAINED_BY = {
    'ch2.param_error': "Why V's level differs",
    'ch2.V_shaping_level': "Why V's level differs",
    'ch3.learning_lap': "Why ch. 3's learning differs",
    'ch3.field_converged': "Why ch. 3's learning differs",
    'ch3.V_shaping_level': "Why V's level differs",
    'ch4.consensus': "Why ch. 5's consensus differs",
    'ch4.V_shaping_level': "Why V's level differs",
    'ch5.learning_lap': "Why ch. 5's consensus differs",
    'ch5.consensus': "Why ch. 5's consensus differs",
    'ch5.V_shaping_level': "Why V's level differs",
    'ch6.first': "Why ch. 6's ranking differs",
    'ch6.second': "Why ch. 6's ranking differs",
    'ch6.head_to_head': "Why ch. 6's ranking differs",
    'ch7.learning_lap': "Why ch. 7's shaping differs",
    'ch7.V_shaping_level': "Why V's level differs",
    'ch7.Z_peak_early': "Why ch. 7's shaping differs",
    'ch7.Z_falls': "Why ch. 7's shaping differs",
}


def load_table(table=THESIS_TABLE):
    """
    Validate the thesis value table and return its rows as :class:`ThesisValue`.

    Raises
    ------
    ValueError
        A row lacks a field, names an unknown kind, measure or run, or has a bad value;
        the message names the row and the field.

    """
    names = {r.name for r in RUNS} | {STUDY}
    ids = {d.get('id') for d in table}
    stray = sorted(set(EXPLAINED_BY) - ids) if table is THESIS_TABLE else []
    if stray:
        raise ValueError(f'EXPLAINED_BY names rows the thesis table does not have: {stray}')
    rows, seen = [], set()
    for i, d in enumerate(table):
        where = f'thesis table row {i} ({d.get("id", "?")})'
        for key in _REQUIRED:
            if key not in d or d[key] in ('', None):
                raise ValueError(f'{where}: missing {key!r}')
        if d['id'] in seen:
            raise ValueError(f'{where}: duplicate id {d["id"]!r}')
        seen.add(d['id'])
        if d['id'].split('.')[0] not in CHAPTERS:
            raise ValueError(f'{where}: id must start with a chapter of {CHAPTERS}')
        if d['kind'] not in KINDS:
            raise ValueError(f'{where}: kind {d["kind"]!r} not one of {KINDS}')
        if not isinstance(d['page'], int) or d['page'] < 1:
            raise ValueError(f'{where}: page {d["page"]!r} must be a positive integer')
        runs = tuple(s.strip() for s in d['runs'].split(','))
        bad = [s for s in runs if s not in names]
        if bad:
            raise ValueError(f'{where}: runs {bad} unknown (known: {sorted(names)})')
        if d['kind'] == 'none':
            if not d.get('reason'):
                raise ValueError(f'{where}: a "none" row needs a reason')
        else:
            if d.get('measure') not in MEASURES:
                raise ValueError(f'{where}: measure {d.get("measure")!r} unknown')
            th = d.get('thesis')
            if d['kind'] == 'range':
                if not (isinstance(th, tuple) and len(th) == 2 and th[0] <= th[1]):
                    raise ValueError(f'{where}: thesis {th!r} must be (lo, hi) with lo <= hi')
            elif d['kind'] == 'equals':
                if not isinstance(th, str):
                    raise ValueError(f'{where}: thesis {th!r} must be a name')
            elif not isinstance(th, (int, float)):
                raise ValueError(f'{where}: thesis {th!r} must be a number')
            if not (isinstance(d.get('tol', 0.0), (int, float)) and d.get('tol', 0.0) >= 0):
                raise ValueError(f'{where}: tol {d.get("tol")!r} must be >= 0')
        files = tuple(f for f in d.get('files', '').split(',') if f)
        rows.append(ThesisValue(
            key=d['id'], runs=runs, figure=d['figure'], section=d['section'], page=d['page'],
            quote=d['quote'], kind=d['kind'], statement=d['statement'],
            thesis=d.get('thesis'), tol=float(d.get('tol', 0.0)),
            measure=d.get('measure', ''), reason=d.get('reason', ''), files=files))
    return rows


# -- citations against the OCR text -------------------------------------------------------

def ocr_pages(text):
    """
    Return ``(normalised text, offsets, pages)`` of the thesis OCR text.

    A page's number is printed alone on a line at its foot; the page numbers of the body
    run up from 36 with at most one skipped (a full-page figure), so a lone number one or
    two above the last is a page foot and other lone numbers are axis ticks. ``offsets``
    are positions in the normalised text (whitespace collapsed to one space) where each
    page ends.
    """
    out, offsets, pages = [], [], []
    last, pos = 35, 0
    for line in text.split('\n'):
        s = ' '.join(line.split())
        if s:
            out.append(s)
            pos += len(s) + 1
        if re.fullmatch(r'\d{2,3}', s) and last < int(s) <= last + 2:
            last = int(s)
            offsets.append(pos)
            pages.append(last)
    return ' '.join(out), offsets, pages


def cited_page(quote, ocr):
    """Return the page on which ``quote`` first appears in the OCR text, or None."""
    norm, offsets, pages = ocr
    at = norm.find(' '.join(quote.split()))
    if at < 0:
        return None
    i = bisect.bisect_right(offsets, at)
    return pages[i] if i < len(pages) else None


# -- our values -----------------------------------------------------------------------------

@dataclasses.dataclass
class RunResult:
    """A finished run's ``metrics.csv`` columns (float arrays) and ``summary.json``."""

    name: str
    columns: dict
    phase: np.ndarray
    summary: dict
    #: ``a_hat - a`` over learning from ``params.csv``, ``(steps, N, m)``; None without it.
    coefficient_errors: np.ndarray = None

    @classmethod
    def load(cls, out_dir):
        """Read ``metrics.csv``, ``summary.json`` and ``params.csv`` from ``out_dir``."""
        with open(os.path.join(out_dir, 'metrics.csv'), newline='') as f:
            rows = list(csv.DictReader(f))
        with open(os.path.join(out_dir, 'summary.json')) as f:
            summary = json.load(f)
        cols = {k: np.array([float(r[k]) if r[k] not in ('', None) else math.nan
                             for r in rows]) for k in rows[0] if k != 'phase'}
        return cls(os.path.basename(os.path.normpath(out_dir)), cols,
                   np.array([r['phase'] for r in rows]), summary,
                   _coefficient_errors(os.path.join(out_dir, PARAMS_FILE)))

    @property
    def learning_steps(self):
        """Return the steps of the learning lap (row ``L`` is its last)."""
        return int(self.summary['learning_steps'])

    def learning(self, key):
        """Return a column over learning, rows 0 .. L."""
        return self.columns[key][:self.learning_steps + 1]

    def shaping(self, key):
        """Return a column over shaping, from the last learning row (shaping starts there)."""
        return self.columns[key][self.learning_steps:]


def _coefficient_errors(path):
    """Return ``params.csv``'s ``a_tilde`` columns as ``(steps, N, m)``, None if absent."""
    if not os.path.exists(path):
        return None
    with open(path, newline='') as f:
        reader = csv.DictReader(f)
        keys = [k for k in reader.fieldnames if k.startswith('a_tilde_')]
        rows = list(reader)
    n_robots = max(int(r['robot']) for r in rows)
    err = np.array([[float(r[k]) for k in keys] for r in rows])
    return err.reshape(len(rows) // n_robots, n_robots, len(keys))


def _coefficient_error_to_zero(results):
    """Return robot 1's largest ``|a_tilde_j|`` at the end of learning over its peak."""
    err = results[0].coefficient_errors
    if err is None:
        return math.nan
    return _to_zero(np.abs(err[:, 0, :]).max(axis=1))


def _rise(v):
    """Return the largest one-step rise of ``v`` over ``|v[0]|`` (0 when it never rises)."""
    if len(v) < 2:
        return math.nan
    return max(float(np.max(np.diff(v))), 0.0) / max(abs(float(v[0])), 1e-300)


def _to_zero(v):
    """Return the last value of ``v`` over its largest (how far it went to 0)."""
    peak = float(np.max(v))
    return float(v[-1]) / peak if peak > 0 else 0.0


def _true_field(summary, points):
    """Return the true field at ``points`` from ``summary.json``'s basis and weights."""
    b = summary['basis']
    c = np.asarray(b['centres'])
    d2 = ((points[:, None, :] - c[None, :, :]) ** 2).sum(-1)
    two_s2 = 2 * b['sigma'] ** 2
    g = np.exp(-d2 / two_s2) - math.exp(-b['rho_trunc'] ** 2 / two_s2)
    g = np.where(d2 < b['rho_trunc'] ** 2, g, 0.0)
    return g @ np.asarray(summary['a_true'])


def _path_length(p):
    p = np.asarray(p)
    return float(np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1).sum())


def _worst(f, higher_is_worse=True):
    """Combine a per-run measure over several runs by its worst value."""
    def measure(results):
        vals = [f(r) for r in results]
        return max(vals) if higher_is_worse else min(vals)
    measure.__doc__ = f.__doc__
    return measure


def _V_drop_after(results, k=900):
    r = results[0]
    v = r.shaping('V')
    if len(v) <= k:
        return math.nan
    total = v[0] - v[-1]
    return float((v[k] - v[-1]) / total) if total > 0 else 0.0


def _study(key):
    def measure(results):
        s = results[0].summary
        if key == 'first':
            return s['order_by_first_places'][0]
        if key == 'second':
            return s['order_by_first_places'][1]
        if key == 'set_wins':
            return sum(v['head_to_head'].get('all_time>min_time', 0)
                       > v['head_to_head'].get('min_time>all_time', 0)
                       for v in s['per_set'].values())
        return s['collision_instances'] + s['deadlock_instances']
    return measure


#: Our value of each measure from the finished runs (a list of :class:`RunResult`).
MEASURES = {
    'learning_steps': lambda rs: rs[0].learning_steps,
    'V_start': lambda rs: float(rs[0].columns['V'][0]),
    'V_rise_learning': _worst(lambda r: _rise(r.learning('V'))),
    'V_rise_shaping': _worst(lambda r: _rise(r.shaping('V'))),
    'V_rise_both': _worst(lambda r: max(_rise(r.learning('V')), _rise(r.shaping('V')))),
    'V_shaping_span': lambda rs: (float(np.min(rs[0].shaping('V'))),
                                  float(np.max(rs[0].shaping('V')))),
    'V_drop_after_900': _V_drop_after,
    'param_error_after_learning':
        lambda rs: float(rs[0].learning('param_error_integral')[-1]),
    'field_error_after_learning':
        _worst(lambda r: max(r.summary['field_error_after_learning']['whole_region'])),
    'waypoint_error_est_to_zero': _worst(lambda r: _to_zero(r.shaping('mean_waypoint_error_est'))),
    'waypoint_error_moving_est_to_zero':
        _worst(lambda r: _to_zero(r.shaping('mean_waypoint_error_moving_est'))),
    'consensus_to_zero_learning': _worst(lambda r: _to_zero(r.learning('consensus_error'))),
    'final_waypoints_dynamic': _worst(lambda r: float(np.mean(np.concatenate(
        [_true_field(r.summary, np.asarray(rob['final_path'])) > 0
         for rob in r.summary['robots']]))), higher_is_worse=False),
    'path_length_ratio': lambda rs: (sum(_path_length(rob['final_path'])
                                         for rob in rs[0].summary['robots'])
                                     / sum(_path_length(rob['final_path'])
                                           for rob in rs[1].summary['robots'])),
    'margin_true_shaping_start': lambda rs: float(rs[0].shaping('margin_true')[0]),
    'margin_true_final': lambda rs: float(rs[0].columns['margin_true'][-1]),
    'margin_true_gain_shaping':
        lambda rs: float(rs[0].shaping('margin_true')[-1] - rs[0].shaping('margin_true')[0]),
    'Z_mean_peak_position': lambda rs: (float(np.argmax(rs[0].shaping('Z_mean')))
                                        / max(len(rs[0].shaping('Z_mean')) - 1, 1)),
    'Z_mean_final_over_peak': lambda rs: _to_zero(rs[0].shaping('Z_mean')),
    'coefficient_error_to_zero': _coefficient_error_to_zero,
    'collision_steps': lambda rs: int(rs[0].summary['collision']['collisions']),
    'study_first': _study('first'),
    'study_second': _study('second'),
    'study_all_time_set_wins': _study('set_wins'),
    'study_unsafe_instances': _study('unsafe'),
}


# -- verdicts -------------------------------------------------------------------------------

def verdict(kind, thesis, ours, tol=0.0, reason=''):
    """
    Decide whether our value matches the thesis's.

    Parameters
    ----------
    kind : str
        'value': matches when ``|ours - thesis| <= tol |thesis|`` (``tol`` relative);
        'range': ``thesis = (lo, hi)``, ours a number or a (min, max) pair, matches when
        inside ``[lo - tol |lo|, hi + tol |hi|]``; 'at_most' / 'at_least': ours against the
        bound ``thesis`` give or take ``tol``; 'equals': the same name; 'none': the thesis's
        value cannot be compared (``reason``).
    thesis, ours
        The two values; ``ours`` None or NaN means not measured in this run.

    Returns
    -------
    (str, str)
        ``('matches' | 'differs' | 'not comparable', detail)``, the detail saying by how
        much or why.

    """
    if kind == 'none':
        return 'not comparable', reason
    if ours is None or (isinstance(ours, float) and math.isnan(ours)):
        return 'not comparable', reason or 'not measured in this run (too few iterations)'
    if kind == 'equals':
        return ('matches', '') if ours == thesis else ('differs', f'{ours} instead')
    if kind == 'value':
        diff = ours - thesis
        rel = diff / abs(thesis) if thesis else math.inf if diff else 0.0
        if abs(diff) <= tol * abs(thesis):
            return 'matches', f'{rel:+.1%} (tolerance ±{tol:.0%})'
        return 'differs', f'by {diff:+.4g} ({rel:+.1%}; tolerance ±{tol:.0%})'
    if kind == 'range':
        lo, hi = thesis
        lo_t, hi_t = lo - tol * abs(lo), hi + tol * abs(hi)
        o_lo, o_hi = (ours, ours) if np.isscalar(ours) else ours
        if lo_t <= o_lo and o_hi <= hi_t:
            return 'matches', f'inside (tolerance ±{tol:.0%})'
        below, above = max(lo_t - o_lo, 0.0), max(o_hi - hi_t, 0.0)
        parts = [f'{below:.4g} below'] if below else []
        parts += [f'{above:.4g} above'] if above else []
        return 'differs', ' and '.join(parts) + f' the range (tolerance ±{tol:.0%})'
    if kind == 'at_most':
        if ours <= thesis + tol:
            return 'matches', f'bound {thesis:g}' + (f' + {tol:g}' if tol else '')
        return 'differs', f'{ours - thesis:+.4g} over the bound'
    if kind == 'at_least':
        if ours >= thesis - tol:
            return 'matches', f'bound {thesis:g}' + (f' - {tol:g}' if tol else '')
        return 'differs', f'{ours - thesis:+.4g} under the bound'
    raise ValueError(f'verdict: kind {kind!r} not one of {KINDS}')


def _fmt(v):
    if v is None:
        return '—'
    if isinstance(v, str):
        return v
    if isinstance(v, tuple) or isinstance(v, list):
        return ' … '.join(_fmt(x) for x in v)
    if isinstance(v, (bool, np.bool_)):
        return str(bool(v))
    if isinstance(v, (int, np.integer)):
        return f'{int(v)}'
    if math.isnan(v):
        return 'n/a'
    return f'{v:.4g}'


def _thesis_fmt(row):
    th = row.thesis
    if row.kind == 'none':
        return '(no value)'
    if row.kind == 'range':
        return f'{_fmt(th[0])} … {_fmt(th[1])}'
    if row.kind == 'at_most':
        return f'≤ {_fmt(th)}'
    if row.kind == 'at_least':
        return f'≥ {_fmt(th)}'
    return _fmt(th)


# -- running --------------------------------------------------------------------------------

def select(targets):
    """
    Return ``(runs, rows)`` for the command's CHAPTER / FIGURE arguments.

    ``ch2`` … ``ch7`` select a chapter; ``2-2``, ``fig2-2`` or ``fig. 2-2`` the rows citing
    that figure (and the runs they need). No argument selects everything.
    """
    rows = load_table()
    if not targets:
        chosen = rows
    else:
        chosen = []
        for t in targets:
            t = t.strip().lower()
            m = re.fullmatch(r'ch(\d)', t)
            f = re.fullmatch(r'(?:figs?\.?\s*)?(\d-\d+)', t)
            if m:
                hit = [r for r in rows if r.chapter == t]
            elif f:
                hit = [r for r in rows if f.group(1) in re.findall(r'\d-\d+', r.figure)]
            else:
                raise ValueError(f'infopath thesis: {t!r} is neither a chapter (ch2 … ch7) '
                                 'nor a figure (e.g. 2-2)')
            if not hit:
                raise ValueError(f'infopath thesis: no thesis value cites {t!r}')
            chosen += [r for r in hit if r not in chosen]
    needed = {s for r in chosen for s in r.runs}
    runs = [r for r in RUNS if r.name in needed]
    if STUDY in needed:
        runs.append(STUDY)
    return runs, chosen


def _overrides(tr, quick):
    steps = QUICK_SHAPING_STEPS if quick else tr.shaping_steps
    over = {'phases.shaping_steps': steps}
    if tr.shaping_snapshots is not None:
        over['figures.shaping_snapshots'] = [k for k in tr.shaping_snapshots if k <= steps]
    if tr.learning_snapshots is not None:
        over['figures.learning_snapshots'] = list(tr.learning_snapshots)
    return over


def _run_one(job):
    """Run one scenario (or the policy study) into its directory; return the wall time."""
    item, out, quick, quiet, lp_threads = job
    t0 = time.perf_counter()
    if item == STUDY:
        cmd = [sys.executable, '-m', 'infopath_ros.cli.main', 'collision-study', '--out', out,
               '--jobs', '1']
        if quick:
            cmd += ['--cases', '2', '--steps', '500']
        if quiet:
            cmd.append('--quiet')
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    else:
        scenario = load_scenario(config_path(item.config), overrides=_overrides(item, quick))
        run(scenario, out, quiet=quiet, figures=True, lp_threads=lp_threads)
    return time.perf_counter() - t0


def run_all(runs, out_dir, *, quick=False, jobs=1, quiet=False):
    """
    Run ``runs`` into ``out_dir/<name>/``, ``jobs`` at a time; return their wall times.

    With one job each run shows the runner's own progress bar; with several, one bar
    counts the finished runs.
    """
    from tqdm import tqdm

    names = [r if r == STUDY else r.name for r in runs]
    lp = 1 if jobs > 1 else min(2, os.cpu_count() or 1)
    work = [(r, os.path.join(out_dir, n), quick, quiet or jobs > 1, lp)
            for r, n in zip(runs, names)]
    walls = {}
    bar = tqdm(total=len(work), desc='infopath thesis', unit='run', file=sys.stderr,
               disable=quiet, position=0, leave=True)
    if jobs <= 1:
        for n, w in zip(names, work):
            walls[n] = _run_one(w)
            bar.update(1)
    else:
        from concurrent.futures import as_completed, ProcessPoolExecutor
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futures = {pool.submit(_run_one, w): n for n, w in zip(names, work)}
            for fut in as_completed(futures):
                walls[futures[fut]] = fut.result()
                bar.update(1)
    bar.close()
    return walls


# -- the report -----------------------------------------------------------------------------

def compare(rows, out_dir):
    """Return a list of ``(row, ours, verdict, detail)`` from the runs in ``out_dir``."""
    cache, out = {}, []
    for row in rows:
        ours = None
        if row.kind != 'none':
            results = []
            for name in row.runs:
                if name not in cache:
                    cache[name] = _load(os.path.join(out_dir, name), name)
                results.append(cache[name])
            ours = MEASURES[row.measure](results)
        v, detail = verdict(row.kind, row.thesis, ours, row.tol, row.reason)
        out.append((row, ours, v, detail))
    return out


def _load(path, name):
    if name == STUDY:
        with open(os.path.join(path, 'summary.json')) as f:
            return RunResult(name, {}, np.array([]), json.load(f))
    return RunResult.load(path)


def render(compared, runs, out_dir, walls, *, quick, link_root=None, stamp=None):
    """
    Return the Markdown of the comparison.

    ``link_root``: figures are linked relative to it (``out_dir`` for comparison.md);
    None names them as paths instead of links (for docs/thesis.md, whose figures are
    not committed).
    """
    stamp = stamp or provenance()
    lines = [
        '# The thesis and `infopath thesis` side by side',
        '',
        f'Generated by `infopath thesis` on {stamp["date"]} at commit `{stamp["commit"]}`'
        + (' with `--quick` (shaping cut short: iteration-dependent rows are not the '
           "thesis's)" if quick else '') + '. Do not edit by hand: rerun the command.',
        '',
        'Thesis values come from the OCR text of Soltero (2012), cited by figure, section '
        'and page, and are held with their citations in `infopath_ros/cli/thesis.py` '
        "(`THESIS_TABLE`); ours are computed from each run's `metrics.csv`, "
        '`summary.json` and `params.csv`, and the verdict by `verdict()` in the same '
        'module. Values read '
        "off a figure's axis ticks are approximate, hence the tolerances. Wall times are "
        "the runner's, on the machine that made this file, with the commit each run "
        'names in its `summary.json`.',
        '',
    ]
    counts = {}
    for chapter in CHAPTERS:
        part = [c for c in compared if c[0].chapter == chapter]
        if not part:
            continue
        lines += [f'## Chapter {chapter[2:]}', '']
        ch_runs = [r for r in runs if (r == STUDY and chapter == 'ch6')
                   or (r != STUDY and r.chapter == chapter)]
        lines += _settings_table(ch_runs, quick, walls, out_dir)
        lines += ['| figure (citation) | thesis: claim | thesis | ours | verdict |',
                  '|---|---|---|---|---|']
        c = counts.setdefault(chapter, {'matches': 0, 'differs': 0, 'not comparable': 0})
        for row, ours, v, detail in part:
            c[v] += 1
            figs = _figure_refs(row, out_dir, link_root)
            claim = row.statement + (f' (OCR: `{row.quote}`)' if row.kind != 'none' else '')
            why = EXPLAINED_BY.get(row.key) if v == 'differs' else None
            cells = [row.citation, claim, _thesis_fmt(row), _fmt(ours),
                     f'**{v}**' + (f': {detail}' if detail else '')
                     + (f'; computed in "{why}" below' if why else '')]
            lines.append('| ' + ' | '.join(c.replace('|', '\\|') for c in cells[:4])
                         + f'{figs} | ' + cells[4].replace('|', '\\|') + ' |')
        lines += ['', f'Verdicts: {c["matches"]} match, {c["differs"]} differ, '
                      f'{c["not comparable"]} not comparable.', '']
    return '\n'.join(lines) + '\n', counts


def _settings_table(ch_runs, quick, walls, out_dir):
    out = ['| run | shaping iterations: thesis (source) | config/ | used | snapshots '
           '(learning; shaping) | wall time (code) |', '|---|---|---|---|---|---|']
    for r in ch_runs:
        wall = walls.get(r if r == STUDY else r.name)
        wall_s = f'{wall:.0f} s' if wall is not None else '—'
        code = _run_commit(os.path.join(out_dir, r if r == STUDY else r.name))
        wall_s += f' (`{code}`)' if code else ''
        if r == STUDY:
            used = '2 cases × 500 steps' if quick else '100 cases × 10,000 steps'
            out.append(f'| {STUDY} (`infopath collision-study`) | 10,000 per instance '
                       f'(§6.6.1, p. 106) | — | {used} | — | {wall_s} |')
            continue
        cfg = load_scenario(config_path(r.config))
        used = _overrides(r, quick)
        learn = used.get('figures.learning_snapshots', cfg.learning_snapshots)
        shape = used.get('figures.shaping_snapshots', cfg.shaping_snapshots)
        snaps = f'{", ".join(map(str, learn))}; {", ".join(map(str, shape))}'
        if tuple(shape) != tuple(cfg.shaping_snapshots) or tuple(learn) != tuple(
                cfg.learning_snapshots):
            snaps += (f' (config/: {", ".join(map(str, cfg.learning_snapshots))}; '
                      f'{", ".join(map(str, cfg.shaping_snapshots))})')
        differs = ('' if cfg.shaping_steps == r.shaping_steps or not r.count_quote
                   else ' (differs from the thesis)')
        if r.snapshot_cite:
            snaps += f', thesis: {r.snapshot_cite}'
        thesis_count = (f'{r.shaping_steps} ({r.shaping_cite})' if r.count_quote
                        else 'not stated (config kept)')
        out.append(f'| {r.name} | {thesis_count} | '
                   f'{cfg.shaping_steps}{differs} | {used["phases.shaping_steps"]} | {snaps} '
                   f'| {wall_s} |')
    return out + ['']


def _run_commit(path):
    """Return the commit a run's ``summary.json`` names (``infopath sim`` stamps it)."""
    try:
        with open(os.path.join(path, 'summary.json')) as f:
            return json.load(f).get('code', {}).get('commit', '')
    except OSError:
        return ''


def _figure_refs(row, out_dir, link_root):
    refs = []
    for name in row.runs:
        for f in row.files:
            path = os.path.join(out_dir, name, f)
            if not os.path.exists(path):
                continue
            if link_root is None:
                refs.append(f'`{name}/{f}`')
            else:
                refs.append(f'[{name}/{f}]({os.path.relpath(path, link_root)})')
    return ('<br>' + ', '.join(refs)) if refs else ''


# -- command line -----------------------------------------------------------------------------

def add_arguments(parser):
    """Add the ``infopath thesis`` arguments."""
    parser.add_argument('targets', nargs='*', metavar='CHAPTER|FIGURE',
                        help='ch2 … ch7, or a figure such as 2-2 (default: everything)')
    parser.add_argument('--out', required=True, help='output directory (one per run inside)')
    parser.add_argument('--quick', action='store_true',
                        help=f'shape for {QUICK_SHAPING_STEPS} iterations only (a smoke test; '
                             "the iteration-dependent rows are then not the thesis's)")
    parser.add_argument('--jobs', type=int, default=1,
                        help='runs at a time, each in its own process (default: %(default)s)')
    parser.add_argument('--docs', default=None,
                        help='also write the comparison (figures named, not linked) there, '
                             'e.g. docs/thesis.md')
    parser.add_argument('--no-run', action='store_true',
                        help='only rebuild comparison.md from the runs already in --out')
    parser.add_argument('--quiet', action='store_true', help='no progress bar')


def main(args):
    """Run ``infopath thesis``; return the exit code."""
    if args.jobs < 1:
        print(f'infopath thesis: --jobs must be >= 1 (got {args.jobs})', file=sys.stderr)
        return 2
    try:
        runs, rows = select(args.targets)
    except ValueError as exc:
        print(exc, file=sys.stderr)
        return 2
    os.makedirs(args.out, exist_ok=True)
    walls_path = os.path.join(args.out, 'wall_times.json')
    walls = {}
    if os.path.exists(walls_path):
        with open(walls_path) as f:
            walls = json.load(f)
    if not args.no_run:
        walls.update(run_all(runs, args.out, quick=args.quick, jobs=args.jobs,
                             quiet=args.quiet))
        with open(walls_path, 'w') as f:
            json.dump(walls, f, indent=1)
    compared = compare(rows, args.out)
    stamp = provenance()
    text, counts = render(compared, runs, args.out, walls, quick=args.quick,
                          link_root=args.out, stamp=stamp)
    with open(os.path.join(args.out, 'comparison.md'), 'w', encoding='utf-8') as f:
        f.write(text)
    if args.docs:
        doc, _ = render(compared, runs, args.out, walls, quick=args.quick, stamp=stamp)
        kept = kept_sections(args.docs)
        with open(args.docs, 'w', encoding='utf-8') as f:
            f.write(doc + _DOCS_TAIL + kept)
    for chapter, c in counts.items():
        print(f'{chapter}: {c["matches"]} match, {c["differs"]} differ, '
              f'{c["not comparable"]} not comparable')
    print(f'comparison: {os.path.join(args.out, "comparison.md")}')
    return 0


#: Everything from this line on in the ``--docs`` file is kept when it is rewritten: the
#: sections other scripts generate (e.g. ``bench/thesis_v_level.py``'s tables, pasted
#: with their own stamp).
KEPT_MARK = '<!-- kept by infopath thesis --docs: generated by the scripts each section names -->'


def kept_sections(path):
    """Return the text of ``path`` from :data:`KEPT_MARK` on ('' without the file or mark)."""
    try:
        with open(path, encoding='utf-8') as f:
            old = f.read()
    except FileNotFoundError:
        return ''
    at = old.find(KEPT_MARK)
    return '' if at < 0 else '\n' + old[at:]


_DOCS_TAIL = """
## Running it

`infopath thesis --out out/thesis` runs every chapter (`ch2` … `ch7`, or single figures
such as `2-2`) and writes `out/thesis/comparison.md` with the figures linked;
`--docs docs/thesis.md` rewrites this file. Each run's outputs (`metrics.csv`,
`summary.json`, the PNGs named above) are in `out/thesis/<run>/`; the file names are in
[outputs.md](outputs.md). A single scenario still runs with
`infopath sim config/<scenario>.yaml --out DIR` (with the config's iteration counts).
"""


if __name__ == '__main__':
    parser = argparse.ArgumentParser(prog='infopath thesis')
    add_arguments(parser)
    sys.exit(main(parser.parse_args()))
