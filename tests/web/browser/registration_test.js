// The registration gate from the browser: `handstation serve --model` (a coarse template,
// a 3-subject model: all it needs is to register and fit) with a curator who imports a
// simulated hand whose middle finger is cut off at its proximal segment. The registration's
// self-check does not pass it, so the chain stops before the posture correction; the curator
// sees the verdict and its reasons and the registered template coloured by hand part inside
// the translucent scan, accepts the registration, and the chain goes on to the registered scan.
//   registration_test.js <handstation> <work folder>
'use strict';
const fs = require('fs');
const os = require('os');
const path = require('path');
const h = require('./harness');
const { check, assert } = h;

const [exe, work] = process.argv.slice(2);
const data = fs.mkdtempSync(path.join(os.tmpdir(), 'hs_browser_registration_'));
// `serve --model` needs a rig: the first four cameras of sim-50 (their preview is all it is used for).
const rig = path.join(data, 'rig-sim-4.yaml');
{
  const lines = fs.readFileSync(path.join(__dirname, '..', '..', '..', 'config', 'rigs', 'sim-50.yaml'), 'utf8').split('\n');
  const cameras = lines.indexOf('cameras:');
  fs.writeFileSync(rig, [...lines.slice(0, cameras + 5), ''].join('\n').replace('id: sim-50\n', 'id: sim-4-registration-test\n'));
}
const handstation = (args, input) => h.handstation(exe, args, input);
const seconds = (t0) => ((Date.now() - t0) / 1000).toFixed(1);

// A model on a coarse template (2.5 mm edges, about 9 300 vertices) from 3 simulated subjects,
// and one more subject of the same template, as tests/station/station_test_util.h builds them.
function buildModel(dir) {
  const template = path.join(dir, 'template');
  const pop = path.join(dir, 'pop');
  const weights = path.join(dir, 'w.bbw');
  const model = path.join(dir, 'model.hsm');
  handstation(['sim', 'template', '--edge-length', '2.5', '--out', template]);
  handstation(['sim', 'population', '--count', '3', '--seed', '1', '--no-scan', '--template', template, '--out', pop]);
  handstation(['sim', 'population', '--count', '1', '--seed', '1001', '--no-scan', '--template', template, '--out', path.join(dir, 'new')]);
  handstation(['model', 'skinning-weights', '--template', template, '--out', weights]);
  for (const s of fs.readdirSync(pop).filter((n) => n.startsWith('subject_'))) {
    handstation(['model', 'correct-posture', '--template', template, '--weights', weights,
      '--in', path.join(pop, s, 'posed.ply'), '--out', path.join(pop, s, 'corrected.ply')]);
  }
  handstation(['model', 'build', '--method', 'pca', '--in', pop, '--filter', 'corrected.ply', '--template', template,
    '--weights', weights, '--out', model]);
  return model;
}

// A binary little-endian PLY as core/'s writer writes it: {positions [[x,y,z]], faces [[a,b,c]]}.
function readPly(file) {
  const buf = fs.readFileSync(file);
  const end = buf.indexOf('end_header\n') + 'end_header\n'.length;
  const header = buf.subarray(0, end).toString('latin1').split('\n');
  assert(header.includes('format binary_little_endian 1.0'), `${file}: not binary little-endian`);
  const sizes = { char: 1, uchar: 1, int8: 1, uint8: 1, short: 2, ushort: 2, int16: 2, uint16: 2, int: 4, uint: 4,
    int32: 4, uint32: 4, float: 4, float32: 4, double: 8, float64: 8 };
  const elements = [];
  for (const line of header) {
    const w = line.split(' ');
    if (w[0] === 'element') elements.push({ name: w[1], count: Number(w[2]), props: [] });
    if (w[0] === 'property') elements[elements.length - 1].props.push(w[1] === 'list' ? { list: [w[2], w[3]], name: w[4] } : { type: w[1], name: w[2] });
  }
  const read = (type, at) => {
    switch (type) {
      case 'double': case 'float64': return buf.readDoubleLE(at);
      case 'float': case 'float32': return buf.readFloatLE(at);
      case 'int': case 'int32': return buf.readInt32LE(at);
      case 'uint': case 'uint32': return buf.readUInt32LE(at);
      case 'uchar': case 'uint8': return buf.readUInt8(at);
      default: throw new Error(`${file}: PLY type ${type} not handled by the test`);
    }
  };
  let at = end;
  const out = { positions: [], faces: [] };
  for (const e of elements) {
    for (let i = 0; i < e.count; ++i) {
      const row = {};
      for (const p of e.props) {
        if (p.list) {
          const n = read(p.list[0], at); at += sizes[p.list[0]];
          row[p.name] = [];
          for (let k = 0; k < n; ++k) { row[p.name].push(read(p.list[1], at)); at += sizes[p.list[1]]; }
        } else { row[p.name] = read(p.type, at); at += sizes[p.type]; }
      }
      if (e.name === 'vertex') out.positions.push([row.x, row.y, row.z]);
      if (e.name === 'face') out.faces.push(row.vertex_indices);
    }
  }
  return out;
}

// A template-topology hand without the parts `cut` (the template's part labels, in the order of
// model/hand_topology.h), as an ASCII PLY.
function cutHand(posed, templateJson, cut) {
  const m = readPly(posed);
  const labels = JSON.parse(fs.readFileSync(templateJson, 'utf8')).labels;
  assert(labels.length === m.positions.length, `${templateJson}: ${labels.length} labels for ${m.positions.length} vertices`);
  const faces = m.faces.filter((f) => f.every((v) => !cut.includes(labels[v])));
  const used = [...new Set(faces.flat())].sort((a, b) => a - b);
  const index = new Map(used.map((v, i) => [v, i]));
  return ['ply', 'format ascii 1.0', `element vertex ${used.length}`, 'property double x', 'property double y', 'property double z',
    `element face ${faces.length}`, 'property list uchar int vertex_indices', 'end_header',
    ...used.map((v) => m.positions[v].join(' ')), ...faces.map((f) => `3 ${f.map((v) => index.get(v)).join(' ')}`), ''].join('\n');
}

// Pixels of the registration view by hue: how many pixels are clearly of each part colour's hue
// (web/mesh_files.h: thumb red, index orange, middle green, ring blue, little purple).
function partPixels(page) {
  return page.evaluate(() => {
    const src = document.querySelector('#registration-canvas canvas');
    const c = document.createElement('canvas');
    c.width = src.width; c.height = src.height;
    const g = c.getContext('2d');
    g.drawImage(src, 0, 0);
    const d = g.getImageData(0, 0, c.width, c.height).data;
    const hues = { red: 0, orange: 0, green: 0, blue: 0, purple: 0 };
    for (let i = 0; i < d.length; i += 4) {
      const [r, gr, b] = [d[i], d[i + 1], d[i + 2]];
      const max = Math.max(r, gr, b), min = Math.min(r, gr, b);
      if (max - min < 40) continue;  // grey: the palm, the scan, the background
      let hue = max === r ? ((gr - b) / (max - min)) * 60 : max === gr ? (2 + (b - r) / (max - min)) * 60 : (4 + (r - gr) / (max - min)) * 60;
      if (hue < 0) hue += 360;
      if (hue < 18 || hue >= 330) hues.red++;
      else if (hue < 45) hues.orange++;
      else if (hue >= 90 && hue < 160) hues.green++;
      else if (hue >= 200 && hue < 250) hues.blue++;
      else if (hue >= 260 && hue < 330) hues.purple++;
    }
    return hues;
  });
}

h.run(async () => {
  const modelDir = fs.mkdtempSync(path.join(os.tmpdir(), 'hs_browser_registration_model_'));
  let t0 = Date.now();
  const model = buildModel(modelDir);
  console.log(`# coarse template and a 3-subject model built in ${seconds(t0)} s`);
  // Labels 8 and 9: the middle finger's middle and distal segments.
  const cut = cutHand(path.join(modelDir, 'new', 'subject_000', 'posed.ply'), path.join(modelDir, 'template', 'template.json'), [8, 9]);
  handstation(['account', 'add', '--data', data, '--username', 'tina', '--role', 'technician'], 'tina-password\n');
  handstation(['account', 'add', '--data', data, '--username', 'cora', '--role', 'curator'], 'cora-password\n');
  const browser = await h.launchBrowser();
  // The patient's subject, made by a technician's session on the stand-in stages (a captured
  // session on this station would run the whole simulated chain).
  let station = await h.startServer(exe, ['--data', data, '--port', '0', '--test-stages']);
  try {
    const tina = await h.logIn(browser, station.url, 'tina', 'tina-password');
    await tina.waitForSelector('#tech-view:not([hidden])');
    await tina.check('#posture-ok');
    await tina.fill('#pseudonym', 'GATE-01');
    await tina.click('#start-session');
    await tina.waitForSelector('tr[data-pseudonym="GATE-01"] [data-state="done"]', { timeout: 15000 });
    await tina.context().close();
  } finally {
    await h.stopServer(station);
  }
  station = await h.startServer(exe, ['--data', data, '--port', '0', '--rig', rig, '--model', model, '--workers', '1'], 60000);
  try {
    const cora = await h.logIn(browser, station.url, 'cora', 'cora-password');
    const scanRow = '#scans-table tr[data-pseudonym="GATE-01"]';
    const button = `${scanRow} [data-action="registration"]`;
    let stopped = false;
    let sessionId = null;
    const sessionFile = () => JSON.parse(fs.readFileSync(path.join(data, 'captures', `session_${sessionId}`, 'session.json'), 'utf8'));
    await check('an imported hand with its middle finger cut off stops at the registration gate', async () => {
      await cora.waitForSelector('#import-subject option', { state: 'attached', timeout: 10000 });
      const subject = await cora.$eval('#import-subject', (sel) => [...sel.options].find((o) => o.textContent === 'GATE-01').value);
      await cora.selectOption('#import-subject', subject);
      await cora.setInputFiles('#import-file', { name: 'cut.ply', mimeType: 'application/octet-stream', buffer: Buffer.from(cut) });
      t0 = Date.now();
      await cora.click('#import-go');
      await cora.waitForSelector(button, { timeout: 120000 });
      console.log(`# registered and stopped at the gate ${seconds(t0)} s after the click`);
      const error = await cora.textContent(`${scanRow} [data-role="registration-error"]`);
      assert(/self-check says (review|failed)/.test(error), `the row says: ${error}`);
      assert(/Registration: (review|failed)/.test(await cora.textContent(button)), 'the button does not name the verdict');
      stopped = true;
    });
    const needStop = () => assert(stopped, 'not checked: the chain did not stop at the gate');
    await check('the curator sees the verdict, its reasons and the template coloured by hand part inside the scan', async () => {
      needStop();
      await cora.click(button);
      await cora.waitForSelector('#registration-card:not([hidden]) #registration-verdict[data-gate="stopped"]', { timeout: 10000 });
      sessionId = Number((await cora.textContent('#registration-session')).match(/#(\d+)/)[1]);
      const verdict = await cora.textContent('#registration-verdict');
      const file = JSON.parse(fs.readFileSync(path.join(data, 'captures', `session_${sessionId}`, 'register', 'report.json'), 'utf8'));
      assert(verdict.includes(`self-check says ${file.verdict}`), `the page says "${verdict}", the report ${file.verdict}`);
      const reasons = await cora.$$eval('#registration-reasons li:not(.hint)', (li) => li.map((x) => x.textContent));
      assert(reasons.length > 0 && JSON.stringify(reasons) === JSON.stringify(file.check.reasons),
        `reasons on the page ${JSON.stringify(reasons)}, in the report ${JSON.stringify(file.check.reasons)}`);
      assert(await cora.isVisible('#registration-accept'), 'no Accept registration button');
      const legend = await cora.$$eval('#registration-legend [data-part]', (d) => d.map((x) => x.dataset.part));
      assert(legend.join() === 'palm,thumb,index,middle,ring,little', `legend: ${legend}`);
      await cora.waitForSelector('#registration-status[data-state="ready"]', { timeout: 60000 });
      const status = await cora.textContent('#registration-status');
      assert(/coloured by hand part, inside the translucent scan/.test(status), status);
      const hues = await partPixels(cora);
      console.log(`# part colours in view (pixels): ${JSON.stringify(hues)}`);
      assert(Object.values(hues).filter((n) => n > 200).length >= 4, `fewer than 4 part colours in view: ${JSON.stringify(hues)}`);
      await cora.screenshot({ path: path.join(work, 'registration.png'), fullPage: true });
    });
    await check('accepting it records the curator and the chain goes on to the registered scan', async () => {
      needStop();
      t0 = Date.now();
      await cora.click('#registration-accept');
      await cora.waitForSelector('#registration-verdict[data-gate="accepted"]', { timeout: 10000 });
      assert(await cora.isHidden('#registration-accept'), 'the button stays after the acceptance');
      assert((await cora.textContent('#registration-verdict')).includes('accepted by cora'), 'the page does not say who accepted it');
      const accepted = sessionFile().registration_accepted;
      assert(accepted && accepted.by === 'cora', `session.json: ${JSON.stringify(accepted)}`);
      await cora.waitForSelector(`${scanRow} [data-registration="registered"]`, { timeout: 60000 });
      console.log(`# from the click on Accept to the registered scan ${seconds(t0)} s`);
      const stages = sessionFile().stages;
      for (const stage of ['correct', 'fit', 'restore', 'measure', 'export'])
        assert(stages[stage].state === 'done', `${stage}: ${JSON.stringify(stages[stage])}`);
      assert(await cora.$eval(`${scanRow} [data-action="training"]`, (b) => !b.disabled), 'the registered import cannot join the training set');
    });
  } finally {
    await browser.close();
    await h.stopServer(station);
  }
});
