// The operator's dashboard (DESIGN §11): reads /api/v1/health and the /api/v1/events stream,
// switches mode, shows the tracked features on the live frame, runs the calibration wizard
// through the service and uploads a camchain. No dependencies; `npm run build` copies and
// minifies it into web/dist, which the service serves as HttpApiOptions::web_root.
//
// The API token lives in this page's memory; "remember in this tab" puts it in sessionStorage
// (gone when the tab closes). Never localStorage, never in a URL.
'use strict';
(() => {
  const $ = (id) => document.getElementById(id);
  const RETRY_MS = 1000; // how often to try again while the service is away
  const STALE_MS = 3500; // no message for this long = the service is gone (health is 1 Hz)
  const WINDOW_MS = 60000; // chart span
  const FEATURE_FLOOR = 20; // DESIGN §4 VIO feature floor
  const SYNC_RED_MS = 30;
  let flowGate = 50; // flow_quality_min, read from the config when it says
  let firmware = null; // from the config; the operator may override in the selector
  let health = null;
  let selectedMode = null;
  let es = null;
  let connected = false;
  let lastMsg = 0;
  let retryTimer = 0;

  const fmt = (v, digits, unit) =>
    v === null || v === undefined ? '—' : (digits === undefined ? String(v) : Number(v).toFixed(digits)) + (unit || '');
  const text = (id, v) => { $(id).textContent = v; };

  // ---- connection ---------------------------------------------------------------------------
  function setConnected(on) {
    connected = on;
    $('disconnected').hidden = on;
    // Values shown while away are stale: grey them out and never leave "ARMABLE" standing.
    document.body.classList.toggle('offline', !on);
    if (!on) {
      $('pill').className = 'pill pill-unknown';
      $('pill').textContent = 'NO LINK';
      $('armable').className = 'tag';
      $('armable').textContent = 'NO LINK';
    }
  }
  function lost() {
    if (es) { es.close(); es = null; }
    setConnected(false);
    clearTimeout(retryTimer);
    retryTimer = setTimeout(connect, RETRY_MS);
  }
  async function connect() {
    try {
      const r = await fetch('api/v1/health', { cache: 'no-store' });
      if (!r.ok) throw new Error('health ' + r.status);
      onHealth(await r.json());
    } catch (e) {
      lost();
      return;
    }
    loadConfig();
    wizardPoll();
    if (es) es.close();
    es = new EventSource('api/v1/events');
    es.addEventListener('health', (e) => onHealth(JSON.parse(e.data)));
    es.addEventListener('calibration_progress', (e) => onProgress(JSON.parse(e.data)));
    es.addEventListener('calibration_complete', (e) => onComplete(JSON.parse(e.data)));
    es.addEventListener('set_mode', () => { lastMsg = Date.now(); });
    es.addEventListener('log', () => { lastMsg = Date.now(); });
    es.onerror = lost; // EventSource's own retry cannot tell us when it is down; we do it ourselves
  }
  setInterval(() => { if (connected && Date.now() - lastMsg > STALE_MS) lost(); }, 500);

  async function loadConfig() {
    try {
      const r = await fetch('api/v1/config', { cache: 'no-store' });
      if (!r.ok) return;
      const yaml = await r.text();
      const gate = /^flow_quality_min:\s*(\d+)/m.exec(yaml);
      if (gate) flowGate = Number(gate[1]);
      const fw = /^firmware:\s*(ardupilot|px4|inav)\b/m.exec(yaml);
      if (fw && firmware === null) { firmware = fw[1]; $('fw').value = firmware; renderParams(); }
    } catch (e) { /* the health loop notices a dead service */ }
  }

  // ---- health -------------------------------------------------------------------------------
  function onHealth(h) {
    lastMsg = Date.now();
    if (!connected) setConnected(true);
    health = h;
    render(h);
    pushCharts(h);
  }

  function pillClass(state) {
    return { active: 'pill-ok', standby: 'pill-warn', critical: 'pill-bad', terminating: 'pill-bad' }[state] || 'pill-unknown';
  }
  function syncBand(ms) {
    if (ms === null || ms === undefined) return null;
    const a = Math.abs(ms);
    return a <= 10 ? 'good' : a <= SYNC_RED_MS ? 'fair' : 'bad';
  }
  // DESIGN §11: the first matching reason, in this order (hybrid's lost VIO half first: the
  // autopilot is on flow alone).
  function fallbackReason(h) {
    if (h.hybrid && h.hybrid.vioDown) return h.hybrid.banner || 'VIO is down: optical flow only';
    if (h.flowQuality !== null && h.flowQuality < flowGate) return `Flow quality ${h.flowQuality} is below the gate ${flowGate}`;
    if (h.cameraImuSyncOffsetMs !== null && Math.abs(h.cameraImuSyncOffsetMs) > SYNC_RED_MS) {
      return `Camera–IMU sync ${h.cameraImuSyncOffsetMs.toFixed(1)} ms is worse than ${SYNC_RED_MS} ms`;
    }
    const flowMode = h.mode === 'optical_flow' || h.mode === 'optical_flow_degraded' || h.mode === 'hybrid_of_plus_vio';
    if (flowMode && h.flowScaleSource == null) return 'No scale source for the flow';
    if (h.estimatorFeatureCount !== null && h.estimatorFeatureCount < FEATURE_FLOOR) {
      return `Only ${h.estimatorFeatureCount} features tracked (need ${FEATURE_FLOOR})`;
    }
    return null;
  }

  function render(h) {
    const pill = $('pill');
    pill.className = 'pill ' + pillClass(h.companionState);
    pill.textContent = (h.companionState || 'unknown').toUpperCase();
    text('mode-now', h.mode ? 'mode ' + h.mode : '');
    text('mode-current', fmt(h.mode));
    text('suggested', h.suggestedMode ? `Suggested: ${h.suggestedMode} — ${h.suggestedModeReason || ''}` : 'Suggested: —');
    renderModes(h);

    const fb = fallbackReason(h);
    $('fallback').hidden = fb === null;
    $('fallback').textContent = fb ? 'Fallback: ' + fb : '';

    text('s-camera', `${fmt(h.recommendedCameraId)} (${fmt(h.detectedCameraCount)} found)`);
    text('s-calib', h.cameraIntrinsicsLoaded === null ? '—' : h.cameraIntrinsicsLoaded ? 'intrinsics loaded' : 'not calibrated');
    text('s-imu', `${fmt(h.imuSource)} @ ${fmt(h.imuRateHz, 0, ' Hz')}`);
    const band = syncBand(h.cameraImuSyncOffsetMs);
    const sync = $('s-sync');
    sync.textContent = band ? `${fmt(h.cameraImuSyncOffsetMs, 1, ' ms')} (${{ good: '≤10', fair: '≤30', bad: '>30' }[band]} ms)` : '—';
    sync.className = band ? 'band-' + band : '';
    sync.dataset.band = band || '';
    text('s-range', `${fmt(h.rangefinderTopology)}${h.detectedRangefinderDriver ? ' (' + h.detectedRangefinderDriver + ')' : ''}`);
    text('s-dist', fmt(h.flowDistanceM, 2, ' m'));
    text('s-scale', fmt(h.flowScaleSource));

    text('e-state', fmt(h.estimatorState));
    text('e-quality', h.flowQuality === null ? '—' : `${h.flowQuality} / 255 @ ${fmt(h.flowRateHz, 0, ' Hz')}`);
    text('e-vioq', fmt(h.vioQuality));
    text('e-features', fmt(h.estimatorFeatureCount));
    text('e-drift', fmt(h.estimatorDriftEstimateM, 2, ' m'));
    text('e-resets', fmt(h.vioResetCounter));

    const pa = h.preArmReport;
    const armable = $('armable');
    armable.textContent = pa ? (pa.armable ? 'ARMABLE' : 'NOT ARMABLE') : '—';
    armable.className = 'tag ' + (pa ? (pa.armable ? 'sev-ok' : 'sev-blocking') : '');
    const rows = (pa ? pa.checks : []).map((c) => {
      const tr = document.createElement('tr');
      tr.dataset.id = c.id;
      tr.dataset.severity = c.severity;
      for (const [v, cls] of [[c.id, ''], [c.severity, 'sev-' + c.severity], [c.detail, 'muted']]) {
        const td = document.createElement('td');
        td.textContent = v;
        td.className = cls;
        tr.appendChild(td);
      }
      return tr;
    });
    $('prearm').replaceChildren(...rows);
    renderParams();
  }

  // ---- mode ---------------------------------------------------------------------------------
  let modesShown = '';
  function renderModes(h) {
    const modes = h.availableEstimators || [];
    const key = modes.join(',') + '|' + h.suggestedMode;
    if (key !== modesShown) {
      modesShown = key;
      if (!modes.includes(selectedMode)) selectedMode = h.mode;
      $('mode-list').replaceChildren(...modes.map((m) => {
        const li = document.createElement('li');
        li.innerHTML = '<label><input type="radio" name="mode"> <span></span></label>';
        li.querySelector('input').value = m;
        li.querySelector('span').textContent = m;
        if (m === h.suggestedMode) li.firstChild.insertAdjacentHTML('beforeend', '<span class="suggested-tag">suggested</span>');
        li.querySelector('input').checked = m === selectedMode;
        li.querySelector('input').addEventListener('change', () => { selectedMode = m; updateSwitch(); renderParams(); });
        return li;
      }));
    }
    updateSwitch();
  }
  function updateSwitch() {
    $('mode-switch').disabled = !health || !selectedMode || selectedMode === health.mode;
  }
  const TOKEN_KEY = 'vn-token';
  function rememberToken() {
    if ($('token-remember').checked) sessionStorage.setItem(TOKEN_KEY, $('token').value.trim());
    else sessionStorage.removeItem(TOKEN_KEY);
  }
  function authHeaders() {
    const t = $('token').value.trim();
    rememberToken();
    return t ? { Authorization: 'Bearer ' + t } : {};
  }
  async function reason(r) {
    try { const j = await r.json(); return j.reason || `HTTP ${r.status}`; } catch (e) { return `HTTP ${r.status}`; }
  }
  function message(id, ok, msg) {
    $(id).textContent = msg;
    $(id).className = ok ? 'okmsg' : 'error';
  }
  $('mode-switch').addEventListener('click', () => {
    $('confirm-text').textContent = `Switch from ${health.mode} to ${selectedMode}? The estimator restarts.`;
    $('confirm').showModal();
  });
  $('confirm').addEventListener('close', async () => {
    if ($('confirm').returnValue !== 'ok') return;
    const mode = selectedMode;
    try {
      const r = await fetch('api/v1/mode', {
        method: 'POST', headers: { 'Content-Type': 'application/json', ...authHeaders() }, body: JSON.stringify({ mode }),
      });
      if (r.ok) message('mode-msg', true, `Switched to ${mode}`);
      else message('mode-msg', false, `Refused: ${await reason(r)}`);
    } catch (e) {
      message('mode-msg', false, 'Refused: the service is not reachable');
    }
  });

  // ---- autopilot parameters (DESIGN §6) -----------------------------------------------------
  const FLOW = {
    ardupilot: [['FLOW_TYPE', '5', 'MAVLink OPTICAL_FLOW'], ['EK3_SRC1_VELXY', '5', 'optical flow'], ['EK3_SRC1_POSXY', '0', 'none'],
      ['EK3_SRC1_POSZ', '1 or 2', 'baro or rangefinder'], ['RNGFND1_TYPE', '10', 'MAVLink DISTANCE_SENSOR'],
      ['RNGFND1_ORIENT', '25', 'down'], ['EK3_FLOW_DELAY', 'measured', 'flow latency [ms]']],
    px4: [['EKF2_OF_CTRL', '1', 'fuse optical flow'], ['SENS_FLOW_ROT', 'mount', 'camera yaw on the airframe'],
      ['EKF2_OF_DELAY', '20 (default)', 'flow latency [ms]'], ['EKF2_OF_QMIN', 'gate', 'lowest quality fused']],
    inav: [['serial port', 'MSP', 'the companion UART (MSP v2)'], ['opflow_hardware', 'MSP', ''], ['rangefinder_hardware', 'MSP', ''],
      ['opflow_scale', '10.5 (default)', 'counts per degree']],
  };
  const VIO = {
    ardupilot: [['VISO_TYPE', '3', 'MAVLink ODOMETRY'], ['EK3_SRC1_POSXY', '6', 'external nav'], ['EK3_SRC1_VELXY', '6', 'external nav'],
      ['EK3_SRC1_POSZ', '1 or 6', 'baro or external nav'], ['EK3_SRC1_YAW', '1 or 6', 'compass or external nav'],
      ['VISO_DELAY_MS', 'measured', 'VIO latency [ms]']],
    px4: [['EKF2_EV_CTRL', '15', 'bits: 0 horiz. pos, 1 vert. pos, 2 velocity, 3 yaw'], ['EKF2_EV_DELAY', 'measured', 'VIO latency [ms]']],
    inav: null,
  };
  function renderParams() {
    const fw = $('fw').value;
    const mode = selectedMode || (health && health.mode) || 'off';
    text('params-mode', mode);
    let rows = [];
    let note = '';
    const flow = mode === 'optical_flow' || mode === 'optical_flow_degraded';
    const vio = mode.startsWith('vio');
    if (mode === 'off') note = 'Mode off sends nothing: no parameters to set.';
    else if (flow) {
      rows = FLOW[fw];
      if (mode === 'optical_flow_degraded' && fw === 'ardupilot') rows = rows.filter((r) => !r[0].startsWith('RNGFND'));
    } else if (vio || mode === 'hybrid_of_plus_vio') {
      if (!VIO[fw]) note = 'iNav has no VIO input: use an optical-flow mode.';
      else rows = mode === 'hybrid_of_plus_vio' ? VIO[fw].concat(FLOW[fw]) : VIO[fw];
      if (mode === 'hybrid_of_plus_vio' && VIO[fw]) note = 'Hybrid: both sets; switching sources in flight is not covered here.';
    }
    $('params').replaceChildren(...rows.map(([p, v, d]) => {
      const tr = document.createElement('tr');
      tr.innerHTML = '<td><code></code></td><td></td><td class="muted"></td>';
      tr.children[0].firstChild.textContent = p;
      tr.children[1].textContent = v;
      tr.children[2].textContent = d;
      return tr;
    }));
    text('params-note', note);
  }
  $('fw').addEventListener('change', () => { firmware = $('fw').value; renderParams(); });

  // ---- charts -------------------------------------------------------------------------------
  const SERIES = [
    ['quality', (h) => h.flowQuality, 0],
    ['sync', (h) => h.cameraImuSyncOffsetMs, 1],
    ['features', (h) => h.estimatorFeatureCount, 0],
    ['drift', (h) => h.estimatorDriftEstimateM, 2],
  ].map(([name, get, digits]) => ({ name, get, digits, points: [] }));
  function pushCharts(h) {
    const now = performance.now();
    for (const s of SERIES) {
      const v = s.get(h);
      if (v !== null && v !== undefined) s.points.push([now, v]);
      while (s.points.length && s.points[0][0] < now - WINDOW_MS) s.points.shift();
      text('v-' + s.name, v === null || v === undefined ? '—' : Number(v).toFixed(s.digits));
      draw(s, now);
    }
  }
  function draw(s, now) {
    const c = $('c-' + s.name);
    const g = c.getContext('2d');
    const W = c.width, H = c.height, pad = 14;
    g.clearRect(0, 0, W, H);
    c.dataset.points = String(s.points.length);
    if (!s.points.length) return;
    let lo = Math.min(...s.points.map((p) => p[1])), hi = Math.max(...s.points.map((p) => p[1]));
    if (hi - lo < 1e-9) { lo -= 1; hi += 1; }
    const x = (t) => W - ((now - t) / WINDOW_MS) * W;
    const y = (v) => H - pad - ((v - lo) / (hi - lo)) * (H - 2 * pad);
    g.fillStyle = '#888';
    g.font = '10px sans-serif';
    g.fillText('-60 s', 2, H - 3);
    g.textAlign = 'right';
    g.fillText(hi.toFixed(s.digits), W - 2, 10);
    g.fillText(lo.toFixed(s.digits), W - 2, H - 3);
    g.textAlign = 'left';
    g.strokeStyle = '#2563eb';
    g.lineWidth = 1.5;
    g.beginPath();
    s.points.forEach(([t, v], i) => (i ? g.lineTo(x(t), y(v)) : g.moveTo(x(t), y(v))));
    g.stroke();
  }

  // ---- calibration --------------------------------------------------------------------------
  $('camchain-upload').addEventListener('click', async () => {
    const f = $('camchain-file').files[0];
    if (!f) { message('camchain-msg', false, 'Choose a camchain YAML file first'); return; }
    try {
      const r = await fetch('api/v1/calibration/camchain', {
        method: 'PUT', headers: { 'Content-Type': 'application/yaml', ...authHeaders() }, body: await f.text(),
      });
      if (r.ok) message('camchain-msg', true, `Camchain ${f.name} applied`);
      else message('camchain-msg', false, `Rejected: ${await reason(r)}`);
    } catch (e) {
      message('camchain-msg', false, 'Rejected: the service is not reachable');
    }
  });
  function onProgress(p) {
    lastMsg = Date.now();
    if (p.session) wizardPoll();
    onProgressView(p);
  }
  function onComplete(c) {
    lastMsg = Date.now();
    if (c.session) wizardPoll();
    const out = $('calib-result');
    if (c.error) {
      out.className = 'error';
      out.textContent = 'Calibration failed: ' + (typeof c.error === 'string' ? c.error : JSON.stringify(c.error));
      return;
    }
    const r = typeof c.result === 'string' ? JSON.parse(c.result) : c.result || {};
    $('calib-progress').value = 100;
    out.className = 'okmsg';
    out.textContent = `RMS ${fmt(r.reprojectionRmsPx, 3, ' px')} · fx ${fmt(r.fx, 1)} fy ${fmt(r.fy, 1)} ` +
      `cx ${fmt(r.cx, 1)} cy ${fmt(r.cy, 1)} · time offset ${r.timeshiftCamImuS == null ? '—' : (r.timeshiftCamImuS * 1000).toFixed(2) + ' ms'}`;
  }

  // ---- live view: the newest frame with the estimator's tracked features -------------------
  const FRAME_MS = 500; // ~2 Hz; the service encodes only while someone asks
  let frameBusy = false;
  async function refreshFrame() {
    if (!connected || frameBusy || document.visibilityState === 'hidden') return;
    frameBusy = true;
    try {
      const r = await fetch('api/v1/features', { cache: 'no-store' });
      if (!r.ok) { frameMessage(await reason(r)); return; }
      const f = await r.json();
      // The image that very list belongs to (the service keeps the last few).
      const img = await fetch('api/v1/frame?t_ns=' + encodeURIComponent(f.t_ns), { cache: 'no-store' });
      if (!img.ok) { frameMessage(await reason(img)); return; }
      const bitmap = await createImageBitmap(await img.blob());
      drawFrame(bitmap, f);
    } catch (e) {
      frameMessage('the service is not reachable');
    } finally {
      frameBusy = false;
    }
  }
  function frameMessage(msg) {
    $('frame-canvas').hidden = true;
    $('frame-msg').hidden = false;
    text('frame-msg', msg);
    text('frame-count', '—');
  }
  function drawFrame(bitmap, f) {
    const c = $('frame-canvas');
    c.width = f.width;
    c.height = f.height;
    const g = c.getContext('2d');
    g.drawImage(bitmap, 0, 0, f.width, f.height);
    g.fillStyle = '#00ff66';
    for (const [u, v] of f.points) {
      g.beginPath();
      g.arc(u + 0.5, v + 0.5, 2, 0, 2 * Math.PI); // pixel centres at integers: +0.5 on a canvas
      g.fill();
    }
    c.dataset.tNs = String(f.t_ns);
    c.dataset.points = String(f.points.length);
    c.dataset.pointsJson = JSON.stringify(f.points);
    c.hidden = false;
    $('frame-msg').hidden = !!f.featuresAvailable;
    text('frame-msg', f.featuresAvailable ? '' : 'This estimator tracks no image features (VIO runs in its engine).');
    text('frame-count', `${f.points.length} features`);
  }
  setInterval(refreshFrame, FRAME_MS);

  // ---- calibration wizard (through the service's camera) ------------------------------------
  let wizardTimer = null; // the next poll while a solve runs
  async function wizardCall(method, pathPart) {
    const r = await fetch('api/v1/calibration/session' + pathPart, {
      method, headers: { 'Content-Type': 'application/json', ...authHeaders() }, body: method === 'DELETE' ? undefined : '{}',
    });
    const body = await r.json().catch(() => ({}));
    if (!r.ok) throw new Error(body.reason || `HTTP ${r.status}`);
    return body;
  }
  async function wizardAction(label, fn) {
    try {
      await fn();
    } catch (e) {
      message('wiz-msg', false, `${label} refused: ${e.message === 'Failed to fetch' ? 'the service is not reachable' : e.message}`);
    }
  }
  async function wizardPoll() {
    try {
      const r = await fetch('api/v1/calibration/session', { cache: 'no-store' });
      if (r.ok) renderWizard(await r.json());
    } catch (e) { /* the health loop notices a dead service */ }
  }
  function renderWizard(w) {
    const st = w.state;
    text('wiz-state', st);
    $('wiz-capture').disabled = !(st === 'capturing' || st === 'solved' || st === 'failed');
    $('wiz-solve').disabled = !(st === 'capturing' || st === 'failed') || w.acceptedFrames < w.minFrames;
    $('wiz-apply').disabled = st !== 'solved';
    $('wiz-cancel').disabled = st === 'idle';
    const cov = w.coverage || { cols: 0, rows: 0, cells: [] };
    const rows = [];
    for (let y = 0; y < cov.rows; ++y) {
      const tr = document.createElement('tr');
      for (let x = 0; x < cov.cols; ++x) {
        const td = document.createElement('td');
        const n = cov.cells[y * cov.cols + x];
        if (n > 0) td.className = 'covered';
        td.title = `${n} corners`;
        tr.appendChild(td);
      }
      rows.push(tr);
    }
    $('wiz-grid').replaceChildren(...rows);
    $('wiz-grid').dataset.covered = String(cov.cells.filter((n) => n > 0).length);
    text('wiz-covered', st === 'idle' ? '—' : `${Math.round((cov.coveredFraction || 0) * 100)}% · ${w.acceptedFrames}/${w.minFrames} frames · ${w.tiltedFrames} tilted`);
    $('wiz-frames').replaceChildren(...(w.frames || []).map((f, i) => {
      const li = document.createElement('li');
      li.textContent = `${f.tags} tags${f.accepted ? '' : ' (not enough)'}${f.tiltDeg == null ? '' : ', tilt ' + Math.round(f.tiltDeg) + '°'}`;
      li.className = f.accepted ? '' : 'rejected';
      li.dataset.tags = String(f.tags);
      li.dataset.index = String(i);
      return li;
    }));
    $('wiz-guidance').replaceChildren(...(w.guidance || []).map((g) => {
      const li = document.createElement('li');
      li.textContent = g;
      return li;
    }));
    if (w.progress) onProgressView(w.progress);
    if (st === 'solved' && w.result) {
      showResult(w.result);
      if ($('wiz-msg').textContent === 'Solving…') message('wiz-msg', true, 'Solved: check the result, then apply.');
    }
    if (st === 'failed' && w.error) { $('calib-result').className = 'error'; text('calib-result', 'Calibration failed: ' + w.error); }
    // One pending poll at most: progress events poll too, and each must not start its own chain.
    clearTimeout(wizardTimer);
    if (st === 'solving') wizardTimer = setTimeout(wizardPoll, 1000);
  }
  function onProgressView(p) {
    $('calib-progress').value = Number(p.percent) || 0;
    text('calib-stage', `${p.stage || ''} ${fmt(p.percent, 0, '%')} ${p.detail || ''}`.trim());
  }
  function showResult(r) {
    const out = $('calib-result');
    out.className = 'okmsg';
    const d = (r.distortion || []).map((k) => Number(k).toFixed(4)).join(', ');
    out.textContent = `RMS ${fmt(r.reprojectionRmsPx, 3, ' px')} · fx ${fmt(r.fx, 1)} fy ${fmt(r.fy, 1)} ` +
      `cx ${fmt(r.cx, 1)} cy ${fmt(r.cy, 1)} · distortion [${d}] · ` +
      `time offset ${r.timeshiftCamImuS == null ? 'not estimated (kept)' : (r.timeshiftCamImuS * 1000).toFixed(2) + ' ms'}`;
    out.dataset.rms = String(r.reprojectionRmsPx);
  }
  $('wiz-start').addEventListener('click', () => wizardAction('Start', async () => {
    renderWizard(await wizardCall('POST', ''));
    text('calib-result', '');
    message('wiz-msg', true, 'Session started: hold the board in front of the camera and capture.');
  }));
  $('wiz-capture').addEventListener('click', () => wizardAction('Capture', async () => {
    const c = await wizardCall('POST', '/capture');
    renderWizard(c.session);
    message('wiz-msg', c.accepted, `Frame ${c.index + 1}: ${c.tagCount} tags` + (c.accepted ? '' : ` — ${c.reason}`));
  }));
  $('wiz-solve').addEventListener('click', () => wizardAction('Solve', async () => {
    renderWizard(await wizardCall('POST', '/solve'));
    message('wiz-msg', true, 'Solving…');
  }));
  $('wiz-apply').addEventListener('click', () => wizardAction('Apply', async () => {
    await wizardCall('POST', '/apply');
    message('wiz-msg', true, 'Calibration applied');
    wizardPoll();
  }));
  $('wiz-cancel').addEventListener('click', () => wizardAction('Cancel', async () => {
    await wizardCall('DELETE', '');
    message('wiz-msg', true, 'Session cancelled');
    wizardPoll();
  }));

  // Any token kept by an older page in localStorage is dropped: it outlived every tab.
  localStorage.removeItem(TOKEN_KEY);
  const kept = sessionStorage.getItem(TOKEN_KEY);
  $('token').value = kept || '';
  $('token-remember').checked = kept !== null;
  $('token-remember').addEventListener('change', rememberToken);
  $('token').addEventListener('change', rememberToken);
  renderParams();
  connect();
  wizardPoll();
})();
