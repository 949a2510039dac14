// Cross-checks src/mavlink against node-mavlink (an independent implementation, pinned in
// package-lock.json): our frames must decode field-for-field and re-encode byte-identically in
// node-mavlink, and frames node-mavlink encodes must decode identically in our parser.
//
// Needs the C++ fixture: VN_BUILD_DIR=<abs build dir> npm test
// (the fixture is $VN_BUILD_DIR/tests/unit/mavlink_fixture/mavlink_fixture).
'use strict';

const { test } = require('node:test');
const assert = require('node:assert/strict');
const fs = require('node:fs');
const path = require('node:path');
const { spawnSync } = require('node:child_process');
const {
  MavLinkPacketSplitter, MavLinkPacketParser, MavLinkProtocolV1, MavLinkProtocolV2,
  minimal, common, ardupilotmega,
} = require('node-mavlink');

const REGISTRY = { ...minimal.REGISTRY, ...common.REGISTRY, ...ardupilotmega.REGISTRY };

function fixturePath() {
  const dir = process.env.VN_BUILD_DIR;
  if (!dir) {
    throw new Error('VN_BUILD_DIR is not set: run as VN_BUILD_DIR=<abs build dir> npm test');
  }
  const exe = path.join(dir, 'tests', 'unit', 'mavlink_fixture', 'mavlink_fixture');
  if (!fs.existsSync(exe)) {
    throw new Error(`MAVLink fixture not found at ${exe}: build the CMake target mavlink_fixture`);
  }
  return exe;
}

function runFixture(args, input) {
  const r = spawnSync(fixturePath(), args, { input, encoding: 'utf8', maxBuffer: 64 << 20 });
  if (r.error) throw r.error;
  return { status: r.status, lines: r.stdout.split('\n').filter((l) => l.length > 0).map((l) => JSON.parse(l)), stderr: r.stderr };
}

// One value as the fixture prints it: 64-bit integers as decimal strings, NaN/Infinity as strings,
// char arrays as strings, other numbers as JSON numbers.
function normalize(value, field) {
  const base = field.type.replace('[]', '');
  const one = (v) => {
    if (typeof v === 'bigint') return v.toString();
    if (base === 'float' || base === 'double') {
      if (Number.isNaN(v)) return 'NaN';
      if (v === Infinity) return 'Infinity';
      if (v === -Infinity) return '-Infinity';
    }
    return v;
  };
  if (base === 'char' && field.length > 0) return value;
  if (Array.isArray(value)) return value.map(one);
  return one(value);
}

function nodeFields(data, clazz) {
  const out = {};
  for (const f of clazz.FIELDS) out[f.source] = normalize(data[f.name], f);
  return out;
}

async function splitAndParse(buffer) {
  const crcErrors = [];
  const splitter = new MavLinkPacketSplitter({}, { onCrcError: (b) => crcErrors.push(b) });
  const parser = new MavLinkPacketParser();
  const packets = [];
  splitter.pipe(parser);
  parser.on('data', (p) => packets.push(p));
  const done = new Promise((resolve, reject) => {
    parser.on('end', resolve);
    parser.on('error', reject);
    splitter.on('error', reject);
  });
  splitter.end(buffer);
  await done;
  return { packets, crcErrors };
}

test('node-mavlink decodes every frame we encode, field for field, and re-encodes it byte-identically', async () => {
  const { status, lines, stderr } = runFixture(['emit']);
  assert.equal(status, 0, `fixture emit failed: ${stderr}`);
  const names = new Set(lines.map((l) => l.name));
  assert.ok(names.size >= 25, `expected all 25 messages, got ${[...names].join(',')}`);
  for (const line of lines) {
    const label = `${line.name} v${line.version} seq ${line.seq}`;
    const clazz = REGISTRY[line.id];
    assert.ok(clazz, `${label}: node-mavlink has no class for id ${line.id}`);
    assert.equal(clazz.MSG_NAME, line.name, label);
    const bytes = Buffer.from(line.hex, 'hex');
    const { packets, crcErrors } = await splitAndParse(bytes);
    assert.equal(crcErrors.length, 0, `${label}: node-mavlink reports a CRC error`);
    assert.equal(packets.length, 1, `${label}: node-mavlink found ${packets.length} packets`);
    const p = packets[0];
    assert.equal(p.header.msgid, line.id, label);
    assert.equal(p.header.seq, line.seq, label);
    assert.equal(p.header.sysid, line.sysid, label);
    assert.equal(p.header.compid, line.compid, label);
    const data = p.protocol.data(p.payload, clazz);
    const got = nodeFields(data, clazz);
    for (const f of clazz.FIELDS) {
      assert.deepStrictEqual(got[f.source], line.fields[f.source], `${label}: field ${f.source}`);
    }
    assert.deepStrictEqual(Object.keys(line.fields).sort(), clazz.FIELDS.map((f) => f.source).sort(), `${label}: field set`);
    const allZero = line.version === 2 && bytes[1] === 1 && bytes[10] === 0;
    if (allZero) {
      // An all-zero payload: the MAVLink spec (and the C library's _mav_trim_payload) keep one
      // byte; node-mavlink 2.3.0 truncates to zero bytes. Ours must keep exactly one.
      assert.equal(bytes.length, 10 + 1 + 2, `${label}: all-zero payload must keep one byte`);
    } else if (line.version === 2) {
      // Same values, same header → node-mavlink must produce our exact bytes (truncation included).
      const again = new MavLinkProtocolV2(line.sysid, line.compid).serialize(data, line.seq);
      assert.equal(again.toString('hex'), line.hex, `${label}: re-encoded bytes differ`);
    }
  }
});

// Deterministic pseudo-random generator so a failure reproduces.
function rng(seed) {
  let s = BigInt(seed) & 0xffffffffffffffffn;
  return () => {
    s ^= s << 13n; s &= 0xffffffffffffffffn;
    s ^= s >> 7n;
    s ^= s << 17n; s &= 0xffffffffffffffffn;
    return s;
  };
}

function randomValue(type, next, length) {
  const r = next();
  const n32 = Number(r & 0xffffffffn);
  switch (type) {
    case 'uint8_t': case 'uint8_t_mavlink_version': return n32 & 0xff;
    case 'int8_t': return (n32 & 0xff) - 128;
    case 'uint16_t': return n32 & 0xffff;
    case 'int16_t': return (n32 & 0xffff) - 32768;
    case 'uint32_t': return n32 >>> 0;
    case 'int32_t': return n32 | 0;
    case 'uint64_t': return r;
    case 'int64_t': return BigInt.asIntN(64, r);
    case 'float': return Math.fround((n32 / 0xffffffff) * 2e4 - 1e4);
    case 'double': return (n32 / 0xffffffff) * 2e6 - 1e6 + 1 / 3;
    case 'char[]': {
      const len = 1 + (n32 % length);  // sometimes full length (no NUL), sometimes shorter
      let s = '';
      for (let i = 0; i < len; i++) s += String.fromCharCode(65 + ((n32 >> (i % 24)) + i) % 26);
      return s;
    }
    default: throw new Error(`no generator for ${type}`);
  }
}

test('our parser decodes frames node-mavlink encodes (v2 and v1) to the same values', async () => {
  const { lines: ours } = runFixture(['emit']);
  const ids = [...new Set(ours.map((l) => l.id))];
  const cases = [];
  let seq = 0;
  for (const id of ids) {
    const clazz = REGISTRY[id];
    for (const variant of ['random', 'nan', 'v1']) {
      if (variant === 'v1' && id > 255) continue;
      const next = rng(0x9e3779b9 + id * 7 + cases.length);
      const data = new clazz();
      let nanDone = false;
      for (const f of clazz.FIELDS) {
        if (f.length > 0 && f.type !== 'char[]') {
          data[f.name] = Array.from({ length: f.length }, () => randomValue(f.type.replace('[]', ''), next));
        } else {
          data[f.name] = randomValue(f.type, next, f.length);
        }
        if (variant === 'nan' && !nanDone && (f.type === 'float' || f.type === 'float[]')) {
          if (f.length > 0) data[f.name][0] = NaN; else data[f.name] = NaN;
          nanDone = true;
        }
      }
      const Proto = variant === 'v1' ? MavLinkProtocolV1 : MavLinkProtocolV2;
      const bytes = new Proto(7, 158).serialize(data, seq & 0xff);
      cases.push({ id, clazz, data, variant, seq: seq & 0xff, hex: bytes.toString('hex') });
      seq++;
    }
  }
  const { status, lines, stderr } = runFixture(['decode'], cases.map((c) => c.hex).join('\n') + '\n');
  assert.equal(lines.length, cases.length, `fixture printed ${lines.length} lines for ${cases.length} frames: ${stderr}`);
  cases.forEach((c, i) => {
    const label = `${c.clazz.MSG_NAME} ${c.variant}`;
    const out = lines[i];
    assert.ok(!out.error, `${label}: fixture: ${JSON.stringify(out)}`);
    assert.equal(out.id, c.id, label);
    assert.equal(out.seq, c.seq, label);
    assert.equal(out.sysid, 7, label);
    assert.equal(out.compid, 158, label);
    assert.equal(out.version, c.variant === 'v1' ? 1 : 2, label);
    const want = nodeFields(c.data, c.clazz);
    for (const f of c.clazz.FIELDS) {
      assert.deepStrictEqual(out.fields[f.source], want[f.source], `${label}: field ${f.source}`);
    }
  });
  assert.equal(status, 0, `fixture decode exited ${status}`);
});
