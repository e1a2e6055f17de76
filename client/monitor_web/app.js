// drumsim monitor: the pages over the monitor's JSON API (/api/v1/, the proto's
// JSON mapping) and its Server-Sent Events. Charts: uPlot. Text from the daemon
// (names, messages) is always set as text, never as HTML.
'use strict';

const state = { session: null, timers: [], sources: [], plots: [] };

// ---- helpers ----------------------------------------------------------------

function el(tag, attrs, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === undefined || v === null || v === false) continue;
    if (k === 'class') e.className = v;
    else if (k.startsWith('on')) e.addEventListener(k.slice(2), v);
    else e.setAttribute(k, v === true ? '' : v);
  }
  for (const c of children.flat()) {
    if (c === null || c === undefined) continue;
    e.appendChild(c instanceof Node ? c : document.createTextNode(String(c)));
  }
  return e;
}

function stateName(s) { return String(s || '').replace(/^RUN_STATE_/, ''); }
function terminal(s) { return ['SUCCEEDED', 'FAILED', 'CANCELLED'].includes(stateName(s)); }
function num(v, digits = 4) {
  if (v === undefined || v === null || v === '' || Number.isNaN(Number(v))) return '';
  const x = Number(v);
  if (x !== 0 && (Math.abs(x) < 1e-3 || Math.abs(x) >= 1e5)) return x.toExponential(digits - 1);
  return String(Number(x.toPrecision(digits)));
}
function when(ts) { return ts ? ts.replace('T', ' ').replace(/\.\d+Z$/, 'Z') : ''; }
function duration(s) {
  if (!(s >= 0) || !Number.isFinite(s)) return '';
  if (s < 90) return Math.round(s) + ' s';
  if (s < 5400) return Math.round(s / 60) + ' min';
  return (s / 3600).toFixed(1) + ' h';
}
function axisNumbers(u, vals) { return vals.map((v) => num(v, 3)); }
function stateTag(s) { const n = stateName(s); return el('span', { class: 'state ' + n }, n); }

function toast(msg) {
  const t = document.getElementById('toast');
  t.textContent = msg;
  t.hidden = false;
  clearTimeout(toast.timer);
  toast.timer = setTimeout(() => { t.hidden = true; }, 8000);
}

class ApiError extends Error {
  constructor(status, body) {
    super(body && body.message ? body.message : 'HTTP ' + status);
    this.httpStatus = status;
    this.code = body && body.status;
  }
}

async function api(path, options = {}) {
  const headers = Object.assign({}, options.headers || {});
  if (options.method && options.method !== 'GET' && state.session && state.session.csrf_token) {
    headers['X-Drumsim-CSRF'] = state.session.csrf_token;
  }
  const res = await fetch(path, Object.assign({}, options, { headers, credentials: 'same-origin' }));
  const text = await res.text();
  let body = null;
  try { body = text ? JSON.parse(text) : null; } catch (e) { body = { message: text }; }
  if (!res.ok) {
    // A signed-in session that ended (the monitor restarted): sign in again.
    if (res.status === 401 && path !== '/api/v1/session' && state.session && state.session.sign_in) {
      state.session.signed_in = false;
      showSignIn();
    }
    throw new ApiError(res.status, body);
  }
  return body;
}

function every(ms, fn) {
  let stopped = false;
  const tick = async () => {
    if (stopped) return;
    try { await fn(); } catch (e) { showError(e); }
    if (!stopped) state.timers.push(setTimeout(tick, ms));
  };
  tick();
  state.timers.push({ stop: () => { stopped = true; } });
}

function stream(url, handlers) {
  const es = new EventSource(url);
  for (const [name, fn] of Object.entries(handlers)) {
    es.addEventListener(name, (ev) => {
      if (name === 'error' && !ev.data) return;
      fn(ev.data ? JSON.parse(ev.data) : null, ev);
    });
  }
  es.addEventListener('error', (ev) => {
    if (ev.data) { es.close(); showError(new ApiError(0, JSON.parse(ev.data))); }
  });
  state.sources.push(es);
  return es;
}

function cleanup() {
  for (const t of state.timers) { if (t && t.stop) t.stop(); else clearTimeout(t); }
  for (const s of state.sources) s.close();
  for (const p of state.plots) p.destroy();
  state.timers = []; state.sources = []; state.plots = [];
}

function showError(e) {
  const msg = e instanceof ApiError && e.code ? e.code + ': ' + e.message : String(e.message || e);
  toast(msg);
}

function chartsAvailable(container) {
  if (window.uPlot) return true;
  container.appendChild(el('p', { class: 'error' }, window.uPlotMissing || 'uPlot did not load'));
  return false;
}

function sceneOf(run) {
  try { return run.scene_json ? JSON.parse(run.scene_json) : null; } catch (e) { return null; }
}

// ---- routing ----------------------------------------------------------------

function go(path) { history.pushState(null, '', path); route(); }

document.addEventListener('click', (ev) => {
  const a = ev.target.closest('a');
  if (a && a.getAttribute('href') && a.getAttribute('href').startsWith('/') &&
      !a.hasAttribute('download') && !a.getAttribute('href').startsWith('/api/') &&
      !ev.ctrlKey && !ev.metaKey && ev.button === 0) {
    ev.preventDefault();
    go(a.getAttribute('href'));
  }
});
window.addEventListener('popstate', route);

async function route() {
  cleanup();
  const main = document.getElementById('main');
  main.replaceChildren();
  if (!state.session) {
    state.session = await api('/api/v1/session');
    const who = document.getElementById('who');
    who.textContent = 'drumsimd ' + state.session.server + ' · ' + state.session.version;
  }
  if (state.session.sign_in && !state.session.signed_in) return showSignIn();
  document.getElementById('sign-out').hidden = !state.session.sign_in;
  const path = location.pathname;
  const page = path.split('/')[1] || 'runs';
  for (const a of document.querySelectorAll('[data-nav]')) {
    a.classList.toggle('active', a.dataset.nav === page);
  }
  let m;
  if ((m = path.match(/^\/runs\/(run-[0-9a-f]+)$/))) return runPage(main, m[1]);
  if ((m = path.match(/^\/sweeps\/(sweep-[0-9a-f]+)$/))) return sweepPage(main, m[1]);
  if (page === 'sweeps') return sweepsPage(main);
  if (page === 'daemon') return daemonPage(main);
  return runsPage(main);
}

function showSignIn() {
  cleanup();
  const main = document.getElementById('main');
  const input = el('input', { type: 'password', id: 'token', autocomplete: 'off', size: 50,
    placeholder: 'dst_...' });
  const err = el('p', { class: 'error', id: 'sign-in-error' });
  const form = el('form', { class: 'signin', onsubmit: async (ev) => {
    ev.preventDefault();
    try {
      state.session = await api('/api/v1/session', { method: 'POST',
        headers: { 'Content-Type': 'application/json' },
        body: JSON.stringify({ token: input.value }) });
      input.value = '';
      if (location.pathname === '/sign-in') history.replaceState(null, '', '/runs');
      route();
    } catch (e) { err.textContent = (e.code ? e.code + ': ' : '') + e.message; }
  } }, el('label', { for: 'token' }, 'Your drumsim token (drumsim token create; never shared with others)'),
  input, el('button', { type: 'submit', id: 'sign-in' }, 'Sign in'), err);
  main.replaceChildren(el('h1', {}, 'Sign in'), form);
}

document.getElementById('sign-out').addEventListener('click', async () => {
  try { await api('/api/v1/session', { method: 'DELETE' }); } catch (e) { /* signed out anyway */ }
  state.session = null;
  route();
});

// ---- runs -------------------------------------------------------------------

function forcingOf(run) {
  const s = sceneOf(run);
  if (!s) return {};
  return {
    a: s.vibration && s.vibration.amplitude, f: s.vibration && s.vibration.frequency,
    omega: s.drum && s.drum.omega_rpm,
  };
}

function progressCell(run) {
  const p = run.progress || {};
  let frac = terminal(run.state) ? 1 : 0;
  if (stateName(run.state) === 'RUNNING' && p.end_time > 0) {
    frac = p.phase === 'running' ? p.sim_time / p.end_time : 0;
  }
  frac = Math.max(0, Math.min(1, frac || 0));
  return el('td', { 'data-progress': frac.toFixed(3) },
    el('span', { class: 'bar' }, el('span', { style: 'width:' + (100 * frac).toFixed(0) + '%' })),
    ' ', stateName(run.state) === 'RUNNING' ? (p.phase || '') + ' ' + duration(p.eta_seconds) : '');
}

function runsPage(main) {
  const params = new URLSearchParams(location.search);
  const name = el('input', { id: 'filter-name', placeholder: 'name contains', value: params.get('name') || '' });
  const sweep = el('input', { id: 'filter-sweep', placeholder: 'sweep-…', value: params.get('sweep') || '' });
  const st = el('select', { id: 'filter-state' },
    ['', 'QUEUED', 'RUNNING', 'SUCCEEDED', 'FAILED', 'CANCELLED'].map(
      (s) => el('option', { value: s, selected: (params.get('state') || '') === s }, s || 'any state')));
  const tbody = el('tbody');
  const table = el('table', { id: 'runs' }, el('thead', {}, el('tr', {},
    ['id', 'name', 'owner', 'state', 'A (um)', 'f (Hz)', 'Omega (rpm)', 'progress', 'Delta K_min (J)',
      'regime', 'created'].map((h) => el('th', {}, h)))), tbody);
  main.append(el('h1', {}, 'Runs'), el('div', { class: 'filters' }, name, st, sweep), table);
  const refresh = async () => {
    const q = new URLSearchParams({ page_size: '200', view: 'FULL' });
    if (st.value) q.set('state', st.value);
    if (sweep.value.trim()) q.set('sweep', sweep.value.trim());
    const list = await api('/api/v1/runs?' + q);
    const needle = name.value.trim().toLowerCase();
    const rows = (list.runs || []).filter((r) => !needle || (r.name || '').toLowerCase().includes(needle));
    tbody.replaceChildren(...rows.map((r) => {
      const f = forcingOf(r);
      const s = r.summary || {};
      return el('tr', { 'data-run-id': r.id },
        el('td', {}, el('a', { href: '/runs/' + r.id }, r.id)), el('td', {}, r.name),
        el('td', {}, r.owner), el('td', {}, stateTag(r.state)),
        el('td', { class: 'num' }, f.a !== undefined ? num(f.a * 1e6) : ''),
        el('td', { class: 'num' }, num(f.f)), el('td', { class: 'num' }, num(f.omega)),
        progressCell(r),
        el('td', { class: 'num', 'data-delta-k-min': s.delta_k_min !== undefined ? s.delta_k_min : '' },
          num(s.delta_k_min)),
        el('td', {}, s.regime || ''), el('td', {}, when(r.create_time)));
    }));
  };
  for (const input of [name, st, sweep]) {
    input.addEventListener('change', () => {
      const q = new URLSearchParams();
      if (name.value) q.set('name', name.value);
      if (st.value) q.set('state', st.value);
      if (sweep.value) q.set('sweep', sweep.value);
      history.replaceState(null, '', '/runs' + (q.toString() ? '?' + q : ''));
      refresh().catch(showError);
    });
  }
  every(1500, refresh);
}

// The excursions of e = K - K_rigid in the steady window, as the run analysis
// finds them with its default levels (peak 0.5, exit 0.2 of the window's
// range, none below 5 m g d): the gaps are the intervals between consecutive
// excursions.
function findGaps(t, e, t0, t1, mgd) {
  let lo = Infinity, hi = -Infinity;
  for (let i = 0; i < t.length; ++i) {
    if (t[i] >= t0 && t[i] <= t1) { lo = Math.min(lo, e[i]); hi = Math.max(hi, e[i]); }
  }
  if (!(hi > lo) || hi - lo < 5 * mgd) return [];
  const P = hi - lo, peaks = [];
  let open = null;
  for (let i = 0; i < t.length; ++i) {
    if (t[i] < t0 || t[i] > t1) continue;
    if (open === null && e[i] > lo + 0.5 * P) open = t[i];
    else if (open !== null && e[i] < lo + 0.2 * P) { peaks.push([open, t[i]]); open = null; }
  }
  if (open !== null) peaks.push([open, t1]);
  const gaps = [];
  for (let k = 1; k < peaks.length; ++k) gaps.push([peaks[k - 1][1], peaks[k][0]]);
  return gaps;
}

function runPage(main, id) {
  const title = el('h1', {}, 'Run ', id);
  const info = el('table', { class: 'kv', id: 'run-info' });
  const summary = el('div', { id: 'summary' });
  const logToggle = el('input', { type: 'checkbox', id: 'log-scale', checked: true });
  const cancel = el('button', { class: 'danger', id: 'cancel', hidden: true }, 'Cancel run');
  const chartBox = el('div', { id: 'kt-chart' });
  const angleBox = el('div', { id: 'angle-chart' });
  const count = el('span', { id: 'sample-count', 'data-count': '0' }, '0 samples');
  const downloads = el('span', {}, 'Download: ',
    el('a', { class: 'button', href: '/api/v1/runs/' + id + '/samples.csv', download: true, id: 'dl-csv' }, 'samples CSV'), ' ',
    el('a', { class: 'button', href: '/api/v1/runs/' + id + '/plot.png', download: true, id: 'dl-png' }, 'plot PNG'), ' ',
    el('a', { class: 'button', href: '/api/v1/runs/' + id + '/plot.svg', download: true, id: 'dl-svg' }, 'plot SVG'));
  main.append(title, el('div', { class: 'panel' }, info),
    el('div', { class: 'toolbar' }, el('label', {}, logToggle, ' log scale'), count, downloads, cancel),
    chartBox, angleBox, summary);
  if (!chartsAvailable(chartBox)) return;
  const data = { t: [], trans: [], rot: [], rigid: [], angle: [] };
  let run = null, window = [0.5, 1.0], duration_s = null, kt = null, angle = null, mgd = 0;

  const shade = (u) => {
    if (duration_s === null) return;
    const ctx = u.ctx, top = u.bbox.top, h = u.bbox.height;
    const x0 = u.valToPos(window[0] * duration_s, 'x', true), x1 = u.valToPos(window[1] * duration_s, 'x', true);
    ctx.save();
    ctx.fillStyle = 'rgba(76, 175, 80, 0.10)';
    ctx.fillRect(x0, top, x1 - x0, h);
    ctx.fillStyle = 'rgba(255, 152, 0, 0.18)';
    const e = data.trans.map((k, i) => k - data.rigid[i]);
    for (const [g0, g1] of findGaps(data.t, e, window[0] * duration_s, window[1] * duration_s, mgd)) {
      const a = u.valToPos(g0, 'x', true), b = u.valToPos(g1, 'x', true);
      ctx.fillRect(a, top + h - 6 * devicePixelRatio, b - a, 6 * devicePixelRatio);
    }
    ctx.restore();
  };
  const makePlots = () => {
    for (const p of [kt, angle]) if (p) { p.destroy(); state.plots = state.plots.filter((q) => q !== p); }
    const width = Math.max(600, Math.min(1100, main.clientWidth - 20));
    const log = logToggle.checked;
    kt = new uPlot({
      title: 'K(t): translational, rotational and rigid-body kinetic energy (J)' +
        ' — steady window shaded, gaps between avalanches marked',
      width, height: 340,
      scales: { x: { time: false }, y: log ? { distr: 3 } : {} },
      axes: [{ label: 't (s)' }, { label: 'J', size: 80, values: axisNumbers }],
      series: [{ label: 't (s)' },
        { label: 'K translational', stroke: '#1565c0', width: 1.5 },
        { label: 'K rotational', stroke: '#6a1b9a', width: 1.2 },
        { label: 'K_rigid', stroke: '#2e7d32', width: 1.2, dash: [6, 4] }],
      hooks: { drawClear: [shade] },
    }, ktData(log), chartBox);
    angle = new uPlot({
      title: 'free-surface angle (deg)', width, height: 200,
      scales: { x: { time: false } },
      axes: [{ label: 't (s)' }, { label: 'deg', size: 50 }],
      series: [{ label: 't (s)' }, { label: 'surface angle', stroke: '#ef6c00', width: 1.2 }],
    }, [data.t, data.angle], angleBox);
    state.plots.push(kt, angle);
  };
  // A log axis cannot show 0: those points are left out.
  const ktData = (log) => {
    const f = (v) => (log && !(v > 0) ? null : v);
    return [data.t, data.trans.map(f), data.rot.map(f), data.rigid.map(f)];
  };
  let redraw = null;
  const scheduleRedraw = () => {
    if (redraw) return;
    redraw = requestAnimationFrame(() => {
      redraw = null;
      kt.setData(ktData(logToggle.checked));
      angle.setData([data.t, data.angle]);
      count.textContent = data.t.length + ' samples';
      count.dataset.count = String(data.t.length);
      if (run) count.dataset.lastSampleAt = String(performance.now());
    });
  };
  logToggle.addEventListener('change', makePlots);

  const showRun = (r) => {
    run = r;
    const f = forcingOf(r);
    const scene = sceneOf(r);
    if (scene) {
      const a = scene.analysis || {};
      window = [a.steady_window_start !== undefined ? a.steady_window_start : 0.5,
        a.steady_window_end !== undefined ? a.steady_window_end : 1.0];
      const pa = scene.particles || {}, d = pa.diameter || 1e-3, gv = scene.gravity || [0, 0, -9.81];
      mgd = (pa.density || 2500) * Math.PI * d * d * d / 6 * Math.hypot(...gv) * d;
      const tm = scene.time || {};
      duration_s = tm.duration > 0 ? tm.duration : (f.omega > 0 ? (tm.turns || 2) * 60 / f.omega : null);
    }
    const p = r.progress || {};
    info.replaceChildren(...[
      ['name', r.name], ['state', stateTag(r.state)], ['owner', r.owner], ['worker', r.worker],
      ['slurm job', r.slurm_job_id], ['sweep', r.sweep_id ? el('a', { href: '/sweeps/' + r.sweep_id }, r.sweep_id) : ''],
      ['forcing', f.a !== undefined ? 'A = ' + num(f.a * 1e6) + ' um, f = ' + num(f.f) + ' Hz' : ''],
      ['Omega', f.omega !== undefined ? num(f.omega) + ' rpm' : ''],
      ['progress', stateName(r.state) === 'RUNNING' ? (p.phase + ' ' + num(p.sim_time) + ' / ' + num(p.end_time) +
        ' s, ETA ' + duration(p.eta_seconds)) : ''],
      ['created', when(r.create_time)], ['finished', when(r.finish_time)],
      ['failure', r.failure_reason],
    ].filter(([, v]) => v).map(([k, v]) => el('tr', {}, el('td', {}, k), el('td', {}, v))));
    cancel.hidden = !(state.session.can_cancel && !terminal(r.state));
    if (terminal(r.state) && r.summary) {
      const s = r.summary;
      summary.replaceChildren(el('h2', {}, 'Summary'), el('table', { class: 'kv' }, ...[
        ['Delta K_min (J)', num(s.delta_k_min, 6), 'summary-delta-k-min', s.delta_k_min],
        ['definition', s.delta_k_min_definition], ['regime', s.regime], ['regime (strict)', s.regime_strict],
        ['avalanches', s.avalanche_count], ['gaps (returned)', s.gaps + ' (' + s.gaps_returned + ')'],
        ['mean avalanche period (s)', num(s.mean_avalanche_period)],
        ['surface angle before / after (deg)', num(s.surface_angle_before) + ' / ' + num(s.surface_angle_after)],
        ['vibration floor (J)', num(s.vibration_floor)], ['steps', s.steps],
        ['particle-steps / s', num(s.particle_steps_per_second)], ['wall seconds', num(s.wall_seconds)],
        ['build', s.build_version],
      ].map(([k, v, id, raw]) => el('tr', {}, el('td', {}, k),
        el('td', { id, 'data-value': raw !== undefined ? JSON.stringify(raw) : undefined }, v)))));
    } else if (terminal(r.state)) {
      summary.replaceChildren(el('h2', {}, 'Summary'), el('p', { class: 'muted' }, 'no summary: the run ' + stateName(r.state)));
    }
  };
  cancel.addEventListener('click', async () => {
    if (!confirm('Cancel ' + id + '?')) return;
    try { showRun(await api('/api/v1/runs/' + id + ':cancel', { method: 'POST' })); } catch (e) { showError(e); }
  });

  api('/api/v1/runs/' + id).then((r) => {
    showRun(r);
    makePlots();
    stream('/api/v1/runs/' + id + '/samples?from=0', {
      sample: (s) => {
        data.t.push(s.time); data.trans.push(s.kinetic_translational); data.rot.push(s.kinetic_rotational);
        data.rigid.push(s.kinetic_rigid); data.angle.push(s.surface_angle);
        scheduleRedraw();
      },
      progress: (p) => { if (run) { run.progress = p; showRun(run); } },
      run: async (r, ev) => {
        ev.target.close();
        try { showRun(await api('/api/v1/runs/' + id)); } catch (e) { showRun(r); }
        scheduleRedraw();
      },
    });
  }).catch((e) => { main.append(el('p', { class: 'error', id: 'page-error' }, (e.code || '') + ': ' + e.message)); });
}

// ---- sweeps -----------------------------------------------------------------

function sweepsPage(main) {
  const tbody = el('tbody');
  main.append(el('h1', {}, 'Sweeps'), el('table', { id: 'sweeps' }, el('thead', {}, el('tr', {},
    ['id', 'name', 'owner', 'state', 'done / total', 'forcings x Omega', 'created'].map((h) => el('th', {}, h)))), tbody));
  every(2000, async () => {
    const list = await api('/api/v1/sweeps?page_size=100');
    tbody.replaceChildren(...(list.sweeps || []).map((s) => {
      const done = (s.points || []).filter((p) => terminal(p.run_state)).length;
      return el('tr', { 'data-sweep-id': s.id }, el('td', {}, el('a', { href: '/sweeps/' + s.id }, s.id)),
        el('td', {}, s.name), el('td', {}, s.owner), el('td', {}, stateTag(s.state)),
        el('td', { class: 'num' }, done + ' / ' + (s.points || []).length),
        el('td', {}, (s.forcings || []).length + ' x ' + (s.omega_rpm || []).length),
        el('td', {}, when(s.create_time)));
    }));
  });
}

function forcingLabel(sweep, i) {
  const f = sweep.forcings[i] || {};
  return (f.label || '#' + i) + ' (A=' + num(f.amplitude * 1e6) + ' um, f=' + num(f.frequency) + ' Hz)';
}

const PALETTE = ['#1565c0', '#c62828', '#2e7d32', '#6a1b9a', '#ef6c00', '#00838f', '#4e342e', '#ad1457',
  '#283593', '#9e9d24', '#37474f'];

function sweepPage(main, id) {
  const head = el('div', { class: 'panel', id: 'sweep-info' });
  const grid = el('div', { id: 'grid' });
  const hingeBox = el('div', { id: 'hinge-chart' });
  const critBox = el('div', { id: 'critical-chart' });
  const cancel = el('button', { class: 'danger', id: 'cancel-sweep', hidden: true }, 'Cancel sweep');
  main.append(el('h1', {}, 'Sweep ', id), head, el('div', { class: 'toolbar' }, cancel),
    el('h2', {}, 'Forcing x Omega, coloured by regime'),
    el('div', { class: 'legend' }, el('span', { class: 'grid' }, ''),
      el('span', { style: 'background:#ffcc80' }, 'discrete'), el('span', { style: 'background:#80deea' }, 'continuous'),
      el('span', { style: 'outline:2px solid #1976d2' }, 'running'), el('span', { style: 'color:#999' }, 'queued')),
    grid, el('h2', {}, 'Delta K_min(Omega) per forcing, with the hinge fit and its onset Omega_c'), hingeBox,
    el('h2', {}, 'Omega_c(A) against the model (Fig. 3b)'), critBox);
  if (!chartsAvailable(hingeBox)) return;
  let sweep = null, model = null, hinge = null, crit = null, drawn = '', modelFor = '';
  const started = Date.now();
  let firstDone = null;

  const render = () => {
    if (!sweep) return;
    const pts = sweep.points || [];
    const done = pts.filter((p) => terminal(p.run_state)).length;
    if (done > 0 && firstDone === null) firstDone = { t: Date.now(), n: done };
    let eta = '';
    if (terminal(sweep.state)) eta = 'finished';
    else if (firstDone && done > firstDone.n) {
      const rate = (done - firstDone.n) / ((Date.now() - firstDone.t) / 1000);
      eta = duration((pts.length - done) / rate);
    } else {
      const running = pts.filter((p) => stateName(p.run_state) === 'RUNNING' && p.progress);
      if (running.length) eta = '≥ ' + duration(Math.max(...running.map((p) => p.progress.eta_seconds || 0)));
    }
    head.replaceChildren(el('table', { class: 'kv' }, ...[
      ['name', sweep.name], ['state', stateTag(sweep.state)], ['owner', sweep.owner],
      ['done', el('span', { id: 'sweep-done', 'data-done': done, 'data-total': pts.length }, done + ' / ' + pts.length)],
      ['ETA', el('span', { id: 'sweep-eta' }, eta)], ['seeds', sweep.seeds], ['created', when(sweep.create_time)],
      ['failure', sweep.failure_reason],
    ].filter(([, v]) => v !== '' && v !== undefined).map(([k, v]) => el('tr', {}, el('td', {}, k), el('td', {}, v)))));
    cancel.hidden = !(state.session.can_cancel && !terminal(sweep.state));
    // The grid: one row per forcing, one column per Omega (several seeds: the first's colour).
    const omegas = sweep.omega_rpm || [];
    const rows = (sweep.forcings || []).map((f, i) => el('tr', {}, el('th', {}, forcingLabel(sweep, i)),
      ...omegas.map((w) => {
        const cell = pts.filter((p) => (p.forcing_index || 0) === i && Number(p.omega_rpm) === Number(w));
        const p = cell[0] || {};
        const st = stateName(p.run_state);
        const cls = [st, p.regime || ''].join(' ');
        return el('td', { class: cls, 'data-state': st, 'data-regime': p.regime || '',
          title: cell.map((c) => c.run_id + ' ' + stateName(c.run_state)).join('\n') },
        p.run_id ? el('a', { href: '/runs/' + p.run_id }, p.delta_k_min !== undefined ? num(p.delta_k_min, 3) : st.toLowerCase()) : '');
      })));
    grid.replaceChildren(el('table', { class: 'grid', id: 'sweep-grid' },
      el('thead', {}, el('tr', {}, el('th', {}, 'forcing \\ Omega (rpm)'), ...omegas.map((w) => el('th', {}, num(w))))),
      el('tbody', {}, ...rows)));
    drawCharts();
  };

  const drawCharts = () => {
    const key = JSON.stringify([sweep.points.map((p) => [p.run_state, p.delta_k_min]), sweep.omega_c_fits, model]);
    if (key === drawn) return;
    drawn = key;
    for (const p of [hinge, crit]) if (p) { p.destroy(); state.plots = state.plots.filter((q) => q !== p); }
    hinge = crit = null;
    critBox.replaceChildren();
    const width = Math.max(600, Math.min(1100, main.clientWidth - 20));
    // Delta K_min(Omega): one point series and one hinge curve per forcing.
    const fits = {};
    for (const f of sweep.omega_c_fits || []) fits[f.forcing_index || 0] = f;
    const omegas = [...new Set([...(sweep.omega_rpm || [])])].sort((a, b) => a - b);
    const lo = omegas[0] || 0, hi = omegas[omegas.length - 1] || 1;
    const fine = [];
    for (let k = 0; k <= 60; ++k) fine.push(lo + (hi - lo) * k / 60);
    const tables = [], series = [{ label: 'Omega (rpm)' }];
    (sweep.forcings || []).forEach((f, i) => {
      const colour = PALETTE[i % PALETTE.length];
      const ok = sweep.points.filter((p) => (p.forcing_index || 0) === i && stateName(p.run_state) === 'SUCCEEDED' &&
        p.delta_k_min !== undefined).sort((a, b) => a.omega_rpm - b.omega_rpm);
      tables.push([ok.map((p) => p.omega_rpm), ok.map((p) => p.delta_k_min)]);
      series.push({ label: forcingLabel(sweep, i), stroke: colour, width: 0, paths: () => null,
        points: { show: true, size: 7, fill: colour } });
      const fit = fits[i];
      if (fit && stateName(fit.outcome) !== 'HINGE_OUTCOME_INSUFFICIENT_DATA' && Number.isFinite(fit.c)) {
        tables.push([fine, fine.map((w) => Math.max(fit.c, fit.c + fit.a * (w - fit.omega_c)))]);
        series.push({ label: 'hinge ' + (sweep.forcings[i].label || '#' + i) + ': Omega_c = ' + num(fit.omega_c) + ' rpm',
          stroke: colour, width: 1.2, dash: [5, 4], points: { show: false } });
      }
    });
    if (tables.length) {
      const fitsNow = fits;
      hinge = new uPlot({
        width, height: 320, scales: { x: { time: false } },
        axes: [{ label: 'Omega (rpm)' }, { label: 'Delta K_min (J)', size: 80, values: axisNumbers }],
        series, spanGaps: true,
        hooks: { draw: [(u) => { // the onset: a vertical line at each forcing's Omega_c
          const ctx = u.ctx;
          ctx.save();
          Object.entries(fitsNow).forEach(([i, f]) => {
            if (stateName(f.outcome) !== 'HINGE_OUTCOME_TRANSITION') return;
            const x = u.valToPos(f.omega_c, 'x', true);
            ctx.strokeStyle = PALETTE[i % PALETTE.length];
            ctx.setLineDash([2, 3]);
            ctx.beginPath(); ctx.moveTo(x, u.bbox.top); ctx.lineTo(x, u.bbox.top + u.bbox.height); ctx.stroke();
          });
          ctx.restore();
        }] },
      }, uPlot.join(tables), hingeBox);
      for (const s of hinge.series) s.spanGaps = true;
      state.plots.push(hinge);
    }
    // Fig. 3b: measured Omega_c(A) (bounds as open markers) and the model curves.
    const measured = [], upper = [], lower = [];
    for (const f of sweep.omega_c_fits || []) {
      const a = (sweep.forcings[f.forcing_index || 0] || {}).amplitude * 1e6;
      const o = stateName(f.outcome);
      if (o === 'HINGE_OUTCOME_TRANSITION') measured.push([a, f.omega_c]);
      else if (o === 'HINGE_OUTCOME_CONTINUOUS_EVERYWHERE') upper.push([a, f.omega_c]);
      else if (o === 'HINGE_OUTCOME_DISCRETE_EVERYWHERE') lower.push([a, f.omega_c]);
    }
    // The model curves share one amplitude grid (the series); the measured
    // Omega_c and the bounds are markers drawn over them.
    const curves = ((model && model.curves) || []).filter((c) => c.points.length);
    const marks = [[measured, '#000', 'DEM Omega_c'], [upper, '#fff', 'Omega_c <= smallest Omega (continuous everywhere)'],
      [lower, '#999', 'Omega_c >= largest Omega (discrete everywhere)']].filter(([p]) => p.length);
    critBox.dataset.measured = String(measured.length + upper.length + lower.length);
    critBox.dataset.curves = String(curves.length);
    const grid = curves.length ? curves[0].points.map((p) => p[0])
      : [...measured, ...upper, ...lower].map((p) => p[0]).sort((a, b) => a - b);
    if (grid.length) {
      const data = [grid];
      const cseries = [{ label: 'A (um)' }];
      curves.forEach((c, k) => {
        const at = new Map(c.points.map((p) => [p[0], p[1]]));
        data.push(grid.map((a) => (at.has(a) ? at.get(a) : null)));
        cseries.push({ label: c.name + ' (r1=' + num(c.r1) + ', r2=' + num(c.r2) + ', k=' + num(c.k) + ')',
          stroke: k === 0 ? '#c62828' : '#1565c0', width: 1.8, dash: k === 0 ? undefined : [6, 4], spanGaps: true });
      });
      const ys = [...measured, ...upper, ...lower].map((p) => p[1]);
      const xs = [...measured, ...upper, ...lower].map((p) => p[0]);
      crit = new uPlot({
        width, height: 340,
        scales: {
          x: { time: false, range: (u, lo, hi) => [Math.min(lo, ...xs, 0), Math.max(hi, ...xs) * 1.05 || 1] },
          y: { range: (u, lo, hi) => { const a = Math.min(lo, ...ys), b = Math.max(hi, ...ys); const pad = 0.08 * (b - a || 1); return [Math.max(0, a - pad), b + pad]; } },
        },
        axes: [{ label: 'A (um)' }, { label: 'Omega_c (rpm)', size: 60 }],
        series: cseries,
        hooks: { draw: [(u) => {
          const ctx = u.ctx;
          ctx.save();
          for (const [pts, fill] of marks) {
            for (const [a, w] of pts) {
              const x = u.valToPos(a, 'x', true), y = u.valToPos(w, 'y', true);
              ctx.beginPath(); ctx.arc(x, y, 5 * devicePixelRatio, 0, 2 * Math.PI);
              ctx.fillStyle = fill; ctx.fill(); ctx.strokeStyle = '#000'; ctx.lineWidth = 1.5; ctx.stroke();
            }
          }
          ctx.restore();
        }] },
      }, data, critBox);
      state.plots.push(crit);
      critBox.appendChild(el('div', { class: 'legend' }, ...marks.map(([, fill, label]) =>
        el('span', {}, el('span', { style: 'display:inline-block;width:10px;height:10px;border-radius:5px;border:1px solid #000;background:' + fill }), ' ', label))));
    }
  };

  const loadModel = async () => {
    const key = JSON.stringify(sweep.model_fit || null);
    if (key === modelFor && model) return;
    modelFor = key;
    model = await api('/api/v1/sweeps/' + id + '/model');
    render();
  };

  cancel.addEventListener('click', async () => {
    if (!confirm('Cancel every open point of ' + id + '?')) return;
    try { sweep = await api('/api/v1/sweeps/' + id + ':cancel', { method: 'POST' }); render(); } catch (e) { showError(e); }
  });

  api('/api/v1/sweeps/' + id).then((s) => {
    sweep = s;
    render();
    loadModel().catch(showError);
    let pending = null;
    const soon = () => { if (!pending) pending = setTimeout(() => { pending = null; render(); }, 200); };
    stream('/api/v1/sweeps/' + id + '/events', {
      point: (p) => { sweep.points[p.index || 0] = p; soon(); },
      omega_c_fit: (f) => {
        sweep.omega_c_fits = (sweep.omega_c_fits || []).filter((g) => (g.forcing_index || 0) !== (f.forcing_index || 0));
        sweep.omega_c_fits.push(f);
        soon();
      },
      model_fit: (m) => { sweep.model_fit = m; loadModel().catch(showError); },
      sweep: (s2, ev) => { ev.target.close(); sweep = s2; render(); loadModel().catch(showError); },
    });
  }).catch((e) => { main.append(el('p', { class: 'error', id: 'page-error' }, (e.code || '') + ': ' + e.message)); });
  void started;
}

// ---- the daemon -------------------------------------------------------------

function daemonPage(main) {
  const box = el('div', { id: 'daemon' });
  main.append(el('h1', {}, 'Daemon'), box);
  every(2000, async () => {
    const d = await api('/api/v1/daemon');
    const runTable = (runs, id) => el('table', { id }, el('thead', {}, el('tr', {},
      ['run', 'name', 'owner', 'worker', 'slurm job', 'progress', 'attempts'].map((h) => el('th', {}, h)))),
    el('tbody', {}, ...runs.map((r) => el('tr', {}, el('td', {}, el('a', { href: '/runs/' + r.id }, r.id)),
      el('td', {}, r.name), el('td', {}, r.owner), el('td', {}, r.worker), el('td', {}, r.slurm_job_id),
      progressCell(r), el('td', { class: 'num' }, r.attempts)))));
    box.replaceChildren(
      el('div', { class: 'panel' }, el('table', { class: 'kv' },
        el('tr', {}, el('td', {}, 'address'), el('td', {}, d.server)),
        el('tr', {}, el('td', {}, 'health'), el('td', { id: 'health' }, d.health)),
        el('tr', {}, el('td', {}, 'executor'), el('td', { id: 'executor' }, d.executor)),
        el('tr', {}, el('td', {}, 'queue'), el('td', { id: 'queue-length' }, d.queued_count + ' queued')),
        el('tr', {}, el('td', {}, 'workers busy'), el('td', { id: 'running-count' }, d.running_count)),
        el('tr', {}, el('td', {}, 'streams this monitor opened'), el('td', { id: 'streams-opened' }, d.monitor.streams_opened)))),
      el('h2', {}, 'Running (one worker process or Slurm job each)'), runTable(d.running, 'running'),
      el('h2', {}, 'Queue (newest first)'), runTable(d.queued, 'queued'));
  });
}

route().catch(showError);
