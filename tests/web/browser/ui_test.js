// End to end in real headless Chromium: `handstation serve` on a temporary data
// folder with a 4-camera simulated rig; a technician starts sessions, a curator
// adds the scans to the training set, rebuilds the model and retires a scan.
'use strict';
const { chromium } = require('playwright-core');
const { spawn, spawnSync } = require('child_process');
const fs = require('fs');
const os = require('os');
const path = require('path');

const [exe, work] = process.argv.slice(2);
const data = fs.mkdtempSync(path.join(os.tmpdir(), 'hs_browser_'));
let passed = 0;
let failed = 0;

async function check(name, fn) {
  try {
    await fn();
    passed++;
    console.log(`ok - ${name}`);
  } catch (e) {
    failed++;
    console.log(`FAILED - ${name}: ${e.message.split('\n')[0]}`);
  }
}
function assert(cond, what) { if (!cond) throw new Error(what); }

function addAccount(user, role, password) {
  const r = spawnSync(exe, ['account', 'add', '--data', data, '--username', user, '--role', role], { input: password + '\n' });
  if (r.status !== 0) throw new Error(`account add ${user}: ${r.stderr}`);
}

function startServer() {
  const rig = path.join(data, 'rig-sim-4.yaml');
  fs.writeFileSync(rig, [
    'id: sim-4-browser-test',
    'calibration_id: nominal',
    'defaults: {backend: sim, width: 320, height: 240, pixel_format: Mono8, exposure_us: 8000, gain_db: 0, trigger: software}',
    'cameras:',
    ...[0, 1, 2, 3].map((i) => `  - {id: cam0${i}, address: cam0${i}}`),
    ''].join('\n'));
  const server = spawn(exe, ['serve', '--data', data, '--port', '0', '--rig', rig, '--workers', '2'], { stdio: ['ignore', 'pipe', 'pipe'] });
  let log = '';
  return new Promise((resolve, reject) => {
    const timer = setTimeout(() => reject(new Error(`server did not start: ${log}`)), 20000);
    const onData = (chunk) => {
      log += chunk;
      const m = /http:\/\/127\.0\.0\.1:(\d+)\//.exec(log);
      if (m) { clearTimeout(timer); resolve({ server, url: `http://127.0.0.1:${m[1]}`, log: () => log }); }
    };
    server.stdout.on('data', onData);
    server.stderr.on('data', onData);
    server.on('exit', (code) => { clearTimeout(timer); reject(new Error(`server exited ${code}: ${log}`)); });
  });
}

async function logIn(browser, url, user, password) {
  const context = await browser.newContext({ viewport: { width: 1280, height: 900 } });
  const page = await context.newPage();
  await page.goto(url);
  await page.fill('#login-user', user);
  await page.fill('#login-pass', password);
  await page.click('#login-submit');
  return page;
}

(async () => {
  addAccount('tina', 'technician', 'tina-password');
  addAccount('tom', 'technician', 'tom-password');
  addAccount('cora', 'curator', 'cora-password');
  let station = await startServer();
  const { url } = station;
  const browser = await chromium.launch({ executablePath: process.env.CHROMIUM, headless: true, args: ['--no-sandbox'] });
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

    await check('two technicians start sessions at once and see capture finish', async () => {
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

    await check('logging out ends the session', async () => {
      await tom.click('#logout');
      await tom.waitForSelector('#login-view', { state: 'visible' });
      const status = await tom.evaluate(async () => (await fetch('/api/sessions')).status);
      assert(status === 401, `after logout GET /api/sessions gave ${status}`);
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
      await again.context().close();
    });

  } finally {
    await browser.close();
    if (station.server.exitCode === null) {
      station.server.kill('SIGTERM');
      await new Promise((r) => station.server.on('exit', r));
    }
    if (failed) console.log(station.log());
    fs.rmSync(data, { recursive: true, force: true });
  }
  console.log(`${passed} passed, ${failed} failed`);
  process.exit(failed ? 1 : 0);
})().catch((e) => {
  console.log(`FAILED - ${e.message}`);
  console.log(`${passed} passed, ${failed + 1} failed`);
  process.exit(1);
});
