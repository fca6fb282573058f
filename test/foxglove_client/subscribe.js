// Copyright 2026 The infopath_ros authors
//
// Licensed under the Apache License, Version 2.0 (the "License");
// you may not use this file except in compliance with the License.
// You may obtain a copy of the License at
//
//     http://www.apache.org/licenses/LICENSE-2.0
//
// Unless required by applicable law or agreed to in writing, software
// distributed under the License is distributed on an "AS IS" BASIS,
// WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
// See the License for the specific language governing permissions and
// limitations under the License.

// Subscribe through `infopath view` with Foxglove's own protocol client and print what
// arrives, decoded by Foxglove's ROS 2 CDR reader, one JSON object per line.
//
//   node subscribe.js URL TOPIC[,TOPIC...] COUNT TIMEOUT_S
//
// Prints {"advertised": topic, ...} for every channel subscribed, then
// {"topic", "timestamp", "message"} per message; exits 0 once every topic has COUNT
// messages, 3 on timeout. The server speaks only the foxglove.sdk.v1 subprotocol, so
// the WebSocket offers it (FoxgloveClient takes any socket that speaks the protocol).
'use strict';

const { FoxgloveClient } = require('@foxglove/ws-protocol');
const { parse } = require('@foxglove/rosmsg');
const { MessageReader } = require('@foxglove/rosmsg2-serialization');
const WebSocket = require('ws');

const [url, topicsArg, countArg, timeoutArg] = process.argv.slice(2);
const topics = topicsArg.split(',');
const want = Number(countArg);
const ws = new WebSocket(url, ['foxglove.sdk.v1']);
const client = new FoxgloveClient({ ws });
const subs = new Map();
const counts = new Map(topics.map((t) => [t, 0]));

function print(obj) {
  process.stdout.write(JSON.stringify(obj, (k, v) => (typeof v === 'bigint' ? String(v) : v)) + '\n');
}

client.on('advertise', (channels) => {
  for (const ch of channels) {
    if (!topics.includes(ch.topic) || [...subs.values()].some((s) => s.topic === ch.topic)) {
      continue;
    }
    const reader = new MessageReader(parse(ch.schema, { ros2: true }));
    subs.set(client.subscribe(ch.id), { topic: ch.topic, reader });
    print({ advertised: ch.topic, encoding: ch.encoding, schemaName: ch.schemaName,
            schemaEncoding: ch.schemaEncoding });
  }
});

client.on('message', ({ subscriptionId, timestamp, data }) => {
  const sub = subs.get(subscriptionId);
  if (sub === undefined) {
    return;
  }
  const bytes = new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
  print({ topic: sub.topic, timestamp, message: sub.reader.readMessage(bytes) });
  counts.set(sub.topic, counts.get(sub.topic) + 1);
  if ([...counts.values()].every((c) => c >= want)) {
    ws.close();
    process.exit(0);
  }
});

client.on('error', (err) => process.stderr.write(`client error: ${err}\n`));
setTimeout(() => {
  process.stderr.write(`timeout: ${JSON.stringify([...counts])}\n`);
  process.exit(3);
}, Number(timeoutArg) * 1000);
