// Comparisons: /ui/comparisons (the jobs and a form) and /ui/comparisons/{id} (the result
// table, sortable by any column with a click or Enter/Space on its header button, and the
// trajectory grid: the comparison's plot.svg, fetched with the key and shown as an image).
// A comparison has no event stream: the page polls it once a second until it ends.

import { getJson, request, ApiError, notice, describe } from './api.js';
import { navigate } from './nav.js';
import { FINISHED, cell, short, showFieldErrors, fillScenarios, controllerLabel } from './forms.js';

const $ = (id) => document.getElementById(id);

export function showComparisonList() {
  const abort = new AbortController();
  const { signal } = abort;
  const form = $('comparison-form');
  getJson('/v1/comparisons?limit=50', { signal }).then((page) => {
    $('comparison-rows').replaceChildren(...page.items.map((c) => {
      const tr = document.createElement('tr');
      const a = document.createElement('a');
      a.href = `/ui/comparisons/${encodeURIComponent(c.id)}`; a.textContent = short(c.id);
      a.setAttribute('aria-label', `Comparison ${c.id}`);
      cell(tr, a); cell(tr, c.status);
      cell(tr, c.controllers.map((k) => k.label).join(', '));
      cell(tr, c.scenarios.join(', '));
      cell(tr, String(c.runs), 'num');
      cell(tr, new Date(c.created_at).toLocaleString());
      return tr;
    }));
    $('comparison-empty').hidden = page.items.length > 0;
  }).catch((error) => { const t = describe(error); if (t) notice(t); });
  fillScenarios($('comparison-scenarios'), signal, ['u', 'snail']).catch((error) => { const t = describe(error); if (t) notice(t); });
  (async () => {
    const items = (await getJson('/v1/controllers?limit=100', { signal })).items;
    $('comparison-controllers').replaceChildren(...items.map((c, i) => {
      const id = `comparison-controller-${i}`;
      const label = document.createElement('label'); label.htmlFor = id;
      label.textContent = controllerLabel(c);
      const box = document.createElement('input'); box.type = 'checkbox'; box.id = id; box.value = c.id;
      box.checked = ['genetic_fuzzy', 'pure_fuzzy'].includes(c.id);
      const li = document.createElement('li'); li.append(box, label);
      return li;
    }));
  })().catch((error) => { if (!signal.aborted) { const t = describe(error); if (t) notice(t); } });

  async function submit(event) {
    event.preventDefault();
    const body = {
      scenario_ids: [...$('comparison-scenarios').selectedOptions].map((o) => o.value),
      controllers: [...form.querySelectorAll('#comparison-controllers input:checked')].map((b) => ({ controller_id: b.value })),
    };
    const seeds = $('comparison-seeds').value.trim();
    if (seeds) body.seeds = seeds.split(/[\s,]+/).filter(Boolean).map(Number);
    const steps = $('comparison-max-steps').value.trim();
    if (steps) body.max_steps = Number(steps);
    $('comparison-submit').disabled = true;
    try {
      const r = await request('/v1/comparisons', { method: 'POST', signal, headers: { 'content-type': 'application/json' }, body: JSON.stringify(body) });
      navigate(`/ui/comparisons/${encodeURIComponent((await r.json()).id)}`);
    } catch (error) {
      if (error instanceof ApiError && error.problem && error.status !== 401) showFieldErrors(form, $('comparison-errors'), error.problem);
      else { const t = describe(error); if (t) notice(t); }
    } finally { $('comparison-submit').disabled = false; }
  }
  form.addEventListener('submit', submit);
  return () => { abort.abort(); form.removeEventListener('submit', submit); };
}

const COLUMNS = [
  ['controller', 'Controller', (r) => r.controller, 'text'],
  ['scenario', 'Scenario', (r) => r.scenario, 'text'],
  ['success_rate', 'Success', (r) => r.success_rate, (v) => `${Math.round(v * 100)}%`],
  ['failures', 'Failures', (r) => Object.values(r.failures).reduce((a, b) => a + b, 0), (v, r) => Object.entries(r.failures).map(([k, n]) => `${k} ${n}`).join(', ') || '—'],
  ['mean_time_s', 'Mean time (s)', (r) => r.mean_time_s, (v) => (v == null ? '—' : v.toFixed(1))],
  ['mean_path_length_m', 'Mean path (m)', (r) => r.mean_path_length_m, (v) => (v == null ? '—' : v.toFixed(2))],
  ['path_efficiency', 'Path efficiency', (r) => r.path_efficiency, (v) => (v == null ? '—' : v.toFixed(2))],
  ['min_clearance_m', 'Min clearance (m)', (r) => r.min_clearance_m, (v) => v.toFixed(3)],
  ['mean_score', 'Mean score', (r) => r.mean_score, (v) => v.toFixed(3)],
];

export function showComparison(id) {
  const abort = new AbortController();
  const { signal } = abort;
  const base = `/v1/comparisons/${encodeURIComponent(id)}`;
  let rows = [];
  let sort = { key: null, dir: 1 };
  let timer = 0;
  let objectUrl = null;
  $('comparison-title').textContent = `Comparison ${short(id)}`;
  $('comparison-status').textContent = '…';
  $('comparison-grid').hidden = true;
  const head = $('comparison-head');
  head.replaceChildren(...COLUMNS.map(([key, label, , kind]) => {
    const th = document.createElement('th'); th.scope = 'col'; th.setAttribute('aria-sort', 'none');
    if (kind !== 'text') th.className = 'num';
    const b = document.createElement('button'); b.type = 'button'; b.className = 'sort'; b.dataset.key = key; b.textContent = label;
    th.append(b);
    return th;
  }));

  function render() {
    const col = COLUMNS.find((c) => c[0] === sort.key);
    const sorted = [...rows];
    if (col) {
      sorted.sort((a, b) => {
        const x = col[2](a); const y = col[2](b);
        if (x == null && y == null) return 0;
        if (x == null) return 1; // missing values last either way
        if (y == null) return -1;
        return (typeof x === 'string' ? x.localeCompare(y) : x - y) * sort.dir;
      });
    }
    for (const th of head.children) {
      const key = th.firstChild.dataset.key;
      th.setAttribute('aria-sort', key === sort.key ? (sort.dir > 0 ? 'ascending' : 'descending') : 'none');
    }
    $('comparison-result-rows').replaceChildren(...sorted.map((r) => {
      const tr = document.createElement('tr');
      for (const [, , value, kind] of COLUMNS) {
        const v = value(r);
        cell(tr, kind === 'text' ? v : kind(v, r), kind === 'text' ? '' : 'num');
      }
      return tr;
    }));
  }

  const onSort = (event) => {
    const b = event.target.closest('button.sort');
    if (!b) return;
    sort = { key: b.dataset.key, dir: sort.key === b.dataset.key ? -sort.dir : 1 };
    render();
  };
  head.addEventListener('click', onSort);

  async function poll() {
    const c = await getJson(base, { signal });
    $('comparison-status').textContent = `${c.status}${c.error ? `: ${c.error}` : ''} · ${c.runs} runs`;
    $('comparison-sub').textContent = `controllers ${c.controllers.map((k) => k.label).join(', ')} · scenarios ${c.scenarios.join(', ')} · seeds ${c.seeds.join(', ')}`;
    if (!FINISHED.has(c.status)) { timer = setTimeout(() => poll().catch(fail), 1000); return; }
    rows = c.results || [];
    render();
    $('comparison-table').dataset.rows = String(rows.length);
    if (c.status === 'completed') {
      const blob = await (await request(`${base}/plot.svg`, { signal })).blob();
      objectUrl = URL.createObjectURL(blob);
      const img = $('comparison-plot');
      img.src = objectUrl;
      img.alt = `Trajectories of ${c.controllers.map((k) => k.label).join(', ')} (rows) on ${c.scenarios.join(', ')} (columns)`;
      $('comparison-grid').hidden = false;
    }
  }
  function fail(error) { if (!signal.aborted) { const t = describe(error); if (t) notice(t); } }
  poll().catch(fail);

  return () => {
    abort.abort(); clearTimeout(timer); head.removeEventListener('click', onSort);
    if (objectUrl) URL.revokeObjectURL(objectUrl);
  };
}
