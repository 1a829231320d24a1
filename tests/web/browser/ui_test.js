// End to end in real headless Chromium: `handstation serve` on a temporary data
// folder with a 4-camera simulated rig (cam03 overexposed, so the quality gate
// says retake); technicians watch the live preview, follow the posture guide,
// start sessions, see the quality verdict with the failed camera's picture and
// the 3D result; a curator adds the scans to the training set, rebuilds the
// model, retires a scan and compares two model versions.
'use strict';
const fs = require('fs');
const os = require('os');
const path = require('path');
const h = require('./harness');
const { check, assert } = h;

const [exe, work] = process.argv.slice(2);
const data = fs.mkdtempSync(path.join(os.tmpdir(), 'hs_browser_'));

function addAccount(user, role, password) {
  h.handstation(exe, ['account', 'add', '--data', data, '--username', user, '--role', role], password + '\n');
}

function startServer() {
  const rig = path.join(data, 'rig-sim-4.yaml');
  fs.writeFileSync(rig, [
    'id: sim-4-browser-test',
    'calibration_id: nominal',
    'defaults: {backend: sim, width: 320, height: 240, pixel_format: Mono8, exposure_us: 8000, gain_db: 0, trigger: software}',
    'cameras:',
    ...[0, 1, 2].map((i) => `  - {id: cam0${i}, address: cam0${i}}`),
    '  - {id: cam03, address: cam03, exposure_us: 40000}',
    ''].join('\n'));
  return h.startServer(exe, ['--data', data, '--port', '0', '--rig', rig, '--workers', '2']);
}

// What the scan chain's export writes for the viewer (export/deviation.ply): here a
// small octahedron whose vertex colours run from blue (fit inside) to red (outside),
// with double coordinates as core/'s PLY writer writes them.
function writeDeviationPly(sessionId) {
  const folder = path.join(data, 'captures', `session_${sessionId}`, 'export');
  fs.mkdirSync(folder, { recursive: true });
  const v = [[40, 0, 0, 255, 0, 0], [-40, 0, 0, 0, 0, 255], [0, 60, 0, 255, 255, 255], [0, -60, 0, 255, 128, 128],
    [0, 0, 25, 128, 128, 255], [0, 0, -25, 255, 0, 0]];
  const f = [[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]];
  fs.writeFileSync(path.join(folder, 'deviation.ply'), ['ply', 'format ascii 1.0', `element vertex ${v.length}`,
    'property double x', 'property double y', 'property double z', 'property uchar red', 'property uchar green', 'property uchar blue',
    `element face ${f.length}`, 'property list uchar int vertex_indices', 'end_header',
    ...v.map((p) => p.join(' ')), ...f.map((t) => `3 ${t.join(' ')}`), ''].join('\n'));
  // export/measurements.json as station/'s measure stage writes it (figures of a main-job hand).
  const digit = (length_mm, circumference_mm) => ({ length_mm, circumference_mm });
  fs.writeFileSync(path.join(folder, 'measurements.json'), JSON.stringify({
    definitions: { hand_length: 'wrist centre to middle fingertip along the middle digit\'s bones' },
    digits: { index: digit(89.634, 67.359), little: digit(77.243, 58.408), middle: digit(99.866, 65.566),
      ring: digit(91.002, 60.462), thumb: digit(65.859, 68.228) },
    hand_breadth_mm: 65.159, hand_length_mm: 195.147, measured_on: 'fitted model, standard posture',
    wrist_circumference_mm: 154.173 }));
}

// A finer deviation mesh, large enough that the viewer first shows it decimated: an
// octahedron subdivided 6 times onto a sphere of radius 60 mm (32 768 triangles), red on
// the +x side, blue on the -x side (the viewer looks along -z: both in view).
const SPHERE_TRIANGLES = 32768;
function writeDeviationSphere(sessionId) {
  const v = [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]];
  let f = [[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]];
  for (let level = 0; level < 6; level++) {
    const mid = new Map();
    const midpoint = (a, b) => {
      const key = a < b ? `${a},${b}` : `${b},${a}`;
      if (!mid.has(key)) {
        const p = v[a].map((x, k) => x + v[b][k]);
        const n = Math.hypot(...p);
        v.push(p.map((x) => x / n));
        mid.set(key, v.length - 1);
      }
      return mid.get(key);
    };
    f = f.flatMap(([a, b, c]) => {
      const ab = midpoint(a, b), bc = midpoint(b, c), ca = midpoint(c, a);
      return [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]];
    });
  }
  const folder = path.join(data, 'captures', `session_${sessionId}`, 'export');
  const red = (x) => Math.round(255 * (x + 1) / 2);
  fs.writeFileSync(path.join(folder, 'deviation.ply'), ['ply', 'format ascii 1.0', `element vertex ${v.length}`,
    'property double x', 'property double y', 'property double z', 'property uchar red', 'property uchar green', 'property uchar blue',
    `element face ${f.length}`, 'property list uchar int vertex_indices', 'end_header',
    ...v.map(([x, y, z]) => `${60 * x} ${60 * y} ${60 * z} ${red(x)} 0 ${255 - red(x)}`), ...f.map((t) => `3 ${t.join(' ')}`), ''].join('\n'));
}

async function httpStatus(url) {
  return new Promise((resolve) => {
    require('http').get(url, (res) => { res.resume(); resolve(res.statusCode); }).on('error', () => resolve(0));
  });
}

const logIn = h.logIn;

h.run(async () => {
  addAccount('tina', 'technician', 'tina-password');
  addAccount('tom', 'technician', 'tom-password');
  addAccount('cora', 'curator', 'cora-password');
  addAccount('ada', 'admin', 'ada-password');
  let station = await startServer();
  const { url } = station;
  const browser = await h.launchBrowser();
  try {
    await check('a wrong password is refused with a clear message', async () => {
      const page = await logIn(browser, url, 'tina', 'not-her-password');
      await page.waitForSelector('#notice.error:has-text("wrong username or password")', { timeout: 10000 });
      assert(await page.isVisible('#login-view'), 'login form not shown');
      await page.context().close();
    });

    const tina = await logIn(browser, url, 'tina', 'tina-password');
    const tom = await logIn(browser, url, 'tom', 'tom-password');
    await check('technicians see the technician page', async () => {
      for (const p of [tina, tom]) {
        await p.waitForSelector('#tech-view', { state: 'visible', timeout: 10000 });
        assert((await p.textContent('#user-role')) === 'technician', 'role shown');
        assert(!(await p.isVisible('#curator-view')), 'curator page shown to a technician');
      }
    });

    await check('the technician sees the live preview mosaic of every camera refreshing', async () => {
      await tina.waitForSelector('#preview-status[data-state="live"]', { timeout: 15000 });
      await tina.waitForFunction(() => window.hsPreviewStats.frames >= 6, null, { timeout: 20000 });
      const { w, h, frames, lat } = await tina.evaluate(() => ({ w: window.hsPreviewStats.width, h: window.hsPreviewStats.height,
        frames: window.hsPreviewStats.frames, lat: window.hsPreviewStats.latencies_ms.slice() }));
      assert(w === 4 * 128 && h === 96, `mosaic is ${w}x${h}, expected 4 tiles of 128x96`);
      assert(/4\/4 cameras, frame \d+/.test(await tina.textContent('#preview-status')), 'camera count shown');
      lat.sort((a, b) => a - b);
      console.log(`# preview: ${frames} frames, request to picture median ${lat[lat.length >> 1].toFixed(1)} ms, ` +
        `worst ${lat[lat.length - 1].toFixed(1)} ms (4 cameras, Chromium)`);
      await tina.click('#preview-toggle');
      await tina.waitForSelector('#preview-status[data-state="stopped"]');
      await tina.click('#preview-toggle');
      await tina.waitForSelector('#preview-status[data-state="live"]', { timeout: 10000 });
      // A slow network: the half-size picture, once a second; and back.
      await tina.check('#preview-slow');
      await tina.waitForFunction(() => window.hsPreviewStats.width === 2 * 128 && window.hsPreviewStats.height === 48,
        null, { timeout: 10000 });
      const slowLine = await tina.textContent('#preview-status');
      assert(/slow network: half size, once a second, \d+ kB/.test(slowLine), `status: ${slowLine}`);
      await tina.uncheck('#preview-slow');
      await tina.waitForFunction(() => window.hsPreviewStats.width === 4 * 128, null, { timeout: 10000 });
    });

    await check('the posture guide is shown and must be confirmed before a capture', async () => {
      assert(await tina.isVisible('#posture-card'), 'no posture guide');
      assert(await tina.evaluate(() => document.querySelector('#posture-card img').naturalWidth > 0), 'posture picture missing');
      assert((await tina.$$('#posture-card li')).length >= 4, 'posture instructions missing');
      await tina.fill('#pseudonym', 'PW-0000');
      await tina.click('#start-session');
      await tina.waitForSelector('#notice.error:has-text("Check the scanning posture")', { timeout: 5000 });
      assert((await tina.$$('tr[data-pseudonym="PW-0000"]')).length === 0, 'a session started without the posture check');
      await tina.fill('#pseudonym', '');
    });

    await check('two technicians start sessions at once and see capture finish', async () => {
      await tina.check('#posture-ok');
      await tom.check('#posture-ok');
      await tina.fill('#pseudonym', 'PW-0001');
      await tina.selectOption('#consent', 'given');
      await tom.fill('#pseudonym', 'PW-0002');
      await tom.selectOption('#consent', 'given');
      await Promise.all([tina.click('#start-session'), tom.click('#start-session')]);
      await tina.waitForSelector('#notice.ok:has-text("started for PW-0001")', { timeout: 10000 });
      await tina.waitForSelector('tr[data-pseudonym="PW-0001"] .badge[data-state="done"]', { timeout: 30000 });
      await tom.waitForSelector('tr[data-pseudonym="PW-0002"] .badge[data-state="done"]', { timeout: 30000 });
      assert((await tina.$$('tr[data-pseudonym="PW-0002"]')).length === 0, "tina sees tom's session");
      // A capture-only station (no model) writes no report, so it offers none.
      assert((await tina.$$('tr[data-pseudonym="PW-0001"] a[data-action="report"]')).length === 0, 'report link without a report');
      await tina.screenshot({ path: path.join(work, 'technician.png'), fullPage: true });
    });

    await check('the quality verdict shows the reasons and the failed camera\'s picture', async () => {
      await tina.waitForSelector('tr[data-pseudonym="PW-0001"] .badge[data-state="retake"]', { timeout: 10000 });
      await tina.click('tr[data-pseudonym="PW-0001"] button[data-action="quality"]');
      await tina.waitForSelector('#quality-card:not([hidden]) #quality-verdict .badge[data-state="retake"]', { timeout: 10000 });
      assert((await tina.$$('#quality-reasons li')).length >= 1, 'no reasons listed');
      await tina.waitForFunction(() => document.querySelector('#quality-thumbs figure[data-camera="cam03"] img')?.naturalWidth > 0,
        null, { timeout: 10000 });
      assert((await tina.textContent('#quality-thumbs figure[data-camera="cam03"] figcaption')).includes('cam03'), 'caption');
      assert((await tina.$$('#quality-thumbs figure')).length === 1, 'only cam03 failed');
      const stolen = await tom.evaluate(async (u) => (await fetch(u)).status,
        await tina.getAttribute('#quality-thumbs figure[data-camera="cam03"] img', 'src'));
      assert(stolen === 404, `another technician got ${stolen} for the picture`);
      await tina.screenshot({ path: path.join(work, 'quality.png'), fullPage: true });
      await tina.click('#quality-close');
    });

    await check('the 3D viewer shows the deviation mesh with a legend and the hand measurements', async () => {
      const id = await tina.getAttribute('tr[data-pseudonym="PW-0001"]', 'data-session');
      writeDeviationPly(id);
      await tina.waitForSelector('tr[data-pseudonym="PW-0001"] button[data-action="viewer"]', { timeout: 10000 });
      await tina.click('tr[data-pseudonym="PW-0001"] button[data-action="viewer"]');
      // The measurements need no WebGL: shown with or without three.js.
      await tina.waitForSelector('#viewer-measurements:not([hidden])', { timeout: 10000 });
      const hand = await tina.textContent('#measurements-hand');
      assert(/Hand length\s*195\.1 mm/.test(hand) && /Wrist circumference\s*154\.2 mm/.test(hand), `hand: ${hand}`);
      const digits = await tina.$$eval('#measurements-digits tbody tr', (rows) => rows.map((r) => r.textContent));
      assert(digits.length === 5 && /^Thumb\s*65\.9 mm\s*68\.2 mm$/.test(digits[0]), `digits: ${digits.join(' | ')}`);
      assert((await tina.getAttribute('#measurements-hand tr', 'title')).includes('middle fingertip'), 'no definition tooltip');
      await tina.waitForSelector('#viewer-status:not([data-state="loading"])', { timeout: 20000 });
      const status = await tina.textContent('#viewer-status');
      if ((await httpStatus(`${url}/vendor/three/package.json`)) !== 200) {
        assert(/three\.js is not installed/.test(status), `without three.js the viewer said: ${status}`);
        console.log('# three.js not installed (build target web_vendor): checked the viewer says so');
        return;
      }
      assert((await tina.getAttribute('#viewer-status', 'data-state')) === 'ready', `viewer: ${status}`);
      assert(status.includes('6 vertices, 8 triangles'), status);
      assert(await tina.isHidden('#viewer-full'), 'a mesh this small is shown whole: no "Full resolution"');
      assert((await tina.textContent('.legend')).includes('1 mm'), 'legend');
      // Red and blue pixels on the canvas: the mesh is drawn with its vertex colours.
      const px = await h.viewerPixels(tina);
      assert(px.red > 50 && px.blue > 50, `canvas pixels red ${px.red}, blue ${px.blue}`);
      const before = await tina.evaluate(() => document.querySelector('#viewer-canvas canvas').toDataURL());
      const box = await tina.$('#viewer-canvas canvas').then((e) => e.boundingBox());
      await tina.mouse.move(box.x + box.width / 2, box.y + box.height / 2);
      await tina.mouse.down();
      await tina.mouse.move(box.x + box.width / 2 + 120, box.y + box.height / 2 + 30, { steps: 5 });
      await tina.mouse.up();
      const after = await tina.evaluate(() => document.querySelector('#viewer-canvas canvas').toDataURL());
      assert(before !== after, 'dragging did not rotate the view');
      await tina.screenshot({ path: path.join(work, 'viewer.png'), fullPage: true });
    });

    await check('a large deviation mesh is shown decimated first, then at full resolution on request', async () => {
      const id = await tina.getAttribute('tr[data-pseudonym="PW-0001"]', 'data-session');
      if ((await httpStatus(`${url}/vendor/three/package.json`)) !== 200) {
        console.log('# three.js not installed (build target web_vendor): the decimated view is not checked');
        return;
      }
      writeDeviationSphere(id);
      await tina.click('#viewer-close');
      const t0 = Date.now();
      await tina.click('tr[data-pseudonym="PW-0001"] button[data-action="viewer"]');
      await tina.waitForSelector('#viewer-status[data-state="ready"][data-resolution="decimated"]', { timeout: 30000 });
      const quick = await tina.textContent('#viewer-status');
      const quickMs = Date.now() - t0;
      const triangles = Number((/(\d+) triangles/.exec(quick) || ['', '0'])[1]);
      assert(triangles > 15000 && triangles <= 16000, `decimated view: ${quick}`);
      assert(quick.includes(`simplified from ${SPHERE_TRIANGLES}`), quick);
      let px = await h.viewerPixels(tina);
      assert(px.red > 50 && px.blue > 50 && px.drawn > 0.05, `decimated view: red ${px.red}, blue ${px.blue}, drawn ${px.drawn}`);
      const t1 = Date.now();
      await tina.click('#viewer-full');
      await tina.waitForSelector('#viewer-status[data-state="ready"][data-resolution="full"]', { timeout: 30000 });
      const full = await tina.textContent('#viewer-status');
      assert(full.includes(`${SPHERE_TRIANGLES} triangles`), `full view: ${full}`);
      assert(await tina.isHidden('#viewer-full'), 'the full view still offers "Full resolution"');
      px = await h.viewerPixels(tina);
      assert(px.red > 50 && px.blue > 50, `full view: red ${px.red}, blue ${px.blue}`);
      console.log(`# viewer: decimated view ${quickMs} ms after the click (${quick.trim()}); full view ${Date.now() - t1} ms after "Full resolution"`);
      await tina.click('#viewer-close');
    });

    const cora = await logIn(browser, url, 'cora', 'cora-password');
    await check('the curator sees subjects with consent and the scans', async () => {
      await cora.waitForSelector('#curator-view', { state: 'visible', timeout: 10000 });
      await cora.waitForSelector('#subjects-table tr[data-pseudonym="PW-0001"] .badge[data-state="given"]', { timeout: 10000 });
      await cora.waitForSelector('#scans-table tr[data-pseudonym="PW-0002"]', { timeout: 10000 });
    });

    await check('the curator adds both scans to the training set and rebuilds the model', async () => {
      for (const p of ['PW-0001', 'PW-0002']) {
        await cora.check(`#scans-table tr[data-pseudonym="${p}"] input[data-action="training"]`);
        await cora.waitForFunction((sel) => document.querySelector(sel)?.checked,
          `#scans-table tr[data-pseudonym="${p}"] input[data-action="training"]`);
      }
      await cora.waitForTimeout(1200);  // one refresh, so the boxes reflect the server
      await cora.click('#rebuild');
      await cora.waitForSelector('#notice.ok:has-text("Model rebuild queued")', { timeout: 10000 });
      await cora.waitForSelector('#models-table tr[data-version="1"] .badge[data-state="current"]', { timeout: 30000 });
    });

    await check('retiring a scan flags the model for rebuild', async () => {
      await cora.click('#scans-table tr[data-pseudonym="PW-0001"] button[data-action="retire"]');
      await cora.fill('#retire-reason', 'consent withdrawn by the patient');
      await cora.click('#retire-confirm');
      await cora.waitForSelector('#notice.ok:has-text("v1 flagged for rebuild")', { timeout: 10000 });
      await cora.waitForSelector('#models-table tr[data-version="1"] .badge[data-state="needs_rebuild"]', { timeout: 10000 });
      await cora.waitForSelector('#scans-table tr[data-pseudonym="PW-0001"] .badge[data-state="retired"]', { timeout: 10000 });
      assert(await cora.isDisabled('#scans-table tr[data-pseudonym="PW-0001"] input[data-action="training"]'), 'retired scan still selectable');
      await cora.screenshot({ path: path.join(work, 'curator.png'), fullPage: true });
    });

    await check('a technician cannot reach the curator API from the browser', async () => {
      const status = await tina.evaluate(async () => (await fetch('/api/scans')).status);
      assert(status === 403, `GET /api/scans as technician gave ${status}`);
      const noCsrf = await tina.evaluate(async () => (await fetch('/api/sessions', {
        method: 'POST', headers: { 'Content-Type': 'application/json' }, body: '{"pseudonym":"X-1"}' })).status);
      assert(noCsrf === 403, `POST without CSRF token gave ${noCsrf}`);
    });

    await check('a changed password needs the current one and signs out the other browser', async () => {
      const elsewhere = await logIn(browser, url, 'tom', 'tom-password');
      await elsewhere.waitForSelector('#tech-view', { state: 'visible', timeout: 10000 });
      await tom.click('#password-open');
      await tom.fill('#password-current', 'not-toms-password');
      await tom.fill('#password-new', 'a new passphrase');
      await tom.click('#password-confirm');
      await tom.waitForSelector('#password-error:has-text("the current password is wrong")', { timeout: 5000 });
      await tom.fill('#password-current', 'tom-password');
      await tom.click('#password-confirm');
      await tom.waitForSelector('#notice.ok:has-text("Password changed")', { timeout: 5000 });
      assert(!(await tom.isVisible('#password-dialog')), 'the dialog stayed open');
      await elsewhere.waitForSelector('#login-view', { state: 'visible', timeout: 10000 });  // its next refresh
      await tom.waitForTimeout(1100);
      assert(await tom.isVisible('#tech-view'), 'the browser that changed it was signed out');
      await elsewhere.context().close();
    });

    await check('logging out ends the session', async () => {
      await tom.click('#logout');
      await tom.waitForSelector('#login-view', { state: 'visible' });
      const status = await tom.evaluate(async () => (await fetch('/api/sessions')).status);
      assert(status === 401, `after logout GET /api/sessions gave ${status}`);
    });
    await check('an admin disables an account: it cannot sign in until enabled again', async () => {
      const ada = await logIn(browser, url, 'ada', 'ada-password');
      await ada.waitForSelector('#accounts-table tr[data-username="tom"] button[data-action="disable"]', { timeout: 10000 });
      assert((await ada.$$('#accounts-table tr[data-username="ada"] button')).length === 0, 'an admin is offered to disable herself');
      const [csv] = await Promise.all([ada.waitForEvent('download'), ada.click('#audit-csv')]);
      const auditFile = path.join(work, 'audit.csv');
      await csv.saveAs(auditFile);
      const lines = fs.readFileSync(auditFile, 'utf8').split('\r\n');
      assert(lines[0] === 'id,at_utc,actor,action,subject_id,details', `audit CSV header: ${lines[0]}`);
      assert(lines.some((l) => l.includes('"scan.retire"')), 'the retire is not in the audit CSV');
      fs.rmSync(auditFile);
      await ada.click('#accounts-table tr[data-username="tom"] button[data-action="disable"]');
      await ada.waitForSelector('#accounts-table tr[data-username="tom"] .badge[data-state="disabled"]', { timeout: 10000 });
      const page = await logIn(browser, url, 'tom', 'a new passphrase');
      await page.waitForSelector('#notice.error:has-text("this account is disabled")', { timeout: 10000 });
      await ada.click('#accounts-table tr[data-username="tom"] button[data-action="enable"]');
      await ada.waitForSelector('#accounts-table tr[data-username="tom"] .badge[data-state="active"]', { timeout: 10000 });
      await page.click('#login-submit');
      await page.waitForSelector('#tech-view', { state: 'visible', timeout: 10000 });
      await page.context().close();
      await ada.context().close();
    });

    await check('a station killed during a model rebuild restarts with the job interrupted and resumable', async () => {
      await cora.waitForTimeout(1100);  // the retire above is refreshed into the page
      await cora.click('#rebuild');
      await cora.waitForSelector('#notice.ok:has-text("Model rebuild queued")', { timeout: 10000 });
      station.server.kill('SIGKILL');  // the stand-in rebuild takes 0.5 s: killed while queued or running
      await new Promise((r) => station.server.on('exit', r));
      station = await startServer();
      const again = await logIn(browser, station.url, 'cora', 'cora-password');
      await again.waitForSelector('#jobs-table .badge[data-state="interrupted"]', { timeout: 10000 });
      await again.click('#jobs-table button[data-action="resume"]');
      await again.waitForSelector('#models-table tr[data-version="2"] .badge[data-state="current"]', { timeout: 30000 });
      await again.waitForSelector('#models-table tr[data-version="1"] .badge[data-state="needs_rebuild"]', { timeout: 10000 });
      station.again = again;
    });

    await check('the curator compares two model versions\' evaluation curves', async () => {
      const page = station.again;
      await page.selectOption('#compare-a', '1');
      await page.selectOption('#compare-b', '2');
      await page.click('#compare-go');
      await page.waitForSelector('#compare-charts svg, #notice.error', { timeout: 10000 });
      if (await page.isVisible('#notice.error')) throw new Error(`compare: ${await page.textContent('#notice')}`);
      for (const chart of ['compactness', 'generalization', 'specificity']) {
        await page.waitForSelector(`#compare-charts svg[data-chart="${chart}"] circle.series-b`, { timeout: 10000 });
        assert((await page.$$(`#compare-charts svg[data-chart="${chart}"] polyline`)).length === 2, `${chart}: two curves`);
      }
      assert((await page.textContent('#compare-charts .legend-line')).includes('v1'), 'legend names v1');
      await page.selectOption('#compare-b', '1');
      await page.click('#compare-go');
      await page.waitForSelector('#notice.error:has-text("two different model versions")', { timeout: 5000 });
      await page.screenshot({ path: path.join(work, 'compare.png'), fullPage: true });
      await page.context().close();
    });

    await check('a curator imports an external scan mesh; a corrupt one is refused with the reason; a hand-sized one is registered and joins the training set', async () => {
      const page = await logIn(browser, station.url, 'cora', 'cora-password');
      await page.waitForSelector('#import-subject option', { state: 'attached', timeout: 10000 });
      const subject = await page.$eval('#import-subject', (sel, p) => [...sel.options].find((o) => o.textContent === p).value, 'PW-0002');
      await page.selectOption('#import-subject', subject);
      const tetrahedron = 'v 0 0 0\nv 40 0 0\nv 0 40 0\nv 0 0 40\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n';
      await page.setInputFiles('#import-file', { name: '../outside.obj', mimeType: 'model/obj', buffer: Buffer.from(tetrahedron) });
      await page.click('#import-go');
      await page.waitForSelector('#notice.ok:has-text("Imported scan-")', { timeout: 10000 });
      assert((await page.textContent('#notice')).includes('OBJ, 4 vertices, 4 triangles, in mm'), await page.textContent('#notice'));
      await page.waitForSelector('#scans-table tr[data-pseudonym="PW-0002"] [data-source="import"]', { timeout: 10000 });
      // 69 mm across: no hand in millimetres, so its registration (the station's stand-in, like the real one) fails and says why.
      const small = (await page.textContent('#notice')).match(/Imported (scan-[0-9a-f]{16})/)[1];
      const smallRow = `#scans-table tr[data-scan="${small}"]`;
      await page.waitForSelector(`${smallRow} [data-registration="failed"]`, { timeout: 20000 });
      const why = await page.textContent(`${smallRow} [data-role="registration-error"]`);
      assert(why.includes('expected for a hand in millimetres'), `registration error: ${why}`);
      assert(await page.$eval(`${smallRow} [data-action="training"]`, (b) => b.disabled), 'an unregistered import can be ticked');
      const imported = fs.readdirSync(path.join(data, 'imports'));
      assert(imported.length === 1 && /^import_[0-9a-f]{16}$/.test(imported[0]), `imports/: ${imported.join(', ')}`);
      await page.selectOption('#import-subject', subject);
      await page.setInputFiles('#import-file', { name: 'broken.obj', mimeType: 'model/obj', buffer: Buffer.from('v 0 0 0\nf 1 2 3\n') });
      await page.click('#import-go');
      await page.waitForSelector('#notice.error:has-text("Import: mesh: not a readable OBJ mesh")', { timeout: 10000 });
      assert(fs.readdirSync(path.join(data, 'imports')).length === 1, 'the refused file left something in imports/');
      // A hand-sized one in metres (0.1 m: 173 mm across once converted): queued, registered, then it
      // joins the training set like a captured scan.
      const hand = 'v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n';
      await page.selectOption('#import-subject', subject);
      await page.setInputFiles('#import-file', { name: 'hand.obj', mimeType: 'model/obj', buffer: Buffer.from(hand) });
      await page.selectOption('#import-units', 'm');
      await page.click('#import-go');
      await page.waitForSelector('#notice.ok:has-text("registration to the template")', { timeout: 10000 });
      assert((await page.textContent('#notice')).includes('in m;'), await page.textContent('#notice'));
      assert(await page.$eval('#import-units', (s) => s.value) === 'mm', 'the form kept the units of the last import');
      const registered = (await page.textContent('#notice')).match(/Imported (scan-[0-9a-f]{16})/)[1];
      const row = `#scans-table tr[data-scan="${registered}"]`;
      await page.waitForSelector(`${row} [data-registration="registered"]`, { timeout: 20000 });
      await page.waitForSelector(`${row} [data-action="training"]:not([disabled])`, { timeout: 5000 });
      await page.check(`${row} [data-action="training"]`);
      const inSet = async () => (await page.evaluate(() => fetch('/api/scans').then((r) => r.json())))
        .find((x) => x.opaque_id === registered).in_training_set;
      for (let i = 0; i < 50 && !(await inSet()); ++i) await page.waitForTimeout(100);
      assert(await inSet(), 'the registered import did not join the training set');
      assert(fs.readdirSync(path.join(data, 'imports')).length === 2, `imports/: ${fs.readdirSync(path.join(data, 'imports'))}`);
      await page.screenshot({ path: path.join(work, 'import.png'), fullPage: true });
      await page.context().close();
    });

  } finally {
    await browser.close();
    await h.stopServer(station);
    if (h.tally.failed) console.log(station.log());
    fs.rmSync(data, { recursive: true, force: true });
  }
});
