// The viewer's entry point: client-side routing under /ui/, the header (health, queue
// depth, API key) and the notice line. Pages live in their own modules.

import { apiKey, setApiKey, onUnauthorized, getJson, ApiError, notice } from './api.js';
import { navigate, onNavigate } from './nav.js';
import { showEpisodes } from './episodes.js';
import { showPlayer } from './player.js';
import { showNew } from './new.js';
import { showTuningList, showTuningJob } from './tuning.js';
import { showComparisonList, showComparison } from './comparisons.js';

const $ = (id) => document.getElementById(id);
const pages = ['page-episodes', 'page-player', 'page-new', 'page-tuning', 'page-tuning-job', 'page-comparisons', 'page-comparison', 'page-missing'];
let leave = null; // the current page's clean-up

function show(page) {
  for (const p of pages) $(p).hidden = p !== page;
}

async function route() {
  if (leave) { leave(); leave = null; }
  notice('');
  const url = new URL(location.href);
  const path = url.pathname.replace(/\/+$/, '') || '/ui';
  let m;
  if (path === '/ui' || path === '/ui/episodes') {
    show('page-episodes');
    document.title = 'Episodes · culdesac';
    leave = showEpisodes(url);
  } else if ((m = path.match(/^\/ui\/episodes\/([^/]+)$/))) {
    show('page-player');
    document.title = 'Episode · culdesac';
    leave = showPlayer(decodeURIComponent(m[1]), url);
  } else if (path === '/ui/new') {
    show('page-new');
    document.title = 'New episode · culdesac';
    leave = showNew(url);
  } else if (path === '/ui/tuning') {
    show('page-tuning');
    document.title = 'Tuning · culdesac';
    leave = showTuningList(url);
  } else if ((m = path.match(/^\/ui\/tuning\/([^/]+)$/))) {
    show('page-tuning-job');
    document.title = 'Tuning job · culdesac';
    leave = showTuningJob(decodeURIComponent(m[1]));
  } else if (path === '/ui/comparisons') {
    show('page-comparisons');
    document.title = 'Comparisons · culdesac';
    leave = showComparisonList(url);
  } else if ((m = path.match(/^\/ui\/comparisons\/([^/]+)$/))) {
    show('page-comparison');
    document.title = 'Comparison · culdesac';
    leave = showComparison(decodeURIComponent(m[1]));
  } else {
    show('page-missing');
    document.title = 'Not found · culdesac';
  }
}

onNavigate(route);

document.addEventListener('click', (event) => {
  const a = event.target.closest('a[href]');
  if (!a || event.defaultPrevented || event.button !== 0 || event.metaKey || event.ctrlKey || event.shiftKey || event.altKey) return;
  const url = new URL(a.href, location.href);
  if (url.origin !== location.origin || !url.pathname.startsWith('/ui/') || url.pathname.startsWith('/ui/assets/')) return;
  event.preventDefault();
  navigate(url.pathname + url.search);
});
window.addEventListener('popstate', route);

// The header: readiness and the number of queued and running episodes.
const QUEUE_PAGES = 5;
async function refreshHeader() {
  const health = $('health');
  try {
    const r = await fetch('/readyz', { cache: 'no-store' });
    health.textContent = r.ok ? 'ready' : 'not ready';
    health.className = r.ok ? 'ok' : 'bad';
  } catch {
    health.textContent = 'unreachable';
    health.className = 'bad';
  }
  const queue = $('queue');
  if (needKeyShown) return; // refused: ask again once the key changes
  try {
    const active = (items) => items.filter((e) => e.status === 'queued' || e.status === 'running').length;
    let count = 0;
    let cursor = null;
    let pagesRead = 0;
    do {
      const page = await getJson(`/v1/episodes?limit=100${cursor ? `&cursor=${encodeURIComponent(cursor)}` : ''}`);
      count += active(page.items);
      cursor = page.next_cursor;
      pagesRead += 1;
    } while (cursor && pagesRead < QUEUE_PAGES);
    // Tuning jobs and comparisons are few and long: their newest 100 are enough.
    const [tuning, comparisons] = await Promise.all(['/v1/tuning-jobs?limit=100', '/v1/comparisons?limit=100'].map((p) => getJson(p)));
    const jobs = active(tuning.items) + active(comparisons.items);
    const more = cursor || tuning.next_cursor || comparisons.next_cursor;
    queue.textContent = `queue ${more ? '≥ ' : ''}${count + jobs}`;
    queue.title = `Queued and running: ${count} episodes (among the ${cursor ? `newest ${pagesRead * 100}` : 'visible'}), ${active(tuning.items)} tuning jobs, ${active(comparisons.items)} comparisons`;
    queue.className = '';
  } catch (error) {
    queue.textContent = error instanceof ApiError && error.status === 401 ? 'queue: key needed' : 'queue ?';
    queue.className = 'bad';
  }
}

let needKeyShown = false;
onUnauthorized(() => {
  $('key').placeholder = 'cds_… (needed here)';
  if (!needKeyShown) {
    needKeyShown = true;
    notice(apiKey()
      ? 'The service refused this API key (unknown or revoked): enter another in the header.'
      : 'This service needs an API key: enter one in the header field "API key".');
  }
});

function setupKey() {
  const form = $('key-form');
  const input = $('key');
  input.value = apiKey();
  form.addEventListener('submit', (event) => {
    event.preventDefault();
    setApiKey(input.value.trim());
    needKeyShown = false;
    refreshHeader();
    route();
  });
  $('key-forget').addEventListener('click', () => {
    input.value = '';
    setApiKey('');
    needKeyShown = false;
    refreshHeader();
    route();
  });
}

setupKey();
route();
refreshHeader();
setInterval(() => { if (!document.hidden) refreshHeader(); }, 5000);
