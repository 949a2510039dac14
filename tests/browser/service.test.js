// The dashboard against the real service on the simulator (`vision-nav serve-sim`), in Debian's
// Chromium: the cards show what /api/v1/health reports, a mode switch changes the service, a bad
// camchain shows the service's error, and killing/restarting the service shows disconnected and
// then recovery.
//
//   VN_BUILD_DIR=<abs build dir> npm test
// (the binary is $VN_BUILD_DIR/apps/vision-nav/vision-nav; screenshots go to
// $VN_BUILD_DIR/browser-artifacts/).
'use strict';

const { test, before, after } = require('node:test');
const assert = require('node:assert/strict');
const fs = require('node:fs');
const os = require('node:os');
const path = require('node:path');
const { spawn } = require('node:child_process');
const net = require('node:net');
const { chromium } = require('playwright-core');

const { webRoot } = require('./common.js');
const TOKEN = 'browser-test-token-0123456789';
const WAIT = { timeout: 30000 }; // bound on waiting for the page to reflect a change (not a speed check)
const CHROMIUM_ARGS = ['--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
  '--disable-background-networking', '--disable-component-update', '--disable-sync'];

let dataDir;
let svc;
let browser;
let page;
let base;

function artifactsDir() {
  const dir = path.join(process.env.VN_BUILD_DIR, 'browser-artifacts');
  fs.mkdirSync(dir, { recursive: true });
  return dir;
}

/** A free loopback port (the service prints its port only at exit: stdout is block-buffered). */
function freePort() {
  return new Promise((resolve, reject) => {
    const srv = net.createServer();
    srv.once('error', reject);
    srv.listen(0, '127.0.0.1', () => { const { port } = srv.address(); srv.close(() => resolve(port)); });
  });
}

/** Starts `vision-nav serve-sim` on `port` and resolves {port, child, exited} once /api/v1/health answers. */
async function startService(port) {
  const dir = process.env.VN_BUILD_DIR;
  if (!dir) throw new Error('VN_BUILD_DIR is not set: run as VN_BUILD_DIR=<abs build dir> npm test');
  const exe = path.join(dir, 'apps', 'vision-nav', 'vision-nav');
  if (!fs.existsSync(exe)) throw new Error(`vision-nav not found at ${exe}: build the CMake target vision-nav`);
  const child = spawn(exe, ['serve-sim', '--http-port', String(port), '--token', TOKEN, '--web-root', webRoot(),
    '--duration', '3600', '--data-dir', dataDir], { stdio: ['ignore', 'ignore', 'inherit'] });
  let code = null;
  const exited = new Promise((resolve) => child.on('exit', (c, sig) => { code = c ?? sig; resolve(code); }));
  for (;;) {
    if (code !== null) throw new Error(`vision-nav serve-sim exited with ${code} before serving`);
    try {
      const r = await fetch(`http://127.0.0.1:${port}/api/v1/health`);
      if (r.ok) return { port, child, exited };
    } catch (e) { /* not up yet */ }
    await new Promise((r) => setTimeout(r, 200));
  }
}
async function stopService(s) {
  s.child.kill('SIGTERM');
  await s.exited;
}

const textOf = (sel) => page.textContent(sel);
const until = (fn, arg) => page.waitForFunction(fn, arg, WAIT);
const fetchHealth = async () => (await fetch(base + '/api/v1/health')).json();

before(async () => {
  dataDir = fs.mkdtempSync(path.join(os.tmpdir(), 'vn-dashboard-'));
  svc = await startService(await freePort());
  base = `http://127.0.0.1:${svc.port}`;
  browser = await chromium.launch({ executablePath: '/usr/bin/chromium', headless: true, args: CHROMIUM_ARGS });
  page = await browser.newPage({ viewport: { width: 1280, height: 1100 } });
  await page.goto(base + '/');
  await page.fill('#token', TOKEN);
  await until(() => document.getElementById('mode-current').textContent !== '—');
});

after(async () => {
  if (browser) await browser.close();
  if (svc) await stopService(svc);
  if (dataDir) fs.rmSync(dataDir, { recursive: true, force: true });
});

test('cards show what the real service reports', async () => {
  // Let a few snapshots flow so the estimator has produced output.
  await until(() => Number(document.getElementById('c-quality').dataset.points || 0) >= 3 ||
    Number(document.getElementById('c-features').dataset.points || 0) >= 3);
  const h = await fetchHealth();
  assert.equal(await textOf('#mode-current'), h.mode);
  const pill = (h.companionState || 'unknown').toUpperCase();
  assert.equal(await textOf('#pill'), pill);
  const modes = await page.$$eval('#mode-list input', (is) => is.map((i) => i.value));
  assert.deepEqual(modes, h.availableEstimators);
  assert.equal(await textOf('#s-range'), `${h.rangefinderTopology ?? '—'}${h.detectedRangefinderDriver ? ' (' + h.detectedRangefinderDriver + ')' : ''}`);
  assert.equal(await textOf('#s-scale'), h.flowScaleSource ?? '—');
  const ids = await page.$$eval('#prearm tr', (trs) => trs.map((t) => t.dataset.id));
  assert.deepEqual(ids, (h.preArmReport?.checks ?? []).map((c) => c.id));
  await page.screenshot({ path: path.join(artifactsDir(), 'service.png'), fullPage: true });
});

test('the live view draws the frame with the tracked features /api/v1/features reports', async () => {
  await until(() => !document.getElementById('frame-canvas').hidden &&
    Number(document.getElementById('frame-canvas').dataset.points || 0) >= 20);
  // What the page drew, and what the API says about that very frame (kept for a few frames).
  let shown;
  let api;
  for (let i = 0; i < 20 && !api; ++i) {
    // One evaluation: the page redraws every 500 ms, so every field must come from the same frame.
    shown = await page.$eval('#frame-canvas', (c) => ({
      t: c.dataset.tNs, points: JSON.parse(c.dataset.pointsJson), w: c.width, h: c.height,
      count: document.getElementById('frame-count').textContent,
    }));
    const r = await fetch(`${base}/api/v1/features?t_ns=${shown.t}`);
    if (r.ok) api = await r.json();
  }
  assert.ok(api, 'the frame the page showed was never still kept by the service');
  assert.ok(shown.points.length >= 20, `only ${shown.points.length} features drawn`);
  assert.deepEqual(shown.points, api.points);
  assert.equal(shown.w, api.width);
  assert.equal(shown.h, api.height);
  assert.ok(api.width <= 320, `frame ${api.width} px wide`);
  assert.equal(shown.count, `${api.points.length} features`);
  // The canvas holds an image (not a blank) and a dot at the features (the page may have moved on
  // to a newer frame: check the pixels of the one it shows now).
  const px = await page.$eval('#frame-canvas', (c) => {
    const pts = JSON.parse(c.dataset.pointsJson);
    const g = c.getContext('2d');
    const img = g.getImageData(0, 0, c.width, c.height).data;
    let sum = 0, sq = 0, n = 0;
    for (let i = 0; i < img.length; i += 4) { sum += img[i]; sq += img[i] * img[i]; ++n; }
    const mean = sum / n;
    const dots = pts.filter(([u, v]) => {
      const d = g.getImageData(Math.round(u), Math.round(v), 1, 1).data;
      return d[0] < 60 && d[1] > 200 && d[2] > 60 && d[2] < 150; // #00ff66
    }).length;
    return { std: Math.sqrt(sq / n - mean * mean), dots, total: pts.length };
  });
  assert.ok(px.std > 10, `canvas looks blank (std ${px.std})`);
  assert.ok(px.dots >= 0.9 * px.total, `${px.dots} of ${px.total} features drawn as dots`);
  await page.locator('#frame-card').screenshot({ path: path.join(artifactsDir(), 'service-live-view.png') });
});

test('the calibration wizard captures the simulated board, solves, applies; intrinsics become loaded', async () => {
  assert.equal((await fetchHealth()).cameraIntrinsicsLoaded, false);
  await page.click('#wiz-start');
  await until(() => document.getElementById('wiz-state').textContent === 'capturing');
  // Refused without the token: the page shows the API's reason.
  await page.fill('#token', '');
  await page.click('#wiz-capture');
  await until(() => document.getElementById('wiz-msg').textContent.startsWith('Capture refused'));
  assert.equal(await textOf('#wiz-msg'), 'Capture refused: missing or wrong bearer token');
  assert.equal(await page.$$eval('#wiz-frames li', (l) => l.length), 0);
  await page.screenshot({ path: path.join(artifactsDir(), 'service-wizard-refused.png'), fullPage: true });
  await page.fill('#token', TOKEN);
  for (let i = 1; i <= 8; ++i) {
    await page.click('#wiz-capture');
    await until((n) => document.querySelectorAll('#wiz-frames li').length === n, i);
  }
  const state = await (await fetch(base + '/api/v1/calibration/session')).json();
  const tags = await page.$$eval('#wiz-frames li', (l) => l.map((li) => Number(li.dataset.tags)));
  assert.deepEqual(tags, state.frames.map((f) => f.tags));
  assert.ok(tags.filter((n) => n >= state.minTags).length >= 5, `detections per frame: ${tags}`);
  assert.equal(Number(await page.getAttribute('#wiz-grid', 'data-covered')), state.coverage.cells.filter((n) => n > 0).length);
  const guidance = await page.$$eval('#wiz-guidance li', (l) => l.map((li) => li.textContent));
  assert.deepEqual(guidance, state.guidance);
  await page.screenshot({ path: path.join(artifactsDir(), 'service-wizard-captured.png'), fullPage: true });

  await page.click('#wiz-solve');
  await until(() => document.getElementById('calib-result').dataset.rms !== undefined);
  const solved = await (await fetch(base + '/api/v1/calibration/session')).json();
  assert.equal(solved.state, 'solved');
  assert.ok(solved.result.reprojectionRmsPx < 1.0, `RMS ${solved.result.reprojectionRmsPx}`);
  assert.match(await textOf('#calib-result'), new RegExp(`^RMS ${solved.result.reprojectionRmsPx.toFixed(3)} px · fx ${solved.result.fx.toFixed(1)}`));
  assert.equal(await page.getAttribute('#calib-progress', 'value'), '100');
  await page.screenshot({ path: path.join(artifactsDir(), 'service-wizard-solved.png'), fullPage: true });

  await page.click('#wiz-apply');
  await until(() => document.getElementById('wiz-msg').textContent === 'Calibration applied');
  await until(() => document.getElementById('s-calib').textContent === 'intrinsics loaded');
  assert.equal((await fetchHealth()).cameraIntrinsicsLoaded, true);
  await page.screenshot({ path: path.join(artifactsDir(), 'service-wizard-applied.png'), fullPage: true });
});

test('a mode switch through the page changes the service', async () => {
  const h = await fetchHealth();
  const target = h.availableEstimators.find((m) => m !== h.mode && m === 'off') ||
    h.availableEstimators.find((m) => m !== h.mode);
  assert.ok(target, `no other mode in ${h.availableEstimators}`);
  await page.check(`#mode-list input[value="${target}"]`);
  await page.click('#mode-switch');
  await page.click('#confirm-ok');
  await until(() => document.getElementById('mode-msg').textContent !== '');
  assert.equal(await textOf('#mode-msg'), `Switched to ${target}`);
  await until((m) => document.getElementById('mode-current').textContent === m, target);
  assert.equal((await fetchHealth()).mode, target);
  // and back
  await page.check(`#mode-list input[value="${h.mode}"]`);
  await page.click('#mode-switch');
  await page.click('#confirm-ok');
  await until((m) => document.getElementById('mode-current').textContent === m, h.mode);
});

test('the service refuses an unknown mode and a wrong token; the page shows the refusal reason', async () => {
  const r = await fetch(base + '/api/v1/mode', {
    method: 'POST', headers: { Authorization: 'Bearer ' + TOKEN, 'Content-Type': 'application/json' },
    body: JSON.stringify({ mode: 'warp_drive' }),
  });
  assert.equal(r.ok, false);
  assert.equal((await r.json()).error, true);
  await page.fill('#token', 'wrong-token');
  const current = await textOf('#mode-current');
  const other = (await page.$$eval('#mode-list input', (is) => is.map((i) => i.value))).find((m) => m !== current);
  await page.check(`#mode-list input[value="${other}"]`);
  await page.click('#mode-switch');
  await page.click('#confirm-ok');
  await until(() => document.getElementById('mode-msg').textContent.includes('bearer'));
  assert.equal(await textOf('#mode-msg'), 'Refused: missing or wrong bearer token');
  await page.fill('#token', TOKEN);
});

test('a bad camchain upload shows the service error', async () => {
  const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vn-camchain-'));
  const bad = path.join(tmp, 'bad.yaml');
  fs.writeFileSync(bad, 'cam0:\n  camera_model: pinhole\n  intrinsics: [420.0, 421.0]\n');
  const direct = await fetch(base + '/api/v1/calibration/camchain', {
    method: 'PUT', headers: { Authorization: 'Bearer ' + TOKEN }, body: fs.readFileSync(bad, 'utf8'),
  });
  assert.equal(direct.ok, false);
  const reason = (await direct.json()).reason;
  await page.setInputFiles('#camchain-file', bad);
  await page.click('#camchain-upload');
  await until(() => document.getElementById('camchain-msg').textContent !== '');
  assert.equal(await textOf('#camchain-msg'), 'Rejected: ' + reason);
  fs.rmSync(tmp, { recursive: true });
});

test('the service stopping shows disconnected; a restart on the same port recovers', async () => {
  const port = svc.port;
  await stopService(svc);
  svc = null;
  await until(() => !document.getElementById('disconnected').hidden);
  assert.equal(await textOf('#pill'), 'NO LINK');
  svc = await startService(port);
  await until(() => document.getElementById('disconnected').hidden);
  const h = await fetchHealth();
  await until((m) => document.getElementById('mode-current').textContent === m, h.mode);
});
