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

"""The clean-up of stale Fast DDS shared-memory segments removes only unused groups."""

import mmap
import os

from infopath_ros.ros.dds_shm import clean_stale_segments


def _touch(d, name, size=0):
    with open(os.path.join(d, name), 'wb') as f:
        f.write(b'\0' * size)


def test_only_groups_nobody_holds_are_removed(tmp_path):
    d = str(tmp_path)
    for base in ('fastrtps_port7014', 'fastrtps_port7015', 'fastrtps_port7016',
                 'fastrtps_0123abcd'):
        _touch(d, base, 4096)
        _touch(d, base + '_el')
        _touch(d, f'sem.{base}_mutex', 32)
    _touch(d, 'lttng-ust-wait-6')            # not Fast DDS: never touched
    _touch(d, 'fastrtps_port7017_el')        # a lone lock file is a group too
    held_open = open(os.path.join(d, 'fastrtps_port7015_el'), 'rb')   # a live lock holder
    f = open(os.path.join(d, 'fastrtps_0123abcd'), 'r+b')
    mapped = mmap.mmap(f.fileno(), 4096)                                 # a live mapping
    f.close()
    try:
        removed = clean_stale_segments(d)
    finally:
        held_open.close()
        mapped.close()
    assert sorted(removed) == sorted([
        'fastrtps_port7014', 'fastrtps_port7014_el', 'sem.fastrtps_port7014_mutex',
        'fastrtps_port7016', 'fastrtps_port7016_el', 'sem.fastrtps_port7016_mutex',
        'fastrtps_port7017_el'])
    left = sorted(os.listdir(d))
    assert 'lttng-ust-wait-6' in left
    assert {'fastrtps_port7015', 'fastrtps_port7015_el', 'sem.fastrtps_port7015_mutex',
            'fastrtps_0123abcd', 'fastrtps_0123abcd_el'} <= set(left)
    # Once their holders are gone, those groups go too.
    assert sorted(clean_stale_segments(d)) == sorted([
        'fastrtps_port7015', 'fastrtps_port7015_el', 'sem.fastrtps_port7015_mutex',
        'fastrtps_0123abcd', 'fastrtps_0123abcd_el', 'sem.fastrtps_0123abcd_mutex'])
    assert os.listdir(d) == ['lttng-ust-wait-6']


def test_a_missing_directory_is_nothing_to_do(tmp_path):
    assert clean_stale_segments(str(tmp_path / 'absent')) == []
