// Tuning: /ui/tuning (the jobs and a form for a new one) and /ui/tuning/{id} (its progress
// live from GET /v1/tuning-jobs/{id}/events: best and mean fitness and diversity per
// generation on a chart and in a table; cancel; once completed, the tuned controller's
// parameters beside the defaults and a link to run it).

import { getJson, request, sse, ApiError, notice, describe } from './api.js';
import { FINISHED, cell, link, short, showFieldErrors, fillScenarios } from './forms.js';
import { navigate } from './nav.js';
import { PALETTE } from './world.js';
import { niceStep, stepDecimals } from './plots.js';

const $ = (id) => document.getElementById(id);
const num = (v) => (v === '' || v == null ? undefined : Number(v));
const f3 = (v) => (v == null ? '—' : Number(v).toFixed(3));

// ---- the list and the form

export function showTuningList() {
  const abort = new AbortController();
  const { signal } = abort;
  const form = $('tuning-form');
  getJson('/v1/tuning-jobs?limit=50', { signal }).then((page) => {
    $('tuning-rows').replaceChildren(...page.items.map((j) => {
      const tr = document.createElement('tr');
      cell(tr, link(`/ui/tuning/${encodeURIComponent(j.id)}`, short(j.id), `Tuning job ${j.id}`));
      cell(tr, j.status);
      cell(tr, `${j.progress.generation} / ${j.progress.generations}`, 'num');
      cell(tr, f3(j.progress.best_fitness), 'num');
      cell(tr, (j.scenario_ids || [`${j.scenario_count} inline`]).join(', '));
      cell(tr, new Date(j.created_at).toLocaleString());
      return tr;
    }));
    $('tuning-empty').hidden = page.items.length > 0;
  }).catch((error) => { const t = describe(error); if (t) notice(t); });
  fillScenarios($('tuning-scenarios'), signal).catch((error) => { const t = describe(error); if (t) notice(t); });

  async function submit(event) {
    event.preventDefault();
    const body = { scenario_ids: [...$('tuning-scenarios').selectedOptions].map((o) => o.value) };
    for (const input of form.querySelectorAll('input[data-name]')) {
      const v = input.value.trim();
      if (v === '') continue;
      body[input.dataset.name] = input.dataset.list ? v.split(/[\s,]+/).filter(Boolean).map(Number) : num(v);
    }
    $('tuning-submit').disabled = true;
    try {
      const r = await request('/v1/tuning-jobs', { method: 'POST', signal, headers: { 'content-type': 'application/json' }, body: JSON.stringify(body) });
      const job = await r.json();
      navigate(`/ui/tuning/${encodeURIComponent(job.id)}`);
    } catch (error) {
      if (error instanceof ApiError && error.problem && error.status !== 401) showFieldErrors(form, $('tuning-errors'), error.problem);
      else { const t = describe(error); if (t) notice(t); }
    } finally { $('tuning-submit').disabled = false; }
  }
  form.addEventListener('submit', submit);
  return () => { abort.abort(); form.removeEventListener('submit', submit); };
}

// ---- one job

/** Best and mean fitness (left axis) and diversity (right axis, 0–0.5) per generation. */
class GenerationChart {
  constructor(canvas) { this.canvas = canvas; this.points = []; this.total = 1; }
  resize() {
    const c = this.canvas; const dpr = window.devicePixelRatio || 1;
    const w = Math.max(240, c.clientWidth || 600); const h = 220;
    c.style.height = `${h}px`; c.width = Math.round(w * dpr); c.height = Math.round(h * dpr); this.dpr = dpr;
    this.draw();
  }
  draw() {
    const c = this.canvas; const g = c.getContext('2d'); const d = this.dpr || 1;
    g.fillStyle = '#fff'; g.fillRect(0, 0, c.width, c.height);
    const L = 52 * d; const R = c.width - 46 * d; const T = 22 * d; const B = c.height - 26 * d;
    const pts = this.points;
    let lo = Math.min(...pts.flatMap((p) => [p.best_fitness, p.mean_fitness])); let hi = Math.max(...pts.flatMap((p) => [p.best_fitness, p.mean_fitness]));
    if (!Number.isFinite(lo)) { lo = 0; hi = 1; }
    if (hi - lo < 1e-9) { hi += 0.5; lo -= 0.5; }
    const pad = (hi - lo) * 0.08; lo -= pad; hi += pad;
    const n = Math.max(this.total - 1, 1);
    const X = (i) => L + ((R - L) * i) / n;
    const Y = (v) => B - ((B - T) * (v - lo)) / (hi - lo);
    const YD = (v) => B - ((B - T) * v) / 0.5;
    g.strokeStyle = '#ddd'; g.lineWidth = d; g.font = `${11 * d}px system-ui, sans-serif`; g.fillStyle = '#333';
    // Fitness ticks at round numbers (1, 2 or 5 × 10^k apart) inside the range.
    const step = niceStep((hi - lo) / 4);
    for (let v = Math.ceil(lo / step) * step; v <= hi + 1e-9; v += step) {
      const y = Y(v);
      g.beginPath(); g.moveTo(L, y); g.lineTo(R, y); g.stroke();
      g.textAlign = 'right'; g.fillText(v.toFixed(stepDecimals(step)), L - 4 * d, y + 4 * d);
    }
    g.textAlign = 'left';
    for (let k = 0; k <= 5; k += 1) g.fillText((0.1 * k).toFixed(1), R + 4 * d, YD(0.1 * k) + 4 * d);
    g.textAlign = 'center';
    const every = Math.max(1, Math.ceil(this.total / 10));
    for (let i = 0; i < this.total; i += every) g.fillText(String(i), X(i), B + 16 * d);
    g.textAlign = 'left'; g.fillText('fitness', 4 * d, T - 8 * d);
    g.textAlign = 'right'; g.fillText('diversity', c.width - 4 * d, T - 8 * d); g.textAlign = 'left';
    const series = [
      ['best_fitness', PALETTE.real, Y, []], ['mean_fitness', PALETTE.virtual, Y, []], ['diversity', PALETTE.goal, YD, [5 * d, 4 * d]],
    ];
    for (const [key, colour, y, dash] of series) {
      g.strokeStyle = colour; g.fillStyle = colour; g.lineWidth = 2 * d; g.setLineDash(dash);
      g.beginPath(); pts.forEach((p, i) => (i ? g.lineTo(X(p.generation), y(p[key])) : g.moveTo(X(p.generation), y(p[key])))); g.stroke();
      g.setLineDash([]);
      for (const p of pts) { g.beginPath(); g.arc(X(p.generation), y(p[key]), 3 * d, 0, 2 * Math.PI); g.fill(); }
    }
  }
}

function flatten(obj, prefix = '', out = {}) {
  for (const [k, v] of Object.entries(obj || {})) {
    if (v && typeof v === 'object' && !Array.isArray(v)) flatten(v, `${prefix}${k}.`, out); else out[`${prefix}${k}`] = v;
  }
  return out;
}

export function showTuningJob(id) {
  const abort = new AbortController();
  const { signal } = abort;
  const base = `/v1/tuning-jobs/${encodeURIComponent(id)}`;
  const chart = new GenerationChart($('generations-chart'));
  const rows = $('generations-rows');
  const cancel = $('tuning-cancel');
  rows.replaceChildren(); $('tuning-result').hidden = true; $('tuning-job-status').textContent = '…';
  $('tuning-job-title').textContent = `Tuning job ${short(id)}`;
  $('generations').dataset.points = '0';
  cancel.hidden = true;

  function showJob(j) {
    chart.total = j.progress.generations; chart.draw();
    $('tuning-job-status').textContent = `${j.status}${j.error ? `: ${j.error}` : ''} · generation ${j.progress.generation} of ${j.progress.generations}`;
    $('tuning-job-sub').textContent = `scenarios ${(j.scenario_ids || [`${j.scenario_count} inline`]).join(', ')} · population ${j.config.population} · seed ${j.config.seed}`;
    cancel.hidden = FINISHED.has(j.status);
  }

  function addPoint(p) {
    if (chart.points.some((q) => q.generation === p.generation)) return;
    chart.points.push(p); chart.draw();
    const tr = document.createElement('tr');
    cell(tr, String(p.generation), 'num'); cell(tr, f3(p.best_fitness), 'num'); cell(tr, f3(p.mean_fitness), 'num');
    cell(tr, f3(p.diversity), 'num'); cell(tr, String(p.evaluations), 'num');
    rows.append(tr);
    $('generations').dataset.points = String(chart.points.length);
  }

  async function showResult(controllerId) {
    const tuned = await getJson(`/v1/controllers/${encodeURIComponent(controllerId)}`, { signal });
    const d = await getJson(`/v1/controllers/${encodeURIComponent(tuned.kind)}`, { signal }); // the kind's defaults
    const a = flatten(tuned.params); const b = flatten(d?.params);
    $('tuning-controller').textContent = `${tuned.kind} · ${tuned.id}`;
    $('tuning-run').href = `/ui/new?controller=${encodeURIComponent(tuned.id)}`;
    const show = (v) => (typeof v === 'number' ? String(Math.round(v * 10000) / 10000) : JSON.stringify(v));
    $('params-rows').replaceChildren(...Object.keys({ ...b, ...a }).map((k) => {
      const tr = document.createElement('tr');
      const th = document.createElement('th'); th.scope = 'row'; th.textContent = k; tr.append(th);
      cell(tr, show(a[k]), 'num'); cell(tr, show(b[k]), 'num');
      if (show(a[k]) !== show(b[k])) { // marked by colour and, for screen readers, in words
        tr.className = 'changed';
        const note = document.createElement('span'); note.className = 'sr'; note.textContent = ' (tuned away from the default)';
        th.append(note);
      }
      return tr;
    }));
    $('tuning-result').hidden = false;
  }

  const onResize = () => chart.resize();
  const onCancel = async () => {
    try { showJob(await (await request(`${base}/cancel`, { method: 'POST', signal })).json()); } catch (error) { const t = describe(error); if (t) notice(t); }
  };
  window.addEventListener('resize', onResize);
  cancel.addEventListener('click', onCancel);
  chart.resize();

  (async () => {
    showJob(await getJson(base, { signal }));
    let lastId = null; let final = null;
    for (let attempt = 0; attempt < 20 && !final && !signal.aborted; attempt += 1) {
      let retry = 1;
      try {
        await sse(`${base}/events`, (type, data, eventId) => {
          lastId = eventId ?? lastId;
          const value = JSON.parse(data);
          if (type === 'generation') {
            addPoint(value);
            $('tuning-job-status').textContent = `running · generation ${value.generation + 1} of ${chart.total}`;
          } else if (type === 'shutdown') retry = value.retry_after_s ?? 3;
          else if (['completed', 'failed', 'cancelled'].includes(type)) final = { type, value };
        }, { signal, lastEventId: lastId });
      } catch (error) {
        if (signal.aborted) return;
        if (error instanceof ApiError) throw error;
      }
      if (!final) await new Promise((r) => { setTimeout(r, retry * 1000); });
    }
    showJob(await getJson(base, { signal }));
    if (final?.type === 'completed') await showResult(final.value.controller_id);
  })().catch((error) => { if (!signal.aborted) { const t = describe(error); if (t) notice(t); } });

  return () => { abort.abort(); window.removeEventListener('resize', onResize); cancel.removeEventListener('click', onCancel); };
}
