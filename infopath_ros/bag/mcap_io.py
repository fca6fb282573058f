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
rosbag2-compatible MCAP bags: write and read them without ROS.

This is the only module that imports ``mcap`` and ``mcap_ros2``; it never imports rclpy.
A bag is a directory in the layout rosbag2 (Jazzy) writes with its ``mcap`` storage plugin::

    <bag>/metadata.yaml        rosbag2_bagfile_information, version 9
    <bag>/<bag>_0.mcap         profile 'ros2', ros2msg schemas, CDR messages
    <bag>/<bag>_1.mcap         ... one more file per split

Decisions that follow rosbag2 Jazzy (rosbag2_storage ``yaml.hpp``/``qos.cpp`` and
rosbag2_storage_mcap ``mcap_storage.cpp``/``message_definition_cache.cpp``):

* ``metadata.yaml`` has version 9: ``offered_qos_profiles`` is a YAML *sequence* of QoS
  mappings whose policies are the rmw strings (``keep_last``, ``reliable``, ``transient_local``,
  ``automatic`` ...) and whose durations are ``{sec, nsec}``; the infinite duration is
  ``{sec: 9223372036, nsec: 854775807}`` (``RMW_DURATION_INFINITE``). ``ros_distro`` is
  ``jazzy``.
* Every MCAP channel carries the metadata keys ``offered_qos_profiles`` (the same sequence,
  dumped to a YAML string) and ``topic_type_hash`` (``RIHS01_...``), and every file ends with a
  ``rosbag2`` metadata record holding ``serialized_metadata``: rosbag2 reads the metadata
  version from it and, without it, would parse the QoS strings as version 8 integers and fail.
* Chunk compression (zstd or lz4) is MCAP-internal, as with rosbag2's ``zstd_fast`` storage
  preset, so ``compression_format`` and ``compression_mode`` are ``''``: non-empty values name
  rosbag2_compression's whole-file or per-message compression, which readers would then try to
  undo.
* Schemas are the concatenated ``.msg`` texts rosbag2 builds: the root definition, then for each
  dependency (depth first, sorted per level, each once) a line of 80 ``=``, ``MSG: pkg/Type`` and
  the dependency's text.
"""

import heapq
import io
import json
import logging
import os
from pathlib import Path
import re
import struct
import sys
from typing import NamedTuple
import zlib

from infopath_ros.core.errors import InfopathError
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, DataEnd, Footer, Header, Message, Schema
from mcap.stream_reader import breakup_chunk
from mcap.writer import CompressionType, Writer
import yaml

_LOG = logging.getLogger(__name__)

#: Metadata version written by rosbag2 in ROS 2 Jazzy.
METADATA_VERSION = 9
ROS_DISTRO = 'jazzy'
STORAGE_IDENTIFIER = 'mcap'
SERIALIZATION_FORMAT = 'cdr'
#: The rosbag2 MCAP storage refuses splits below this size.
MIN_SPLIT_BYTES = 1024
#: The default chunk size of the MCAP C++ writer that rosbag2 uses.
DEFAULT_CHUNK_SIZE = 768 * 1024
#: ``RMW_DURATION_INFINITE`` in nanoseconds.
INFINITE_NS = 0x7FFFFFFFFFFFFFFF

_MAGIC = b'\x89MCAP0\r\n'
_OPCODE_CHUNK = 0x06
_OPCODE_FOOTER = 0x02
_COMPRESSIONS = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
                 None: CompressionType.NONE, 'none': CompressionType.NONE}
# Upper bounds on what a message and a chunk add to a file beyond the payload: the message
# record (opcode, length, channel, sequence, two times = 31 B), its message-index entry (16 B);
# the chunk record header with its compression name (<= 53 B), a DataEnd (13 B), one message-
# index record header per channel (15 B) and slack for a compressor that cannot shrink the data.
_MESSAGE_OVERHEAD = 31 + 16
_CHUNK_OVERHEAD = 53 + 13 + 64
_CHANNEL_INDEX_OVERHEAD = 15

# rmw policy names (rmw/qos_string_conversions.c) by the rmw enum values rclpy also uses.
_HISTORY = {0: 'system_default', 1: 'keep_last', 2: 'keep_all', 3: 'unknown'}
_RELIABILITY = {0: 'system_default', 1: 'reliable', 2: 'best_effort', 3: 'unknown',
                4: 'best_available'}
_DURABILITY = {0: 'system_default', 1: 'transient_local', 2: 'volatile', 3: 'unknown',
               4: 'best_available'}
_LIVELINESS = {0: 'system_default', 1: 'automatic', 2: 'manual_by_node', 3: 'manual_by_topic',
               4: 'unknown', 5: 'best_available'}
_POLICIES = {'history': _HISTORY, 'reliability': _RELIABILITY, 'durability': _DURABILITY,
             'liveliness': _LIVELINESS}
_FOXY_INFINITIES = ((0x7FFFFFFF, 0xFFFFFFFF), (0x7FFFFFFF, 0x7FFFFFFF))
_DURATIONS = ('deadline', 'lifespan', 'liveliness_lease_duration')
_QOS_KEYS = ('history', 'depth', 'reliability', 'durability', 'deadline', 'lifespan',
             'liveliness', 'liveliness_lease_duration', 'avoid_ros_namespace_conventions')

# rosbag2_storage_mcap/message_definition_cache.cpp, same expressions.
_PACKAGE_TYPENAME = re.compile(r'^([a-zA-Z][a-zA-Z0-9_]*)/((?:msg|srv)/)?([a-zA-Z][a-zA-Z0-9_]*)$')
_MSG_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_PRIMITIVES = frozenset(('bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16',
                         'uint16', 'int32', 'uint32', 'int64', 'uint64', 'string'))
_DELIMITER = '=' * 80 + '\n'
_MAX_DEPTH = 50


class BagError(InfopathError):
    """
    A bag cannot be written, or cannot be read (completely).

    Attributes
    ----------
    path : str or None
        The file (or directory) concerned.
    offset : int or None
        Byte offset in ``path`` of the first record that could not be read, if any.
    reason : str
        What went wrong.
    """

    def __init__(self, reason, *, path=None, offset=None):
        self.path = None if path is None else str(path)
        self.offset = offset
        self.reason = reason
        where = '' if path is None else f'{path}: '
        at = '' if offset is None else f' at byte offset {offset}'
        super().__init__(f'{where}{reason}{at}')


class BagMessage(NamedTuple):
    """One recorded message: topic, type name, raw CDR bytes and log (receive) time in ns."""

    topic: str
    type: str  # noqa: A003 - the rosbag2 field name
    data: bytes
    log_time_ns: int


class TopicInfo(NamedTuple):
    """A topic of a bag as metadata.yaml lists it."""

    name: str
    type: str  # noqa: A003 - the rosbag2 field name
    message_count: int
    offered_qos_profiles: list
    type_description_hash: str
    serialization_format: str


# ---------------------------------------------------------------------------------------------
# QoS as rosbag2 stores it
# ---------------------------------------------------------------------------------------------

def duration_dict(nanoseconds):
    """
    Return ``{'sec', 'nsec'}`` of a duration the way ``rmw_time_t`` stores it.

    Parameters
    ----------
    nanoseconds : int
        Non-negative duration; ``INFINITE_NS`` gives ``RMW_DURATION_INFINITE``.
    """
    ns = int(nanoseconds)
    if ns < 0:
        raise ValueError(f'duration: must be >= 0 ns (got {nanoseconds!r})')
    return {'sec': ns // 1_000_000_000, 'nsec': ns % 1_000_000_000}


def duration_ns(value):
    """Return nanoseconds of a ``{'sec', 'nsec'}`` mapping (saturating at ``INFINITE_NS``)."""
    if not isinstance(value, dict) or set(value) != {'sec', 'nsec'}:
        raise ValueError(f'duration: expected a mapping with sec and nsec (got {value!r})')
    return min(int(value['sec']) * 1_000_000_000 + int(value['nsec']), INFINITE_NS)


def default_qos():
    """
    Return rosbag2's default QoS (``Rosbag2QoS{}``): keep_last 10, reliable, volatile.

    Durations are ``{0, 0}`` (unspecified) and liveliness is ``system_default``, as in
    ``rmw_qos_profile_default``.
    """
    zero = {'sec': 0, 'nsec': 0}
    return {'history': 'keep_last', 'depth': 10, 'reliability': 'reliable',
            'durability': 'volatile', 'deadline': dict(zero), 'lifespan': dict(zero),
            'liveliness': 'system_default', 'liveliness_lease_duration': dict(zero),
            'avoid_ros_namespace_conventions': False}


def normalize_qos(qos):
    """
    Return a QoS mapping in the rosbag2 version-9 form (a new dict, keys in rosbag2's order).

    Parameters
    ----------
    qos : mapping
        With the keys of :func:`default_qos`. Policies may be the rmw strings or the rmw enum
        integers (metadata versions <= 8 stored integers); missing keys take the default.

    Raises
    ------
    ValueError
        On an unknown key, policy or a malformed duration, naming it.
    """
    if not isinstance(qos, dict):
        raise ValueError(f'qos: expected a mapping (got {qos!r})')
    unknown = set(qos) - set(_QOS_KEYS)
    if unknown:
        raise ValueError(f'qos: unknown keys {sorted(unknown)} (got {qos!r})')
    out = default_qos()
    for key, value in qos.items():
        if key in _POLICIES:
            names = _POLICIES[key]
            if isinstance(value, bool) or not isinstance(value, (int, str)):
                raise ValueError(f'qos.{key}: expected a policy name (got {value!r})')
            if isinstance(value, int):
                if value not in names:
                    raise ValueError(f'qos.{key}: unknown policy {value!r}')
                value = names[value]
            value = value.lower()
            if value not in names.values():
                raise ValueError(f'qos.{key}: unknown policy (got {value!r})')
            out[key] = value
        elif key in _DURATIONS:
            ns = duration_ns(value)
            # rosbag2 reads the "infinity" that Foxy-era rmw implementations reported as
            # RMW_DURATION_INFINITE (rosbag2_storage qos.cpp); so do we.
            if (value['sec'], value['nsec']) in _FOXY_INFINITIES:
                ns = INFINITE_NS
            out[key] = duration_dict(ns)
        elif key == 'depth':
            if isinstance(value, bool) or int(value) != value or value < 0:
                raise ValueError(f'qos.depth: expected an integer >= 0 (got {value!r})')
            out[key] = int(value)
        else:
            out[key] = bool(value)
    return out


def _parse_qos_field(value, version):
    """Return a list of normalised QoS dicts from metadata (sequence, or a YAML string <= v8)."""
    if value is None or value == '':
        return []
    if isinstance(value, str):
        value = yaml.safe_load(value)
    if isinstance(value, dict):
        value = [value]
    if not isinstance(value, list):
        raise ValueError(f'offered_qos_profiles: expected a sequence (got {value!r})')
    return [normalize_qos(q) for q in value]


def dump_qos_profiles(profiles):
    """Return the YAML text rosbag2 stores as the channel's ``offered_qos_profiles``."""
    if not profiles:
        return ''
    return yaml.safe_dump([normalize_qos(q) for q in profiles], sort_keys=False,
                          default_flow_style=False).strip()


# ---------------------------------------------------------------------------------------------
# Message definitions from the installed interface packages
# ---------------------------------------------------------------------------------------------

def _share_dirs():
    """Return the ``share`` directories to look in: AMENT_PREFIX_PATH, then sys.prefix."""
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    seen = []
    for prefix in prefixes:
        share = Path(prefix) / 'share'
        if share not in seen:
            seen.append(share)
    return seen


def _split_type(type_name):
    match = _PACKAGE_TYPENAME.match(type_name)
    if match is None:
        raise BagError(f'message type name {type_name!r} is not of the form pkg/msg/Type')
    return match.group(1), (match.group(2) or 'msg/').rstrip('/'), match.group(3)


def _interface_file(type_name, suffix):
    package, namespace, name = _split_type(type_name)
    for share in _share_dirs():
        candidate = share / package / namespace / f'{name}{suffix}'
        if candidate.is_file():
            return candidate
    return None


def message_definition(type_name):
    """
    Return the full ros2msg schema text of a message type, built as rosbag2 builds it.

    Parameters
    ----------
    type_name : str
        ``pkg/msg/Type`` (or ``pkg/Type``).

    Raises
    ------
    BagError
        If the ``.msg`` file of the type or of one of its dependencies is not installed.
    """
    specs = {}

    def load(name):
        if name not in specs:
            path = _interface_file(name, '.msg')
            if path is None:
                raise BagError(f'no .msg definition of {name!r} under {_share_dirs()}')
            text = path.read_text(encoding='utf-8')
            package = _split_type(name)[0]
            deps = set()
            for found in _MSG_FIELD_TYPE.findall(text):
                if found in _PRIMITIVES:
                    continue
                deps.add(found if '/' in found else f'{package}/{found}')
            specs[name] = (text, sorted(deps))
        return specs[name]

    seen = set()

    def append(name, depth):
        if depth <= 0:
            raise BagError(f'definition of {type_name!r} nests deeper than {_MAX_DEPTH}')
        text, deps = load(name)
        parts = [text]
        for dep in deps:
            if dep not in seen:
                seen.add(dep)
                parts.append('\n' + _DELIMITER + f'MSG: {dep}\n' + append(dep, depth - 1))
        return ''.join(parts)

    return append(type_name, _MAX_DEPTH)


def type_description_hash(type_name):
    """
    Return the ``RIHS01_...`` type hash of an installed message type, or ``''`` if unknown.

    Read from the ``.json`` type description that rosidl installs beside the ``.msg`` file.
    """
    path = _interface_file(type_name, '.json')
    if path is None:
        return ''
    try:
        data = json.loads(path.read_text(encoding='utf-8'))
        full = '/'.join(_split_type(type_name))
        for entry in data.get('type_hashes', []):
            if entry.get('type_name') == full:
                return str(entry['hash_string'])
    except (ValueError, KeyError, TypeError):
        return ''
    return ''


# ---------------------------------------------------------------------------------------------
# Writer
# ---------------------------------------------------------------------------------------------

class _Topic:
    __slots__ = ('name', 'type', 'qos', 'msgdef', 'hash', 'fmt', 'count')

    def __init__(self, name, type_name, qos, msgdef, type_hash, fmt):
        self.name = name
        self.type = type_name
        self.qos = qos
        self.msgdef = msgdef
        self.hash = type_hash
        self.fmt = fmt
        self.count = 0


class BagWriter:
    """
    Write a rosbag2 (Jazzy, MCAP storage) bag directory from raw CDR messages.

    Parameters
    ----------
    directory : str or Path
        The bag directory. It must not exist, or be empty; it is created. Files are named
        ``<basename>_<i>.mcap`` as rosbag2 names them.
    compression : {'zstd', 'lz4', None}
        MCAP chunk compression.
    max_bytes : int, optional
        Split: a file is closed before a message would make its message data (chunks and
        message indexes, counted uncompressed so as an upper bound) exceed ``max_bytes``; the
        file's trailing metadata record and summary come on top (rosbag2 similarly lets a file
        grow past the limit). A message larger than the limit gets a file of its own. At least
        ``MIN_SPLIT_BYTES`` (the rosbag2 MCAP storage minimum).
    max_duration_s : float, optional
        Split: a file is closed before a message whose log time is more than ``max_duration_s``
        after the file's first message, so every file spans at most ``max_duration_s``.
    chunk_size : int
        Uncompressed bytes per MCAP chunk; smaller chunks lose less on a crash.

    Notes
    -----
    Messages are written as given: no re-encoding. ``metadata.yaml`` is written by
    :meth:`close` (also on each split, so a crashed recording keeps the metadata of its closed
    files). Not thread-safe: one thread writes.
    """

    def __init__(self, directory, *, compression='zstd', max_bytes=None, max_duration_s=None,
                 chunk_size=DEFAULT_CHUNK_SIZE):
        if compression not in _COMPRESSIONS:
            raise ValueError(f"compression: expected 'zstd', 'lz4' or None (got {compression!r})")
        if max_bytes is not None and (int(max_bytes) != max_bytes or max_bytes < MIN_SPLIT_BYTES):
            raise ValueError(f'max_bytes: expected an integer >= {MIN_SPLIT_BYTES} '
                             f'(got {max_bytes!r})')
        if max_duration_s is not None and not float(max_duration_s) > 0.0:
            raise ValueError(f'max_duration_s: expected > 0 (got {max_duration_s!r})')
        if int(chunk_size) != chunk_size or chunk_size < 1:
            raise ValueError(f'chunk_size: expected an integer >= 1 (got {chunk_size!r})')
        self.path = Path(directory)
        if self.path.exists() and (not self.path.is_dir() or any(self.path.iterdir())):
            raise BagError('bag directory exists and is not empty', path=self.path)
        self.path.mkdir(parents=True, exist_ok=True)
        self.compression = None if compression in (None, 'none') else compression
        self.max_bytes = None if max_bytes is None else int(max_bytes)
        self.max_duration_ns = (None if max_duration_s is None
                                else int(round(float(max_duration_s) * 1e9)))
        self.chunk_size = int(chunk_size)
        self._topics = {}
        self._files = []      # closed files: path, starting_time, duration, message_count
        self._file_count = 0
        self._closed = False
        self._open_file()

    # -- public -----------------------------------------------------------------------------

    @property
    def files(self):
        """Paths of the MCAP files written so far (the open one included)."""
        names = [f['path'] for f in self._files]
        if self._writer is not None:
            names.append(self._open_name())
        return [self.path / n for n in names]

    @property
    def message_count(self):
        """Number of messages written."""
        return sum(t.count for t in self._topics.values())

    @property
    def topics(self):
        """Topic name -> type name of every added topic."""
        return {t.name: t.type for t in self._topics.values()}

    def add_topic(self, name, type_name, *, qos=None, msgdef=None, type_hash=None,
                  serialization_format=SERIALIZATION_FORMAT):
        """
        Declare a topic before writing its messages.

        Parameters
        ----------
        name : str
            Absolute topic name (e.g. ``/odom``).
        type_name : str
            ``pkg/msg/Type``.
        qos : mapping or list of mappings, optional
            The publishers' offered QoS (see :func:`normalize_qos`); default ``[]`` (unknown),
            as rosbag2 stores a topic with no discovered publisher.
        msgdef : str, optional
            ros2msg schema text; default built from the installed ``.msg`` files
            (:func:`message_definition`).
        type_hash : str, optional
            ``RIHS01_...``; default read from the installed type description.

        Raises
        ------
        BagError
            If the topic exists with another type, or its definition cannot be found.
        """
        self._check_open()
        if not isinstance(name, str) or not name.startswith('/'):
            raise ValueError(f'topic name: expected an absolute name (got {name!r})')
        if '/' not in str(type_name):
            raise ValueError(f'type_name: expected pkg/msg/Type (got {type_name!r})')
        if name in self._topics:
            if self._topics[name].type != type_name:
                raise BagError(f'topic {name!r} already added with type '
                               f'{self._topics[name].type!r}, not {type_name!r}', path=self.path)
            return
        if qos is None:
            qos = []
        elif isinstance(qos, dict):
            qos = [qos]
        qos = [normalize_qos(q) for q in qos]
        if msgdef is None:
            msgdef = message_definition(type_name)
        if type_hash is None:
            type_hash = type_description_hash(type_name)
        self._topics[name] = _Topic(name, type_name, qos, msgdef, type_hash, serialization_format)
        self._register(self._topics[name])

    def write(self, topic, data, log_time_ns, *, publish_time_ns=None):
        """
        Append one serialized message.

        Parameters
        ----------
        topic : str
            A topic declared with :meth:`add_topic`.
        data : bytes-like
            The CDR bytes, written unchanged.
        log_time_ns : int
            Receive time in ns since the epoch (the bag's time axis).
        publish_time_ns : int, optional
            Send time; default ``log_time_ns``.
        """
        self._check_open()
        t = self._topics.get(topic)
        if t is None:
            raise BagError(f'topic {topic!r} was not added', path=self.path)
        log_time_ns = int(log_time_ns)
        if log_time_ns < 0:
            raise ValueError(f'log_time_ns: must be >= 0 (got {log_time_ns!r})')
        data = bytes(data)
        if self._file_msgs:
            if (self.max_bytes is not None and self._stream.tell() + self._pending
                    + self._message_cost(topic, len(data)) > self.max_bytes):
                self._rotate()
            elif (self.max_duration_ns is not None
                  and log_time_ns - self._file_first > self.max_duration_ns):
                self._rotate()
        self._pending += self._message_cost(topic, len(data))
        self._chunk_started = True
        self._chunk_channels.add(topic)
        self._writer.add_message(self._channels[topic], log_time_ns, data,
                                 log_time_ns if publish_time_ns is None else int(publish_time_ns),
                                 0)
        if self._stream.tell() != self._last_tell:
            # The writer flushed a chunk: everything pending is now counted by tell().
            self._chunk_flushed()
        t.count += 1
        self._file_msgs += 1
        self._file_counts[topic] = self._file_counts.get(topic, 0) + 1
        if self._file_first is None:
            self._file_first = self._file_last = log_time_ns
        else:
            self._file_first = min(self._file_first, log_time_ns)
            self._file_last = max(self._file_last, log_time_ns)

    def flush(self):
        """Write the current chunk to disk, so that a crash loses nothing written before."""
        self._check_open()
        self._writer.flush()
        self._chunk_flushed()

    def close(self):
        """Finish the open file and write ``metadata.yaml``. Idempotent."""
        if self._closed:
            return
        self._close_file()
        self._write_metadata_yaml()
        self._closed = True

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def metadata(self):
        """Return the ``rosbag2_bagfile_information`` mapping of the files closed so far."""
        files = list(self._files)
        starts = [f['starting_time']['nanoseconds_since_epoch'] for f in files
                  if f['message_count']]
        ends = [f['starting_time']['nanoseconds_since_epoch'] + f['duration']['nanoseconds']
                for f in files if f['message_count']]
        start = min(starts) if starts else 0
        end = max(ends) if ends else 0
        counts = {}
        for f in files:
            for name, n in f['_counts'].items():
                counts[name] = counts.get(name, 0) + n
        topics = [{
            'topic_metadata': {
                'name': t.name,
                'type': t.type,
                'serialization_format': t.fmt,
                'offered_qos_profiles': [dict(q) for q in t.qos],
                'type_description_hash': t.hash,
            },
            'message_count': counts.get(t.name, 0),
        } for t in self._topics.values()]
        return {
            'version': METADATA_VERSION,
            'storage_identifier': STORAGE_IDENTIFIER,
            'duration': {'nanoseconds': end - start},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': sum(counts.values()),
            'topics_with_message_count': topics,
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [f['path'] for f in files],
            'files': [{k: v for k, v in f.items() if not k.startswith('_')} for f in files],
            'custom_data': None,
            'ros_distro': ROS_DISTRO,
        }

    # -- internals --------------------------------------------------------------------------

    def _check_open(self):
        if self._closed:
            raise BagError('bag writer is closed', path=self.path)

    def _open_name(self):
        return f'{self.path.name}_{self._file_count}.mcap'

    def _open_file(self):
        self._stream = open(self.path / self._open_name(), 'wb')
        self._writer = Writer(self._stream, chunk_size=self.chunk_size,
                              compression=_COMPRESSIONS[self.compression], enable_crcs=True)
        self._writer.start(profile='ros2', library='infopath_ros')
        self._channels = {}
        self._schemas = {}
        self._file_first = None
        self._file_last = None
        self._file_msgs = 0
        self._file_counts = {}
        self._chunk_flushed()
        # Like rosbag2's create_topic: every known topic has its channel in every file.
        for t in self._topics.values():
            self._register(t)

    def _chunk_flushed(self):
        self._last_tell = self._stream.tell()
        self._pending = 0
        self._chunk_started = False
        self._chunk_channels = set()

    def _register(self, t):
        # Schema and channel records go into the current chunk: count their exact sizes.
        cost = 0
        if t.type not in self._schemas:
            data = t.msgdef.encode('utf-8')
            self._schemas[t.type] = self._writer.register_schema(t.type, 'ros2msg', data)
            cost += 9 + 2 + 4 + len(t.type.encode()) + 4 + len('ros2msg') + 4 + len(data)
        meta = {'offered_qos_profiles': dump_qos_profiles(t.qos), 'topic_type_hash': t.hash}
        self._channels[t.name] = self._writer.register_channel(
            t.name, t.fmt, self._schemas[t.type], meta)
        cost += 9 + 2 + 2 + 4 + len(t.name.encode()) + 4 + len(t.fmt) + 4 + sum(
            8 + len(k.encode()) + len(v.encode()) for k, v in meta.items())
        if not self._chunk_started:
            cost += _CHUNK_OVERHEAD
            self._chunk_started = True
        self._pending += cost
        if self._stream.tell() != self._last_tell:
            self._chunk_flushed()

    def _message_cost(self, topic, size):
        cost = size + _MESSAGE_OVERHEAD
        if not self._chunk_started:
            cost += _CHUNK_OVERHEAD
        if topic not in self._chunk_channels:
            cost += _CHANNEL_INDEX_OVERHEAD
        return cost

    def _rotate(self):
        self._close_file()
        self._file_count += 1
        self._open_file()
        self._write_metadata_yaml()

    def _close_file(self):
        first = self._file_first or 0
        last = self._file_last or 0
        self._files.append({
            'path': self._open_name(),
            'starting_time': {'nanoseconds_since_epoch': first},
            'duration': {'nanoseconds': last - first},
            'message_count': self._file_msgs,
            '_counts': dict(self._file_counts),
        })
        # rosbag2 stores the bag's metadata so far in each file (update_metadata on split);
        # its readers take the metadata version (and so the QoS format) from this record.
        # The last chunk goes first, so the metadata record follows all message data.
        self._writer.flush()
        self._writer.add_metadata('rosbag2', {'serialized_metadata': yaml.safe_dump(
            self.metadata(), sort_keys=False, default_flow_style=False)})
        self._writer.finish()
        self._stream.close()
        self._writer = None
        self._stream = None

    def _write_metadata_yaml(self):
        text = yaml.safe_dump({'rosbag2_bagfile_information': self.metadata()},
                              sort_keys=False, default_flow_style=False)
        tmp = self.path / 'metadata.yaml.tmp'
        tmp.write_text(text, encoding='utf-8')
        tmp.replace(self.path / 'metadata.yaml')


# ---------------------------------------------------------------------------------------------
# Reader
# ---------------------------------------------------------------------------------------------

def _read_exact(stream, n, path, offset, what):
    data = stream.read(n)
    if len(data) != n:
        raise BagError(f'file ends inside {what} (needs {n} bytes, has {len(data)})',
                       path=path, offset=offset)
    return data


def _parse(cls, body, *args):
    return cls.read(ReadDataStream(io.BytesIO(body)), *args)


def _scan_file(path):
    """
    Yield the records of an MCAP file in file order, validating as it goes.

    Yields ``Schema``, ``Channel``, ``Message`` (messages of a chunk sorted by log time) and
    finally ``Footer``. Raises BagError with the byte offset of the first unreadable record.
    """
    with open(path, 'rb') as f:
        _read_exact(f, len(_MAGIC), path, 0, 'the magic')
        f.seek(0)
        if f.read(len(_MAGIC)) != _MAGIC:
            raise BagError('not an MCAP file (bad magic)', path=path, offset=0)
        while True:
            offset = f.tell()
            head = f.read(9)
            if not head:
                raise BagError('file ends without a footer (truncated)', path=path,
                               offset=offset)
            if len(head) != 9:
                raise BagError('file ends inside a record header (truncated)', path=path,
                               offset=offset)
            opcode, length = struct.unpack('<BQ', head)
            body = _read_exact(f, length, path, offset, f'a record (opcode {opcode:#x})')
            try:
                if opcode == _OPCODE_CHUNK:
                    chunk = _parse(Chunk, body)
                    if len(chunk.data) + 4 + len(chunk.compression) + 32 > length:
                        raise ValueError('chunk data overruns its record')
                    records = breakup_chunk(chunk, validate_crc=True)
                    messages = []
                    for rec in records:
                        if isinstance(rec, Message):
                            messages.append(rec)
                        elif isinstance(rec, (Schema, Channel)):
                            yield rec
                    messages.sort(key=lambda m: m.log_time)
                    yield from messages
                elif opcode == 0x03:
                    yield _parse(Schema, body)
                elif opcode == 0x04:
                    yield _parse(Channel, body)
                elif opcode == 0x05:
                    yield _parse(Message, body, length)
                elif opcode == 0x01:
                    _parse(Header, body)
                elif opcode == 0x0F:
                    _parse(DataEnd, body)
                elif opcode == _OPCODE_FOOTER:
                    footer = _parse(Footer, body)
                    yield footer
                    return
            except BagError:
                raise
            except (McapError, ValueError, struct.error, UnicodeDecodeError, zlib.error,
                    RuntimeError, MemoryError, OverflowError) as exc:
                raise BagError(f'unreadable record (opcode {opcode:#x}): {exc}', path=path,
                               offset=offset) from exc
            except Exception as exc:  # noqa: BLE001 - decompressors raise their own types
                raise BagError(f'unreadable record (opcode {opcode:#x}): '
                               f'{type(exc).__name__}: {exc}', path=path, offset=offset) from exc


def _first_bad_offset(path):
    """Return the BagError the sequential scan of ``path`` ends with, or None."""
    try:
        for _ in _scan_file(path):
            pass
    except BagError as exc:
        return exc
    return None


class BagReader:
    """
    Read a rosbag2 MCAP bag directory (or a single ``.mcap`` file).

    Parameters
    ----------
    directory : str or Path
        The bag directory. If ``metadata.yaml`` is missing (a recording that crashed before
        closing), every ``*.mcap`` file in it is read, in the order of its split index.
    on_error : {'raise', 'stop'}
        What iteration does at the first unreadable record of a file (a truncated or corrupted
        file, typically the last of a crashed recording). In both modes every message before
        that record is yielded first (in time order). ``'raise'`` then raises :class:`BagError`
        (naming the file and the byte offset). ``'stop'`` logs a warning, stops reading that
        file, goes on with the others, and appends the error to :attr:`errors`.

    Notes
    -----
    Messages come in log-time order across split files. A file with an intact summary is read
    through its chunk index (exact log-time order); a file without one (truncated) is read
    sequentially, each chunk's messages sorted by log time, and merged with the others.
    """

    def __init__(self, directory, *, on_error='raise'):
        if on_error not in ('raise', 'stop'):
            raise ValueError(f"on_error: expected 'raise' or 'stop' (got {on_error!r})")
        self.on_error = on_error
        self.path = Path(directory)
        self.errors = []
        self.metadata = None
        if self.path.is_file():
            self._files = [self.path]
        elif self.path.is_dir():
            meta_path = self.path / 'metadata.yaml'
            if meta_path.is_file():
                try:
                    doc = yaml.safe_load(meta_path.read_text(encoding='utf-8'))
                    self.metadata = doc['rosbag2_bagfile_information']
                except (yaml.YAMLError, KeyError, TypeError) as exc:
                    raise BagError(f'metadata.yaml is not rosbag2 metadata: {exc}',
                                   path=meta_path) from exc
                self._files = [self.path / p for p in self.metadata['relative_file_paths']]
                # A split file that was still open when the recorder died is not listed yet.
                listed = {p.name for p in self._files}
                self._files += [p for p in self._mcap_files() if p.name not in listed]
            else:
                self._files = self._mcap_files()
            if not self._files:
                raise BagError('no .mcap files in bag directory', path=self.path)
        else:
            raise BagError('no such bag', path=self.path)
        self._topics = None
        self._definitions = {}

    def _mcap_files(self):
        def index(p):
            tail = p.stem.rsplit('_', 1)[-1]
            return (int(tail) if tail.isdigit() else -1, p.name)
        return sorted(self.path.glob('*.mcap'), key=index)

    @property
    def files(self):
        """Paths of the bag's MCAP files, in split order."""
        return list(self._files)

    @property
    def topics(self):
        """
        Topic name -> :class:`TopicInfo` (type, message count, offered QoS profiles, hash).

        From ``metadata.yaml``; for files it does not list (or without it), from the MCAP
        channels, with counts from the file summaries (or a scan of a file that has none).
        """
        if self._topics is None:
            self._topics = self._collect_topics()
        return dict(self._topics)

    @property
    def message_count(self):
        """Total number of messages according to the metadata (or the files)."""
        return sum(t.message_count for t in self.topics.values())

    @property
    def definitions(self):
        """Type name -> ros2msg schema text, from the files' schemas."""
        if not self._definitions:
            for path in self._files:
                for schema, _channel in self._file_channels(path)[0].values():
                    if schema is not None:
                        self._definitions.setdefault(schema.name, schema.data.decode())
        return dict(self._definitions)

    def _collect_topics(self):
        topics = {}
        listed = set()
        if self.metadata is not None:
            version = int(self.metadata.get('version', 0))
            listed = set(self.metadata.get('relative_file_paths', []))
            for entry in self.metadata.get('topics_with_message_count', []) or []:
                tm = entry['topic_metadata']
                topics[tm['name']] = TopicInfo(
                    tm['name'], tm['type'], int(entry.get('message_count', 0)),
                    _parse_qos_field(tm.get('offered_qos_profiles'), version),
                    str(tm.get('type_description_hash', '') or ''),
                    tm.get('serialization_format', SERIALIZATION_FORMAT))
        for path in self._files:
            if path.name in listed:
                continue
            channels, counts = self._file_channels(path)
            for cid, (schema, channel) in channels.items():
                old = topics.get(channel.topic)
                qos = _parse_qos_field(channel.metadata.get('offered_qos_profiles'), 9)
                n = counts.get(cid, 0) + (old.message_count if old else 0)
                topics[channel.topic] = TopicInfo(
                    channel.topic, schema.name if schema else (old.type if old else ''), n,
                    old.offered_qos_profiles if old else qos,
                    channel.metadata.get('topic_type_hash', ''), channel.message_encoding)
        return topics

    def _file_channels(self, path):
        """Return ({channel id: (schema, channel)}, {channel id: count}) of one file."""
        try:
            with open(path, 'rb') as f:
                reader = SeekingReader(f, validate_crcs=True)
                summary = reader.get_summary()
                if summary is not None:
                    channels = {cid: (summary.schemas.get(ch.schema_id), ch)
                                for cid, ch in summary.channels.items()}
                    counts = (dict(summary.statistics.channel_message_counts)
                              if summary.statistics else {})
                    return channels, counts
        except Exception:  # noqa: BLE001 - any damage: fall back to a scan
            pass
        schemas, channels, counts = {}, {}, {}
        try:
            for rec in _scan_file(path):
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    channels[rec.id] = (schemas.get(rec.schema_id), rec)
                elif isinstance(rec, Message):
                    counts[rec.channel_id] = counts.get(rec.channel_id, 0) + 1
        except BagError:
            pass
        return channels, counts

    def _iter_file(self, path, index, topics):
        """Yield (log_time, index, seq, BagMessage) of one file, in log-time order."""
        seq = 0
        if not path.is_file():
            raise BagError('bag file is missing', path=path)
        summary = None
        try:
            with open(path, 'rb') as f:
                summary = SeekingReader(f, validate_crcs=True).get_summary()
        except Exception:  # noqa: BLE001 - no usable summary: read sequentially
            summary = None
        if summary is not None and summary.chunk_indexes:
            try:
                with open(path, 'rb') as f:
                    reader = SeekingReader(f, validate_crcs=True)
                    for schema, channel, msg in reader.iter_messages(topics=topics,
                                                                     log_time_order=True):
                        type_name = schema.name if schema is not None else ''
                        yield (msg.log_time, index, seq,
                               BagMessage(channel.topic, type_name, msg.data, msg.log_time))
                        seq += 1
                return
            except Exception as exc:  # noqa: BLE001 - locate the damage for the message
                err = _first_bad_offset(path)
                if err is None:
                    raise BagError(f'unreadable: {type(exc).__name__}: {exc}',
                                   path=path) from exc
                raise err from exc
        schemas, channels = {}, {}
        for rec in _scan_file(path):
            if isinstance(rec, Schema):
                schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                channels[rec.id] = rec
            elif isinstance(rec, Message):
                channel = channels.get(rec.channel_id)
                if channel is None:
                    raise BagError(f'message on unknown channel {rec.channel_id}', path=path)
                if topics is not None and channel.topic not in topics:
                    continue
                schema = schemas.get(channel.schema_id)
                yield (rec.log_time, index, seq,
                       BagMessage(channel.topic, schema.name if schema else '', rec.data,
                                  rec.log_time))
                seq += 1

    def _guarded(self, path, index, topics):
        try:
            yield from self._iter_file(path, index, topics)
        except BagError as exc:
            if self.on_error == 'raise':
                raise
            self.errors.append(exc)
            _LOG.warning('bag %s: %s (the messages before it were read)', self.path, exc)

    def messages(self, topics=None):
        """
        Iterate the bag's messages as :class:`BagMessage` in log-time order.

        Parameters
        ----------
        topics : iterable of str, optional
            Only these topics.
        """
        topics = None if topics is None else list(topics)
        streams = [self._guarded(p, i, topics) for i, p in enumerate(self._files)]
        for item in heapq.merge(*streams):
            yield item[3]

    def __iter__(self):
        return self.messages()

    def decoded(self, topics=None):
        """
        Iterate ``(topic, type, message, log_time_ns)`` with messages decoded by mcap_ros2.

        The messages are mcap_ros2 dynamic objects (attribute access like ROS messages),
        decoded from the bag's own schemas, so no ROS installation is needed.
        """
        from mcap_ros2.decoder import DecoderFactory

        factory = DecoderFactory()
        decoders = {}
        defs = self.definitions
        for m in self.messages(topics):
            dec = decoders.get(m.type)
            if dec is None:
                if m.type not in defs:
                    raise BagError(f'no schema for type {m.type!r}', path=self.path)
                schema = Schema(id=len(decoders) + 1, name=m.type, encoding='ros2msg',
                                data=defs[m.type].encode())
                dec = decoders[m.type] = factory.decoder_for('cdr', schema)
            yield m.topic, m.type, dec(m.data), m.log_time_ns

    def close(self):
        """Release resources (files are opened per iteration, so nothing is held)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
