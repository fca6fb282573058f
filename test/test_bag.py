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
Round trips of infopath_ros.bag.mcap_io, cross-checked with an independent reader (rosbags).

rosbags parses the bag's own schema texts, recomputes every type's RIHS01 hash from them and
compares it with the stored ``type_description_hash``, and decodes the CDR itself, so the
writer's schemas, metadata and bytes are checked by code that did not write them.
"""

import io
import json
from pathlib import Path
import subprocess
import sys

from geometry_msgs.msg import PoseStamped
from infopath_ros.bag import mcap_io as bag
from infopath_ros.core.errors import InfopathError
from mcap.reader import make_reader
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.serialization import serialize_message
# The independent reader (test extra 'rosbags>=0.10'): imported, not skipped, so that a
# missing install fails loudly instead of silently dropping the cross-check.
import rosbags.highlevel as rosbags_highlevel
import rosbags.typesys as rosbags_typesys
from std_msgs.msg import Int32, String
import yaml

T0 = 1_700_000_000_000_000_000


def _random_messages(rng, n):
    """Return [(topic, type, msg, log_time_ns)] of three types, times increasing."""
    out = []
    t = T0
    for i in range(n):
        t += int(rng.integers(1, 20_000_000))
        kind = i % 3
        if kind == 0:
            msg = String(data=''.join(rng.choice(list('abcxyz '), size=int(rng.integers(0, 40)))))
            out.append(('/chatter', 'std_msgs/msg/String', msg, t))
        elif kind == 1:
            msg = PoseStamped()
            msg.header.frame_id = 'map'
            msg.header.stamp.sec = int(t // 10**9)
            msg.header.stamp.nanosec = int(t % 10**9)
            msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = rng.normal(size=3)
            q = rng.normal(size=4)
            q /= np.linalg.norm(q)
            (msg.pose.orientation.x, msg.pose.orientation.y, msg.pose.orientation.z,
             msg.pose.orientation.w) = q
            out.append(('/pose', 'geometry_msgs/msg/PoseStamped', msg, t))
        else:
            msg = Odometry()
            msg.header.frame_id = 'odom'
            msg.child_frame_id = f'base_{i}'
            msg.pose.pose.position.x = float(rng.normal())
            msg.twist.twist.linear.y = float(rng.normal())
            msg.pose.covariance = rng.normal(size=36).tolist()
            out.append(('/odom', 'nav_msgs/msg/Odometry', msg, t))
    return out


def _write(directory, msgs, **kwargs):
    """Write ``msgs``; return the writer and the CDR bytes written.

    The bytes are kept because Fast-CDR leaves alignment padding uninitialised, so serialising
    the same message twice can give different (equally valid) bytes.
    """
    datas = [serialize_message(m[2]) for m in msgs]
    with bag.BagWriter(directory, **kwargs) as w:
        for topic, typ in sorted({(m[0], m[1]) for m in msgs}):
            w.add_topic(topic, typ, qos=bag.default_qos())
        for (topic, _typ, _msg, t), data in zip(msgs, datas):
            w.write(topic, data, t)
    return w, datas


def _fields(msg, typ):
    """Compare-ready values from either a rclpy message or a rosbags / mcap_ros2 object."""
    if typ == 'std_msgs/msg/String':
        return (msg.data,)
    if typ == 'geometry_msgs/msg/PoseStamped':
        p, o = msg.pose.position, msg.pose.orientation
        return (msg.header.frame_id, msg.header.stamp.sec, msg.header.stamp.nanosec,
                p.x, p.y, p.z, o.x, o.y, o.z, o.w)
    return (msg.header.frame_id, msg.child_frame_id, msg.pose.pose.position.x,
            msg.twist.twist.linear.y, tuple(float(c) for c in msg.pose.covariance))


def _rosbags_read(directory):
    with rosbags_highlevel.AnyReader([Path(directory)]) as reader:
        return [(c.topic, c.msgtype, reader.deserialize(raw, c.msgtype), t)
                for c, t, raw in reader.messages()]


@pytest.mark.parametrize('compression', ['zstd', 'lz4', None])
def test_round_trip_matches_original_and_independent_reader(tmp_path, compression):
    rng = np.random.default_rng(1)
    msgs = _random_messages(rng, 150)
    d = tmp_path / 'rt'
    _w, datas = _write(d, msgs, compression=compression, chunk_size=2048)
    reader = bag.BagReader(d)
    got = list(reader)
    # Our reader: the exact bytes, topics, types and times, in order.
    assert [(m.topic, m.type, m.data, m.log_time_ns) for m in got] == [
        (t, ty, data, ts) for (t, ty, _m, ts), data in zip(msgs, datas)]
    # rosbags: decodes from the bag's schemas and checks their RIHS01 hashes.
    indep = _rosbags_read(d)
    assert len(indep) == len(msgs)
    for (t, ty, m, ts), (it, ity, im, its) in zip(msgs, indep):
        assert (it, ity, its) == (t, ty, ts)
        assert _fields(im, ty) == _fields(m, ty)
    # mcap_ros2 dynamic decoding from the same schemas.
    for (t, ty, m, ts), (dt, dty, dm, dts) in zip(msgs, reader.decoded()):
        assert (dt, dty, dts) == (t, ty, ts)
        assert _fields(dm, ty) == _fields(m, ty)
    # Chunks use the requested compression.
    with open(d / 'rt_0.mcap', 'rb') as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    assert len(chunks) > 1
    assert {c.compression for c in chunks} == {compression or ''}
    # Counts: metadata.yaml == what was written == what the files hold.
    meta = yaml.safe_load((d / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['message_count'] == len(msgs)
    for entry in meta['topics_with_message_count']:
        name = entry['topic_metadata']['name']
        assert entry['message_count'] == sum(1 for m in msgs if m[0] == name)
        assert reader.topics[name].message_count == entry['message_count']


def test_compression_shrinks_compressible_data(tmp_path):
    msgs = [('/chatter', 'std_msgs/msg/String', String(data='a' * 500), T0 + i) for i in
            range(200)]
    sizes = {}
    for c in ('zstd', 'lz4', None):
        d = tmp_path / f'c_{c}'
        _w, datas = _write(d, msgs, compression=c)
        sizes[c] = (d / f'c_{c}_0.mcap').stat().st_size
        assert [m.data for m in bag.BagReader(d)] == datas
    assert sizes['zstd'] < sizes[None] / 5
    assert sizes['lz4'] < sizes[None] / 5


def test_out_of_order_log_times_are_read_in_time_order(tmp_path):
    rng = np.random.default_rng(7)
    times = T0 + rng.integers(0, 10**9, size=300)
    d = tmp_path / 'ooo'
    with bag.BagWriter(d, chunk_size=512, max_bytes=4096) as w:
        w.add_topic('/n', 'std_msgs/msg/Int32')
        for i, t in enumerate(times):
            w.write('/n', serialize_message(Int32(data=i)), int(t))
    got = [(m.log_time_ns, m.data) for m in bag.BagReader(d)]
    order = np.argsort(times, kind='stable')
    # Split files overlap in time here; the merge must still give a global time order.
    assert [g[0] for g in got] == sorted(int(t) for t in times)
    assert sorted(got) == sorted((int(times[i]), serialize_message(Int32(data=int(i))))
                                 for i in order)


def _chunk_data_end(path):
    with open(path, 'rb') as f:
        summary = make_reader(f).get_summary()
    return max(c.chunk_start_offset + c.chunk_length + c.message_index_length
               for c in summary.chunk_indexes), summary


def test_split_by_size(tmp_path):
    rng = np.random.default_rng(2)
    msgs = _random_messages(rng, 400)
    d = tmp_path / 'size'
    max_bytes = 16 * 1024
    w, _datas = _write(d, msgs, compression=None, max_bytes=max_bytes, chunk_size=1024)
    files = w.files
    payload = sum(len(serialize_message(m[2])) for m in msgs)
    # Uncompressed, the files cannot hold the payload in fewer than payload / max_bytes files.
    assert len(files) >= int(np.ceil(payload / max_bytes))
    meta = yaml.safe_load((d / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['relative_file_paths'] == [f.name for f in files]
    assert [f['path'] for f in meta['files']] == [f.name for f in files]
    total = 0
    for f, entry in zip(files, meta['files']):
        end, summary = _chunk_data_end(f)
        assert end <= max_bytes
        assert summary.statistics.message_count == entry['message_count'] > 0
        with open(f, 'rb') as fh:
            times = [m.log_time for _, _, m in make_reader(fh).iter_messages()]
        assert entry['starting_time']['nanoseconds_since_epoch'] == min(times)
        assert entry['duration']['nanoseconds'] == max(times) - min(times)
        total += entry['message_count']
    assert total == len(msgs) == meta['message_count']
    assert [m.log_time_ns for m in bag.BagReader(d)] == [m[3] for m in msgs]
    assert [x[3] for x in _rosbags_read(d)] == [m[3] for m in msgs]


def test_split_by_duration(tmp_path):
    rng = np.random.default_rng(3)
    msgs = _random_messages(rng, 300)
    d = tmp_path / 'dur'
    max_s = 0.25
    w, _datas = _write(d, msgs, max_duration_s=max_s)
    per_file = []
    for f in w.files:
        with open(f, 'rb') as fh:
            per_file.append([m.log_time for _, _, m in make_reader(fh).iter_messages()])
    assert len(per_file) > 5
    for k, times in enumerate(per_file):
        assert max(times) - min(times) <= max_s * 1e9
        if k + 1 < len(per_file):
            # Not split early: the next file's first message would have broken the limit.
            assert per_file[k + 1][0] - times[0] > max_s * 1e9
    assert sum(len(t) for t in per_file) == len(msgs)
    assert [x[3] for x in _rosbags_read(d)] == [m[3] for m in msgs]


def test_metadata_yaml_has_what_rosbag2_jazzy_reads(tmp_path):
    rng = np.random.default_rng(4)
    msgs = _random_messages(rng, 60)
    d = tmp_path / 'meta'
    with bag.BagWriter(d, max_bytes=8 * 1024) as w:
        infinite = bag.duration_dict(bag.INFINITE_NS)
        w.add_topic('/chatter', 'std_msgs/msg/String', qos={
            'history': 'unknown', 'depth': 0, 'reliability': 'reliable',
            'durability': 'transient_local', 'deadline': infinite, 'lifespan': infinite,
            'liveliness': 'automatic', 'liveliness_lease_duration': infinite})
        w.add_topic('/pose', 'geometry_msgs/msg/PoseStamped', qos=bag.default_qos())
        w.add_topic('/odom', 'nav_msgs/msg/Odometry')
        for topic, _typ, msg, t in msgs:
            w.write(topic, serialize_message(msg), t)
    doc = yaml.safe_load((d / 'metadata.yaml').read_text())
    assert list(doc) == ['rosbag2_bagfile_information']
    info = doc['rosbag2_bagfile_information']
    # The keys rosbag2_storage's YAML decoder requires for version 9 (yaml.hpp).
    for key in ('version', 'storage_identifier', 'duration', 'starting_time', 'message_count',
                'topics_with_message_count', 'relative_file_paths', 'compression_format',
                'compression_mode', 'files', 'custom_data', 'ros_distro'):
        assert key in info, key
    assert info['version'] == 9
    assert info['storage_identifier'] == 'mcap'
    assert info['ros_distro'] == 'jazzy'
    assert (info['compression_format'], info['compression_mode']) == ('', '')
    assert info['starting_time']['nanoseconds_since_epoch'] == msgs[0][3]
    assert info['duration']['nanoseconds'] == msgs[-1][3] - msgs[0][3]
    for f in info['files']:
        assert set(f) == {'path', 'starting_time', 'duration', 'message_count'}
        assert (d / f['path']).is_file()
    installed_hash = {}
    for entry in info['topics_with_message_count']:
        tm = entry['topic_metadata']
        assert set(tm) == {'name', 'type', 'serialization_format', 'offered_qos_profiles',
                           'type_description_hash'}
        assert tm['serialization_format'] == 'cdr'
        assert isinstance(tm['offered_qos_profiles'], list)
        for q in tm['offered_qos_profiles']:
            assert list(q) == ['history', 'depth', 'reliability', 'durability', 'deadline',
                               'lifespan', 'liveliness', 'liveliness_lease_duration',
                               'avoid_ros_namespace_conventions']
        pkg, _, name = tm['type'].split('/')
        js = json.loads((Path(sys.prefix) / 'share' / pkg / 'msg' / f'{name}.json').read_text())
        installed_hash[tm['type']] = js['type_hashes'][0]['hash_string']
        assert tm['type_description_hash'] == installed_hash[tm['type']]
    chatter = [e for e in info['topics_with_message_count']
               if e['topic_metadata']['name'] == '/chatter'][0]
    q = chatter['topic_metadata']['offered_qos_profiles'][0]
    assert q['deadline'] == {'sec': 9223372036, 'nsec': 854775807}
    assert (q['history'], q['durability']) == ('unknown', 'transient_local')
    # Every file: a 'rosbag2' metadata record (version 9) and channel metadata with the QoS.
    for f in info['files']:
        with open(d / f['path'], 'rb') as fh:
            reader = make_reader(fh)
            header = reader.get_header()
            assert header.profile == 'ros2'
            records = [m for m in reader.iter_metadata() if m.name == 'rosbag2']
            assert len(records) == 1
            inner = yaml.safe_load(records[0].metadata['serialized_metadata'])
            assert inner['version'] == 9
            summary = reader.get_summary()
            for ch in summary.channels.values():
                assert ch.message_encoding == 'cdr'
                schema = summary.schemas[ch.schema_id]
                assert schema.encoding == 'ros2msg'
                meta_q = yaml.safe_load(ch.metadata['offered_qos_profiles'] or '[]')
                want = [e['topic_metadata'] for e in info['topics_with_message_count']
                        if e['topic_metadata']['name'] == ch.topic][0]
                assert meta_q == want['offered_qos_profiles']
                assert ch.metadata['topic_type_hash'] == installed_hash[schema.name]
    # The QoS comes back from our reader too.
    assert bag.BagReader(d).topics['/chatter'].offered_qos_profiles == [q]
    # rosbags' own rosbag2 reader accepts the metadata (it validates version and QoS).
    from rosbags.rosbag2 import Reader
    with Reader(d) as r:
        assert r.message_count == len(msgs)
        qos = {c.topic: c.ext.offered_qos_profiles for c in r.connections}
        assert qos['/chatter'][0].durability.name == 'TRANSIENT_LOCAL'
        assert qos['/chatter'][0].deadline.sec == 9223372036


@pytest.mark.parametrize('type_name', ['std_msgs/msg/String', 'geometry_msgs/msg/PoseStamped',
                                       'nav_msgs/msg/Odometry', 'rosgraph_msgs/msg/Clock',
                                       'geometry_msgs/msg/PoseWithCovarianceStamped'])
def test_message_definition_hashes_to_the_installed_type_hash(type_name):
    text = bag.message_definition(type_name)
    pkg, _, name = type_name.split('/')
    share = Path(sys.prefix) / 'share' / pkg / 'msg'
    assert text.startswith((share / f'{name}.msg').read_text())
    deps = [line[5:] for line in text.splitlines() if line.startswith('MSG: ')]
    assert len(deps) == len(set(deps))
    # Independent: rosbags parses the text and computes the RIHS01 hash of the parsed types.
    store = rosbags_typesys.get_typestore(rosbags_typesys.Stores.EMPTY)
    store.register(rosbags_typesys.get_types_from_msg(text, type_name))
    want = json.loads((share / f'{name}.json').read_text())['type_hashes'][0]['hash_string']
    assert store.hash_rihs01(type_name) == want == bag.type_description_hash(type_name)


def test_message_definition_of_unknown_type_is_a_bag_error():
    with pytest.raises(bag.BagError, match='no_such_msgs/msg/Thing'):
        bag.message_definition('no_such_msgs/msg/Thing')
    with pytest.raises(bag.BagError, match='not of the form'):
        bag.message_definition('bad type')


def _chunked_bag(tmp_path, n=120, files=1, compression='zstd'):
    msgs = [('/n', 'std_msgs/msg/Int32', Int32(data=i), T0 + i * 1_000_000) for i in range(n)]
    d = tmp_path / 'crash'
    w = bag.BagWriter(d, chunk_size=256, compression=compression,
                      max_duration_s=(n * 1e-3 / files) if files > 1 else None)
    w.add_topic('/n', 'std_msgs/msg/Int32')
    for topic, _typ, msg, t in msgs:
        w.write(topic, serialize_message(msg), t)
    w.close()
    # Int32 has no padding, so its CDR bytes are deterministic.
    return d, w.files, msgs


def _complete_chunk_messages(path, cut):
    """Count the messages in the chunks that end before byte ``cut`` (from the intact index)."""
    with open(path, 'rb') as f:
        reader = make_reader(f)
        complete = [ci for ci in reader.get_summary().chunk_indexes
                    if ci.chunk_start_offset + ci.chunk_length <= cut]
        if not complete:
            return 0
        # Chunks of this single-topic bag hold consecutive, increasing times.
        last = max(ci.message_end_time for ci in complete)
        return sum(1 for _, _, m in reader.iter_messages() if m.log_time <= last)


@pytest.mark.parametrize('fraction', [0.35, 0.6, 0.999, 1.2])
@pytest.mark.parametrize('compression', ['zstd', None])
def test_truncated_last_file_gives_clear_error_and_readable_prefix(tmp_path, fraction,
                                                                   compression):
    d, files, msgs = _chunked_bag(tmp_path, compression=compression)
    path = files[-1]
    data = path.read_bytes()
    with open(path, 'rb') as f:
        data_end = make_reader(f).get_summary().chunk_indexes[-1]
        data_end = data_end.chunk_start_offset + data_end.chunk_length
    # Fractions of the message data; 1.2 cuts into the metadata record / summary.
    cut = min(int(data_end * fraction), len(data) - 10)
    want = _complete_chunk_messages(path, cut)
    assert 0 < want <= len(msgs)
    assert (want < len(msgs)) == (fraction < 1)
    path.write_bytes(data[:cut])
    expected = [serialize_message(m[2]) for m in msgs[:want]]

    got = []
    with pytest.raises(bag.BagError) as info:
        for m in bag.BagReader(d):
            got.append(m.data)
    assert got == expected
    err = info.value
    assert isinstance(err, InfopathError)
    assert err.path == str(path) and path.name in str(err)
    assert 'byte offset' in str(err) and err.offset is not None
    assert 0 < err.offset <= cut
    assert 'truncated' in str(err) or 'ends inside' in str(err)

    reader = bag.BagReader(d, on_error='stop')
    assert [m.data for m in reader] == expected
    assert len(reader.errors) == 1 and reader.errors[0].offset == err.offset


def test_corrupted_chunk_in_split_bag(tmp_path):
    d, files, msgs = _chunked_bag(tmp_path, n=120, files=3, compression=None)
    assert len(files) == 3
    first = files[0]
    with open(first, 'rb') as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    bad = chunks[len(chunks) // 2]
    data = bytearray(first.read_bytes())
    # Flip payload bytes in the middle of the chunk: the chunk CRC no longer matches.
    mid = bad.chunk_start_offset + bad.chunk_length - 20
    data[mid:mid + 4] = bytes(b ^ 0xFF for b in data[mid:mid + 4])
    first.write_bytes(bytes(data))
    with open(files[1], 'rb') as f1, open(files[2], 'rb') as f2:
        later = (sum(1 for _ in make_reader(f1).iter_messages())
                 + sum(1 for _ in make_reader(f2).iter_messages()))
    before = sum(1 for m in msgs if m[3] < bad.message_start_time)

    got = []
    with pytest.raises(bag.BagError) as info:
        for m in bag.BagReader(d):
            got.append(m.log_time_ns)
    assert got == [m[3] for m in msgs[:before]]
    assert info.value.offset == bad.chunk_start_offset
    assert first.name in str(info.value) and 'CRC' in str(info.value).upper()

    reader = bag.BagReader(d, on_error='stop')
    stopped = [m.log_time_ns for m in reader]
    assert stopped == [m[3] for m in msgs[:before]] + [m[3] for m in msgs[-later:]]
    assert len(reader.errors) == 1


def test_bag_without_metadata_yaml_reads_from_files(tmp_path):
    d, files, msgs = _chunked_bag(tmp_path, n=90, files=3)
    (d / 'metadata.yaml').unlink()
    reader = bag.BagReader(d)
    assert reader.metadata is None
    assert reader.files == files
    assert reader.topics['/n'].message_count == len(msgs)
    assert reader.topics['/n'].type == 'std_msgs/msg/Int32'
    assert [m.data for m in reader] == [serialize_message(m[2]) for m in msgs]


def test_crash_before_close_keeps_flushed_messages(tmp_path):
    # A writer killed mid-recording: the open file has no summary and no metadata.yaml entry.
    script = (
        'import os, sys\n'
        'from rclpy.serialization import serialize_message\n'
        'from std_msgs.msg import Int32\n'
        'from infopath_ros.bag import mcap_io as bag\n'
        'w = bag.BagWriter(sys.argv[1], chunk_size=128, max_duration_s=0.02)\n'
        "w.add_topic('/n', 'std_msgs/msg/Int32')\n"
        'for i in range(50):\n'
        f"    w.write('/n', serialize_message(Int32(data=i)), {T0} + i * 1_000_000)\n"
        'w.flush()\n'
        'os._exit(0)\n')
    d = tmp_path / 'killed'
    subprocess.run([sys.executable, '-c', script, str(d)], check=True,
                   cwd=Path(__file__).resolve().parents[1], timeout=60)
    reader = bag.BagReader(d, on_error='stop')
    got = [Int32Value(m.data) for m in reader]
    assert got == list(range(50))
    assert len(reader.errors) == 1 and 'footer' in str(reader.errors[0])
    with pytest.raises(bag.BagError, match='footer'):
        list(bag.BagReader(d))


def Int32Value(data):  # noqa: N802 - reads like a constructor
    """Decode std_msgs/Int32 CDR: 4-byte encapsulation header, then a little-endian int32."""
    assert data[:2] == b'\x00\x01'
    return int.from_bytes(data[4:8], 'little', signed=True)


def test_writer_rejects_bad_use(tmp_path):
    (tmp_path / 'full').mkdir()
    (tmp_path / 'full' / 'x').write_text('')
    with pytest.raises(bag.BagError, match='not empty'):
        bag.BagWriter(tmp_path / 'full')
    with pytest.raises(ValueError, match='compression'):
        bag.BagWriter(tmp_path / 'a', compression='gzip')
    with pytest.raises(ValueError, match='max_bytes'):
        bag.BagWriter(tmp_path / 'b', max_bytes=10)
    with pytest.raises(ValueError, match='max_duration_s'):
        bag.BagWriter(tmp_path / 'c', max_duration_s=0)
    w = bag.BagWriter(tmp_path / 'd')
    with pytest.raises(bag.BagError, match='not added'):
        w.write('/x', b'', 0)
    w.add_topic('/x', 'std_msgs/msg/Int32')
    with pytest.raises(bag.BagError, match='already added'):
        w.add_topic('/x', 'std_msgs/msg/String')
    with pytest.raises(ValueError, match='absolute'):
        w.add_topic('x', 'std_msgs/msg/Int32')
    w.close()
    w.close()
    with pytest.raises(bag.BagError, match='closed'):
        w.write('/x', b'', 0)
    # An empty bag is still a valid bag.
    reader = bag.BagReader(tmp_path / 'd')
    assert list(reader) == [] and reader.topics['/x'].message_count == 0
    with pytest.raises(bag.BagError, match='no such bag'):
        bag.BagReader(tmp_path / 'missing')


def test_qos_normalisation():
    q = bag.normalize_qos({'history': 1, 'depth': 5, 'reliability': 2, 'durability': 1,
                           'liveliness': 1,
                           'deadline': {'sec': 0x7FFFFFFF, 'nsec': 0xFFFFFFFF}})
    assert (q['history'], q['reliability'], q['durability'], q['liveliness']) == (
        'keep_last', 'best_effort', 'transient_local', 'automatic')
    assert bag.duration_ns(q['deadline']) == bag.INFINITE_NS
    assert bag.duration_dict(1_500_000_000) == {'sec': 1, 'nsec': 500_000_000}
    with pytest.raises(ValueError, match='reliability'):
        bag.normalize_qos({'reliability': 'sometimes'})
    with pytest.raises(ValueError, match='unknown keys'):
        bag.normalize_qos({'colour': 'red'})
    # Version-8 metadata stored QoS as a YAML string with integer policies.
    v8 = yaml.safe_dump([{'history': 1, 'depth': 1, 'reliability': 1, 'durability': 2,
                          'deadline': {'sec': 0, 'nsec': 0}, 'lifespan': {'sec': 0, 'nsec': 0},
                          'liveliness': 1, 'liveliness_lease_duration': {'sec': 0, 'nsec': 0},
                          'avoid_ros_namespace_conventions': False}])
    parsed = bag._parse_qos_field(v8, 8)
    assert parsed[0]['durability'] == 'volatile'
    assert yaml.safe_load(bag.dump_qos_profiles(parsed)) == parsed


def test_bag_module_does_not_import_rclpy():
    code = 'import sys, infopath_ros.bag.mcap_io; print("rclpy" in sys.modules)'
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         cwd=Path(__file__).resolve().parents[1], check=True, timeout=60)
    assert out.stdout.strip() == 'False'


def test_reader_accepts_a_single_file(tmp_path):
    d, files, msgs = _chunked_bag(tmp_path, n=30)
    reader = bag.BagReader(files[0])
    assert len(list(reader)) == 30
    buf = io.BytesIO(files[0].read_bytes())
    assert sum(1 for _ in make_reader(buf).iter_messages()) == 30
