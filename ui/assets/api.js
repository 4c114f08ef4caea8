// Requests to the service's /v1 API: the key from the header field, problem+json errors and
// how a failure is shown (the notice line), and a Server-Sent Events reader over fetch
// (EventSource cannot send Authorization).

const KEY = 'culdesac.key';

export function apiKey() {
  try { return localStorage.getItem(KEY) || ''; } catch { return ''; }
}

export function setApiKey(key) {
  try {
    if (key) localStorage.setItem(KEY, key); else localStorage.removeItem(KEY);
  } catch { /* storage disabled: the key lasts for this page only */ }
  memoryKey = key;
}

let memoryKey = null;
const listeners = new Set();

/** Called with an ApiError whenever the service answers 401 (a key is needed or wrong). */
export function onUnauthorized(fn) { listeners.add(fn); }

export class ApiError extends Error {
  constructor(status, problem) {
    super(problem?.detail || problem?.title || `HTTP ${status}`);
    this.status = status;
    this.problem = problem;
  }
}

function headers(extra) {
  const h = new Headers(extra || {});
  const key = memoryKey ?? apiKey();
  if (key) h.set('Authorization', `Bearer ${key}`);
  return h;
}

async function failure(response) {
  let problem = null;
  try { problem = await response.json(); } catch { /* not JSON */ }
  const error = new ApiError(response.status, problem);
  if (response.status === 401) listeners.forEach((fn) => fn(error));
  return error;
}

/** fetch with the key; resolves to the Response when it is 2xx, else rejects with an ApiError. */
export async function request(path, options = {}) {
  const response = await fetch(path, { ...options, headers: headers(options.headers) });
  if (!response.ok) throw await failure(response);
  return response;
}

export async function getJson(path, options = {}) {
  return (await request(path, { ...options, headers: { Accept: 'application/json', ...(options.headers || {}) } })).json();
}

/** Reads an NDJSON body line by line, calling onLine(object) for each. */
export async function ndjson(path, onLine, { signal } = {}) {
  const response = await request(path, { signal, headers: { Accept: 'application/x-ndjson' } });
  const reader = response.body.pipeThrough(new TextDecoderStream()).getReader();
  let buffer = '';
  for (;;) {
    const { value, done } = await reader.read();
    if (done) break;
    buffer += value;
    let nl;
    let start = 0;
    while ((nl = buffer.indexOf('\n', start)) >= 0) {
      const line = buffer.slice(start, nl);
      start = nl + 1;
      if (line) onLine(JSON.parse(line));
    }
    buffer = buffer.slice(start);
  }
  if (buffer.trim()) onLine(JSON.parse(buffer));
}

/**
 * Follows an SSE stream: onEvent(type, data, id) per event. Resolves when the stream ends.
 * lastEventId resumes after that event (the server honours Last-Event-ID).
 */
export async function sse(path, onEvent, { signal, lastEventId } = {}) {
  const extra = { Accept: 'text/event-stream' };
  if (lastEventId != null) extra['Last-Event-ID'] = String(lastEventId);
  const response = await request(path, { signal, headers: extra, cache: 'no-store' });
  const reader = response.body.pipeThrough(new TextDecoderStream()).getReader();
  let buffer = '';
  let type = 'message';
  let data = [];
  let id = null;
  for (;;) {
    const { value, done } = await reader.read();
    if (done) break;
    buffer += value;
    let nl;
    while ((nl = buffer.indexOf('\n')) >= 0) {
      let line = buffer.slice(0, nl);
      buffer = buffer.slice(nl + 1);
      if (line.endsWith('\r')) line = line.slice(0, -1);
      if (line === '') {
        if (data.length) onEvent(type, data.join('\n'), id);
        type = 'message';
        data = [];
        continue;
      }
      if (line.startsWith(':')) continue;
      const colon = line.indexOf(':');
      const field = colon < 0 ? line : line.slice(0, colon);
      let val = colon < 0 ? '' : line.slice(colon + 1);
      if (val.startsWith(' ')) val = val.slice(1);
      if (field === 'event') type = val;
      else if (field === 'data') data.push(val);
      else if (field === 'id') id = val;
    }
  }
}

/** Shows a message in the notice line under the header (none hides it). */
export function notice(text) {
  const el = document.getElementById('notice');
  el.textContent = text || '';
  el.hidden = !text;
}

/** A message for an error of a request: a 401 asks for a key. */
export function describe(error) {
  if (error instanceof ApiError) {
    if (error.status === 401) return 'This service needs an API key: enter one in the header field "API key".';
    if (error.status === 403) return `The key's scope is too small: ${error.message}`;
    return `${error.status}: ${error.message}`;
  }
  if (error?.name === 'AbortError') return '';
  return `The service did not answer: ${error?.message || error}`;
}

/**
 * The form field a problem's JSON pointer names: the field whose
 * `data-pointer` is the longest prefix of it (on a segment boundary), or,
 * for a pointer to a whole object (a shape, the start), its first field.
 */
export function fieldFor(inputs, pointer) {
  const p = pointer || '';
  return inputs.filter((el) => p === el.dataset.pointer || p.startsWith(`${el.dataset.pointer}/`))
    .sort((a, b) => b.dataset.pointer.length - a.dataset.pointer.length)[0]
    ?? (p ? inputs.find((el) => el.dataset.pointer.startsWith(`${p}/`)) : undefined);
}
