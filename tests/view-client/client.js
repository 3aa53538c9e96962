// The Foxglove WebSocket protocol's reference client against `tactus view`: connects,
// takes the server's advertisements, subscribes to the channels named on the command
// line, decodes every message it receives (JSON channels with JSON.parse, protobuf ones
// with protobufjs from the FileDescriptorSet the server advertised) and prints one JSON
// summary: per topic the schema, the count, the receive span and the last message decoded.
//
// usage: node client.js ws://127.0.0.1:PORT SECONDS TOPIC...
"use strict";
const { FoxgloveClient } = require("@foxglove/ws-protocol");
const WebSocket = require("ws");
const protobuf = require("protobufjs");
const descriptor = require("protobufjs/ext/descriptor");

const [url, seconds, ...wanted] = process.argv.slice(2);
// The Foxglove SDK's server names the protocol `foxglove.sdk.v1` (the same messages as
// `foxglove.websocket.v1`, renamed); the client library leaves the name to the socket
// (it stopped checking it in 0.7.5), so the socket offers both.
const ws = new WebSocket(url, ["foxglove.sdk.v1", FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
const client = new FoxgloveClient({ ws });
const channels = new Map(); // subscription id -> { channel, decode }
const topics = {};
let serverInfo = null;

function decoderFor(channel) {
  if (channel.encoding === "json") {
    const text = new TextDecoder();
    return (data) => JSON.parse(text.decode(data));
  }
  if (channel.encoding === "protobuf") {
    const bytes = Buffer.from(channel.schema, "base64");
    const root = protobuf.Root.fromDescriptor(descriptor.FileDescriptorSet.decode(bytes));
    const type = root.lookupType(channel.schemaName);
    return (data) => type.toObject(type.decode(data), { longs: Number, defaults: true });
  }
  throw new Error(`${channel.topic}: encoding ${channel.encoding} not expected`);
}

client.on("serverInfo", (info) => { serverInfo = info; });
client.on("error", (e) => { console.error(`error: ${e}`); process.exit(2); });
client.on("advertise", (advertised) => {
  for (const channel of advertised) {
    topics[channel.topic] = topics[channel.topic] || {
      schemaName: channel.schemaName, encoding: channel.encoding, schemaEncoding: channel.schemaEncoding,
      count: 0, first_ms: null, last_ms: null, last: null,
    };
    if (wanted.includes(channel.topic)) {
      const id = client.subscribe(channel.id);
      channels.set(id, { channel, decode: decoderFor(channel) });
    }
  }
});
client.on("message", ({ subscriptionId, data }) => {
  const entry = channels.get(subscriptionId);
  if (!entry) return;
  const bytes = new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
  const t = topics[entry.channel.topic];
  t.last = entry.decode(bytes); // throws, ending the run, on anything that does not decode
  const now = Date.now();
  t.count += 1;
  t.first_ms = t.first_ms ?? now;
  t.last_ms = now;
});
setTimeout(() => {
  console.log(JSON.stringify({ server: serverInfo && serverInfo.name, topics }));
  client.close();
  process.exit(0);
}, Number(seconds) * 1000);
