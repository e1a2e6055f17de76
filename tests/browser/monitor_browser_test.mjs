// `drumsim monitor` in a real Chromium (Debian's chromium, driven by
// playwright-core from <build>/web-deps): a real drumsimd on a temp store, the
// drumsim CLI to submit work, the monitor in between, and the pages checked as a
// user sees them. One case per CTest test (label `browser`):
//   node monitor_browser_test.mjs runs|sweep|reader|tabs
// Exits 77 (CTest: skipped) when Chromium or playwright-core is not installed.
// Screenshots go to $DRUMSIM_BROWSER_OUT (the build folder's browser-screenshots/).
// Waits are bounded by events (a selector, a count), with deadlines only a hang
// would exceed.
import { spawn, spawnSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { createRequire } from 'node:module';
import net from 'node:net';
import assert from 'node:assert/strict';

const DRUMSIM = process.env.DRUMSIM_PATH;
const DRUMSIMD = process.env.DRUMSIMD_PATH;
const WEB_DEPS = process.env.DRUMSIM_WEB_DEPS;
const OUT = process.env.DRUMSIM_BROWSER_OUT || path.join(os.tmpdir(), 'drumsim-browser');
const CHROMIUM = process.env.DRUMSIM_CHROMIUM || '/usr/bin/chromium';
const LONG = 180_000;  // ms: a deadline only a hang exceeds

function skip(why) {
  console.log('SKIP: ' + why);
  process.exit(77);
}
if (!fs.existsSync(CHROMIUM)) skip(CHROMIUM + ' is not installed (apt-get install chromium)');
let chromium;
try {
  chromium = createRequire(path.join(WEB_DEPS, 'package.json'))('playwright-core').chromium;
} catch (e) {
  skip('playwright-core is not installed in ' + WEB_DEPS + ' (deploy/install-deps.sh)');
}
fs.mkdirSync(OUT, { recursive: true });

const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
const children = [];
for (const sig of ['SIGTERM', 'SIGINT']) process.on(sig, () => process.exit(1));
process.on('exit', () => { for (const c of children) { try { c.kill('SIGKILL'); } catch (e) { /* gone */ } } });

function tiny(duration, sampleInterval) {
  return {
    particles: { explicit: [-0.003, 0.0, 0.003].map((y) => ({ position: [0.0, y, -0.02] })) },
    time: { duration, sample_interval: sampleInterval },
    filling: { settle_max_time: 0.05 },
  };
}

async function waitFile(file, what, proc) {
  for (let i = 0; i < 600; ++i) {
    if (fs.existsSync(file) && fs.readFileSync(file, 'utf8').trim()) return fs.readFileSync(file, 'utf8').trim();
    if (proc && proc.exitCode !== null) throw new Error(what + ' exited with ' + proc.exitCode);
    await sleep(100);
  }
  throw new Error(what + ' did not write ' + file);
}

class Env {
  constructor(name) {
    this.dir = fs.mkdtempSync(path.join(os.tmpdir(), 'drumsim-browser-' + name + '-'));
    this.env = Object.assign({}, process.env, { XDG_CONFIG_HOME: this.dir + '/config' });
    delete this.env.DRUMSIM_TOKEN;
    delete this.env.DRUMSIM_SERVER;
  }
  write(name, text) { const f = path.join(this.dir, name); fs.writeFileSync(f, text); return f; }
  // drumsim ARGS against the daemon (extra env: e.g. DRUMSIM_TOKEN).
  cli(args, env = {}) {
    const r = spawnSync(DRUMSIM, args, { env: Object.assign({ DRUMSIM_SERVER: this.server }, this.env, env),
      encoding: 'utf8', timeout: LONG });
    return { code: r.status, out: r.stdout, err: r.stderr };
  }
  cliOk(args, env = {}) {
    const r = this.cli(args, env);
    assert.equal(r.code, 0, 'drumsim ' + args.join(' ') + ': ' + r.err);
    return r.out;
  }
  async startDaemon(extra = [], listen = '127.0.0.1:0') {
    const log = fs.openSync(path.join(this.dir, 'drumsimd.log'), 'a');
    const portFile = path.join(this.dir, 'drumsimd.port');
    this.daemon = spawn(DRUMSIMD, ['--listen', listen, '--port-file', portFile, '--store', this.dir + '/drumsim.db',
      '--bed-cache', this.dir + '/beds', '--snapshots', this.dir + '/snapshots', '--checkpoints', this.dir + '/ckpt',
      '--log-level', 'debug', ...extra], { stdio: ['ignore', log, log], env: this.env });
    children.push(this.daemon);
    if (listen.startsWith('unix:')) this.server = listen;
    else this.server = '127.0.0.1:' + await waitFile(portFile, 'drumsimd', this.daemon);
  }
  async waitServing(env = {}) {
    for (let i = 0; i < 200; ++i) {
      if (this.cli(['list', '--timeout', '2'], env).code === 0) return;
      await sleep(200);
    }
    throw new Error('drumsimd is not serving:\n' + this.daemonLog());
  }
  daemonLog() { try { return fs.readFileSync(path.join(this.dir, 'drumsimd.log'), 'utf8'); } catch (e) { return ''; } }
  async startMonitor(extra = [], env = {}) {
    const portFile = path.join(this.dir, 'monitor-' + children.length + '.port');
    const log = fs.openSync(path.join(this.dir, 'monitor.log'), 'a');
    const m = spawn(DRUMSIM, ['monitor', '--listen', '127.0.0.1:0', '--port-file', portFile, '--server', this.server, ...extra],
      { stdio: ['ignore', log, log], env: Object.assign({}, this.env, env) });
    children.push(m);
    const port = await waitFile(portFile, 'drumsim monitor', m);
    return { proc: m, port, url: (extra.includes('--tls-cert') ? 'https' : 'http') + '://127.0.0.1:' + port };
  }
  async browser() {
    this.b = await chromium.launch({
      executablePath: CHROMIUM, headless: true, timeout: LONG,
      args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
        '--disable-background-networking', '--disable-component-update', '--disable-sync'],
    });
    return this.b;
  }
  async page(url, options = {}) {
    const ctx = await this.b.newContext(Object.assign({ viewport: { width: 1280, height: 900 } }, options));
    const page = await ctx.newPage();
    page.setDefaultTimeout(LONG);
    page.on('dialog', (d) => d.accept());
    page.on('pageerror', (e) => console.log('page error: ' + e.message));
    if (url) await page.goto(url);
    return page;
  }
  async close() {
    if (this.b) await this.b.close();
    for (const c of children) { try { c.kill('SIGTERM'); } catch (e) { /* gone */ } }
  }
}

async function shot(page, name) {
  await page.screenshot({ path: path.join(OUT, name + '.png'), fullPage: true });
}

async function waitFor(what, fn, ms = LONG) {
  const end = Date.now() + ms;
  for (;;) {
    const v = await fn();
    if (v) return v;
    if (Date.now() > end) throw new Error('timed out waiting for ' + what);
    await sleep(250);
  }
}

// A free loopback port (bound and released; a tiny race is accepted).
function freePort() {
  return new Promise((resolve) => {
    const srv = net.createServer();
    srv.listen(0, '127.0.0.1', () => { const p = srv.address().port; srv.close(() => resolve(p)); });
  });
}

async function metric(port, series) {
  const res = await fetch('http://127.0.0.1:' + port + '/metrics');
  const text = await res.text();
  const line = text.split('\n').find((l) => l.startsWith(series + ' '));
  return line === undefined ? null : Number(line.slice(series.length + 1));
}

function runJson(env, id, extra = {}) { return JSON.parse(env.cliOk(['get', id, '-o', 'json'], extra)); }
const stateOf = (run) => String(run.state).replace(/^RUN_STATE_/, '');
const countOf = (page) => page.$eval('#sample-count', (e) => Number(e.dataset.count));

// A run submitted through the CLI appears in the runs page without a reload;
// a long run's chart gains points while it runs (and the cancel button stops
// it); a finished run's Delta K_min on the page is `drumsim get -o json`'s.
async function caseRuns() {
  const env = new Env('runs');
  try {
    await env.startDaemon(['--workers', '2']);
    await env.waitServing();
    const mon = await env.startMonitor();
    await env.browser();
    const page = await env.page(mon.url + '/runs');
    await page.waitForSelector('table#runs');
    let reloads = 0;
    page.on('load', () => ++reloads);

    // A sample every 2 s of simulated time (a few a second): each new tab loads
    // the history so far, which must stay small for 20 tabs to open quickly.
    const longScene = env.write('long.json', JSON.stringify(tiny(20000, 2)));
    const longId = env.cliOk(['submit', '--scene', longScene, '--name', 'browser-long']).trim().split('\n')[0];
    await page.waitForSelector(`tr[data-run-id="${longId}"]`);
    assert.equal(reloads, 0, 'the runs page reloaded');
    await shot(page, 'runs');

    // Into the run's page by its link (no reload), the chart fills while it runs.
    await page.click(`tr[data-run-id="${longId}"] a`);
    await page.waitForSelector('#kt-chart canvas');
    await waitFor('the first samples', async () => (await countOf(page)) > 0);
    const n1 = await countOf(page);
    const n2 = await waitFor('more samples', async () => { const n = await countOf(page); return n > n1 ? n : 0; });
    assert.equal(stateOf(runJson(env, longId)), 'RUNNING', 'the run ended before the chart grew');
    console.log(`chart grew from ${n1} to ${n2} samples while ${longId} ran`);
    assert.equal(reloads, 0, 'the page reloaded');
    await page.click('#log-scale');  // linear axis
    await shot(page, 'run-live');
    await page.click('#log-scale');
    await page.click('#cancel');
    await waitFor('the cancel', async () => stateOf(runJson(env, longId)) === 'CANCELLED');
    await page.waitForSelector('#run-info .state.CANCELLED');

    // A short run to its end: the summary's Delta K_min is the CLI's.
    const shortScene = env.write('short.json', JSON.stringify(tiny(0.3, 0.002)));
    const shortId = env.cliOk(['submit', '--wait', '--scene', shortScene, '--name', 'browser-short']).trim().split('\n')[0];
    const got = runJson(env, shortId);
    assert.equal(stateOf(got), 'SUCCEEDED');
    await page.goto(mon.url + '/runs/' + shortId);
    const cell = await page.waitForSelector('#summary-delta-k-min');
    const onPage = JSON.parse(await cell.getAttribute('data-value'));
    assert.equal(Number(onPage), Number(got.summary.delta_k_min), 'Delta K_min on the page vs drumsim get -o json');
    await waitFor('every sample', async () => (await countOf(page)) === Number(got.sample_count));
    console.log(`Delta K_min of ${shortId}: page ${onPage}, drumsim get ${got.summary.delta_k_min}`);
    await shot(page, 'run-final');
    // The downloads answer with the files.
    const csv = await page.evaluate(async (id) => (await fetch('/api/v1/runs/' + id + '/samples.csv')).text(), shortId);
    assert.equal(csv.trim().split('\n').length, Number(got.sample_count) + 1, 'samples CSV rows');
    for (const [ext, type] of [['svg', 'image/svg+xml'], ['png', 'image/png']]) {
      const r = await page.evaluate(async ([id, e]) => {
        const res = await fetch('/api/v1/runs/' + id + '/plot.' + e);
        return { status: res.status, type: res.headers.get('content-type'), size: (await res.arrayBuffer()).byteLength };
      }, [shortId, ext]);
      assert.equal(r.status, 200, 'plot.' + ext);
      assert.equal(r.type, type);
      assert.ok(r.size > 1000, 'plot.' + ext + ' size ' + r.size);
    }
    const daemonPage = await env.page(mon.url + '/daemon');
    await daemonPage.waitForSelector('#health');
    assert.equal(await daemonPage.textContent('#health'), 'SERVING');
    await shot(daemonPage, 'daemon');
  } catch (e) {
    console.log('--- drumsimd log (tail) ---\n' + env.daemonLog().slice(-4000));
    throw e;
  } finally {
    await env.close();
  }
}

// A sweep's page fills its grid as points finish and draws Delta K_min(Omega)
// and Fig. 3b (the measured Omega_c against the model's curve).
async function caseSweep() {
  const env = new Env('sweep');
  try {
    await env.startDaemon(['--workers', '2']);
    await env.waitServing();
    const mon = await env.startMonitor();
    await env.browser();
    const base = env.write('base.json', JSON.stringify(tiny(0.3, 0.01)));
    const out = env.cliOk(['sweep', 'submit', '--scene', base, '--name', 'browser-sweep',
      '--forcing', '0:120:a', '--forcing', '0.5:120:b', '--forcing', '0.8:120:c',
      '--omega', '2', '--omega', '5', '--omega', '10']);
    const id = out.match(/sweep-[0-9a-f]{12}/)[0];
    const page = await env.page(mon.url + '/sweeps/' + id);
    await page.waitForSelector('#sweep-grid');
    await page.waitForFunction(() => {
      const d = document.querySelector('#sweep-done');
      return d && d.dataset.done === d.dataset.total;
    }, null, { timeout: LONG * 2 });
    const sweep = JSON.parse(env.cliOk(['sweep', 'get', id, '-o', 'json']));
    const cells = await page.$$eval('#sweep-grid td', (tds) => tds.map((t) => [t.dataset.state, t.dataset.regime]));
    assert.equal(cells.length, 9);
    for (let i = 0; i < 9; ++i) {
      const p = sweep.points[i];
      assert.equal(cells[i][0], String(p.run_state).replace(/^RUN_STATE_/, ''), 'grid cell ' + i);
      assert.equal(cells[i][1], p.regime || '', 'grid cell ' + i + ' regime');
    }
    // Fig. 3b: every forcing with an outcome in range is a point, and the model draws a curve.
    const fits = await waitFor('the fits', async () => {
      const s = JSON.parse(env.cliOk(['sweep', 'get', id, '-o', 'json']));
      return (s.omega_c_fits || []).length === 3 ? s.omega_c_fits : null;
    });
    const inRange = fits.filter((f) => !String(f.outcome).includes('INSUFFICIENT')).length;
    await page.waitForFunction((n) => {
      const c = document.querySelector('#critical-chart');
      return c && Number(c.dataset.measured) === n && Number(c.dataset.curves) >= 1 && c.querySelector('canvas');
    }, inRange);
    await page.waitForSelector('#hinge-chart canvas');
    console.log(`sweep ${id}: grid 3 x 3, ${inRange} Omega_c points in Fig. 3b`);
    await shot(page, 'sweep');
    const list = await env.page(mon.url + '/sweeps');
    await list.waitForSelector(`tr[data-sweep-id="${id}"]`);
  } catch (e) {
    console.log('--- drumsimd log (tail) ---\n' + env.daemonLog().slice(-4000));
    throw e;
  } finally {
    await env.close();
  }
}

// With a reader's token the page has no cancel button, and a cancel forced
// through the API is refused with the daemon's own message; a request without
// the CSRF token is refused by the monitor. A monitor with sign-in over TLS
// takes each browser's token and sets a HttpOnly, Secure, SameSite=Strict cookie.
async function caseReader() {
  const env = new Env('reader');
  try {
    const tokens = [];
    const lines = [];
    for (const [user, role] of [['alice', 'user'], ['rita', 'reader']]) {
      const r = spawnSync(DRUMSIM, ['token', 'create', '--user', user, '--role', role], { encoding: 'utf8' });
      assert.equal(r.status, 0, r.stderr);
      const [token, line] = r.stdout.trim().split('\n');
      tokens.push(token);
      lines.push(line);
    }
    const [alice, rita] = tokens;
    const tokenFile = env.write('tokens', lines.join('\n') + '\n');
    fs.chmodSync(tokenFile, 0o600);
    await env.startDaemon(['--workers', '1', '--tokens', tokenFile], 'unix:' + env.dir + '/d.sock');
    await env.waitServing({ DRUMSIM_TOKEN: alice });
    // A sample every 2 s of simulated time (a few a second): each new tab loads
    // the history so far, which must stay small for 20 tabs to open quickly.
    const longScene = env.write('long.json', JSON.stringify(tiny(20000, 2)));
    const id = env.cliOk(['submit', '--scene', longScene, '--name', 'alice-run'], { DRUMSIM_TOKEN: alice }).trim().split('\n')[0];
    const mon = await env.startMonitor([], { DRUMSIM_TOKEN: rita });
    await env.browser();
    const page = await env.page(mon.url + '/runs/' + id);
    await page.waitForSelector('#run-info');
    await page.waitForFunction(() => document.querySelector('#run-info .state'));
    assert.equal(await page.$eval('#cancel', (b) => b.hidden), true, 'a reader sees a cancel button');
    await shot(page, 'run-reader');
    const cli = env.cli(['cancel', id], { DRUMSIM_TOKEN: rita });
    assert.equal(cli.code, 7, cli.err);
    const daemonMessage = cli.err.split('\n')[0].replace(/^drumsim: error: PERMISSION_DENIED: /, '');
    const forced = await page.evaluate(async (runId) => {
      const s = await (await fetch('/api/v1/session')).json();
      const res = await fetch('/api/v1/runs/' + runId + ':cancel', { method: 'POST', headers: { 'X-Drumsim-CSRF': s.csrf_token } });
      return { status: res.status, body: await res.json() };
    }, id);
    assert.equal(forced.status, 403);
    assert.equal(forced.body.status, 'PERMISSION_DENIED');
    assert.equal(forced.body.code, 7);
    assert.equal(forced.body.message, daemonMessage, 'the daemon\'s message');
    console.log('forced cancel refused: ' + forced.body.message);
    const noCsrf = await page.evaluate(async (runId) => {
      const res = await fetch('/api/v1/runs/' + runId + ':cancel', { method: 'POST' });
      return { status: res.status, body: await res.json() };
    }, id);
    assert.equal(noCsrf.status, 403);
    assert.match(noCsrf.body.message, /X-Drumsim-CSRF/);
    assert.equal(stateOf(runJson(env, id, { DRUMSIM_TOKEN: alice })), 'RUNNING');

    // Sign-in over TLS: the user's own token, forwarded (alice may cancel her run).
    const key = path.join(env.dir, 'monitor.key'), crt = path.join(env.dir, 'monitor.crt');
    const ssl = spawnSync('openssl', ['req', '-x509', '-newkey', 'rsa:2048', '-nodes', '-keyout', key, '-out', crt,
      '-days', '1', '-subj', '/CN=127.0.0.1', '-addext', 'subjectAltName=IP:127.0.0.1'], { encoding: 'utf8' });
    assert.equal(ssl.status, 0, ssl.stderr);
    const tls = await env.startMonitor(['--sign-in', '--tls-cert', crt, '--tls-key', key], { DRUMSIM_TOKEN: '' });
    const sp = await env.page(tls.url + '/runs/' + id, { ignoreHTTPSErrors: true });
    await sp.waitForSelector('#token');
    await shot(sp, 'sign-in');
    console.log('sign-in page shown');
    await sp.fill('#token', 'dst_not-a-token');
    await sp.click('#sign-in');
    await sp.waitForFunction(() => document.querySelector('#sign-in-error').textContent.includes('UNAUTHENTICATED'));
    await sp.fill('#token', alice);
    await sp.click('#sign-in');
    await sp.waitForSelector('#run-info .state');
    console.log('signed in over TLS as alice');
    const cookies = await sp.context().cookies();
    const c = cookies.find((k) => k.name === 'drumsim_session');
    assert.ok(c, 'a session cookie');
    assert.equal(c.httpOnly, true);
    assert.equal(c.secure, true);
    assert.equal(c.sameSite, 'Strict');
    console.log('session cookie: HttpOnly, Secure, SameSite=Strict');
    await sp.waitForSelector('#cancel:not([hidden])');
    await sp.click('#cancel');
    await waitFor('alice\'s cancel', async () => stateOf(runJson(env, id, { DRUMSIM_TOKEN: alice })) === 'CANCELLED');
    const who = env.daemonLog().match(/CancelRun[^\n]*-> OK/);
    assert.ok(who, 'the daemon logged the cancel');
  } catch (e) {
    console.log('--- drumsimd log (tail) ---\n' + env.daemonLog().slice(-4000));
    throw e;
  } finally {
    await env.close();
  }
}

// 20 tabs on one run: the daemon serves one WatchRun (its metric
// drumsim_open_streams while they are open; its log, one line per stream
// written when the stream ends, afterwards) and the monitor opened one stream.
async function caseTabs() {
  const env = new Env('tabs');
  try {
    const metricsPort = await freePort();
    await env.startDaemon(['--workers', '1', '--metrics-listen', '127.0.0.1:' + metricsPort]);
    await env.waitServing();
    // A sample every 2 s of simulated time (a few a second): each new tab loads
    // the history so far, which must stay small for 20 tabs to open quickly.
    const longScene = env.write('long.json', JSON.stringify(tiny(20000, 2)));
    const id = env.cliOk(['submit', '--scene', longScene, '--name', 'twenty-tabs']).trim().split('\n')[0];
    await waitFor('the run to start', async () => stateOf(runJson(env, id)) === 'RUNNING');
    const mon = await env.startMonitor();
    await env.browser();
    // DRUMSIM_BROWSER_TABS: fewer tabs for a quick look on a loaded machine (CTest: 20).
    const tabs = Number(process.env.DRUMSIM_BROWSER_TABS || 20);
    const pages = [];
    for (let i = 0; i < tabs; ++i) {
      pages.push(await env.page(mon.url + '/runs/' + id));
      console.log(`tab ${i + 1} of ${tabs} open`);
    }
    for (const p of pages) await waitFor('samples in every tab', async () => (await countOf(p)) > 0);
    const counts1 = await Promise.all(pages.map(countOf));
    for (let i = 0; i < tabs; ++i) {
      await waitFor('tab ' + i + ' to gain samples', async () => (await countOf(pages[i])) > counts1[i]);
    }
    const daemon = await pages[0].evaluate(async () => (await fetch('/api/v1/daemon')).json());
    assert.equal(daemon.monitor.streams_opened, 1, 'streams the monitor opened');
    const open = await metric(metricsPort, 'drumsim_open_streams{method="WatchRun"}');
    console.log(`${tabs} tabs open: drumsim_open_streams{method="WatchRun"} = ${open}`);
    assert.equal(open, 1, 'WatchRun streams open at the daemon');
    await shot(pages[tabs - 1], 'run-tab' + tabs);
    env.cliOk(['cancel', id]);
    await waitFor('the final record in every tab', async () => {
      const s = await Promise.all(pages.map((p) => p.$('#run-info .state.CANCELLED')));
      return s.every(Boolean);
    });
    const watches = await waitFor('the stream\'s log line',
      async () => (env.daemonLog().match(/rpc WatchRun /g) || []).length);
    await sleep(500);
    const finalCount = (env.daemonLog().match(/rpc WatchRun /g) || []).length;
    console.log(`${tabs} tabs: ${finalCount} WatchRun at the daemon, ${daemon.monitor.streams_opened} opened by the monitor`);
    assert.equal(watches, 1);
    assert.equal(finalCount, 1, 'WatchRun calls at the daemon');
  } catch (e) {
    console.log('--- drumsimd log (tail) ---\n' + env.daemonLog().slice(-4000));
    throw e;
  } finally {
    await env.close();
  }
}

const cases = { runs: caseRuns, sweep: caseSweep, reader: caseReader, tabs: caseTabs };
const which = process.argv[2];
if (!cases[which]) {
  console.log('usage: monitor_browser_test.mjs ' + Object.keys(cases).join('|'));
  process.exit(2);
}
const started = Date.now();
cases[which]().then(() => {
  console.log(`${which}: passed in ${((Date.now() - started) / 1000).toFixed(1)} s`);
  process.exit(0);
}, (e) => {
  console.log(`${which}: FAILED: ${e.stack || e}`);
  process.exit(1);
});
