// The whole scan chain driven from the browser: `handstation serve --model` on the
// simulated 50-camera rig (no COLMAP, supersampling 1: both have their own tests), a
// technician in headless Chromium watches the preview of all 50 cameras, confirms the
// posture and starts a session with one camera's lens capped (the sim's lens_cap fault):
// the quality gate stops the chain, she sees why with that camera's picture, takes the
// cap off and retakes; she follows the stages live until the report (the station is
// killed in the reconstruction and the job resumed); then the quality verdict, the
// report (HTML and PDF), the 3D result of the fitted model with its measurements, and
// the files, all as the chain wrote them. Prints the times from the clicks to the
// verdict and to the report and each stage's time.
//   chain_test.js <handstation> <work folder> <rig file>
'use strict';
const fs = require('fs');
const os = require('os');
const path = require('path');
const h = require('./harness');
const { check, assert } = h;

const [exe, work, rig] = process.argv.slice(2);
const data = fs.mkdtempSync(path.join(os.tmpdir(), 'hs_browser_chain_'));
const CHAIN_ORDER = ['capture', 'quality', 'reconstruct', 'register', 'correct', 'fit', 'restore', 'measure', 'evaluate', 'export'];
const handstation = (args, input) => h.handstation(exe, args, input);

// The rig served: the given one with a lens cap on one camera while the file `lensCap`
// exists (capture/sim_camera.h); the cap goes on after the preview check, off for the retake.
const CAPPED = 'cam17';
const rigDir = fs.mkdtempSync(path.join(os.tmpdir(), 'hs_browser_chain_rig_'));
const lensCap = path.join(rigDir, `${CAPPED}.lens-cap`);
const servedRig = path.join(rigDir, path.basename(rig));
{
  const text = fs.readFileSync(rig, 'utf8');
  const capped = text.replace(`address: ${CAPPED},`, `address: "${CAPPED}?lens_cap=${lensCap}",`);
  assert(capped !== text, `no camera ${CAPPED} in ${rig}`);
  fs.writeFileSync(servedRig, capped);
}

// A small posture-invariant model (12 simulated subjects) with its template and weights,
// as tests/station/station_test_util.h builds it.
function buildModel(dir) {
  const pop = path.join(dir, 'pop');
  const template = path.join(pop, 'template');
  const weights = path.join(dir, 'w.bbw');
  const model = path.join(dir, 'model.hsm');
  handstation(['sim', 'population', '--count', '12', '--seed', '1', '--no-scan', '--out', pop]);
  handstation(['model', 'skinning-weights', '--template', template, '--out', weights]);
  for (const s of fs.readdirSync(pop).filter((n) => n.startsWith('subject_'))) {
    handstation(['model', 'correct-posture', '--template', template, '--weights', weights,
      '--in', path.join(pop, s, 'posed.ply'), '--out', path.join(pop, s, 'corrected.ply')]);
  }
  handstation(['model', 'build', '--method', 'pca', '--in', pop, '--filter', 'corrected.ply', '--template', template,
    '--weights', weights, '--out', model]);
  return model;
}

const startServer = (model) => h.startServer(exe, ['--data', data, '--port', '0', '--rig', servedRig, '--model', model,
  '--no-colmap', '--sim-supersampling', '1', '--workers', '1'], 60000);

h.run(async () => {
  const modelDir = fs.mkdtempSync(path.join(os.tmpdir(), 'hs_browser_chain_model_'));
  const t_model = Date.now();
  const model = buildModel(modelDir);
  console.log(`# model of 12 simulated subjects built in ${((Date.now() - t_model) / 1000).toFixed(1)} s`);
  handstation(['account', 'add', '--data', data, '--username', 'tina', '--role', 'technician'], 'tina-password\n');
  handstation(['account', 'add', '--data', data, '--username', 'cora', '--role', 'curator'], 'cora-password\n');
  let station = await startServer(model);
  const browser = await h.launchBrowser();
  const logIn = (user, password) => h.logIn(browser, station.url, user, password);
  const row = 'tr[data-pseudonym="CHAIN-01"]';
  let sessionId = null;
  const sessionFile = () => JSON.parse(fs.readFileSync(path.join(data, 'captures', `session_${sessionId}`, 'session.json'), 'utf8'));
  let firstTake = null;  // the capped take's capture stage in session.json, once the gate stopped the chain
  let retakeClicked = null;  // when the retake was asked for
  let chainDone = false;  // the checks after the chain need its result
  const needChain = () => assert(chainDone, 'not checked: the chain did not finish');
  try {
    let tina = await logIn('tina', 'tina-password');
    await check('the preview shows the simulated hand in all 50 cameras of the rig', async () => {
      await tina.waitForSelector('#preview-status[data-state="live"]', { timeout: 30000 });
      // Until the simulated hand is placed (a few seconds after the start) the tiles say so.
      await tina.waitForFunction(() => /50\/50 cameras/.test(document.querySelector('#preview-status').textContent),
        null, { timeout: 60000 });
      await tina.waitForFunction(() => window.hsPreviewStats.frames >= 2, null, { timeout: 30000 });
      // The hand: bright skin in every tile against the rig's dark interior (the sim
      // backend's test pattern would be grey speckle everywhere).
      const tiles = await tina.evaluate(async () => {
        const img = document.querySelector('#preview-img');
        await img.decode();
        const c = document.createElement('canvas');
        c.width = img.naturalWidth; c.height = img.naturalHeight;
        const g = c.getContext('2d');
        g.drawImage(img, 0, 0);
        const { tile_width: tw, tile_height: th, columns } = await (await fetch('/api/preview')).json();
        const out = [];
        for (let i = 0; i < 50; i++) {
          const d = g.getImageData((i % columns) * tw, Math.floor(i / columns) * th, tw, th).data;
          let bright = 0, dark = 0;
          for (let k = 0; k < d.length; k += 4) { bright += d[k] > 90; dark += d[k] < 30; }
          out.push({ bright: bright / (tw * th), dark: dark / (tw * th) });
        }
        return out;
      });
      const without = tiles.map((t, i) => (t.bright > 0.03 && t.dark > 0.2 ? -1 : i)).filter((i) => i >= 0);
      assert(without.length === 0, `no hand seen in the tiles of cameras ${without.join(', ')}: ${JSON.stringify(tiles[without[0]])}`);
    });

    await check(`a session taken with ${CAPPED}'s lens capped is stopped by the quality gate, which shows why with ${CAPPED}'s picture`, async () => {
      fs.writeFileSync(lensCap, 'on\n');
      await tina.check('#posture-ok');
      await tina.fill('#pseudonym', 'CHAIN-01');
      await tina.selectOption('#consent', 'given');
      const t0 = Date.now();
      await tina.click('#start-session');
      await tina.waitForSelector(`${row}`, { timeout: 10000 });
      sessionId = await tina.getAttribute(row, 'data-session');
      const seen = [];
      let failedSince = null;  // the job's failure and the verdict can come one refresh apart
      for (;;) {
        const text = (await tina.textContent(`${row} .progress-text`).catch(() => '')) || '';
        const m = /^\d+% (\w+)(?: \.\.\.|:)/.exec(text.trim());
        const stage = m && CHAIN_ORDER.includes(m[1]) ? m[1] : null;
        if (stage && seen[seen.length - 1] !== stage) seen.push(stage);
        if (await tina.$(`${row} button[data-action="retake"]`)) break;
        if (await tina.$(`${row} a[data-action="report"]`)) throw new Error(`the chain ran to the report with ${CAPPED} capped`);
        if (await tina.$(`${row} .badge[data-state="failed"]`)) {
          failedSince = failedSince ?? Date.now();
          if (Date.now() - failedSince > 5000) throw new Error(`the chain failed without a retake verdict: ${text}`);
        }
        if (Date.now() - t0 > 600000) throw new Error(`no retake verdict after 600 s (stages seen: ${seen.join(', ')})`);
        await tina.waitForTimeout(500);
      }
      const message = await tina.textContent(`${row} .progress-text`);
      assert(/quality gate says retake/.test(message), `the job says: ${message}`);
      const stages = sessionFile().stages;
      assert(stages.capture.state === 'done' && stages.quality.state === 'failed', `after the first take: ${JSON.stringify(stages)}`);
      console.log(`# click to the retake verdict: ${((Date.now() - t0) / 1000).toFixed(1)} s (capture ${stages.capture.seconds.toFixed(1)}, ` +
        `quality ${stages.quality.seconds.toFixed(1)} s; stages seen live: ${seen.join(', ')})`);
      await tina.click(`${row} button[data-action="quality"]`);
      await tina.waitForSelector('#quality-card:not([hidden]) #quality-verdict .badge[data-state="retake"]', { timeout: 10000 });
      const verdict = await tina.textContent('#quality-verdict');
      assert(/50 cameras checked .*retake the capture/.test(verdict), `verdict: ${verdict}`);
      const reasons = await tina.$$eval('#quality-reasons li', (all) => all.map((li) => li.textContent));
      assert(reasons.length > 0 && reasons.every((r) => r.startsWith(`${CAPPED}: `)), `reasons: ${reasons.join('; ')}`);
      assert(reasons.some((r) => /under-exposed/.test(r)), `reasons: ${reasons.join('; ')}`);
      const shown = await tina.$$eval('#quality-thumbs figure', (all) => all.map((f) => f.dataset.camera));
      assert(shown.join() === CAPPED, `failed cameras shown: ${shown.join(', ')}`);
      assert((await tina.textContent(`#quality-thumbs figure[data-camera="${CAPPED}"] figcaption`)).includes('under-exposed'), 'caption');
      // The picture is the capped camera's own: black (a hand's picture has bright skin).
      await tina.waitForFunction((id) => document.querySelector(`#quality-thumbs figure[data-camera="${id}"] img`)?.naturalWidth > 0,
        CAPPED, { timeout: 10000 });
      const brightest = await tina.evaluate((id) => {
        const img = document.querySelector(`#quality-thumbs figure[data-camera="${id}"] img`);
        const c = document.createElement('canvas');
        c.width = img.naturalWidth; c.height = img.naturalHeight;
        const g = c.getContext('2d');
        g.drawImage(img, 0, 0);
        const d = g.getImageData(0, 0, c.width, c.height).data;
        let max = 0;
        for (let k = 0; k < d.length; k += 4) max = Math.max(max, d[k]);
        return max;
      }, CAPPED);
      assert(brightest < 20, `${CAPPED}'s picture is not black: brightest pixel ${brightest}`);
      await tina.click('#quality-close');
      firstTake = stages.capture;
    });

    await check('Retake capture is refused until the posture is confirmed again, then takes the capture again', async () => {
      assert(firstTake, 'not checked: the quality gate did not stop the first take');
      const retake = `${row} button[data-action="retake"]`;
      const job = () => tina.evaluate(async (id) => (await (await fetch('/api/jobs')).json()).jobs.find((j) => j.session_id === id),
        Number(sessionId));
      assert(!(await tina.isChecked('#posture-ok')), 'the posture box is still ticked from the start of the session');
      await tina.click(retake);
      await tina.waitForSelector('#notice.error:has-text("Check the scanning posture")', { timeout: 5000 });
      assert((await job()).state === 'failed', `refused, yet the job is ${(await job()).state}`);
      fs.rmSync(lensCap);  // the technician takes the cap off, checks the posture again, retakes
      await tina.check('#posture-ok');
      await tina.click(retake);
      await tina.waitForSelector(`#notice.ok:has-text("Session #${sessionId}: capture again")`, { timeout: 10000 });
      retakeClicked = Date.now();
      const state = (await job()).state;
      assert(state === 'queued' || state === 'running', `after the retake the job is ${state}`);
      assert(!(await tina.isChecked('#posture-ok')), 'the posture box stayed ticked after the retake');
      await tina.waitForSelector(retake, { state: 'detached', timeout: 10000 });
    });

    await check('the retake runs the whole chain to the report, live, through a station killed in the reconstruction', async () => {
      assert(retakeClicked, 'not checked: no retake');
      const t0 = retakeClicked;
      const seen = [];
      let paused = false;
      let killed = null;  // the session's capture stage as it was when the station was killed
      for (;;) {
        const text = (await tina.textContent(`${row} .progress-text`).catch(() => '')) || '';
        const m = /^\d+% (\w+)(?: \.\.\.|:)/.exec(text.trim());  // "40% register ..." or "50% register: <summary>"
        const stage = m && CHAIN_ORDER.includes(m[1]) ? m[1] : null;
        if (stage && seen[seen.length - 1] !== stage) seen.push(stage);
        if (stage === 'reconstruct' && !killed) {
          // The station dies (SIGKILL) two seconds into the reconstruction; restarted, the
          // technician finds the job interrupted and resumes it: the chain goes on from the
          // reconstruction, the capture is kept as it was.
          await tina.waitForTimeout(2000);
          killed = sessionFile().stages.capture;
          station.server.kill('SIGKILL');
          await new Promise((r) => station.server.on('exit', r));
          station = await startServer(model);
          await tina.context().close();
          tina = await logIn('tina', 'tina-password');
          await tina.waitForSelector(`${row} .badge[data-state="interrupted"]`, { timeout: 20000 });
          const state = sessionFile().stages;
          assert(state.capture.state === 'done' && state.reconstruct.state === 'running', `after the kill: ${JSON.stringify(state)}`);
          await tina.click(`${row} button[data-action="resume"]`);
          continue;
        }
        if ((await tina.getAttribute('#preview-status', 'data-state')) === 'paused') paused = true;
        if (await tina.$(`${row} .badge[data-state="failed"]`)) throw new Error(`the chain failed: ${text}`);
        if (await tina.$(`${row} a[data-action="report"]`)) break;
        if (Date.now() - t0 > 900000) throw new Error(`no report after 900 s (stages seen: ${seen.join(', ')})`);
        await tina.waitForTimeout(500);
      }
      const seconds = (Date.now() - t0) / 1000;
      console.log(`# retake to report through the server, with the kill, restart and resume: ${seconds.toFixed(1)} s`);
      console.log(`# stages seen live: ${seen.join(', ')}`);
      const order = seen.map((s) => CHAIN_ORDER.indexOf(s));
      assert(order.every((v, i) => i === 0 || v > order[i - 1]), `stages out of order: ${seen.join(', ')}`);
      for (const s of ['capture', 'reconstruct', 'register']) assert(seen.includes(s), `stage ${s} not shown (${seen.join(', ')})`);
      assert(paused, 'the preview did not pause for the capture');
      const session = JSON.parse(fs.readFileSync(path.join(data, 'captures', `session_${sessionId}`, 'session.json'), 'utf8'));
      const stageSeconds = CHAIN_ORDER.map((s) => session.stages[s]?.seconds ?? NaN);
      console.log(`# stage seconds: ${CHAIN_ORDER.map((s, i) => `${s} ${stageSeconds[i].toFixed(1)}`).join(', ')}; ` +
        `capture to report without the simulator's evaluate stage ${stageSeconds.reduce((a, b, i) => a + (CHAIN_ORDER[i] === 'evaluate' ? 0 : b), 0).toFixed(1)} s`);
      for (const s of CHAIN_ORDER) assert(session.stages[s]?.state === 'done', `stage ${s}: ${JSON.stringify(session.stages[s])}`);
      assert(killed, 'the station was not killed in the reconstruction');
      assert(JSON.stringify(session.stages.capture) === JSON.stringify(killed), `the capture changed: ${JSON.stringify(session.stages.capture)}`);
      assert(session.stages.capture.finished_utc !== firstTake.finished_utc, `the capture was not taken again: ${JSON.stringify(firstTake)}`);
      const leftovers = fs.readdirSync(path.join(data, 'captures', `session_${sessionId}`)).filter((n) => n.endsWith('.partial'));
      assert(leftovers.length === 0, `left behind: ${leftovers.join(', ')}`);
      console.log(`# ${session.stages.evaluate.summary.line}`);
      chainDone = true;
    });

    await check('the quality verdict of the chain is accept with 50 cameras checked', async () => {
      needChain();
      await tina.waitForSelector(`${row} .badge[data-state="accept"]`, { timeout: 10000 });
      await tina.click(`${row} button[data-action="quality"]`);
      await tina.waitForSelector('#quality-card:not([hidden]) #quality-verdict .badge[data-state="accept"]', { timeout: 10000 });
      const verdict = await tina.textContent('#quality-verdict');
      assert(/50 cameras checked/.test(verdict), `verdict: ${verdict}`);
      assert((await tina.$$('#quality-thumbs figure')).length === 0, 'failed cameras shown for an accepted capture');
      await tina.click('#quality-close');
    });

    await check('the report opens, in HTML with its pictures and in PDF', async () => {
      needChain();
      const href = await tina.getAttribute(`${row} a[data-action="report"]`, 'href');
      const [report] = await Promise.all([tina.context().waitForEvent('page'), tina.click(`${row} a[data-action="report"]`)]);
      await report.waitForLoadState('load');
      assert(report.url().endsWith(href), `opened ${report.url()}`);
      const body = await report.textContent('body');
      assert(/CHAIN-01/.test(body), 'the report does not name the patient');
      const images = await report.$$eval('img', (all) => all.map((i) => ({ src: i.getAttribute('src'), w: i.naturalWidth })));
      assert(images.length >= 2, `the report has ${images.length} pictures`);
      for (const i of images) assert(i.w > 0, `picture ${i.src} did not load`);
      // Its own style sheet applies (the served document's CSP allows it and nothing else).
      const font = await report.evaluate(() => getComputedStyle(document.body).fontFamily);
      assert(/system-ui/.test(font), `the report's style sheet did not apply (font ${font})`);
      await report.close();
      const pdf = await tina.evaluate(async (id) => {
        const r = await fetch(`/api/sessions/${id}/files/report.pdf`);
        return { status: r.status, head: new TextDecoder().decode((await r.arrayBuffer()).slice(0, 5)) };
      }, sessionId);
      const exported = JSON.parse(fs.readFileSync(path.join(data, 'captures', `session_${sessionId}`, 'export', 'report.json'), 'utf8'));
      if (exported.report_pdf) assert(pdf.status === 200 && pdf.head === '%PDF-', `report.pdf: ${pdf.status} ${pdf.head}`);
      else console.log(`# no PDF on this machine: ${exported.pdf_missing_because}`);
    });

    await check('the 3D result shows the fitted hand with its deviation and the measurements', async () => {
      needChain();
      await tina.click(`${row} button[data-action="viewer"]`);
      await tina.waitForSelector('#viewer-measurements:not([hidden])', { timeout: 20000 });
      const hand = await tina.textContent('#measurements-hand');
      const length = Number((/Hand length\s*([\d.]+) mm/.exec(hand) || [])[1]);
      assert(length > 150 && length < 230, `hand length ${length} mm (${hand})`);
      assert((await tina.$$('#measurements-digits tbody tr')).length === 5, 'five digits');
      await tina.waitForSelector('#viewer-status:not([data-state="loading"])', { timeout: 60000 });
      const status = await tina.textContent('#viewer-status');
      const three = await tina.evaluate(async () => (await fetch('/vendor/three/package.json')).status);
      if (three !== 200) {
        assert(/three\.js is not installed/.test(status), `without three.js the viewer said: ${status}`);
        console.log('# three.js not installed (build target web_vendor): checked the viewer says so');
        return;
      }
      assert((await tina.getAttribute('#viewer-status', 'data-state')) === 'ready', `viewer: ${status}`);
      // The quick view is the fitted hand decimated on the station; the whole mesh on request.
      const simplified = Number((/simplified from (\d+)/.exec(status) || ['', '0'])[1]);
      assert(simplified > 20000, `the quick view is not a decimated fitted hand: ${status}`);
      const quick = await h.viewerPixels(tina);
      assert(quick.drawn > 0.05, `the decimated hand covers ${(100 * quick.drawn).toFixed(1)} % of the view`);
      await tina.click('#viewer-full');
      await tina.waitForSelector('#viewer-status[data-state="ready"][data-resolution="full"]', { timeout: 60000 });
      const full = await tina.textContent('#viewer-status');
      const vertices = Number((/([\d,]+) vertices/.exec(full) || ['', '0'])[1].replace(/,/g, ''));
      assert(vertices > 10000, `viewer: ${full}`);
      const { drawn } = await h.viewerPixels(tina);
      assert(drawn > 0.05, `the hand covers ${(100 * drawn).toFixed(1)} % of the view`);
      console.log(`# viewer: ${status}; full: ${full}; the hand covers ${(100 * drawn).toFixed(0)} % of the view`);
    });

    await check('the splint designer\'s files are listed and download', async () => {
      needChain();
      await tina.waitForSelector('#viewer-files:not([hidden]) tr[data-file="fitted_restored.stl"]', { timeout: 10000 });
      const names = await tina.$$eval('#files-table tbody tr', (rows) => rows.map((r) => r.dataset.file));
      for (const f of ['fitted_restored.stl', 'fitted_standard.obj', 'scan.stl', 'coefficients.json', 'report.pdf'])
        assert(names.includes(f), `${f} not listed (${names.join(', ')})`);
      const link = '#files-table tr[data-file="fitted_restored.stl"] a[data-action="download"]';
      assert((await tina.getAttribute(link, 'download')) === 'CHAIN-01_fitted_restored.stl', 'download name');
      const [download] = await Promise.all([tina.waitForEvent('download'), tina.click(link)]);
      const file = path.join(work, 'downloaded.stl');
      await download.saveAs(file);
      // Binary STL: 80-byte header, triangle count, 50 bytes a triangle.
      const stl = fs.readFileSync(file);
      const triangles = stl.readUInt32LE(80);
      assert(triangles > 10000 && stl.length === 84 + 50 * triangles, `STL of ${stl.length} bytes, ${triangles} triangles`);
      const exported = fs.readFileSync(path.join(data, 'captures', `session_${sessionId}`, 'export', 'fitted_restored.stl'));
      assert(stl.equals(exported), 'the download differs from the exported file');
      fs.rmSync(file);
      await tina.screenshot({ path: path.join(work, 'chain_result.png'), fullPage: true });
    });

    await check('the curator sees the scan with its registered mesh', async () => {
      needChain();
      const cora = await logIn('cora', 'cora-password');
      await cora.waitForSelector('#scans-table tr[data-pseudonym="CHAIN-01"]', { timeout: 10000 });
      const scans = await cora.evaluate(async () => (await fetch('/api/scans')).json());
      const scan = scans.find((s) => s.pseudonym === 'CHAIN-01');
      assert(scan && scan.has_mesh, `scan: ${JSON.stringify(scan)}`);
      await cora.context().close();
    });
  } finally {
    await browser.close();
    await h.stopServer(station);
    if (h.tally.failed) console.log(station.log());
    fs.rmSync(data, { recursive: true, force: true });
    fs.rmSync(modelDir, { recursive: true, force: true });
    fs.rmSync(rigDir, { recursive: true, force: true });
  }
});
