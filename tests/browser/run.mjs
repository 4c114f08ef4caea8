// The viewer in Debian's Chromium, driven by playwright-core: every page at 1280×800 and
// 390×844 (screenshots), no console error or page error anywhere, no serious or critical
// axe-core violation, and the user journeys of issue 12. Usage: node run.mjs URL OUTDIR
// (run.sh starts the server). Exits non-zero on the first failure.

import { chromium } from 'playwright-core';
import { createRequire } from 'node:module';
import { mkdirSync } from 'node:fs';
import path from 'node:path';
import assert from 'node:assert/strict';

const require = createRequire(import.meta.url);
const AXE = require.resolve('axe-core');
const [base, out] = process.argv.slice(2);
if (!base || !out) { console.error('usage: node run.mjs URL OUTDIR'); process.exit(2); }
const shots = path.join(out, 'screenshots');
mkdirSync(shots, { recursive: true });

export const VIEWPORTS = { desktop: { width: 1280, height: 800 }, phone: { width: 390, height: 844 } };
const WAIT = 120_000; // the longest a journey waits for the service (an episode, a tuning job)

async function api(method, p, body) {
  const r = await fetch(base + p, {
    method, headers: body ? { 'content-type': 'application/json' } : {},
    body: body ? JSON.stringify(body) : undefined,
  });
  const text = await r.text();
  if (!r.ok) throw new Error(`${method} ${p}: ${r.status} ${text}`);
  return text ? JSON.parse(text) : null;
}

async function finished(kind, id) {
  for (let i = 0; i < WAIT / 250; i += 1) {
    const job = await api('GET', `/v1/${kind}/${id}`);
    if (['completed', 'failed', 'cancelled'].includes(job.status)) return job;
    await new Promise((r) => { setTimeout(r, 250); });
  }
  throw new Error(`${kind} ${id} did not finish`);
}

const browser = await chromium.launch({
  executablePath: '/usr/bin/chromium',
  args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-background-networking',
    '--disable-component-update', '--disable-sync', '--no-first-run', '--disable-quic'],
});

/** A fresh page that records every console error and page error; check() fails on any. */
async function open(viewport) {
  // bypassCSP: the service's CSP (script-src 'self') would refuse the injected axe-core.
  const context = await browser.newContext({ viewport, baseURL: base, bypassCSP: true });
  const page = await context.newPage();
  const errors = [];
  page.on('console', (m) => { if (m.type() === 'error') errors.push(`console: ${m.text()} (${m.location().url})`); });
  page.on('pageerror', (e) => errors.push(`page error: ${e.stack || e}`));
  page.check = () => assert.deepEqual(errors, [], `errors on ${page.url()}`);
  page.done = async () => { page.check(); await context.close(); };
  return page;
}

async function axe(page, name) {
  await page.addScriptTag({ path: AXE });
  const result = await page.evaluate(() => window.axe.run(document, { resultTypes: ['violations'] }));
  const bad = result.violations.filter((v) => v.impact === 'serious' || v.impact === 'critical');
  assert.deepEqual(bad.map((v) => `${v.id} (${v.impact}): ${v.help} — ${v.nodes.slice(0, 3).map((n) => n.target.join(' ')).join(', ')}`), [],
    `axe-core on ${name}`);
}

async function shot(page, name) {
  const file = path.join(shots, `${name}.png`);
  await page.screenshot({ path: file, fullPage: true });
  return file;
}

/** Every page at both sizes: loads without errors, passes axe, is photographed. */
async function tour(name, url, ready) {
  for (const [size, viewport] of Object.entries(VIEWPORTS)) {
    const page = await open(viewport);
    await page.goto(url);
    await ready(page);
    await axe(page, `${name} at ${size}`);
    await shot(page, `${name}-${size}`);
    const overflow = await page.evaluate(() => document.documentElement.scrollWidth - document.documentElement.clientWidth);
    assert.ok(overflow <= 0, `${name} at ${size} scrolls sideways by ${overflow} px`);
    await page.done();
  }
}

const tests = [];
const test = (name, fn) => tests.push({ name, fn });

// A finished episode to look at, by the API (the journeys below make their own in the UI).
let replay;
test('setup: a finished episode of the built-in u', async () => {
  const e = await api('POST', '/v1/episodes', { scenario_id: 'u', controller_id: 'genetic_fuzzy', seed: 3 });
  replay = await finished('episodes', e.id);
  assert.equal(replay.outcome, 'reached_goal');
});

test('episodes list', () => tour('episodes', '/ui/', async (page) => {
  await page.locator('[data-testid=episodes] tbody tr').first().waitFor();
  await page.locator('#health.ok').waitFor();
}));

test('player of a finished episode', () => tour('player', `/ui/episodes/${replay.id}`, async (page) => {
  await page.locator('[data-testid=outcome]', { hasText: 'reached_goal' }).waitFor();
  await page.waitForFunction(() => Number(document.querySelector('[data-testid=scrubber]').max) > 0);
}));

test('deep link with ?t= opens the player at that time', async () => {
  const page = await open(VIEWPORTS.desktop);
  const t = Math.round(replay.metrics.time_s * 0.5 * 10) / 10;
  await page.goto(`/ui/episodes/${replay.id}?t=${t}`);
  await page.locator('[data-testid=outcome]', { hasText: 'reached_goal' }).waitFor();
  await page.waitForFunction(() => Number(document.querySelector('[data-testid=scrubber]').max) > 0);
  await page.waitForTimeout(300);
  const value = Number(await page.locator('[data-testid=scrubber]').inputValue());
  assert.ok(Math.abs(value - t) < 0.11, `scrubber at ${value}, wanted ${t}`);
  assert.match(await page.locator('#clock').textContent(), new RegExp(`^${t.toFixed(1)} s`));
  // Playing moves it on; pausing writes the time back into the address.
  await page.getByTestId('play').click();
  await page.waitForTimeout(500);
  await page.getByTestId('play').click();
  const after = Number(await page.locator('[data-testid=scrubber]').inputValue());
  assert.ok(after > t, `playing did not advance the scrubber (${after})`);
  assert.equal(new URL(page.url()).searchParams.get('t'), after.toFixed(1));
  await page.done();
});

test('unknown page', () => tour('missing', '/ui/nowhere', async (page) => {
  await page.locator('#page-missing:not([hidden])').waitFor();
}));

let failed = 0;
for (const { name, fn } of tests) {
  const started = Date.now();
  try {
    await fn();
    console.log(`ok   ${name} (${((Date.now() - started) / 1000).toFixed(1)} s)`);
  } catch (error) {
    failed += 1;
    console.log(`FAIL ${name}\n${error.stack || error}`);
    break;
  }
}
await browser.close();
console.log(`screenshots: ${shots}`);
if (failed) process.exit(1);
console.log(`${tests.length} browser checks passed`);
