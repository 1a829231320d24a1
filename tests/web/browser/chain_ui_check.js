// By hand, not in CTest (minutes per scan): the whole scan chain through the UI.
// `handstation serve --model M.hsm --no-colmap` on the simulated rig, a technician
// starts a session in headless Chromium; prints the preview state and the job's
// stage as they change, then the quality verdict and the 3D result.
//   NODE_PATH=build/tests/web/browser/node_modules node tests/web/browser/chain_ui_check.js \
//     build/bin/handstation M.hsm config/rigs/sim-50.yaml [screenshot.png]
'use strict';
const { chromium } = require('playwright-core');
const { spawn, spawnSync } = require('child_process');
const fs = require('fs');
const [exe, model, rig, shot] = process.argv.slice(2);
const data = fs.mkdtempSync(require('path').join(require('os').tmpdir(), 'hs_chain_ui_'));

(async () => {
  spawnSync(exe, ['account', 'add', '--data', data, '--username', 'tina', '--role', 'technician'], { input: 'tina-password\n' });
  const server = spawn(exe, ['serve', '--data', data, '--port', '0', '--rig', rig, '--model', model, '--no-colmap'], { stdio: ['ignore', 'pipe', 'pipe'] });
  let log = '';
  const url = await new Promise((res) => { const f = (c) => { log += c; const m = /127\.0\.0\.1:(\d+)\//.exec(log); if (m) res(`http://127.0.0.1:${m[1]}`); }; server.stdout.on('data', f); server.stderr.on('data', f); });
  const browser = await chromium.launch({ executablePath: '/usr/bin/chromium', headless: true, args: ['--no-sandbox', '--use-angle=swiftshader', '--enable-unsafe-swiftshader'] });
  const page = await browser.newPage({ viewport: { width: 1280, height: 900 } });
  page.on('pageerror', (e) => console.log('pageerror', e.message));
  await page.goto(url);
  await page.fill('#login-user', 'tina'); await page.fill('#login-pass', 'tina-password'); await page.click('#login-submit');
  await page.waitForSelector('#preview-status[data-state="live"]', { timeout: 30000 });
  await page.check('#posture-ok'); await page.fill('#pseudonym', 'CH-1'); await page.click('#start-session');
  const t0 = Date.now();
  let last = '';
  for (;;) {
    const st = await page.getAttribute('#preview-status', 'data-state');
    const prog = await page.textContent('tr[data-pseudonym="CH-1"] .progress-text').catch(() => '');
    const line = `${st} | ${prog}`;
    if (line !== last) { console.log(`${((Date.now() - t0) / 1000).toFixed(1)} s: preview ${line}`); last = line; }
    if (await page.$('tr[data-pseudonym="CH-1"] .badge[data-state="done"], tr[data-pseudonym="CH-1"] .badge[data-state="failed"]')) break;
    if (Date.now() - t0 > 420000) { console.log('timeout'); break; }
    await page.waitForTimeout(1000);
  }
  await page.waitForTimeout(1500);
  console.log('row:', await page.textContent('tr[data-pseudonym="CH-1"]'));
  if (await page.$('tr[data-pseudonym="CH-1"] button[data-action="quality"]')) {
    await page.click('tr[data-pseudonym="CH-1"] button[data-action="quality"]');
    await page.waitForTimeout(1000);
    console.log('quality:', await page.textContent('#quality-verdict'));
  }
  if (await page.$('tr[data-pseudonym="CH-1"] button[data-action="viewer"]')) {
    await page.click('tr[data-pseudonym="CH-1"] button[data-action="viewer"]');
    await page.waitForSelector('#viewer-status:not([data-state="loading"])', { timeout: 60000 });
    console.log('viewer:', await page.textContent('#viewer-status'));
  }
  if (shot) await page.screenshot({ path: shot, fullPage: true });
  await browser.close(); server.kill('SIGTERM');
  await new Promise((r) => server.on('exit', r));
  fs.rmSync(data, { recursive: true, force: true });
  console.log(log.split('\n').filter((l) => /error|warning/i.test(l)).join('\n'));
})();
