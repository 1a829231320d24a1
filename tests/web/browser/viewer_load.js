// Load time of the 3D viewer in headless Chromium (SwiftShader WebGL): a stand-in
// station (--test-stages), one technician session, the given deviation.ply copied
// into its export folder, the time from the click on "3D result" to the first frame
// (the decimated mesh; the station decimates it at the first request and caches it),
// then from the click on "Full resolution" to the first frame of the whole file, and
// the same again with the decimated mesh in the station's cache (the viewer reopened).
//   NODE_PATH=build/tests/web/browser/node_modules node tests/web/browser/viewer_load.js \
//     build/bin/handstation <session>/export/deviation.ply [screenshot.png|-] [Mbit/s]
// (screenshot.png: the full view; screenshot_decimated.png: the quick one; Mbit/s: the page's
// downloads throttled to that rate with 20 ms latency, Chromium's network emulation, after login)
'use strict';
const { chromium } = require('playwright-core');
const { spawn, spawnSync } = require('child_process');
const fs = require('fs');
const [exe, ply, shotArg, mbit] = process.argv.slice(2);
const shot = shotArg && shotArg !== '-' ? shotArg : null;
const data = fs.mkdtempSync(require('path').join(require('os').tmpdir(), 'hs_viewer_'));
(async () => {
  spawnSync(exe, ['account', 'add', '--data', data, '--username', 'tina', '--role', 'technician'], { input: 'tina-password\n' });
  const server = spawn(exe, ['serve', '--data', data, '--port', '0', '--test-stages'], { stdio: ['ignore', 'pipe', 'pipe'] });
  const url = await new Promise((res) => { let log = ''; const f = (c) => { log += c; const m = /127\.0\.0\.1:(\d+)\//.exec(log); if (m) res(`http://127.0.0.1:${m[1]}`); }; server.stdout.on('data', f); server.stderr.on('data', f); });
  const browser = await chromium.launch({ executablePath: '/usr/bin/chromium', headless: true, args: ['--no-sandbox', '--use-angle=swiftshader', '--enable-unsafe-swiftshader'] });
  const page = await browser.newPage({ viewport: { width: 1280, height: 900 } });
  page.on('pageerror', (e) => console.log('pageerror', e.message));
  await page.goto(url);
  await page.fill('#login-user', 'tina'); await page.fill('#login-pass', 'tina-password'); await page.click('#login-submit');
  await page.check('#posture-ok'); await page.fill('#pseudonym', 'RV-1'); await page.click('#start-session');
  await page.waitForSelector('tr[data-pseudonym="RV-1"] .badge[data-state="done"]', { timeout: 20000 });
  fs.copyFileSync(ply, `${data}/captures/session_1/export/deviation.ply`);
  if (mbit) {
    const cdp = await page.context().newCDPSession(page);
    await cdp.send('Network.emulateNetworkConditions', { offline: false, latency: 20,
      downloadThroughput: Number(mbit) * 1e6 / 8, uploadThroughput: Number(mbit) * 1e6 / 8 });
    console.log(`network throttled to ${mbit} Mbit/s, 20 ms latency`);
  }
  await page.waitForSelector('button[data-action="viewer"]', { timeout: 10000 });
  const quick = async (what) => {
    const t0 = Date.now();
    await page.click('button[data-action="viewer"]');
    await page.waitForSelector('#viewer-status:not([data-state="loading"])', { timeout: 60000 });
    console.log(`${what}: ${await page.textContent('#viewer-status')} First frame ${Date.now() - t0} ms after the click.`);
  };
  await quick('3D result, first request');
  if (shot) await page.locator('#viewer-card').screenshot({ path: shot.replace(/\.png$/, '_decimated.png') });
  if (await page.isVisible('#viewer-full')) {
    const t1 = Date.now();
    await page.click('#viewer-full');
    await page.waitForSelector('#viewer-status[data-state="ready"][data-resolution="full"]', { timeout: 60000 });
    console.log(`Full resolution: ${await page.textContent('#viewer-status')} First frame ${Date.now() - t1} ms after the click.`);
    if (shot) await page.locator('#viewer-card').screenshot({ path: shot });
    await page.click('#viewer-close');
    await quick('3D result again (decimated mesh cached)');
  }
  await browser.close(); server.kill('SIGTERM');
  await new Promise((r) => server.on('exit', r));
  fs.rmSync(data, { recursive: true, force: true });
})();
