// The browser monitor's figures (a benchmark: prints figures, never passes or
// fails on time): sample-to-pixel latency with 1 and with 20 tabs on one run,
// and the monitor's CPU while a sweep runs two points at a time.
//
//   node bench/run-monitor-latency.mjs        (bench/run-monitor-latency.sh sets the paths)
//
// A real drumsimd (--workers 2) on a temporary store, `drumsim monitor` in
// front of it, Debian's chromium driven by playwright-core (as the browser
// tests in tests/browser). Latency: a sample's time at the daemon is when a
// direct WatchRun client on loopback (`drumsim watch`, line-buffered through
// stdbuf) receives it; its time in the page is when the run page's chart has
// drawn it (the page sets #sample-count's data-count in the animation frame
// that hands the new points to uPlot; a MutationObserver in each tab stamps
// that moment). Both are wall-clock times of this machine (Date.now() here,
// performance.timeOrigin + performance.now() in the page). Only samples that
// arrive after every tab has loaded the run's history count.
// CPU: the monitor process's user + system time (/proc/PID/stat) over the
// sweep's wall time, with one tab on the sweep's page and one on the runs page.
//
// Environment: DRUMSIM_PATH, DRUMSIMD_PATH (the binaries), DRUMSIM_WEB_DEPS
// (the npm folder with playwright-core), DRUMSIM_CHROMIUM (/usr/bin/chromium),
// SAMPLES (live samples per latency case, default 200), TABS ("1 20"),
// SAMPLE_INTERVAL (simulated s between samples of the watched run, default 0.5),
// SWEEP=0 (leave out the CPU figure), SWEEP_POINT_S (simulated s per sweep point, 20).
import { spawn, spawnSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import readline from 'node:readline';
import { createRequire } from 'node:module';

const DRUMSIM = process.env.DRUMSIM_PATH;
const DRUMSIMD = process.env.DRUMSIMD_PATH;
const WEB_DEPS = process.env.DRUMSIM_WEB_DEPS;
const CHROMIUM = process.env.DRUMSIM_CHROMIUM || '/usr/bin/chromium';
const SAMPLES = Number(process.env.SAMPLES || 200);
const TABS = (process.env.TABS || '1 20').split(/\s+/).filter(Boolean).map(Number);
const SAMPLE_INTERVAL = Number(process.env.SAMPLE_INTERVAL || 0.5);
const LONG = 600_000;  // ms: a deadline only a hang exceeds

const chromium = createRequire(path.join(WEB_DEPS, 'package.json'))('playwright-core').chromium;
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
const children = [];
process.on('exit', () => { for (const c of children) { try { c.kill('SIGKILL'); } catch (e) { /* gone */ } } });
for (const sig of ['SIGTERM', 'SIGINT']) process.on(sig, () => process.exit(1));

const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'drumsim-monitor-bench-'));
const env = Object.assign({}, process.env, { XDG_CONFIG_HOME: dir + '/config' });
delete env.DRUMSIM_TOKEN;
delete env.DRUMSIM_SERVER;

async function waitFile(file, what) {
  for (let i = 0; i < 3000; ++i) {
    if (fs.existsSync(file) && fs.readFileSync(file, 'utf8').trim()) return fs.readFileSync(file, 'utf8').trim();
    await sleep(100);
  }
  throw new Error(what + ' did not write ' + file);
}
function cli(args) {
  const r = spawnSync(DRUMSIM, args, { env: Object.assign({ DRUMSIM_SERVER: server }, env), encoding: 'utf8', timeout: LONG });
  if (r.status !== 0) throw new Error('drumsim ' + args.join(' ') + ': ' + r.stderr);
  return r.stdout;
}
const runJson = (id) => JSON.parse(cli(['get', id, '-o', 'json']));
const stateOf = (run) => String(run.state).replace(/^RUN_STATE_/, '');
async function waitFor(what, fn, ms = LONG) {
  const end = Date.now() + ms;
  for (;;) {
    const v = await fn();
    if (v) return v;
    if (Date.now() > end) throw new Error('timed out waiting for ' + what);
    await sleep(200);
  }
}
function tiny(duration, sampleInterval) {
  return {
    particles: { explicit: [-0.003, 0.0, 0.003].map((y) => ({ position: [0.0, y, -0.02] })) },
    time: { duration, sample_interval: sampleInterval },
    filling: { settle_max_time: 0.05 },
  };
}
function quantile(sorted, q) {
  if (sorted.length === 0) return NaN;
  const k = Math.min(sorted.length - 1, Math.max(0, Math.ceil(q * sorted.length) - 1));
  return sorted[k];
}
function cpuSeconds(pid) {  // user + system time of a process, s
  const f = fs.readFileSync('/proc/' + pid + '/stat', 'utf8');
  const fields = f.slice(f.lastIndexOf(')') + 2).split(' ');
  const tick = Number(spawnSync('getconf', ['CLK_TCK'], { encoding: 'utf8' }).stdout.trim()) || 100;
  return (Number(fields[11]) + Number(fields[12])) / tick;
}

// The daemon and the monitor.
const portFile = path.join(dir, 'drumsimd.port');
const dlog = fs.openSync(path.join(dir, 'drumsimd.log'), 'a');
const daemon = spawn(DRUMSIMD, ['--listen', '127.0.0.1:0', '--port-file', portFile, '--store', dir + '/drumsim.db',
  '--bed-cache', dir + '/beds', '--snapshots', dir + '/snapshots', '--checkpoints', dir + '/ckpt', '--workers', '2'],
{ stdio: ['ignore', dlog, dlog], env });
children.push(daemon);
const server = '127.0.0.1:' + await waitFile(portFile, 'drumsimd');
await waitFor('drumsimd serving', async () => spawnSync(DRUMSIM, ['list', '--timeout', '2'],
  { env: Object.assign({ DRUMSIM_SERVER: server }, env) }).status === 0);
const monPort = path.join(dir, 'monitor.port');
const mlog = fs.openSync(path.join(dir, 'monitor.log'), 'a');
const monitor = spawn(DRUMSIM, ['monitor', '--listen', '127.0.0.1:0', '--port-file', monPort, '--server', server],
  { stdio: ['ignore', mlog, mlog], env });
children.push(monitor);
const url = 'http://127.0.0.1:' + await waitFile(monPort, 'drumsim monitor');
const browser = await chromium.launch({
  executablePath: CHROMIUM, headless: true, timeout: LONG,
  args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
    '--disable-background-networking', '--disable-component-update', '--disable-sync',
    '--disable-renderer-backgrounding', '--disable-background-timer-throttling'],
});
async function newPage(u) {
  const ctx = await browser.newContext({ viewport: { width: 1280, height: 900 } });
  const page = await ctx.newPage();
  page.setDefaultTimeout(LONG);
  // Each time the chart's sample count changes (set in the frame that redraws
  // the chart), the wall-clock time and the new count.
  await page.addInitScript(() => {
    window.__drawn = [];
    const watch = () => {
      const el = document.getElementById('sample-count');
      if (!el) return false;
      new MutationObserver(() => {
        window.__drawn.push([Number(el.dataset.count), performance.timeOrigin + performance.now()]);
      }).observe(el, { attributes: true, attributeFilter: ['data-count'] });
      return true;
    };
    const poll = () => { if (!watch()) setTimeout(poll, 5); };
    document.addEventListener('DOMContentLoaded', poll);
  });
  await page.goto(u);
  return page;
}
// A tab's sample count, or -1 when its renderer does not answer within 30 s.
const countOf = (page) => Promise.race([page.$eval('#sample-count', (e) => Number(e.dataset.count)),
  sleep(30_000).then(() => -1)]);

console.log(`drumsim monitor figures: ${spawnSync(DRUMSIM, ['--version'], { encoding: 'utf8' }).stdout.trim()}; ` +
  `${os.cpus()[0].model}, ${os.cpus().length} vCPU; load average ${os.loadavg().map((x) => x.toFixed(1)).join(' ')}`);

// Sample-to-pixel latency with `tabs` tabs on one live run.
async function latency(tabs) {
  const scene = path.join(dir, 'latency.json');
  fs.writeFileSync(scene, JSON.stringify(tiny(2e5 * SAMPLE_INTERVAL, SAMPLE_INTERVAL)));
  const id = cli(['submit', '--scene', scene, '--name', 'latency-' + tabs]).trim().split('\n')[0];
  await waitFor('the run to sample', async () => Number(runJson(id).sample_count) > 0);
  const pages = [];
  for (let i = 0; i < tabs; ++i) {
    pages.push(await newPage(url + '/runs/' + id));
    if (tabs > 1) console.log(`  tab ${i + 1} of ${tabs} open`);
  }
  for (let i = 0; i < pages.length; ++i) {
    await waitFor('samples in tab ' + (i + 1), async () => (await countOf(pages[i])) > 0);
    if (tabs > 1) console.log(`  tab ${i + 1} of ${tabs} has drawn the run's history`);
  }
  // From here on: the direct watcher's arrival time of each sample.
  const from = Number(runJson(id).sample_count) + 2;
  const arrived = new Map();
  const watch = spawn('stdbuf', ['-oL', DRUMSIM, 'watch', id, '--from', String(from), '--no-headers', '--server', server],
    { stdio: ['ignore', 'pipe', 'ignore'], env });
  children.push(watch);
  let next = from;
  readline.createInterface({ input: watch.stdout }).on('line', (line) => {
    if (line.trim() && !line.startsWith('#')) arrived.set(next++, Date.now());
  });
  await waitFor(SAMPLES + ' live samples', async () => arrived.size >= SAMPLES + 5);
  console.log(`  ${arrived.size} live samples received by the direct watcher`);
  // Every tab has drawn the last sample counted.
  const last = from + SAMPLES - 1;
  for (const p of pages) await waitFor('every tab to draw', async () => (await countOf(p)) > last);
  watch.kill('SIGTERM');
  cli(['cancel', id]);
  const lat = [];
  const perTab = [];
  for (const p of pages) {
    const drawn = await p.evaluate(() => window.__drawn);
    const mine = [];
    let k = 0;
    for (let i = from; i <= last; ++i) {
      while (k < drawn.length && drawn[k][0] <= i) ++k;  // the first redraw that holds sample i
      if (k < drawn.length && arrived.has(i)) mine.push(drawn[k][1] - arrived.get(i));
    }
    mine.sort((a, b) => a - b);
    perTab.push(quantile(mine, 0.5));
    lat.push(...mine);
  }
  lat.sort((a, b) => a - b);
  perTab.sort((a, b) => a - b);
  for (const p of pages) await p.context().close();
  const rate = SAMPLES / ((arrived.get(last) - arrived.get(from)) / 1000);
  console.log(`latency, ${tabs} tab(s): ${lat.length} sample-draws (${SAMPLES} samples at ${rate.toFixed(1)}/s x ${tabs} tabs): ` +
    `median ${quantile(lat, 0.5).toFixed(1)} ms, p99 ${quantile(lat, 0.99).toFixed(1)} ms, max ${lat[lat.length - 1].toFixed(1)} ms; ` +
    `tabs' medians ${perTab[0].toFixed(1)}-${perTab[perTab.length - 1].toFixed(1)} ms; load average ${os.loadavg()[0].toFixed(1)}`);
  await waitFor('the cancel', async () => stateOf(runJson(id)) === 'CANCELLED');
}

// The monitor's CPU while a sweep runs two points at a time (drumsimd --workers 2).
async function sweepCpu() {
  const base = path.join(dir, 'sweep.json');
  fs.writeFileSync(base, JSON.stringify(tiny(Number(process.env.SWEEP_POINT_S || 20), 0.01)));
  const out = cli(['sweep', 'submit', '--scene', base, '--name', 'cpu-sweep',
    '--forcing', '0:120:a', '--forcing', '0.5:120:b', '--forcing', '0.8:120:c',
    '--omega', '2', '--omega', '5', '--omega', '10']);
  const id = out.match(/sweep-[0-9a-f]{12}/)[0];
  const sweepPage = await newPage(url + '/sweeps/' + id);
  const runsPage = await newPage(url + '/runs');
  await sweepPage.waitForSelector('#sweep-grid');
  const c0 = cpuSeconds(monitor.pid), t0 = Date.now();
  await sweepPage.waitForFunction(() => {
    const d = document.querySelector('#sweep-done');
    return d && d.dataset.done === d.dataset.total;
  }, null, { timeout: LONG });
  const c1 = cpuSeconds(monitor.pid), t1 = Date.now();
  const wall = (t1 - t0) / 1000;
  const sweep = JSON.parse(cli(['sweep', 'get', id, '-o', 'json']));
  const samples = sweep.points.length ? sweep.points.length * Number(process.env.SWEEP_POINT_S || 20) / 0.01 : 0;
  console.log(`monitor CPU, a 9-point sweep two at a time (2 tabs: the sweep's page and the runs page): ` +
    `${(c1 - c0).toFixed(2)} CPU s over ${wall.toFixed(1)} s = ${(100 * (c1 - c0) / wall).toFixed(1)}% of one vCPU ` +
    `(${samples} samples stored by the sweep; load average ${os.loadavg()[0].toFixed(1)})`);
  await sweepPage.context().close();
  await runsPage.context().close();
}

try {
  for (const t of TABS) await latency(t);
  if (process.env.SWEEP !== '0') await sweepCpu();
} finally {
  await browser.close();
}
process.exit(0);
