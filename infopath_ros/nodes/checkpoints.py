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
The mission's state on disk, for a restarted mission (``nodes.mission_node``).

:class:`MissionFiles` is the one concern: under ``state_dir``, ``mission.npz`` (the
mission's tallies, whole arrays) and ``checkpoints/<node>.npz`` (the newest checkpoint
the mission keeps of each node, the bytes as the node published them, ``ros.node``),
each replaced atomically, all of one ``run_id``. The mission node owns the topics
(``<node>/checkpoint`` in, ``<node>/restore`` out) and what the tallies mean; this
module only reads and writes files.
"""

import os
import zipfile

import numpy as np


def write_atomic(path, write):
    """Write ``path`` through ``write(file)`` to a temporary file, then rename it."""
    tmp = f'{path}.tmp'
    with open(tmp, 'wb') as f:
        write(f)
    os.replace(tmp, path)


class MissionFiles:
    """
    The tallies and the kept checkpoints of one run under a directory.

    Parameters
    ----------
    directory : str
        ``state_dir``.
    run_id : str
        This run. A state of another run (or of an empty ``run_id``) is never taken.
    keys : sequence of str
        The arrays a mission state must hold; a file without one of them is not one.

    """

    def __init__(self, directory, run_id, keys):
        self.directory = directory
        self.run_id = run_id
        self.keys = tuple(keys)
        self._kept = {}     # node -> (checkpoint bytes, not yet written)

    @property
    def state_path(self):
        """Path of ``mission.npz``."""
        return os.path.join(self.directory, 'mission.npz')

    def checkpoint_path(self, name):
        """Path of the file of node ``name`` (``robot1/adaptation``)."""
        return os.path.join(self.directory, 'checkpoints', name.replace('/', '__') + '.npz')

    def keep(self, name, data):
        """Keep ``data``, the newest checkpoint of node ``name``, for the next :meth:`write`."""
        self._kept[name] = (bytes(data), True)

    def write(self, state):
        """
        Write ``state`` (``{name: array}``, ``run_id`` added) and the checkpoints kept since.

        Raises
        ------
        OSError
            The directory cannot be written; the checkpoints not written stay pending.

        """
        os.makedirs(os.path.join(self.directory, 'checkpoints'), exist_ok=True)
        state = dict(state, run_id=np.asarray(self.run_id))
        write_atomic(self.state_path, lambda f: np.savez(f, **state))
        for name, (data, pending) in list(self._kept.items()):
            if pending:
                write_atomic(self.checkpoint_path(name), lambda f: f.write(data))
                self._kept[name] = (data, False)

    def read(self):
        """
        Return this run's state (``{name: array}``), or None: no state, or another run's.

        Raises
        ------
        ValueError
            The file is not a mission state (truncated, another ``.npz``, keys missing).

        """
        path = self.state_path
        if not os.path.exists(path):
            return None
        try:
            with np.load(path, allow_pickle=False) as z:
                state = {n: z[n] for n in z.files}
        except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
            raise ValueError(str(exc)) from None
        absent = set(self.keys) | {'run_id'}
        absent -= set(state)
        if absent:
            raise ValueError(f'no {sorted(absent)}')
        if self.run_id == '' or str(state['run_id']) != self.run_id:
            return None
        return state

    def checkpoint(self, name):
        """Return the checkpoint kept on file of node ``name`` (bytes), or None."""
        try:
            with open(self.checkpoint_path(name), 'rb') as f:
                data = f.read()
        except OSError:
            return None
        self._kept[name] = (data, False)
        return data

    def clear(self):
        """Remove every file here (a fresh run never takes another run's)."""
        kept = os.path.join(self.directory, 'checkpoints')
        for name in os.listdir(kept) if os.path.isdir(kept) else []:
            os.remove(os.path.join(kept, name))
        if os.path.exists(self.state_path):
            os.remove(self.state_path)
