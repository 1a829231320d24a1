// HandStation UI: plain JS against the JSON API. Every value from the server is
// put into the page with textContent, never as HTML.
'use strict';

const state = { me: null, csrf: '', timer: null };
const $ = (id) => document.getElementById(id);

function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === 'class') e.className = v;
    else if (k.startsWith('on')) e.addEventListener(k.slice(2), v);
    else e.setAttribute(k, v);
  }
  for (const c of children) e.append(c instanceof Node ? c : document.createTextNode(String(c ?? '')));
  return e;
}
const badge = (text, cls = text) => el('span', { class: `badge ${cls}`, 'data-state': text }, text.replace('_', ' '));
const utc = (s) => (s || '').replace('T', ' ').replace('Z', '');

function notify(message, kind = 'error') {
  const n = $('notice');
  n.textContent = message;
  n.className = `notice ${kind}`;
  n.hidden = false;
  clearTimeout(notify.timer);
  if (kind === 'ok') notify.timer = setTimeout(() => { n.hidden = true; }, 5000);
}
function clearNotice() { $('notice').hidden = true; }

async function api(method, path, body) {
  const opts = { method, headers: {}, credentials: 'same-origin' };
  if (method !== 'GET') {
    opts.headers['Content-Type'] = 'application/json';
    opts.headers['X-CSRF-Token'] = state.csrf;
    opts.body = JSON.stringify(body ?? {});
  }
  let res;
  try {
    res = await fetch(path, opts);
  } catch (e) {
    throw new Error('The station is not reachable. Check the network and try again.');
  }
  let data = null;
  try { data = await res.json(); } catch (e) { /* not JSON */ }
  if (!res.ok) {
    const err = new Error((data && data.error) || `request failed (${res.status})`);
    err.status = res.status;
    if (res.status === 401 && path !== '/api/login') showLogin(err.message);
    throw err;
  }
  return data;
}

function show(view) {
  for (const id of ['login-view', 'tech-view', 'curator-view', 'admin-view']) $(id).hidden = !view.includes(id);
}

function showLogin(message) {
  state.me = null;
  closeResultViewer();
  closeRegistration();
  clearInterval(state.timer);
  $('user-box').hidden = true;
  show(['login-view']);
  if (message) notify(message === 'not logged in' ? 'Please sign in.' : `Signed out: ${message}.`);
}

function enter(me) {
  state.me = me;
  state.csrf = me.csrf_token;
  $('user-name').textContent = me.username;
  $('user-role').textContent = me.role;
  $('user-box').hidden = false;
  const views = { technician: ['tech-view'], curator: ['curator-view'], admin: ['curator-view', 'admin-view'] }[me.role];
  show(views);
  if (me.role === 'technician') startPreview();
  if (me.role !== 'technician')
    api('GET', '/api/health').then((h) => {
      state.maxUpload = h.max_upload_bytes;
      $('import-limit').textContent = kB(h.max_upload_bytes);
    }).catch(() => { /* the station checks the size anyway */ });
  refresh();
  clearInterval(state.timer);
  state.timer = setInterval(refresh, 1000);
}

async function refresh() {
  if (!state.me) return;
  try {
    if (state.me.role === 'technician') await refreshTechnician();
    else await refreshCurator();
    if (state.me.role === 'admin') await refreshAdmin();
  } catch (e) {
    if (e.status !== 401) notify(e.message);
  }
}

function progressCell(job) {
  if (!job) return el('td', {}, '');
  const p = el('progress', { max: '1', value: String(job.progress) });
  return el('td', { class: 'progress' }, p, el('span', { class: 'progress-text' }, job.state === 'failed' ? job.message : `${Math.round(job.progress * 100)}% ${job.message}`));
}

function resumeButton(job) {
  if (!job || (job.state !== 'interrupted' && job.state !== 'failed')) return '';
  return el('button', { class: 'small ghost', 'data-action': 'resume', onclick: async () => {
    try { await api('POST', `/api/jobs/${job.id}/resume`); notify(`Job ${job.id} resumed.`, 'ok'); refresh(); } catch (e) { notify(e.message); }
  } }, 'Resume');
}
// The quality gate stopped the scan chain: capture again (same session) once the cause is fixed.
function retakeButton(session, job) {
  if (!job || job.kind !== 'capture' || job.state !== 'failed' || session.quality !== 'retake') return '';
  return el('button', { class: 'small', 'data-action': 'retake', onclick: async () => {
    if (!$('posture-ok').checked) { notify('Check the scanning posture with the patient first, then tick the box.'); return; }
    try {
      await api('POST', `/api/jobs/${job.id}/resume`, { rerun_from: 'capture' });
      $('posture-ok').checked = false;
      notify(`Session #${session.id}: capture again.`, 'ok');
      refresh();
    } catch (e) { notify(e.message); }
  } }, 'Retake capture');
}

// ---- live preview: one mosaic of every camera, refreshed about 4 times a second
// (on a slow network: the half-size picture once a second, remembered per browser).
// Latency is measured from the request to the decoded image (window.hsPreviewStats).
const preview = { running: false, paused: false, slow: localStorage.getItem('hs-preview-slow') === '1',
  stats: { frames: 0, latencies_ms: [], width: 0, height: 0 } };
window.hsPreviewStats = preview.stats;
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

function loadImage(img, src) {
  return new Promise((resolve, reject) => {
    img.onload = () => resolve();
    img.onerror = () => reject(new Error('the preview picture did not load'));
    img.src = src;
  });
}

async function startPreview() {
  if (preview.running) return;
  preview.running = true;
  const img = $('preview-img');
  const status = $('preview-status');
  try {
    while (state.me && state.me.role === 'technician' && !preview.paused) {
      const t0 = performance.now();
      try {
        const info = await api('GET', '/api/preview');
        if (preview.paused) return;
        if (!info.available) { status.textContent = info.message; status.dataset.state = 'unavailable'; $('preview-card').classList.add('off'); return; }
        const slow = preview.slow && info.image_small;
        await loadImage(img, slow ? info.image_small : info.image);
        if (preview.paused) return;  // paused while this frame loaded: leave the "paused" line alone
        const ms = performance.now() - t0;
        preview.stats.frames++;
        preview.stats.width = img.naturalWidth;
        preview.stats.height = img.naturalHeight;
        preview.stats.latencies_ms.push(ms);
        if (preview.stats.latencies_ms.length > 200) preview.stats.latencies_ms.shift();
        const failed = info.cameras.filter((c) => !c.ok);
        status.dataset.state = info.paused ? 'paused' : 'live';
        status.textContent = `${info.cameras.length - failed.length}/${info.cameras.length} cameras, frame ${info.frame}, ` +
          `${Math.round(ms)} ms request to picture` + (info.paused ? ' (paused while a capture runs)' : '') +
          (slow ? `; slow network: half size, once a second, ${Math.round(info.bytes_small / 1024)} kB a picture` : '');
        $('preview-failed').textContent = failed.length ? `No picture from ${failed.map((c) => `${c.id} (${c.reason})`).join(', ')}` : '';
        await sleep(Math.max(0, (slow ? 1000 : 250) - (performance.now() - t0)));
      } catch (e) {
        if (e.status === 401 || preview.paused) return;
        status.dataset.state = 'error';
        status.textContent = `Preview: ${e.message}`;
        await sleep(1000);
      }
    }
  } finally {
    preview.running = false;
  }
}

// ---- quality gate verdict of a session, with the failed cameras' pictures
async function openQuality(session) {
  try {
    const q = await api('GET', `/api/sessions/${session.id}/quality`);
    $('quality-session').textContent = `#${session.id} (${session.pseudonym})`;
    const verdict = $('quality-verdict');
    if (!q.available) {
      verdict.replaceChildren(q.message);
      $('quality-reasons').replaceChildren();
      $('quality-thumbs').replaceChildren();
    } else {
      verdict.replaceChildren(badge(q.verdict, q.verdict === 'accept' ? 'done' : 'failed'),
        ` ${q.cameras_checked} cameras checked (${q.source})` + (q.verdict === 'accept' ? '.' : ': retake the capture.'));
      $('quality-reasons').replaceChildren(...q.reasons.map((r) => el('li', {}, r)));
      $('quality-thumbs').replaceChildren(...q.failed.map((c) => el('figure', { 'data-camera': c.id },
        c.image ? el('img', { src: c.image, alt: `camera ${c.id}`, loading: 'lazy' }) : el('div', { class: 'noimg' }, 'no image'),
        el('figcaption', {}, el('strong', {}, c.id), ` ${c.problems.join('; ')}`))));
    }
    $('quality-card').hidden = false;
    $('quality-card').scrollIntoView({ block: 'nearest' });
  } catch (e) { notify(e.message); }
}

// ---- 3D viewer (viewer.js, three.js from /vendor/)
let viewerModule = null;
// The export's hand measurements (export/measurements.json) beside the 3D view;
// each row's tooltip is how it was measured.
const mm = (v) => (typeof v === 'number' ? `${v.toFixed(1)} mm` : '\u2013');
async function showMeasurements(session) {
  const box = $('viewer-measurements');
  box.hidden = true;
  if (!session.measurements) return;
  try {
    const m = await api('GET', `/api/sessions/${session.id}/files/measurements.json`);
    const d = m.definitions || {};
    $('viewer-measured-on').textContent = m.measured_on ? `(${m.measured_on})` : '';
    $('measurements-hand').tBodies[0].replaceChildren(...[
      ['Hand length', m.hand_length_mm, d.hand_length], ['Hand breadth', m.hand_breadth_mm, d.hand_breadth],
      ['Wrist circumference', m.wrist_circumference_mm, d.wrist_circumference],
    ].map(([name, v, how]) => el('tr', { title: how || '' }, el('th', {}, name), el('td', { class: 'mono' }, mm(v)))));
    $('measurements-digits').tBodies[0].replaceChildren(...['thumb', 'index', 'middle', 'ring', 'little']
      .filter((k) => m.digits && m.digits[k]).map((k) => el('tr', { 'data-digit': k },
        el('th', {}, k[0].toUpperCase() + k.slice(1)),
        el('td', { class: 'mono', title: d.digit_length || '' }, mm(m.digits[k].length_mm)),
        el('td', { class: 'mono', title: d.digit_circumference || '' }, mm(m.digits[k].circumference_mm)))));
    box.hidden = false;
  } catch (e) { notify(`measurements: ${e.message}`); }
}

// The session's export, each file with what it is for; downloaded under the
// session's pseudonym so files of different patients do not mix.
const EXPORT_FILES = {
  'fitted_restored.stl': 'fitted model in the patient\'s posture (STL, mm): for the splint',
  'fitted_restored.obj': 'fitted model in the patient\'s posture (OBJ)',
  'fitted_restored.ply': 'fitted model in the patient\'s posture (PLY)',
  'fitted_standard.stl': 'fitted model in the standard posture (STL)',
  'fitted_standard.obj': 'fitted model in the standard posture (OBJ)',
  'fitted_standard.ply': 'fitted model in the standard posture (PLY)',
  'scan.stl': 'the scan mesh (STL, mm)',
  'scan.ply': 'the scan mesh (PLY)',
  'deviation.ply': 'fitted model coloured by its deviation from the scan (PLY)',
  'coefficients.json': 'shape model coefficients',
  'measurements.json': 'hand measurements',
  'report.html': 'the report',
  'report.pdf': 'the report (PDF)',
};
const kB = (n) => (n >= 1 << 20 ? `${(n / (1 << 20)).toFixed(1)} MB` : `${Math.max(1, Math.round(n / 1024))} kB`);
async function showFiles(session) {
  const box = $('viewer-files');
  box.hidden = true;
  try {
    const r = await api('GET', `/api/sessions/${session.id}/files`);
    const files = r.files.filter((f) => EXPORT_FILES[f.name] || /\.(png|json)$/.test(f.name));
    $('files-table').tBodies[0].replaceChildren(...files.map((f) => el('tr', { 'data-file': f.name },
      el('td', {}, el('a', { href: `/api/sessions/${session.id}/files/${f.name}`, download: `${session.pseudonym}_${f.name}`,
        'data-action': 'download' }, f.name)),
      el('td', {}, EXPORT_FILES[f.name] || (f.name.endsWith('.png') ? 'picture' : 'data')),
      el('td', { class: 'mono' }, kB(f.bytes)))));
    box.hidden = files.length === 0;
  } catch (e) { notify(`files: ${e.message}`); }
}

// The viewer first loads the deviation mesh decimated to this many triangles (the
// server's ?faces=, cached on the station); "Full resolution" loads the whole file.
const VIEWER_FACES = 16000;  // kViewerFaces in web/mesh_files.h: the station makes this one when the export is written
async function showResultMesh(session, full) {
  const status = $('viewer-status');
  const button = $('viewer-full');
  button.hidden = true;
  status.dataset.state = 'loading';
  status.textContent = full ? 'Loading the full-resolution mesh ...' : 'Loading the 3D result ...';
  try {
    viewerModule = viewerModule || await import('/viewer.js');
    const url = `/api/sessions/${session.id}/files/deviation.ply${full ? '' : `?faces=${VIEWER_FACES}`}`;
    const r = await viewerModule.openViewer($('viewer-canvas'), url);
    const reduced = r.originalTriangles && r.originalTriangles > r.triangles;
    status.dataset.state = 'ready';
    status.dataset.resolution = reduced ? 'decimated' : 'full';
    status.textContent = `Fitted hand: ${r.vertices} vertices, ${r.triangles} triangles` +
      (reduced ? ` (simplified from ${r.originalTriangles} for a quick view, ${kB(r.bytes)})` : '') +
      (r.colors ? ', coloured by the deviation of the fit from the scan.' : ' (the file has no deviation colours).');
    button.hidden = !reduced;
  } catch (e) {
    status.dataset.state = 'error';
    delete status.dataset.resolution;
    status.textContent = e.message.startsWith('3D viewer') ? e.message : `3D viewer: ${e.message}`;
  }
}
async function openResultViewer(session) {
  if (viewerModule) viewerModule.closeViewer($('viewer-canvas'));
  showMeasurements(session);
  showFiles(session);
  $('viewer-session').textContent = `#${session.id} (${session.pseudonym})`;
  $('viewer-card').hidden = false;
  $('viewer-full').onclick = () => showResultMesh(session, true);
  await showResultMesh(session, false);
  $('viewer-card').scrollIntoView({ block: 'nearest' });
}
function closeResultViewer() {
  if (viewerModule) viewerModule.closeViewer($('viewer-canvas'));
  $('viewer-card').hidden = true;
}

// ---- the registration and its gate (docs/SCAN_SESSION.md): the self-check's verdict and
// reasons, the registered template coloured by hand part inside the translucent scan, and
// "Accept registration" where the self-check stopped the chain before the posture correction.
const VERDICT_CLASS = { ok: 'done', review: 'interrupted', failed: 'failed' };
function registrationButton(sessionId, pseudonym, summary) {
  if (!summary) return '';
  const label = summary.stopped ? `Registration: ${summary.verdict}` : 'Registration';
  return el('button', { class: summary.stopped ? 'small' : 'small ghost', 'data-action': 'registration',
    onclick: () => openRegistration(sessionId, pseudonym) }, label);
}
function showRegistrationText(sessionId, r) {
  const verdict = $('registration-verdict');
  verdict.dataset.verdict = r.verdict;
  verdict.dataset.gate = r.stopped ? 'stopped' : r.accepted ? 'accepted' : 'passed';
  const what = r.accepted ? `; accepted by ${r.accepted.by} (${utc(r.accepted.utc)}): the chain went on.`
    : r.stopped ? ': the chain stopped before the posture correction. Look at the template over the scan: accept it if it ' +
      'fits the hand, or scan again.'
      : '.';
  verdict.replaceChildren(badge(r.verdict, VERDICT_CLASS[r.verdict] || 'pending'),
    ` The registration's self-check says ${r.verdict}${r.chirality ? ` (${r.chirality} hand)` : ''}${what}`);
  $('registration-reasons').replaceChildren(...r.reasons.map((x) => el('li', {}, x)),
    ...r.notes.map((x) => el('li', { class: 'hint' }, `not checked: ${x}`)));
  const accept = $('registration-accept');
  accept.hidden = !r.can_accept;
  accept.onclick = async () => {
    try {
      const out = await api('POST', `/api/sessions/${sessionId}/registration/accept`);
      notify(`Registration of session #${sessionId} accepted: the chain goes on from the posture correction (job #${out.job.id}).`, 'ok');
      showRegistrationText(sessionId, { ...out.registration, can_accept: false });
      refresh();
    } catch (e) { notify(e.message); }
  };
}
async function openRegistration(sessionId, pseudonym) {
  let r;
  try { r = await api('GET', `/api/sessions/${sessionId}/registration`); } catch (e) { notify(e.message); return; }
  if (!r.available) { notify(`Session #${sessionId}: ${r.message}.`); return; }
  $('registration-session').textContent = `#${sessionId} (${pseudonym})`;
  showRegistrationText(sessionId, r);
  $('registration-legend').replaceChildren(...r.parts.map((p) => {
    const swatch = el('span', { class: 'swatch' });
    swatch.style.backgroundColor = `rgb(${p.rgb.join(',')})`;  // through the CSSOM: the CSP allows no style attributes
    return el('div', { class: 'part', 'data-part': p.name }, swatch, p.name);
  }));
  $('registration-card').hidden = false;
  $('registration-card').scrollIntoView({ block: 'nearest' });
  const status = $('registration-status');
  status.dataset.state = 'loading';
  status.textContent = 'Loading the registered template and the scan ...';
  try {
    viewerModule = viewerModule || await import('/viewer.js');
    const [t, scan] = await viewerModule.openViewer($('registration-canvas'), [
      { url: `${r.meshes.template}?faces=${VIEWER_FACES}` },
      { url: `${r.meshes.scan}?faces=${VIEWER_FACES}`, opacity: 0.3, color: 0x9aa4ae }]);
    status.dataset.state = 'ready';
    status.textContent = `Registered template: ${t.triangles} triangles coloured by hand part, inside the translucent scan ` +
      `(${scan.triangles} triangles${scan.originalTriangles > scan.triangles ? ` of ${scan.originalTriangles}` : ''}).`;
  } catch (e) {
    status.dataset.state = 'error';
    status.textContent = e.message.startsWith('3D viewer') ? e.message : `3D viewer: ${e.message}`;
  }
}
function closeRegistration() {
  if (viewerModule) viewerModule.closeViewer($('registration-canvas'));
  $('registration-card').hidden = true;
}

async function refreshTechnician() {
  const [sessions, jobs] = await Promise.all([api('GET', '/api/sessions'), api('GET', '/api/jobs')]);
  const bySession = {};
  for (const j of jobs.jobs) if (j.session_id && !bySession[j.session_id]) bySession[j.session_id] = j;
  const body = $('sessions-table').tBodies[0];
  body.replaceChildren(...sessions.map((s) => {
    const job = bySession[s.id];
    return el('tr', { 'data-session': String(s.id), 'data-pseudonym': s.pseudonym },
      el('td', { class: 'mono' }, `#${s.id}`), el('td', { class: 'mono' }, s.pseudonym), el('td', {}, utc(s.created_utc)),
      el('td', {}, badge(s.stages.capture)),
      el('td', {}, s.quality ? badge(s.quality, s.quality === 'accept' ? 'done' : 'failed') : '',
        s.quality ? el('button', { class: 'small ghost', 'data-action': 'quality', onclick: () => openQuality(s) }, 'Details') : ''),
      progressCell(job),
      el('td', {}, retakeButton(s, job), registrationButton(s.id, s.pseudonym, s.registration), resumeButton(job), s.report
        ? el('a', { class: 'small', href: `/api/sessions/${s.id}/files/report.html`, target: '_blank', 'data-action': 'report' }, 'Report')
        : '', s.deviation
        ? el('button', { class: 'small ghost', 'data-action': 'viewer', onclick: () => openResultViewer(s) }, '3D result')
        : ''));
  }));
  $('sessions-empty').hidden = sessions.length > 0;
}

// Links to a model version's evaluation plots, when its rebuild wrote them.
function modelFiles(m) {
  const files = (m.parameters && m.parameters.files) || [];
  return ['compactness.png', 'generalization.png', 'specificity.png'].filter((f) => files.includes(f)).map((f) =>
    el('a', { class: 'small', href: `/api/models/${m.version}/files/${f}`, target: '_blank', 'data-action': 'curve' },
      f.replace('.png', ' ')));
}

// ---- curator: two model versions' evaluation curves, overlaid
const SVG = 'http://www.w3.org/2000/svg';
function svg(tag, attrs = {}, ...children) {
  const e = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  for (const c of children) e.append(c instanceof Node ? c : document.createTextNode(String(c)));
  return e;
}
function lineChart(name, title, unit, a, b) {
  const w = 340, h = 220, left = 48, right = 10, top = 26, bottom = 34;
  const all = [...a.values, ...b.values].filter(Number.isFinite);
  const n = Math.max(a.values.length, b.values.length, 2);
  let lo = Math.min(...all), hi = Math.max(...all);
  if (!all.length) { lo = 0; hi = 1; }
  if (hi - lo < 1e-9) { lo -= 0.5; hi += 0.5; }
  const x = (i) => left + (i / (n - 1)) * (w - left - right);
  const y = (v) => top + (1 - (v - lo) / (hi - lo)) * (h - top - bottom);
  const line = (series, cls) => svg('polyline', { class: cls, 'data-points': String(series.values.length),
    points: series.values.map((v, i) => `${x(i).toFixed(1)},${y(v).toFixed(1)}`).join(' ') });
  return svg('svg', { viewBox: `0 0 ${w} ${h}`, width: String(w), height: String(h), class: 'chart', 'data-chart': name },
    svg('text', { x: String(left), y: '16', class: 'chart-title' }, title),
    svg('line', { x1: String(left), y1: String(h - bottom), x2: String(w - right), y2: String(h - bottom), class: 'axis' }),
    svg('line', { x1: String(left), y1: String(top), x2: String(left), y2: String(h - bottom), class: 'axis' }),
    svg('text', { x: String(left - 4), y: String(top + 4), class: 'tick', 'text-anchor': 'end' }, `${+hi.toPrecision(3)}`),
    svg('text', { x: String(left - 4), y: String(h - bottom), class: 'tick', 'text-anchor': 'end' }, `${+lo.toPrecision(3)}`),
    svg('text', { x: String(left), y: String(h - bottom + 14), class: 'tick' }, '1'),
    svg('text', { x: String(w - right), y: String(h - bottom + 14), class: 'tick', 'text-anchor': 'end' }, String(n)),
    svg('text', { x: String((left + w) / 2), y: String(h - 4), class: 'tick', 'text-anchor': 'middle' }, `components${unit ? `; ${unit}` : ''}`),
    line(a, 'series-a'), line(b, 'series-b'),
    ...[[a, 'series-a'], [b, 'series-b']].flatMap(([series, cls]) => series.values.map((v, i) =>
      svg('circle', { class: `dot ${cls}`, cx: x(i).toFixed(1), cy: y(v).toFixed(1), r: '2.5' }, svg('title', {}, `${i + 1}: ${v}`)))));
}
async function compareModels(ev) {
  ev.preventDefault();
  try {
    const r = await api('GET', `/api/models/compare?a=${encodeURIComponent($('compare-a').value)}&b=${encodeURIComponent($('compare-b').value)}`);
    const label = (m) => `v${m.version} (${m.num_shapes} scan${m.num_shapes === 1 ? '' : 's'}, ${m.status.replace('_', ' ')})`;
    const charts = [['compactness', 'Compactness', 'fraction of variance', 'compactness'],
      ['generalization', 'Generalization (leave one out)', 'mm', 'generalization_mean_mm'],
      ['specificity', 'Specificity', 'mm', 'specificity_mean_mm']];
    $('compare-charts').replaceChildren(
      el('p', { class: 'legend-line' }, el('span', { class: 'key a' }, ''), label(r.a), '  ', el('span', { class: 'key b' }, ''), label(r.b)),
      ...charts.map(([name, title, unit, key]) => lineChart(name, title, unit, { values: r.a[key] }, { values: r.b[key] })));
  } catch (e) { notify(e.message); }
}
function fillCompareChoices(models) {
  const versions = models.map((m) => String(m.version));
  for (const [id, fallback] of [['compare-a', versions[1] ?? versions[0]], ['compare-b', versions[0]]]) {
    const sel = $(id);
    const keep = versions.includes(sel.value) ? sel.value : fallback;
    if ([...sel.options].map((o) => o.value).join() !== versions.join())
      sel.replaceChildren(...versions.map((v) => el('option', { value: v }, `v${v}`)));
    if (keep !== undefined) sel.value = keep;
  }
  $('compare-go').disabled = versions.length < 2;
}

// The curator's import of an external scan mesh: multipart upload of one part "mesh".
function fillImportChoices(subjects) {
  const sel = $('import-subject');
  const open = subjects.filter((s) => s.consent !== 'withdrawn');
  const keep = sel.value;
  if ([...sel.options].map((o) => o.value).join() !== open.map((s) => String(s.id)).join())
    sel.replaceChildren(...open.map((s) => el('option', { value: String(s.id) }, s.pseudonym)));
  if (open.some((s) => String(s.id) === keep)) sel.value = keep;
  $('import-go').disabled = open.length === 0;
}
async function importScan(ev) {
  ev.preventDefault();
  const file = $('import-file').files[0];
  const subject = $('import-subject').value;
  if (!file || !subject) return;
  // Refused here already when too large: the station answers 413 too, but a browser may not show it mid-upload.
  if (state.maxUpload && file.size > state.maxUpload) {
    notify(`${file.name} is ${kB(file.size)}: the station takes at most ${kB(state.maxUpload)}.`);
    return;
  }
  const form = new FormData();
  form.append('mesh', file);
  form.append('units', $('import-units').value);
  $('import-go').disabled = true;
  try {
    let res;
    try {
      res = await fetch(`/api/subjects/${subject}/scans`, { method: 'POST', body: form, credentials: 'same-origin',
        headers: { 'X-CSRF-Token': state.csrf } });
    } catch (e) { throw new Error('The station is not reachable. Check the network and try again.'); }
    let data = null;
    try { data = await res.json(); } catch (e) { /* not JSON */ }
    if (!res.ok) throw new Error((data && data.error) || `import failed (${res.status})`);
    notify(`Imported ${data.scan.opaque_id} for ${data.scan.pseudonym}: ${data.mesh.format.toUpperCase()}, ` +
      `${data.mesh.vertices} vertices, ${data.mesh.faces} triangles, in ${data.mesh.units}` +
      (data.job ? `; registration to the template ${data.job.state} (job #${data.job.id}).` : '.'), 'ok');
    $('import-form').reset();
    refresh();
  } catch (e) { notify(`Import: ${e.message}`); } finally { $('import-go').disabled = false; }
}

// Where an imported scan is on its way to the template (its registration job); null for captured scans.
const registrationLabels = { queued: 'queued', running: 'registering', registered: 'registered', failed: 'registration failed',
  interrupted: 'interrupted', unavailable: 'not registered' };
function registrationState(scan) {
  const r = scan.registration;
  if (!r) return '';
  const cls = { registered: 'done', unavailable: 'pending' }[r.state] || r.state;
  const out = el('div', { class: 'registration', 'data-registration': r.state }, badge(registrationLabels[r.state] || r.state, cls));
  if (r.state === 'running' || r.state === 'queued')
    out.append(el('span', { class: 'progress-text' }, `${Math.round((r.progress || 0) * 100)}% ${r.message || ''}`));
  else if (r.state === 'failed') out.append(el('div', { class: 'error-text', 'data-role': 'registration-error' }, r.error || r.message));
  else if (r.state !== 'registered') out.append(el('div', { class: 'hint' }, r.message || ''));
  if (r.check) out.append(' ', registrationButton(scan.session_id, scan.pseudonym, r.check));
  return out;
}

async function refreshCurator() {
  const [subjects, scans, models, jobs] = await Promise.all([
    api('GET', '/api/subjects'), api('GET', '/api/scans'), api('GET', '/api/models'), api('GET', '/api/jobs')]);
  $('models-table').tBodies[0].replaceChildren(...models.map((m) => el('tr', { 'data-version': String(m.version) },
    el('td', { class: 'mono' }, `v${m.version}`), el('td', {}, badge(m.status)), el('td', {}, m.scan_ids.length),
    el('td', {}, utc(m.created_utc)), el('td', {}, m.status_reason), el('td', {}, ...modelFiles(m)))));
  $('models-empty').hidden = models.length > 0;
  fillCompareChoices(models);

  $('scans-table').tBodies[0].replaceChildren(...scans.map((s) => {
    const training = el('input', { type: 'checkbox', 'aria-label': `training set ${s.opaque_id}`, 'data-action': 'training' });
    training.checked = s.in_training_set;
    training.disabled = s.retired || (s.source === 'import' && !s.has_mesh);  // an import joins once registered
    training.addEventListener('change', async () => {
      try { await api('POST', `/api/scans/${s.id}/training`, { in: training.checked }); refresh(); } catch (e) { training.checked = !training.checked; notify(e.message); }
    });
    const retire = s.retired ? '' : el('button', { class: 'small danger', 'data-action': 'retire', onclick: () => openRetire(s) }, 'Retire');
    return el('tr', { 'data-scan': s.opaque_id, 'data-pseudonym': s.pseudonym, class: s.retired ? 'retired' : '' },
      el('td', { class: 'mono' }, s.opaque_id, s.source === 'import' ? el('span', { class: 'hint', 'data-source': 'import' }, ' imported') : ''),
      el('td', { class: 'mono' }, s.pseudonym), el('td', {}, utc(s.created_utc)),
      el('td', { title: s.retired_reason }, s.retired ? badge('retired') : badge('active', 'done'), registrationState(s)),
      el('td', {}, el('label', { class: 'inline' }, training)), el('td', {}, retire));
  }));
  $('scans-empty').hidden = scans.length > 0;

  $('subjects-table').tBodies[0].replaceChildren(...subjects.map((s) => {
    const sel = el('select', { 'aria-label': `consent ${s.pseudonym}`, 'data-action': 'consent' },
      ...['pending', 'given', 'withdrawn'].map((c) => el('option', { value: c }, c)));
    sel.value = s.consent;
    sel.addEventListener('change', async () => {
      if (sel.value === 'withdrawn' && !confirm(`Withdraw consent for ${s.pseudonym}? All of their scans are retired.`)) { sel.value = s.consent; return; }
      try { await api('POST', `/api/subjects/${s.id}/consent`, { consent: sel.value, note: 'set in the curator view' }); refresh(); } catch (e) { notify(e.message); }
    });
    return el('tr', { 'data-pseudonym': s.pseudonym }, el('td', { class: 'mono' }, s.pseudonym), el('td', {}, badge(s.consent)),
      el('td', {}, s.num_scans), el('td', {}, utc(s.created_utc)), el('td', {}, sel));
  }));
  $('subjects-empty').hidden = subjects.length > 0;
  fillImportChoices(subjects);

  const q = jobs.queue;
  $('queue-state').textContent = `Queue: ${q.running} running, ${q.waiting} waiting (${q.workers} workers, room for ${q.capacity}).`;
  $('jobs-table').tBodies[0].replaceChildren(...jobs.jobs.slice(0, 15).map((j) => el('tr', { 'data-job': String(j.id) },
    el('td', { class: 'mono' }, `#${j.id}`), el('td', {}, j.kind), el('td', {}, j.owner), el('td', {}, badge(j.state)),
    progressCell(j), el('td', {}, resumeButton(j)))));
}

async function refreshAdmin() {
  const [accounts, audit] = await Promise.all([api('GET', '/api/accounts'), api('GET', '/api/audit')]);
  $('accounts-table').tBodies[0].replaceChildren(...accounts.map((a) => el('tr', { 'data-username': a.username },
    el('td', {}, a.username), el('td', {}, a.role), el('td', {}, badge(a.disabled ? 'disabled' : 'active', a.disabled ? 'failed' : 'done')),
    el('td', {}, a.username === state.me.username ? '' : el('button', { class: 'small ghost', 'data-action': a.disabled ? 'enable' : 'disable',
      onclick: async () => {
        try {
          await api('POST', `/api/accounts/${a.id}/disabled`, { disabled: !a.disabled });
          notify(`Account ${a.username} ${a.disabled ? 'enabled' : 'disabled: its sign-ins have ended'}.`, 'ok');
          refresh();
        } catch (e) { notify(e.message); }
      } }, a.disabled ? 'Enable' : 'Disable')))));
  $('audit-table').tBodies[0].replaceChildren(...audit.slice(0, 50).map((a) => el('tr', {},
    el('td', {}, utc(a.at_utc)), el('td', {}, a.actor), el('td', { class: 'mono' }, a.action),
    el('td', {}, a.subject_id || ''), el('td', {}, a.details))));
}

let retiring = null;
function openRetire(scan) {
  retiring = scan;
  $('retire-scan').textContent = scan.opaque_id;
  $('retire-reason').value = '';
  $('retire-dialog').showModal();
}

document.addEventListener('DOMContentLoaded', async () => {
  $('login-form').addEventListener('submit', async (ev) => {
    ev.preventDefault();
    clearNotice();
    try {
      const me = await api('POST', '/api/login', { username: $('login-user').value, password: $('login-pass').value });
      $('login-pass').value = '';
      enter(me);
    } catch (e) { notify(e.message); }
  });
  $('password-open').addEventListener('click', () => {
    $('password-current').value = '';
    $('password-new').value = '';
    $('password-error').textContent = '';
    $('password-dialog').showModal();
  });
  $('password-form').addEventListener('submit', async (ev) => {
    if (ev.submitter && ev.submitter.value === 'cancel') return;
    ev.preventDefault();
    try {
      await api('POST', '/api/me/password', { current_password: $('password-current').value, new_password: $('password-new').value });
      $('password-dialog').close();
      notify('Password changed; your other sign-ins have ended.', 'ok');
    } catch (e) { $('password-error').textContent = e.message; }
  });
  $('logout').addEventListener('click', async () => {
    try { await api('POST', '/api/logout'); } catch (e) { /* already gone */ }
    showLogin();
    notify('Signed out.', 'ok');
  });
  $('session-form').addEventListener('submit', async (ev) => {
    ev.preventDefault();
    if (!$('posture-ok').checked) { notify('Check the scanning posture with the patient first, then tick the box.'); return; }
    try {
      const r = await api('POST', '/api/sessions', { pseudonym: $('pseudonym').value.trim(), consent: $('consent').value });
      notify(`Session #${r.session.id} started for ${r.session.pseudonym}: capture queued.`, 'ok');
      $('pseudonym').value = '';
      $('posture-ok').checked = false;
      refresh();
    } catch (e) { notify(e.message); }
  });
  $('preview-slow').checked = preview.slow;
  $('preview-slow').addEventListener('change', (e) => {
    preview.slow = e.target.checked;
    localStorage.setItem('hs-preview-slow', preview.slow ? '1' : '0');
  });
  $('preview-toggle').addEventListener('click', () => {
    preview.paused = !preview.paused;
    $('preview-toggle').textContent = preview.paused ? 'Resume' : 'Pause';
    if (preview.paused) { $('preview-status').textContent = 'Preview paused.'; $('preview-status').dataset.state = 'stopped'; } else startPreview();
  });
  $('quality-close').addEventListener('click', () => { $('quality-card').hidden = true; });
  $('viewer-close').addEventListener('click', closeResultViewer);
  $('registration-close').addEventListener('click', closeRegistration);
  $('compare-form').addEventListener('submit', compareModels);
  $('import-form').addEventListener('submit', importScan);
  $('rebuild').addEventListener('click', async () => {
    try { const j = await api('POST', '/api/models/rebuild'); notify(`Model rebuild queued (job #${j.id}).`, 'ok'); refresh(); } catch (e) { notify(e.message); }
  });
  $('export').addEventListener('click', async () => {
    try {
      const r = await api('POST', '/api/export');
      notify(`Exported ${r.num_exported} scan(s) to ${r.folder}` + (r.skipped.length ? `; ${r.skipped.length} skipped (${r.skipped[0]})` : '') + '.', 'ok');
    } catch (e) { notify(e.message); }
  });
  $('account-form').addEventListener('submit', async (ev) => {
    ev.preventDefault();
    try {
      await api('POST', '/api/accounts', { username: $('acc-user').value, password: $('acc-pass').value, role: $('acc-role').value });
      notify(`Account ${$('acc-user').value} added.`, 'ok');
      $('acc-pass').value = '';
      refresh();
    } catch (e) { notify(e.message); }
  });
  $('retire-form').addEventListener('submit', async (ev) => {
    if (ev.submitter && ev.submitter.value !== 'confirm') return;
    ev.preventDefault();
    const reason = $('retire-reason').value.trim();
    if (!reason) { $('retire-reason').focus(); return; }
    try {
      const r = await api('POST', `/api/scans/${retiring.id}/retire`, { reason });
      $('retire-dialog').close();
      const flagged = r.models_flagged.length ? `models ${r.models_flagged.map((v) => 'v' + v).join(', ')} flagged for rebuild` : 'no model was built from it';
      notify(`Scan ${retiring.opaque_id} retired; ${flagged}.`, 'ok');
      refresh();
    } catch (e) { $('retire-dialog').close(); notify(e.message); }
  });
  try { enter(await api('GET', '/api/me')); } catch (e) { showLogin(); }
});
