// What the browser tests share: named checks with a tally, `handstation serve` started
// and found by the URL it prints, Chromium with software WebGL, and signing in.
'use strict';
const { chromium } = require('playwright-core');
const { spawn, spawnSync } = require('child_process');
const path = require('path');

const tally = { passed: 0, failed: 0 };

async function check(name, fn) {
  try {
    await fn();
    tally.passed++;
    console.log(`ok - ${name}`);
  } catch (e) {
    tally.failed++;
    console.log(`FAILED - ${name}: ${e.message.split('\n')[0]}`);
  }
}
function assert(cond, what) { if (!cond) throw new Error(what); }

// Runs a handstation command to its end; throws with its output when it fails.
function handstation(exe, args, input) {
  const r = spawnSync(exe, args, { input, encoding: 'utf8' });
  if (r.status !== 0) throw new Error(`handstation ${args.slice(0, 2).join(' ')}: ${r.stderr || r.stdout}`);
  return r.stdout;
}

// Children that die with this test when it is killed (dies_with_parent.sh).
const diesWithParent = path.join(__dirname, 'dies_with_parent.sh');

// `handstation serve <args>`; resolves once it listens: { server, url, log() }.
function startServer(exe, args, timeoutMs = 20000) {
  const server = spawn(diesWithParent, [exe, 'serve', ...args], { stdio: ['ignore', 'pipe', 'pipe'] });  // exec: the same pid
  let log = '';
  return new Promise((resolve, reject) => {
    const timer = setTimeout(() => reject(new Error(`server did not start: ${log}`)), timeoutMs);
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

async function stopServer(station, signal = 'SIGTERM') {
  if (station.server.exitCode !== null || station.server.signalCode !== null) return;
  station.server.kill(signal);
  await new Promise((r) => station.server.on('exit', r));
}

// SwiftShader gives headless Chromium WebGL for the 3D viewer without a GPU.
function launchBrowser() {
  return chromium.launch({ executablePath: path.join(__dirname, 'chromium.sh'), headless: true,
    env: { ...process.env, HS_CHROMIUM: process.env.CHROMIUM || '/usr/bin/chromium' },
    args: ['--no-sandbox', '--use-angle=swiftshader', '--enable-unsafe-swiftshader'] });
}

// A new browser context (its own cookies) signed in as `user`.
async function logIn(browser, url, user, password) {
  const context = await browser.newContext({ viewport: { width: 1280, height: 900 } });
  const page = await context.newPage();
  page.on('pageerror', (e) => console.log(`# page error (${user}): ${e.message}`));
  await page.goto(url);
  await page.fill('#login-user', user);
  await page.fill('#login-pass', password);
  await page.click('#login-submit');
  return page;
}

// The 3D viewer's canvas in numbers: red and blue pixels (the deviation colours) and the
// fraction of the view that differs from the background (its corner pixel).
function viewerPixels(page) {
  return page.evaluate(() => {
    const src = document.querySelector('#viewer-canvas canvas');
    const c = document.createElement('canvas');
    c.width = src.width; c.height = src.height;
    const g = c.getContext('2d');
    g.drawImage(src, 0, 0);
    const d = g.getImageData(0, 0, c.width, c.height).data;
    let red = 0, blue = 0, drawn = 0;
    for (let i = 0; i < d.length; i += 4) {
      if (d[i] > d[i + 1] + 60 && d[i] > d[i + 2] + 60) red++;
      if (d[i + 2] > d[i] + 60 && d[i + 2] > d[i + 1] + 60) blue++;
      if (Math.abs(d[i] - d[0]) + Math.abs(d[i + 1] - d[1]) + Math.abs(d[i + 2] - d[2]) > 30) drawn++;
    }
    return { red, blue, drawn: drawn / (c.width * c.height) };
  });
}

// Prints the tally and exits with its verdict; `main` is the test's body.
function run(main) {
  main().then(() => {
    console.log(`${tally.passed} passed, ${tally.failed} failed`);
    process.exit(tally.failed ? 1 : 0);
  }, (e) => {
    console.log(`FAILED - ${e.message}`);
    console.log(`${tally.passed} passed, ${tally.failed + 1} failed`);
    process.exit(1);
  });
}

module.exports = { check, assert, handstation, startServer, stopServer, launchBrowser, logIn, viewerPixels, run, tally };
