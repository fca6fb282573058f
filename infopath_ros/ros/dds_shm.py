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
Remove Fast DDS shared-memory segments that no live process uses.

Fast DDS (the RMW of ``ros-jazzy-rclpy[fastrtps]``) adds its shared-memory transport to
every participant under ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, whatever an XML
profile says, and keeps its ports as files in ``/dev/shm`` (``fastrtps_port<N>``, its
lock file ``fastrtps_port<N>_el``, the semaphore ``sem.fastrtps_port<N>_mutex``, and
one ``fastrtps_<hex>`` data segment per participant). A process killed at the wrong
moment (SIGKILL while it held a port's interprocess mutex) leaves a port segment that
the next participant to be given that port index spins on for ever inside
``rclpy.create_node``: measured here, a graph of 16 processes had its 15th and later
participants hang at start-up behind one such file from an earlier day, and the others
waited for their inputs. Fast DDS's own clean-up does not catch this case (the port
has no live lock holder, but its mutex is taken).

:func:`clean_stale_segments` deletes every such file that no live process has open or
mapped (read from ``/proc``), so a segment in use is never touched; segments of other
users are left alone. The launcher calls it before it starts a graph, and the tests
before the session.
"""

import os
import re

__all__ = ['clean_stale_segments']

_SEGMENT = re.compile(r'^(?:sem\.)?(fastrtps_[0-9A-Za-z]+?)(?:_el|_mutex)?$')


def _in_use(shm_dir):
    """Return the base names of the files under ``shm_dir`` any live process holds."""
    used = set()
    prefix = os.path.join(shm_dir, '')
    for pid in os.listdir('/proc'):
        if not pid.isdigit():
            continue
        try:
            with open(f'/proc/{pid}/maps') as f:
                for line in f:
                    i = line.find(prefix)
                    if i >= 0:
                        used.add(line[i + len(prefix):].strip().split(' ')[0])
            for fd in os.listdir(f'/proc/{pid}/fd'):
                target = os.readlink(f'/proc/{pid}/fd/{fd}')
                if target.startswith(prefix):
                    used.add(target[len(prefix):])
        except OSError:
            continue   # gone, or not ours to read: its files keep their owner's uid
    return used


def clean_stale_segments(shm_dir='/dev/shm'):
    """
    Delete the Fast DDS segments of ``shm_dir`` that no live process holds.

    A segment is the group of files of one name ``fastrtps_X`` (``fastrtps_X``,
    ``fastrtps_X_el``, ``sem.fastrtps_X_mutex``); it is removed only when no file of the
    group is open or mapped by any process and every file is owned by this user.

    Returns
    -------
    list of str
        The file names removed (empty when there was nothing to do or no ``shm_dir``).

    """
    try:
        names = os.listdir(shm_dir)
    except OSError:
        return []
    groups = {}
    for name in names:
        m = _SEGMENT.match(name)
        if m:
            groups.setdefault(m.group(1), []).append(name)
    if not groups:
        return []
    used = _in_use(shm_dir)
    uid = os.getuid()
    removed = []
    for files in groups.values():
        if any(f in used for f in files):
            continue
        try:
            if any(os.stat(os.path.join(shm_dir, f)).st_uid != uid for f in files):
                continue
        except OSError:
            continue
        for f in files:
            try:
                os.unlink(os.path.join(shm_dir, f))
                removed.append(f)
            except OSError:
                pass
    return removed
