// An independent client of the Foxglove WebSocket protocol, the official
// @foxglove/ws-protocol, that tests/tests/foxglove.rs and bench/foxglove.sh
// run against daq-foxglove. It advertises nothing of its own: it reads the
// server's channels, subscribes to each, decodes every message by the
// schema the server advertised (JSON, or protobuf from the advertised
// FileDescriptorSet), and prints one JSON summary on standard output.
//
//   node client.mjs --url ws://127.0.0.1:8765 --seconds 10 [--call SERVICE] [--request JSON] [--times]
//
// --seconds counts from the first rig/state message. --call then calls the
// named service (or, when the server advertises none by that name, sends
// the call anyway to service id 1, to see it refused) and keeps reading
// for one more second. --times keeps every rig/state message's log time
// (ns, as strings) in the summary. --dump FILE writes what rig/state,
// rig/health and rig/log brought, for a figure of it. --stall S stops
// reading for S s one second in. --set NAME=VALUE[,NAME=VALUE...] then
// reads the parameters and sets each in turn, keeping the values the
// server answers and the status messages it sends. --encoding E sends the
// call's request in encoding E (default json). --flood N sends N calls of
// the controller service ({"mode":"joint"}) back to back just before the
// call, on the same connection, and counts how they were answered.
// --churn N subscribes to and unsubscribes from daq-foxglove/stats N times.

import wsProtocol from "@foxglove/ws-protocol";
import protobuf from "protobufjs";
import descriptor from "protobufjs/ext/descriptor/index.js";
import WebSocket from "ws";
import fs from "node:fs";

const { FoxgloveClient } = wsProtocol;

function argument(name, fallback) {
  const i = process.argv.indexOf(`--${name}`);
  return i >= 0 && i + 1 < process.argv.length ? process.argv[i + 1] : fallback;
}

const url = argument("url", "ws://127.0.0.1:8765");
const seconds = Number(argument("seconds", "10"));
const call = argument("call", undefined);
const request = argument("request", "{}");
const keepTimes = process.argv.includes("--times");
// --dump FILE: what was received, for a figure (bench/live_view_plot.py).
const dumpFile = argument("dump", undefined);
// --stall S: stop reading the socket 1 s after the first tick, for S s
// (a client that falls behind), then read again.
const stall = Number(argument("stall", "0"));
const dump = { state: [], health: [], log: [] };
// --set joint.kp=0.05,joint.kp=5: after the call, set each in turn (each
// awaits its answer).
const sets = (argument("set", "") || "").split(",").filter((x) => x);
const encoding = argument("encoding", "json");
const flood = Number(argument("flood", "0"));
// --churn N: subscribe to and unsubscribe from daq-foxglove/stats N times
// once it is advertised.
const churn = Number(argument("churn", "0"));

const summary = {
  serverInfo: null,
  channels: [],
  services: [],
  topics: {},
  state: {
    count: 0,
    firstSeq: null,
    lastSeq: null,
    missing: 0,
    outOfOrder: 0,
    firstTimeNs: null,
    lastTimeNs: null,
    latencyUs: null,
    states: [],
    timesNs: [],
    wallFirstNs: null,
    wallLastNs: null,
  },
  log: [],
  config: null,
  lastStats: null,
  call: null,
  flood: { sent: 0, answered: 0, failed: 0, failures: {} },
  parameters: null,
  sets: [],
  statuses: [],
  errors: [],
};

const decoders = new Map(); // channel id -> (bytes) => object
const bySubscription = new Map(); // subscription id -> channel
const latencies = []; // ns, receive time minus the tick's own time
const textDecoder = new TextDecoder();

function decoderFor(channel) {
  if (channel.encoding === "json") {
    JSON.parse(channel.schema); // the schema itself must be JSON
    return (bytes) => JSON.parse(textDecoder.decode(bytes));
  }
  if (channel.encoding === "protobuf") {
    const set = descriptor.FileDescriptorSet.decode(Buffer.from(channel.schema, "base64"));
    const type = protobuf.Root.fromDescriptor(set).lookupType(channel.schemaName);
    return (bytes) => type.toObject(type.decode(bytes), { enums: String, longs: Number });
  }
  throw new Error(`${channel.topic}: unknown encoding ${channel.encoding}`);
}

let stateStarted = null;
let done = false;
// The Foxglove SDK's server speaks foxglove.sdk.v1, the protocol of
// foxglove.websocket.v1 under a new name; FoxgloveClient (since 0.7.5)
// leaves the subprotocol to the WebSocket it is given.
const socket = new WebSocket(url, ["foxglove.sdk.v1"]);
const client = new FoxgloveClient({ ws: socket });

client.on("error", (e) => summary.errors.push(String(e)));
client.on("serverInfo", (info) => {
  summary.serverInfo = info;
});
client.on("status", (s) => summary.statuses.push({ level: s.level, message: s.message }));
const answers = new Map(); // request id -> resolve
client.on("parameterValues", (v) => {
  const resolve = answers.get(v.id);
  if (resolve) {
    answers.delete(v.id);
    resolve(v.parameters);
  }
});
function parameters(id, send) {
  return new Promise((resolve) => {
    answers.set(id, resolve);
    send();
    setTimeout(() => resolve(null), 5000);
  });
}
async function setParameters() {
  summary.parameters = await parameters("get", () => client.getParameters([], "get"));
  for (const [i, set] of sets.entries()) {
    const [name, value] = set.split("=");
    const statusesBefore = summary.statuses.length;
    const answer = await parameters(`set-${i}`, () =>
      client.setParameters([{ name, value: Number(value) }], `set-${i}`),
    );
    // A refusal's status may follow the answer: give it a moment.
    await new Promise((r) => setTimeout(r, 200));
    summary.sets.push({ name, value: Number(value), answer, statuses: summary.statuses.slice(statusesBefore) });
  }
  // The daemon announces its configuration again after applied gains:
  // read on a little for it.
  if (sets.length) await new Promise((r) => setTimeout(r, 1000));
}
client.on("advertiseServices", (services) => summary.services.push(...services));
client.on("advertise", (channels) => {
  for (const channel of channels) {
    summary.channels.push(channel);
    try {
      decoders.set(channel.id, decoderFor(channel));
    } catch (e) {
      summary.errors.push(`${channel.topic}: schema: ${e}`);
      continue;
    }
    if (channel.topic === "daq-foxglove/stats") {
      for (let i = 0; i < churn; i++) client.unsubscribe(client.subscribe(channel.id));
    }
    bySubscription.set(client.subscribe(channel.id), channel);
  }
});

client.on("message", ({ subscriptionId, timestamp, data }) => {
  const now = process.hrtime.bigint(); // CLOCK_MONOTONIC on Linux, as the ticks' time
  const channel = bySubscription.get(subscriptionId);
  if (!channel) return;
  const bytes = new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
  let message;
  try {
    message = decoders.get(channel.id)(bytes);
  } catch (e) {
    summary.errors.push(`${channel.topic}: message: ${e}`);
    return;
  }
  summary.topics[channel.topic] = (summary.topics[channel.topic] ?? 0) + 1;
  if (channel.topic === "rig/state") {
    const s = summary.state;
    if (s.lastSeq !== null) {
      if (message.seq <= s.lastSeq) s.outOfOrder += 1;
      else s.missing += message.seq - s.lastSeq - 1;
    } else {
      s.firstSeq = message.seq;
      s.firstTimeNs = timestamp.toString();
      stateStarted = Date.now();
      if (stall > 0) {
        setTimeout(() => socket.pause(), 1000);
        setTimeout(() => socket.resume(), 1000 + stall * 1000);
      }
    }
    s.lastSeq = message.seq;
    s.wallFirstNs ??= now.toString();
    s.wallLastNs = now.toString();
    s.lastTimeNs = timestamp.toString();
    s.count += 1;
    if (s.states.length === 0 || s.states[s.states.length - 1] !== message.state) {
      s.states.push(message.state);
    }
    latencies.push(Number(now - timestamp));
    if (keepTimes) s.timesNs.push(timestamp.toString());
    if (dumpFile) {
      const { seq, state, q, v_cmd, v_applied, pxc, pxm, pym, wake_latency_ns } = message;
      dump.state.push({ t: timestamp.toString(), seq, state, q, v_cmd, v_applied, pxc, pxm, pym, wake_latency_ns });
    }
  } else if (channel.topic === "rig/log") {
    summary.log.push({ level: message.level, message: message.message, name: message.name });
    if (dumpFile) dump.log.push({ t: timestamp.toString(), level: message.level, message: message.message });
  } else if (channel.topic === "rig/health") {
    if (dumpFile) dump.health.push({ t: timestamp.toString(), wake_us: message.wake_us });
  } else if (channel.topic === "rig/config") {
    summary.config = message;
  } else if (channel.topic === "daq-foxglove/stats") {
    summary.lastStats = message;
  }
});

// The flood's calls have ids from 1000; the call's is 1.
client.on("serviceCallResponse", (r) => {
  if (r.callId >= 1000) {
    summary.flood.answered += 1;
    return;
  }
  summary.call = { ok: true, serviceId: r.serviceId, response: JSON.parse(textDecoder.decode(r.data)) };
});
client.on("serviceCallFailure", (f) => {
  if (f.callId >= 1000) {
    summary.flood.failed += 1;
    summary.flood.failures[f.message] = (summary.flood.failures[f.message] ?? 0) + 1;
    return;
  }
  summary.call = { ok: false, serviceId: f.serviceId, message: f.message };
});

function percentile(sorted, p) {
  return sorted.length ? sorted[Math.min(sorted.length - 1, Math.floor(p * sorted.length))] : null;
}

function finish() {
  if (done) return;
  done = true;
  const sorted = latencies.slice().sort((a, b) => a - b);
  summary.state.latencyUs = {
    p50: percentile(sorted, 0.5) / 1e3,
    p99: percentile(sorted, 0.99) / 1e3,
    max: sorted.length ? sorted[sorted.length - 1] / 1e3 : null,
  };
  for (const c of summary.channels) {
    // The summary names the schema, not its whole text, but keeps the JSON
    // ones for the test to compare with the recorder's.
    if (c.encoding !== "json") c.schema = `(${c.schema.length} base64 characters)`;
  }
  if (dumpFile) fs.writeFileSync(dumpFile, JSON.stringify(dump));
  client.close();
  // Exit once the summary is written: a pipe takes it in pieces.
  process.stdout.write(JSON.stringify(summary) + "\n", () => process.exit(0));
}

function callService() {
  const service = summary.services.find((s) => s.name === call);
  const controller = summary.services.find((s) => s.name === "controller");
  for (let i = 0; i < flood; i++) {
    client.sendServiceCallRequest({
      serviceId: controller ? controller.id : 1,
      callId: 1000 + i,
      encoding: "json",
      data: new TextEncoder().encode('{"mode":"joint"}'),
    });
    summary.flood.sent += 1;
  }
  client.sendServiceCallRequest({
    serviceId: service ? service.id : 1,
    callId: 1,
    encoding,
    data: new TextEncoder().encode(request),
  });
  setTimeout(() => (sets.length ? setParameters().then(finish) : finish()), 1500);
}

const tick = setInterval(() => {
  if (stateStarted !== null && Date.now() - stateStarted >= seconds * 1000) {
    clearInterval(tick);
    if (call) callService();
    else finish();
  }
}, 20);
// Never more than a minute, whatever the server does.
setTimeout(() => {
  summary.errors.push("gave up after 60 s");
  finish();
}, 60000);
