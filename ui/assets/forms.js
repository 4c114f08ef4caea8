// What the job pages (tuning, comparisons) share: table cells and links, short ids, the
// finished job states, server errors shown at the form field their JSON pointer names, and
// the scenario picker.

import { getJson, fieldFor } from './api.js';

export const FINISHED = new Set(['completed', 'failed', 'cancelled']);
export const short = (id) => `${id.slice(0, 8)}…${id.slice(-4)}`;

// A UUIDv7 begins with its timestamp, so two made the same minute share their first characters;
// its last ones are random. Labels end with those.
export const tail = (id) => `…${id.slice(-6)}`;

/** A scenario as a picker shows it: a built-in world by name, a stored one by name and id tail. */
export function scenarioLabel(s) {
  return s.source === 'builtin' ? (s.name || s.id) : `${s.name || '(unnamed)'} · ${tail(s.id)}`;
}

/** A controller as a picker shows it: a built-in by kind, a tuned one by kind, id tail and job. */
export function controllerLabel(c) {
  if (c.source === 'builtin') return c.kind;
  const job = c.source?.tuning_job;
  return `${c.kind} · ${tail(c.id)}${job ? ` (tuning job ${tail(job)})` : ''}`;
}

/** An episode's controller: an external one (a session's) by the name its client gave. */
export function episodeControllerLabel(controller) {
  if (!controller) return '—';
  return controller.kind === 'external' && controller.name ? `${controller.name} (external)` : controller.kind;
}

export function cell(row, text, className) {
  const td = document.createElement('td');
  if (className) td.className = className;
  if (text instanceof Node) td.append(text); else td.textContent = text;
  row.append(td);
  return td;
}

export function link(href, text, label) {
  const a = document.createElement('a');
  a.href = href; a.textContent = text;
  if (label) a.setAttribute('aria-label', label);
  return a;
}

/** Shows a problem's errors at the form's fields (data-pointer), the rest in `box`. */
export function showFieldErrors(form, box, problem) {
  for (const el of form.querySelectorAll('.field-error')) el.remove();
  for (const el of form.querySelectorAll('[aria-invalid]')) { el.removeAttribute('aria-invalid'); el.removeAttribute('aria-errormessage'); }
  box.hidden = true; box.replaceChildren();
  if (!problem) return;
  const errors = problem.errors?.length ? problem.errors : [{ pointer: null, detail: problem.detail || problem.title || 'Not accepted' }];
  const inputs = [...form.querySelectorAll('[data-pointer]')];
  const rest = [];
  let first = null;
  errors.forEach((e, n) => {
    const target = fieldFor(inputs, e.pointer);
    if (!target) { rest.push(e); return; }
    const msg = document.createElement('span');
    msg.className = 'field-error'; msg.id = `${form.id}-error-${n}`; msg.textContent = e.detail;
    target.setAttribute('aria-invalid', 'true'); target.setAttribute('aria-errormessage', msg.id);
    target.insertAdjacentElement('afterend', msg);
    first ??= target;
  });
  if (rest.length) {
    const ul = document.createElement('ul');
    for (const e of rest) { const li = document.createElement('li'); li.textContent = e.pointer ? `${e.pointer}: ${e.detail}` : e.detail; ul.append(li); }
    box.replaceChildren(ul); box.hidden = false;
  }
  (first || box).focus?.();
}

/** Fills a `<select multiple>` with the built-in and stored scenarios. */
export async function fillScenarios(select, signal, chosen = ['u']) {
  const items = [];
  let cursor = null;
  for (let i = 0; i < 10; i += 1) {
    const page = await getJson(`/v1/scenarios?limit=100${cursor ? `&cursor=${encodeURIComponent(cursor)}` : ''}`, { signal });
    items.push(...page.items); cursor = page.next_cursor;
    if (!cursor) break;
  }
  select.replaceChildren(...items.map((s) => {
    const o = document.createElement('option');
    o.value = s.id; o.textContent = s.source === 'builtin' ? s.id : scenarioLabel(s);
    o.selected = chosen.includes(s.id);
    return o;
  }));
}
