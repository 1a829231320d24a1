// No Chromium outlives a killed browser test: a child node process launches the browser as the
// tests do (harness.launchBrowser) with a page open, and is SIGKILLed; every process of the
// browser's tree must be gone within 1 s (polled; the wait for it is bounded at 30 s).
'use strict';
const { spawn } = require('child_process');
const fs = require('fs');
const h = require('./harness');

if (process.argv[2] === 'child') {
  (async () => {
    const browser = await h.launchBrowser();
    const page = await browser.newPage();
    await page.setContent('<p>kept open until this process is killed</p>');
    console.log('ready');
  })().catch((e) => { console.log(`failed ${e.message}`); process.exit(1); });
  return;
}

// pid -> [state, ppid] of every process.
function processes() {
  const out = new Map();
  for (const d of fs.readdirSync('/proc')) {
    if (!/^\d+$/.test(d)) continue;
    try {
      const stat = fs.readFileSync(`/proc/${d}/stat`, 'utf8');
      const f = stat.slice(stat.lastIndexOf(')') + 2).split(' ');
      out.set(Number(d), [f[0], Number(f[1])]);
    } catch { /* gone meanwhile */ }
  }
  return out;
}
function tree(root) {
  const all = processes(), found = [root];
  for (let i = 0; i < found.length; i++)
    for (const [pid, [, ppid]] of all) if (ppid === found[i]) found.push(pid);
  return found;
}
const alive = (pid, all) => all.has(pid) && all.get(pid)[0] !== 'Z';  // a zombie has ended

h.run(async () => {
  const child = spawn(process.execPath, [__filename, 'child'], { stdio: ['ignore', 'pipe', 'inherit'], env: process.env });
  let out = '';
  await new Promise((resolve, reject) => {
    const timer = setTimeout(() => reject(new Error(`no browser within 60 s: ${out}`)), 60000);
    child.stdout.on('data', (c) => {
      out += c;
      if (/ready/.test(out)) { clearTimeout(timer); resolve(); }
      if (/failed/.test(out)) { clearTimeout(timer); reject(new Error(out)); }
    });
  });
  const pids = tree(child.pid).slice(1);  // Chromium and its processes, below the child
  h.assert(pids.length > 1, `no Chromium below the child ${child.pid}`);
  console.log(`# Chromium: ${pids.length} processes`);
  child.kill('SIGKILL');
  await new Promise((r) => child.on('exit', r));
  const died = Date.now();
  let left = pids;
  while (left.length > 0 && Date.now() - died < 30000) {
    await new Promise((r) => setTimeout(r, 2));
    const all = processes();
    left = left.filter((pid) => alive(pid, all));
  }
  const ms = Date.now() - died;
  await h.check(`no Chromium process outlives the killed test by 1 s (the last went after ${ms} ms)`, () => {
    h.assert(left.length === 0, `still running after 30 s: ${left.join(', ')}`);
    h.assert(ms < 1000, `${ms} ms`);
  });
  for (const pid of left) try { process.kill(pid, 'SIGKILL'); } catch { /* gone */ }
});
