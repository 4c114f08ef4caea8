// Frames per second of the player on a 200 000-sample episode (a script, not a test: the
// number depends on the machine; it goes in docs/BENCHMARKS.md with this command).
//
//   target/release/culdesac serve --listen 127.0.0.1:PORT --database /tmp/fps.db \
//     --max-stored-samples 250000 &
//   node tests/browser/fps.mjs http://127.0.0.1:PORT [seconds]
//
// It submits one long episode (the open world, a goal 2 km away, 199 999 steps: 200 000
// samples, all stored), opens its player in Debian's Chromium at 1280×800, plays it at
// 1000× and reads window.culdesacPlayerStats (frames drawn, time spent drawing) over the
// measuring window.

import { chromium } from 'playwright-core';

const [base, secondsArg] = process.argv.slice(2);
if (!base) { console.error('usage: node fps.mjs URL [seconds]'); process.exit(2); }
const seconds = Number(secondsArg || 10);
const STEPS = 199_999;

async function api(method, p, body) {
  const r = await fetch(base + p, { method, headers: body ? { 'content-type': 'application/json' } : {}, body: body ? JSON.stringify(body) : undefined });
  if (!r.ok) throw new Error(`${method} ${p}: ${r.status} ${await r.text()}`);
  return r.json();
}

const scenario = { name: 'fps: open, 2 km', world: { obstacles: [] }, start: { x: 0, y: 0, theta: 1.5708 }, goal: { x: 0, y: 2000 } };
let episode = await api('POST', '/v1/episodes', { scenario, controller_id: 'genetic_fuzzy', seed: 1, max_steps: STEPS });
while (!['completed', 'failed', 'cancelled'].includes(episode.status)) {
  await new Promise((r) => { setTimeout(r, 500); });
  episode = await api('GET', `/v1/episodes/${episode.id}`);
}
if (episode.stored_every !== 1) throw new Error(`the server stored every ${episode.stored_every}th sample: start it with --max-stored-samples 250000`);

const browser = await chromium.launch({
  executablePath: '/usr/bin/chromium',
  args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-background-networking',
    '--disable-component-update', '--disable-sync', '--no-first-run', '--disable-quic'],
});
const page = await (await browser.newContext({ viewport: { width: 1280, height: 800 } })).newPage();
const errors = [];
page.on('pageerror', (e) => errors.push(String(e)));
const loadStart = Date.now();
await page.goto(`${base}/ui/episodes/${episode.id}`);
await page.waitForFunction((n) => window.culdesacPlayerStats.samples === n && Number(document.querySelector('[data-testid=scrubber]').max) > 0, episode.samples, { timeout: 300_000, polling: 200 });
const loadS = (Date.now() - loadStart) / 1000;
await page.selectOption('#speed', '1000');
await page.getByTestId('play').click();
await page.waitForTimeout(1000); // past the first frames
const before = await page.evaluate(() => ({ ...window.culdesacPlayerStats, now: performance.now() }));
await page.waitForTimeout(seconds * 1000);
const after = await page.evaluate(() => ({ ...window.culdesacPlayerStats, now: performance.now() }));
const playing = await page.getByTestId('play').textContent();
await browser.close();
if (errors.length) throw new Error(errors.join('\n'));
const frames = after.frames - before.frames;
const wall = (after.now - before.now) / 1000;
console.log(JSON.stringify({
  samples: episode.samples, outcome: episode.outcome, load_s: Number(loadS.toFixed(1)),
  seconds: Number(wall.toFixed(1)), frames, fps: Number((frames / wall).toFixed(1)),
  mean_draw_ms: Number(((after.drawMs - before.drawMs) / frames).toFixed(2)), still_playing: playing.trim() === 'Pause',
}));
