// UI latency of the live preview in headless Chromium: `handstation serve` on a
// temporary data folder with the given rig, one technician's page open for
// `seconds`, request-to-decoded-picture times from the page (window.hsPreviewStats).
//   NODE_PATH=build/tests/web/browser/node_modules node tests/web/browser/preview_latency.js \
//     build/bin/handstation config/rigs/sim-50.yaml [seconds]
'use strict';
const { chromium } = require('playwright-core');
const { spawn, spawnSync } = require('child_process');
const fs = require('fs');
const os = require('os');
const path = require('path');

const [exe, rig, seconds = '15'] = process.argv.slice(2);
const data = fs.mkdtempSync(path.join(os.tmpdir(), 'hs_preview_'));

(async () => {
  const add = spawnSync(exe, ['account', 'add', '--data', data, '--username', 'tina', '--role', 'technician'], { input: 'tina-password\n' });
  if (add.status !== 0) throw new Error(`account add: ${add.stderr}`);
  const server = spawn(exe, ['serve', '--data', data, '--port', '0', '--rig', rig], { stdio: ['ignore', 'pipe', 'pipe'] });
  const url = await new Promise((resolve, reject) => {
    let log = '';
    const onData = (c) => { log += c; const m = /http:\/\/127\.0\.0\.1:(\d+)\//.exec(log); if (m) resolve(`http://127.0.0.1:${m[1]}`); };
    server.stdout.on('data', onData);
    server.stderr.on('data', onData);
    server.on('exit', (code) => reject(new Error(`server exited ${code}: ${log}`)));
  });
  const browser = await chromium.launch({ executablePath: process.env.CHROMIUM || '/usr/bin/chromium', headless: true, args: ['--no-sandbox'] });
  try {
    const page = await browser.newPage();
    await page.goto(url);
    await page.fill('#login-user', 'tina');
    await page.fill('#login-pass', 'tina-password');
    await page.click('#login-submit');
    await page.waitForSelector('#preview-status[data-state="live"]', { timeout: 30000 });
    await page.evaluate(() => { window.hsPreviewStats.latencies_ms.length = 0; window.hsPreviewStats.frames = 0; });
    await page.waitForTimeout(Number(seconds) * 1000);
    const s = await page.evaluate(() => ({ ...window.hsPreviewStats, latencies_ms: window.hsPreviewStats.latencies_ms.slice() }));
    const lat = s.latencies_ms.sort((a, b) => a - b);
    const q = (p) => lat[Math.min(lat.length - 1, Math.floor(p * lat.length))].toFixed(1);
    console.log(`${rig}: ${s.frames} frames in ${seconds} s (${(s.frames / Number(seconds)).toFixed(1)} per second), ` +
      `mosaic ${s.width}x${s.height}; request to picture: median ${q(0.5)} ms, p90 ${q(0.9)} ms, worst ${q(1)} ms`);
  } finally {
    await browser.close();
    server.kill('SIGTERM');
    await new Promise((r) => server.on('exit', r));
    fs.rmSync(data, { recursive: true, force: true });
  }
})().catch((e) => { console.error(e.message); process.exit(1); });
