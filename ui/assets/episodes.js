// The episodes list: one page of /v1/episodes (newest first), "Older" follows next_cursor.
// The cursor is in the page's URL, so every page is a shareable link.

import { getJson, notice, describe } from './api.js';
import { cell, short, episodeControllerLabel } from './forms.js';

const $ = (id) => document.getElementById(id);

function when(rfc3339) {
  const d = new Date(rfc3339);
  return Number.isNaN(d.getTime()) ? rfc3339 : d.toLocaleString();
}

export function showEpisodes(url) {
  const controller = new AbortController();
  const cursor = url.searchParams.get('cursor');
  const rows = $('episodes-rows');
  const next = $('episodes-next');
  rows.replaceChildren();
  next.hidden = true;
  $('episodes-first').hidden = !cursor;
  $('episodes-empty').hidden = true;
  const query = `/v1/episodes?limit=25${cursor ? `&cursor=${encodeURIComponent(cursor)}` : ''}`;
  getJson(query, { signal: controller.signal }).then((page) => {
    for (const e of page.items) {
      const tr = document.createElement('tr');
      const link = document.createElement('a');
      link.href = `/ui/episodes/${encodeURIComponent(e.id)}`;
      link.textContent = short(e.id);
      link.setAttribute('aria-label', `Play episode ${e.id}`);
      const first = document.createElement('td');
      first.append(link);
      tr.append(first);
      cell(tr, e.outcome ?? '—');
      cell(tr, episodeControllerLabel(e.controller));
      cell(tr, e.scenario_name ?? e.scenario_id ?? '(inline)');
      cell(tr, e.metrics ? `${e.metrics.time_s.toFixed(1)} s` : '—', 'num');
      cell(tr, e.status);
      cell(tr, when(e.created_at));
      rows.append(tr);
    }
    $('episodes-empty').hidden = page.items.length > 0 || !!cursor;
    if (page.next_cursor) {
      next.href = `/ui/episodes?cursor=${encodeURIComponent(page.next_cursor)}`;
      next.hidden = false;
    }
  }).catch((error) => notice(describe(error)));
  return () => controller.abort();
}
