// An independent Foxglove WebSocket client for the tests: Foxglove's reference protocol
// client (@foxglove/ws-protocol) and its ROS 2 CDR codec (@foxglove/rosmsg2-serialization),
// so a misunderstanding of the protocol or of CDR in our server cannot pass on both ends.
//
// usage: node client.js ws://127.0.0.1:PORT
// stdout: one JSON object per line (serverInfo, channels, services, message, response, error)
// stdin:  one JSON command per line:
//   {"op": "subscribe", "topic": "/joint_states"}       (decoded: cdr / ros2msg channels)
//   {"op": "subscribe", "topic": "/tf", "definitions": "msgs-common"}   (decoded with
//    Foxglove's own definitions of the type, @foxglove/rosmsg-msgs-common, not the channel's)
//   {"op": "subscribe", "topic": "/flipper/membrane", "raw": true}   (sizes only)
//   {"op": "publish", "topic": "/cmd_vel", "schemaName": "geometry_msgs/msg/Twist",
//    "definition": "<ros2msg text>", "value": {...}}
//   {"op": "call", "service": "/estop", "request": {}}
//   {"op": "getParameters", "names": ["/servo_driver.command_timeout_s"], "id": "1"}
//   {"op": "setParameters", "parameters": {"/gait_phase.default_preset": "x"}, "id": "2"}
//   {"op": "publishRaw", "topic": "/cmd_vel", "schemaName": "...", "hex": "00ff"}  (bad bytes)
'use strict';

const { FoxgloveClient } = require('@foxglove/ws-protocol');
const { parse } = require('@foxglove/rosmsg');
const { MessageReader, MessageWriter } = require('@foxglove/rosmsg2-serialization');
const { ros2jazzy } = require('@foxglove/rosmsg-msgs-common');
const WebSocket = require('ws');
const readline = require('readline');

const channels = new Map();      // topic -> advertised channel
const readers = new Map();       // subscription id -> {topic, reader}
const services = new Map();      // name -> advertised service
const published = new Map();    // 'topic schemaName' -> {id, writer}: one advertisement
const pendingCalls = new Map();  // call id -> {service, reader}
let nextCallId = 1;

function emit(event) {
  process.stdout.write(JSON.stringify(event, (key, value) =>
    typeof value === 'bigint' ? Number(value)
      : ArrayBuffer.isView(value) ? Array.from(value) : value) + '\n');
}

// The definitions Foxglove itself ships for a type (not the server's schema): the root
// type first, then every type it uses.
function commonDefinitions(schemaName) {
  const wanted = [schemaName.replace('/msg/', '/')];
  const found = [];
  while (wanted.length) {
    const name = wanted.shift();
    if (found.some((d) => d.name === name)) continue;
    const definition = ros2jazzy[name];
    if (!definition) throw new Error(`@foxglove/rosmsg-msgs-common has no ${name}`);
    found.push(definition);
    wanted.push(...definition.definitions.filter((f) => f.isComplex).map((f) => f.type));
  }
  return found;
}

function codecFor(definitionText) {
  const definitions = parse(definitionText, { ros2: true });
  return { reader: new MessageReader(definitions), writer: new MessageWriter(definitions) };
}

// An empty ROS 2 message (std_srvs/Trigger's request) is one uint8 on the wire: the
// rosidl "structure_needs_at_least_one_member" field. Foxglove's codec needs a field.
function withPlaceholder(definitionText) {
  return definitionText.trim() === '' ? 'uint8 structure_needs_at_least_one_member' : definitionText;
}

function schemaOf(service, part) {
  const described = service[part];
  if (described) return { encoding: described.encoding, text: described.schema };
  return { encoding: 'cdr', text: service[`${part}Schema`] ?? '' };
}

// The Foxglove app offers both names of the protocol: the spec's original
// "foxglove.websocket.v1" and "foxglove.sdk.v1", the one the Foxglove SDK's server accepts.
const SUBPROTOCOLS = ['foxglove.sdk.v1', FoxgloveClient.SUPPORTED_SUBPROTOCOL];
const client = new FoxgloveClient({ ws: new WebSocket(process.argv[2], SUBPROTOCOLS) });

client.on('serverInfo', (info) => emit({
  event: 'serverInfo', name: info.name, capabilities: info.capabilities,
  supportedEncodings: info.supportedEncodings ?? [],
}));
client.on('advertise', (advertised) => {
  for (const channel of advertised) channels.set(channel.topic, channel);
  emit({ event: 'channels', channels: advertised.map((c) => ({
    topic: c.topic, encoding: c.encoding, schemaName: c.schemaName,
    schemaEncoding: c.schemaEncoding })) });
});
client.on('unadvertise', (ids) => {
  for (const [topic, channel] of channels) if (ids.includes(channel.id)) channels.delete(topic);
});
client.on('advertiseServices', (advertised) => {
  for (const service of advertised) services.set(service.name, service);
  emit({ event: 'services', services: advertised.map((s) => ({ name: s.name, type: s.type })) });
});
client.on('message', ({ subscriptionId, data }) => {
  const recvMs = performance.timeOrigin + performance.now();   // wall clock, sub-ms
  const subscription = readers.get(subscriptionId);
  if (!subscription) return;
  if (!subscription.reader) {
    return emit({ event: 'raw', topic: subscription.topic, bytes: data.byteLength, recvMs });
  }
  try {
    emit({ event: 'message', topic: subscription.topic, recvMs,
      value: subscription.reader.readMessage(data) });
  } catch (error) {
    emit({ event: 'error', topic: subscription.topic, message: `cannot decode: ${error.message}` });
  }
});
client.on('serviceCallResponse', (response) => {
  const call = pendingCalls.get(response.callId);
  if (!call) return;
  pendingCalls.delete(response.callId);
  emit({ event: 'response', service: call.service, encoding: response.encoding,
    value: call.reader.readMessage(response.data) });
});
client.on('serviceCallFailure', (failure) => {
  const call = pendingCalls.get(failure.callId);
  pendingCalls.delete(failure.callId);
  emit({ event: 'callFailure', callId: failure.callId, service: call?.service,
    message: failure.message });
});
client.on('parameterValues', ({ parameters, id }) => emit({ event: 'parameterValues', id,
  parameters: Object.fromEntries(parameters.map((p) => [p.name, p.value])) }));
client.on('time', ({ timestamp }) => emit({ event: 'time', ns: String(timestamp) }));
client.on('status', (status) => emit({ event: 'status', level: status.level, message: status.message }));
client.on('error', (error) => emit({ event: 'error', message: String(error.message ?? error) }));
client.on('close', () => { emit({ event: 'closed' }); process.exit(0); });

const commands = {
  subscribe({ topic, raw, definitions }) {
    const channel = channels.get(topic);
    if (!channel) return emit({ event: 'error', message: `no channel ${topic}` });
    if (raw) {
      readers.set(client.subscribe(channel.id), { topic, reader: null });
      return emit({ event: 'subscribed', topic });
    }
    if (channel.encoding !== 'cdr' || channel.schemaEncoding !== 'ros2msg') {
      return emit({ event: 'error', message: `${topic} is ${channel.encoding}/${channel.schemaEncoding}` });
    }
    let reader;
    try {
      reader = definitions === 'msgs-common' ? new MessageReader(commonDefinitions(channel.schemaName))
        : codecFor(channel.schema).reader;
    } catch (error) {
      return emit({ event: 'error', message: `${topic}: ${error.message}` });
    }
    const id = client.subscribe(channel.id);
    readers.set(id, { topic, reader });
    emit({ event: 'subscribed', topic });
  },
  publish({ topic, schemaName, definition, value }) {
    const key = `${topic} ${schemaName}`;
    if (!published.has(key)) {
      published.set(key, { id: client.advertise({ topic, encoding: 'cdr', schemaName,
        schemaEncoding: 'ros2msg', schema: definition }), writer: codecFor(definition).writer });
    }
    const { id, writer } = published.get(key);
    client.sendMessage(id, writer.writeMessage(value));
    emit({ event: 'published', topic });
  },
  publishRaw({ topic, schemaName, hex }) {
    const id = client.advertise({ topic, encoding: 'cdr', schemaName, schemaEncoding: 'ros2msg',
      schema: '' });
    client.sendMessage(id, Uint8Array.from(Buffer.from(hex, 'hex')));
    emit({ event: 'published', topic });
  },
  getParameters({ names, id }) {
    client.getParameters(names, id);
  },
  setParameters({ parameters, id }) {
    client.setParameters(Object.entries(parameters).map(([name, value]) => ({ name, value })), id);
  },
  call({ service: name, request }) {
    const service = services.get(name);
    if (!service) return emit({ event: 'error', message: `no service ${name}` });
    const requestSchema = schemaOf(service, 'request');
    const responseSchema = schemaOf(service, 'response');
    const callId = nextCallId++;
    pendingCalls.set(callId, { service: name,
      reader: codecFor(withPlaceholder(responseSchema.text)).reader });
    const data = codecFor(withPlaceholder(requestSchema.text)).writer.writeMessage(
      Object.keys(request ?? {}).length ? request : { structure_needs_at_least_one_member: 0 });
    client.sendServiceCallRequest({ serviceId: service.id, callId,
      encoding: requestSchema.encoding, data: new DataView(data.buffer, data.byteOffset, data.byteLength) });
  },
};

readline.createInterface({ input: process.stdin }).on('line', (line) => {
  if (!line.trim()) return;
  try {
    const command = JSON.parse(line);
    commands[command.op](command);
  } catch (error) {
    emit({ event: 'error', message: `bad command ${line}: ${error.message}` });
  }
}).on('close', () => client.close());
