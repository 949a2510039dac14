// The operator's dashboard (web/) in Debian's Chromium (playwright-core), against the
// dashboard_fixture_server: the real vn::app::HttpApi + EventBus with a scripted backend whose
// snapshots come from the real HealthSnapshot/evaluate_prearm and whose camchain upload uses the
// real parse_camchain. Asserts what the operator sees.
//
//   VN_BUILD_DIR=<abs build dir> npm test
// (the fixture is $VN_BUILD_DIR/tests/unit/browser_fixture/dashboard_fixture_server; screenshots
// go to $VN_BUILD_DIR/browser-artifacts/).
'use strict';

const { test, before, after } = require('node:test');
const assert = require('node:assert/strict');
const fs = require('node:fs');
const os = require('node:os');
const path = require('node:path');
const { spawn } = require('node:child_process');
const readline = require('node:readline');
const { chromium } = require('playwright-core');

const { webRoot } = require('./common.js');
const TOKEN = 'browser-test-token-0123456789';
const WAIT = { timeout: 15000 }; // bound on waiting for the page to reflect a change (not a speed check)
const CHROMIUM_ARGS = ['--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
  '--disable-background-networking', '--disable-component-update', '--disable-sync'];

const VALID_CAMCHAIN = `%YAML 1.1
---
cam0:
  T_cam_imu:
    - [1.0, 0.0, 0.0, 0.01]
    - [0.0, 1.0, 0.0, 0.0]
    - [0.0, 0.0, 1.0, 0.0]
    - [0.0, 0.0, 0.0, 1.0]
  cam_overlaps: []
  camera_model: pinhole
  distortion_coeffs: [0.01, -0.02, 0.0, 0.0]
  distortion_model: radtan
  intrinsics: [420.0, 421.0, 320.0, 240.0]
  resolution: [640, 480]
  rostopic: /cam0/image_raw
  timeshift_cam_imu: 0.004
`;
// Principal point outside the 640x480 image: parse_camchain must refuse it, naming the field.
const BAD_CAMCHAIN = VALID_CAMCHAIN.replace('[420.0, 421.0, 320.0, 240.0]', '[420.0, 421.0, 900.0, 240.0]');

function artifactsDir() {
  const dir = path.join(process.env.VN_BUILD_DIR, 'browser-artifacts');
  fs.mkdirSync(dir, { recursive: true });
  return dir;
}

/** Starts the fixture server and returns {port, cmd(line) -> reply, close()}. */
async function startFixture() {
  const dir = process.env.VN_BUILD_DIR;
  if (!dir) throw new Error('VN_BUILD_DIR is not set: run as VN_BUILD_DIR=<abs build dir> npm test');
  const exe = path.join(dir, 'tests', 'unit', 'browser_fixture', 'dashboard_fixture_server');
  if (!fs.existsSync(exe)) throw new Error(`fixture not found at ${exe}: build the CMake target dashboard_fixture_server`);
  const child = spawn(exe, ['--port', '0', '--token', TOKEN, '--web-root', webRoot(), '--tick-ms', '200'],
    { stdio: ['pipe', 'pipe', 'inherit'] });
  const lines = readline.createInterface({ input: child.stdout });
  const waiting = [];
  const exited = new Promise((resolve) => child.on('exit', resolve));
  lines.on('line', (l) => { const w = waiting.shift(); if (w) w(l); });
  const next = () => new Promise((resolve, reject) => {
    waiting.push(resolve);
    exited.then((code) => reject(new Error(`fixture exited with ${code}`)));
  });
  const first = await next();
  const m = /^ready (\d+)$/.exec(first);
  if (!m) throw new Error(`fixture did not start: ${first}`);
  const cmd = async (line) => {
    const reply = next();
    child.stdin.write(line + '\n');
    const r = await reply;
    if (!r.startsWith('ok')) throw new Error(`fixture refused '${line}': ${r}`);
    return r;
  };
  return { port: Number(m[1]), cmd, close: async () => { child.stdin.end('quit\n'); return exited; } };
}

let fx;
let browser;
let page;
let base;

before(async () => {
  fx = await startFixture();
  base = `http://127.0.0.1:${fx.port}`;
  browser = await chromium.launch({ executablePath: '/usr/bin/chromium', headless: true, args: CHROMIUM_ARGS });
  page = await browser.newPage({ viewport: { width: 1280, height: 1100 } });
  await page.goto(base + '/');
  await page.fill('#token', TOKEN);
  await page.waitForFunction(() => document.getElementById('pill').textContent === 'ACTIVE', null, WAIT);
});

after(async () => {
  if (browser) await browser.close();
  // A clean exit also means no sanitizer report from the fixture (ASan builds).
  if (fx) assert.equal(await fx.close(), 0);
});

const textOf = (sel) => page.textContent(sel);
const until = (fn, arg) => page.waitForFunction(fn, arg, WAIT);
const fetchHealth = async () => (await fetch(base + '/api/v1/health')).json();

test('cards show the live values the API reports', async () => {
  const h = await fetchHealth();
  assert.equal(await page.getAttribute('#pill', 'class'), 'pill pill-ok');
  assert.equal(await textOf('#mode-current'), h.mode);
  assert.equal(h.mode, 'optical_flow');
  assert.match(await textOf('#suggested'), /optical_flow — downward camera and a companion rangefinder found/);
  assert.equal(await textOf('#s-scale'), 'rangefinder');
  assert.equal(await textOf('#s-dist'), '2.40 m');
  assert.equal(await textOf('#s-sync'), '4.0 ms (≤10 ms)');
  assert.equal(await page.getAttribute('#s-sync', 'data-band'), 'good');
  assert.equal(await textOf('#s-imu'), 'mavlink_raw_imu @ 200 Hz');
  assert.equal(await textOf('#s-range'), 'companion (tfluna)');
  assert.equal(await textOf('#s-calib'), 'not calibrated');
  assert.equal(await textOf('#e-state'), 'converged');
  const features = Number(await textOf('#e-features'));
  assert.ok(features >= 118 && features <= 122, `features ${features}`); // the fixture wiggles ±2
  assert.equal(await page.isHidden('#fallback'), true);
  assert.equal(await page.isHidden('#disconnected'), true);
  // Pre-arm rows are the gate's checks for optical_flow, in order.
  const rows = await page.$$eval('#prearm tr', (trs) => trs.map((t) => [t.dataset.id, t.dataset.severity]));
  assert.deepEqual(rows, [
    ['companion_active', 'ok'],
    ['flow_quality', 'ok'],
    ['rangefinder', 'ok'],
    ['imu', 'ok'],
    ['fc_link', 'ok'],
  ]);
  assert.equal(await textOf('#armable'), 'ARMABLE');
  // The fixture has no live view: the card shows the API's reason instead of a fake image.
  await until(() => document.getElementById('frame-msg').textContent === 'this service has no live camera view');
  assert.equal(await page.isHidden('#frame-canvas'), true);
  // ArduPilot (from the config) flow parameters.
  assert.equal(await page.inputValue('#fw'), 'ardupilot');
  const params = await page.$$eval('#params tr', (trs) => trs.map((t) => t.children[0].textContent + '=' + t.children[1].textContent));
  assert.ok(params.includes('FLOW_TYPE=5') && params.includes('RNGFND1_ORIENT=25') && params.includes('EK3_SRC1_VELXY=5'), params.join());
  await page.screenshot({ path: path.join(artifactsDir(), 'dashboard.png'), fullPage: true });
});

test('mode list holds exactly the available modes; firmware changes the parameters', async () => {
  const h = await fetchHealth();
  const modes = await page.$$eval('#mode-list input', (is) => is.map((i) => i.value));
  assert.deepEqual(modes, h.availableEstimators);
  assert.ok(!modes.includes('hybrid_of_plus_vio'));
  const tagged = await page.$$eval('#mode-list li', (lis) => lis.filter((l) => l.textContent.includes('suggested')).map((l) => l.querySelector('input').value));
  assert.deepEqual(tagged, ['optical_flow']);
  await page.selectOption('#fw', 'px4');
  const px4 = await page.$$eval('#params tr', (trs) => trs.map((t) => t.children[0].textContent));
  assert.deepEqual(px4, ['EKF2_OF_CTRL', 'SENS_FLOW_ROT', 'EKF2_OF_DELAY', 'EKF2_OF_QMIN']);
  await page.check('#mode-list input[value="vio"]');
  await page.selectOption('#fw', 'inav');
  assert.match(await textOf('#params-note'), /iNav has no VIO input/);
  await page.selectOption('#fw', 'ardupilot');
  assert.ok((await page.$$eval('#params tr', (trs) => trs.map((t) => t.children[0].textContent))).includes('VISO_TYPE'));
});

test('switching asks for confirmation; a refused switch shows the backend reason', async () => {
  await page.check('#mode-list input[value="vio"]');
  await page.click('#mode-switch');
  assert.equal(await page.isVisible('#confirm'), true);
  assert.equal(await textOf('#confirm-text'), 'Switch from optical_flow to vio? The estimator restarts.');
  await page.click('#confirm-cancel');
  assert.equal(await page.isVisible('#confirm'), false);
  assert.equal((await fetchHealth()).mode, 'optical_flow');
  assert.equal(await textOf('#mode-msg'), '');

  await page.click('#mode-switch');
  await page.click('#confirm-ok');
  await until(() => document.getElementById('mode-msg').textContent !== '');
  assert.equal(await textOf('#mode-msg'), "Refused: mode 'vio' needs a camera calibration: upload a camchain first");
  assert.equal(await page.getAttribute('#mode-msg', 'class'), 'error');
  assert.equal((await fetchHealth()).mode, 'optical_flow');

  // Wrong token: the API's own refusal is shown.
  await page.fill('#token', 'wrong-token');
  await page.click('#mode-switch');
  await page.click('#confirm-ok');
  await until(() => document.getElementById('mode-msg').textContent.includes('bearer'));
  assert.equal(await textOf('#mode-msg'), 'Refused: missing or wrong bearer token');
  await page.fill('#token', TOKEN);
});

test('a confirmed switch changes the service mode and the page follows', async () => {
  await page.check('#mode-list input[value="optical_flow_degraded"]');
  await page.click('#mode-switch');
  await page.click('#confirm-ok');
  await until(() => document.getElementById('mode-current').textContent === 'optical_flow_degraded');
  assert.equal(await textOf('#mode-msg'), 'Switched to optical_flow_degraded');
  assert.equal((await fetchHealth()).mode, 'optical_flow_degraded');
  const rows = await page.$$eval('#prearm tr', (trs) => trs.map((t) => t.dataset.id));
  assert.deepEqual(rows, ['companion_active', 'flow_quality', 'scale_source', 'imu', 'fc_link']);
  const params = await page.$$eval('#params tr', (trs) => trs.map((t) => t.children[0].textContent));
  assert.ok(params.includes('FLOW_TYPE') && !params.includes('RNGFND1_TYPE'), params.join());
  // back to optical_flow for the following tests
  await page.check('#mode-list input[value="optical_flow"]');
  await page.click('#mode-switch');
  await page.click('#confirm-ok');
  await until(() => document.getElementById('mode-current').textContent === 'optical_flow');
});

test('stopping the rangefinder blocks pre-arm', async () => {
  await fx.cmd('set range off');
  await until(() => document.querySelector('#prearm tr[data-id="rangefinder"]')?.dataset.severity === 'blocking');
  assert.equal(await textOf('#prearm tr[data-id="rangefinder"] td:nth-child(3)'), 'rangefinder not healthy');
  assert.equal(await textOf('#armable'), 'NOT ARMABLE');
  await fx.cmd('set range on');
  await until(() => document.getElementById('armable').textContent === 'ARMABLE');
});

test('the pill follows the companion state', async () => {
  await fx.cmd('set estimator degraded');
  await until(() => document.getElementById('pill').textContent === 'CRITICAL');
  assert.equal(await page.getAttribute('#pill', 'class'), 'pill pill-bad');
  assert.equal(await textOf('#e-state'), 'degraded');
  await fx.cmd('set estimator converged');
  await until(() => document.getElementById('pill').textContent === 'ACTIVE');
  assert.equal(await page.getAttribute('#pill', 'class'), 'pill pill-ok');
});

test('fallback banner shows the first matching reason', async () => {
  const banner = () => textOf('#fallback');
  await fx.cmd('set sync_ms 45');
  await fx.cmd('set flow_quality 30');
  await until(() => document.getElementById('fallback').textContent.includes('Flow quality'));
  assert.match(await banner(), /^Fallback: Flow quality (28|29|30|31|32) is below the gate 50$/);
  await page.screenshot({ path: path.join(artifactsDir(), 'fallback.png'), fullPage: true });
  await fx.cmd('set flow_quality 180');
  await until(() => document.getElementById('fallback').textContent.includes('sync'));
  assert.equal(await banner(), 'Fallback: Camera–IMU sync 45.0 ms is worse than 30 ms');
  assert.equal(await page.getAttribute('#s-sync', 'data-band'), 'bad');
  await fx.cmd('set sync_ms 20');
  await fx.cmd('set scale none');
  await fx.cmd('set features 10');
  await until(() => document.getElementById('fallback').textContent.includes('scale'));
  assert.equal(await banner(), 'Fallback: No scale source for the flow');
  assert.equal(await page.getAttribute('#s-sync', 'data-band'), 'fair');
  await fx.cmd('set scale rangefinder');
  await until(() => document.getElementById('fallback').textContent.includes('features'));
  assert.match(await banner(), /^Fallback: Only ([89]|1[012]) features tracked \(need 20\)$/);
  await fx.cmd('set features 120');
  await fx.cmd('set sync_ms 4');
  await until(() => document.getElementById('fallback').hidden);
});

test('charts redraw as snapshots arrive', async () => {
  for (const name of ['quality', 'sync', 'features', 'drift']) {
    const n0 = Number(await page.getAttribute('#c-' + name, 'data-points'));
    const img0 = await page.$eval('#c-' + name, (c) => c.toDataURL());
    await until(([id, n]) => Number(document.getElementById(id).dataset.points) > n + 2, ['c-' + name, n0]);
    const img1 = await page.$eval('#c-' + name, (c) => c.toDataURL());
    assert.notEqual(img1, img0, `${name} canvas did not change`);
  }
  // A blank canvas and a drawn one differ: at least some pixels are the line colour.
  const blue = await page.$eval('#c-features', (c) => {
    const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
    let n = 0;
    for (let i = 0; i < d.length; i += 4) if (d[i + 2] > 150 && d[i] < 120 && d[i + 3] > 0) n++;
    return n;
  });
  assert.ok(blue > 20, `only ${blue} line pixels`);
});

test('camchain upload: a bad file shows the service error, a good one is applied', async () => {
  const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vn-camchain-'));
  const bad = path.join(tmp, 'bad.yaml');
  const good = path.join(tmp, 'good.yaml');
  fs.writeFileSync(bad, BAD_CAMCHAIN);
  fs.writeFileSync(good, VALID_CAMCHAIN);
  const direct = await fetch(base + '/api/v1/calibration/camchain', {
    method: 'PUT', headers: { Authorization: 'Bearer ' + TOKEN }, body: BAD_CAMCHAIN,
  });
  assert.equal(direct.status, 400);
  const reason = (await direct.json()).reason;
  assert.match(reason, /intrinsics\[2\]/);

  await page.setInputFiles('#camchain-file', bad);
  await page.click('#camchain-upload');
  await until(() => document.getElementById('camchain-msg').textContent !== '');
  assert.equal(await textOf('#camchain-msg'), 'Rejected: ' + reason);
  assert.equal(await page.getAttribute('#camchain-msg', 'class'), 'error');
  assert.equal(await textOf('#s-calib'), 'not calibrated');

  await page.setInputFiles('#camchain-file', good);
  await page.click('#camchain-upload');
  await until(() => document.getElementById('camchain-msg').textContent.includes('applied'));
  await until(() => document.getElementById('s-calib').textContent === 'intrinsics loaded');
  fs.rmSync(tmp, { recursive: true });
});

test('calibration progress and result from the event stream', async () => {
  await fx.cmd('event calibration_progress {"stage":"detecting","percent":40,"detail":"12 of 30 frames"}');
  await until(() => document.getElementById('calib-progress').value === 40);
  assert.equal(await textOf('#calib-stage'), 'detecting 40% 12 of 30 frames');
  await fx.cmd('event calibration_complete {"result":{"reprojectionRmsPx":0.2346,"fx":420.5,"fy":421.26,"cx":319.5,"cy":241.0,"timeshiftCamImuS":0.0042}}');
  await until(() => document.getElementById('calib-result').textContent.includes('RMS'));
  assert.equal(await textOf('#calib-result'), 'RMS 0.235 px · fx 420.5 fy 421.3 cx 319.5 cy 241.0 · time offset 4.20 ms');
  await fx.cmd('event calibration_complete {"error":"too few frames with tags (3 < 15)"}');
  await until(() => document.getElementById('calib-result').textContent.includes('failed'));
  assert.equal(await textOf('#calib-result'), 'Calibration failed: too few frames with tags (3 < 15)');
});

test('the service going away shows disconnected, and the page recovers when it returns', async () => {
  await fx.cmd('stop');
  await until(() => !document.getElementById('disconnected').hidden);
  assert.equal(await textOf('#disconnected'), 'Disconnected from the service — retrying…');
  assert.equal(await textOf('#pill'), 'NO LINK');
  assert.equal(await textOf('#armable'), 'NO LINK'); // a stale "ARMABLE" must not stay up
  assert.equal(await page.getAttribute('body', 'class'), 'offline');
  await page.screenshot({ path: path.join(artifactsDir(), 'disconnected.png'), fullPage: true });
  // A switch while away says so instead of failing silently.
  await page.check('#mode-list input[value="off"]');
  await page.click('#mode-switch');
  await page.click('#confirm-ok');
  await until(() => document.getElementById('mode-msg').textContent.includes('not reachable'));
  await fx.cmd('start');
  await until(() => document.getElementById('disconnected').hidden && document.getElementById('pill').textContent === 'ACTIVE');
  assert.equal(await page.getAttribute('body', 'class'), '');
  await until(() => document.getElementById('armable').textContent === 'ARMABLE');
  // Live again: the stream delivers fresh snapshots (the chart keeps growing).
  const n0 = Number(await page.getAttribute('#c-quality', 'data-points'));
  await until((n) => Number(document.getElementById('c-quality').dataset.points) > n + 2, n0);
});
