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
``bench/thesis_policy.py``: why ch. 6's ranking differs from the thesis (docs/thesis.md).

Its conclusion rests on how first places are counted under each tie rule and on the
head-to-head ignoring ties; both are checked on hand-made margins, and the script's
counts on a small run agree with the study's own ranking (``rank_policies``).
"""

from _fixtures import bench_module
from infopath_ros.core.collision.arbiter import POLICIES
from infopath_ros.core.collision.study import rank_policies
import numpy as np
import pytest

# Policy order: all_time, min_time, time_window1, time_window3, greedy.
M = np.array([
    [1.0, 1.0, 0.5, 0.5, 0.5],      # AT = MT tie for first
    [2.0, 2.0, 2.0, 2.0, 2.0],      # all five tie
    [0.1, 0.3, 0.2, 0.0, 0.0],      # MT alone
    [0.4, 0.3, 0.4, 0.1, 0.0],      # AT = TW1 tie
])
STOOD = np.array([
    [5.0, 3.0, 1.0, 1.0, 1.0],      # MT stood less than AT
    [1.0, 1.0, 1.0, 1.0, 1.0],
    [1.0, 1.0, 1.0, 1.0, 1.0],
    [2.0, 1.0, 1.0, 1.0, 1.0],      # TW1 stood less than AT
])


@pytest.mark.parametrize('rule, expected', [
    ('shared', [3, 3, 2, 1, 1]),
    ('split', [0.5 + 0.2 + 0.5, 0.5 + 0.2 + 1, 0.2 + 0.5, 0.2, 0.2]),
    ('sole', [0, 1, 0, 0, 0]),
    ('listing', [3, 1, 0, 0, 0]),            # All-Time wins every tie it is in
    ('mt_first', [1, 3, 0, 0, 0]),           # row 3: AT = TW1, MT not tied -> AT
    ('standing', [1, 2, 1, 0, 0]),           # row 1: all stood 1 -> the legend's first
])
def test_first_places_under_each_tie_rule(rule, expected):
    mod = bench_module('thesis_policy')
    np.testing.assert_allclose(mod.first_places(M, rule, STOOD), expected)
    # Every rule but 'shared' and 'sole' hands out exactly one first place per case.
    if rule not in ('shared', 'sole'):
        assert mod.first_places(M, rule, STOOD).sum() == pytest.approx(len(M))


def test_shared_count_and_head_to_head_agree_with_the_study():
    mod = bench_module('thesis_policy')
    _, counts, wins = rank_policies(M)
    np.testing.assert_array_equal(mod.first_places(M, 'shared'), counts[:, 0])
    h = mod.head_to_head(M, np.array([0, 0, 1, 1]), 2)
    at, mt = POLICIES.index('all_time'), POLICIES.index('min_time')
    assert h == [(0, 0, 2), (1, 1, 0)]             # ties count for neither side
    assert sum(x[0] for x in h) == wins[at, mt] and sum(x[1] for x in h) == wins[mt, at]
    with pytest.raises(ValueError, match='rule'):
        mod.first_places(M, 'coin')


def test_orders_and_rows_are_read_from_the_counts():
    mod = bench_module('thesis_policy')
    assert mod.order_of([3, 3, 2, 1, 1]) == 'AT=MT > TW1 > TW3=G'
    row = mod.variant_row('x', M, np.array([0, 0, 1, 1]), 2)
    cells = [c.strip() for c in row.strip('|').split('|')]
    assert cells[1] == '3 / 3' and cells[3] == '0 / 1' and cells[4] == '3 / 1'
    assert cells[5] == '1 : 1' and cells[7] == '2' and cells[8] == '3 / 1'
