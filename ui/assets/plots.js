// Time plots in plain canvas: each series is drawn as a min–max envelope per pixel column,
// so a 200,000-sample trajectory costs one pass when the data or the size changes; a frame
// only copies the cached picture and draws the time cursor. Click or drag to seek.

import { PALETTE } from './world.js';

export class TimePlot {
  /** series: [{ name, colour, value(track, i) }]; range: fixed [lo, hi] or null (auto). */
  constructor(canvas, track, series, { range = null, onSeek } = {}) {
    this.canvas = canvas; this.track = track; this.series = series; this.range = range;
    this.layer = document.createElement('canvas');
    this.end = 0;
    const seek = (event) => {
      const box = canvas.getBoundingClientRect();
      const f = Math.min(1, Math.max(0, (event.clientX - box.left - this.left / this.dpr) / ((box.width - this.left / this.dpr) || 1)));
      onSeek?.(f * this.end);
    };
    const down = (event) => { canvas.setPointerCapture(event.pointerId); this.dragging = true; seek(event); };
    const move = (event) => { if (this.dragging) seek(event); };
    const up = () => { this.dragging = false; };
    canvas.addEventListener('pointerdown', down);
    canvas.addEventListener('pointermove', move);
    canvas.addEventListener('pointerup', up);
    this.destroy = () => {
      canvas.removeEventListener('pointerdown', down);
      canvas.removeEventListener('pointermove', move);
      canvas.removeEventListener('pointerup', up);
    };
    this.resize();
  }

  resize() {
    const dpr = window.devicePixelRatio || 1;
    const c = this.canvas;
    c.width = Math.max(100, Math.round((c.clientWidth || 600) * dpr));
    c.height = Math.max(60, Math.round((c.clientHeight || 120) * dpr));
    this.dpr = dpr; this.left = 44 * dpr;
    this.rebuild();
  }

  /** Recomputes the cached picture from the track (call when samples arrive). */
  rebuild(end = this.track.end) {
    const t = this.track; const c = this.canvas; const d = this.dpr;
    this.end = Math.max(end, 1e-9);
    const L = this.layer; L.width = c.width; L.height = c.height;
    const g = L.getContext('2d');
    g.fillStyle = '#fff'; g.fillRect(0, 0, L.width, L.height);
    const W = c.width - this.left; const top = 6 * d; const H = c.height - top - 16 * d;
    const cols = Math.max(1, Math.floor(W));
    const k = this.series.length;
    const mins = new Float32Array(cols * k).fill(Infinity); const maxs = new Float32Array(cols * k).fill(-Infinity);
    let lo = Infinity; let hi = -Infinity;
    for (let i = 0; i < t.n; i += 1) {
      const col = Math.min(cols - 1, Math.floor((t.t[i] / this.end) * cols));
      for (let s = 0; s < k; s += 1) {
        const v = this.series[s].value(t, i);
        if (!Number.isFinite(v)) continue;
        const at = col * k + s;
        if (v < mins[at]) mins[at] = v;
        if (v > maxs[at]) maxs[at] = v;
        if (v < lo) lo = v;
        if (v > hi) hi = v;
      }
    }
    if (this.range) [lo, hi] = this.range;
    if (!(hi > lo)) { lo = Number.isFinite(lo) ? lo - 1 : -1; hi = lo + 2; }
    const pad = this.range ? 0 : (hi - lo) * 0.05; lo -= pad; hi += pad;
    const Y = (v) => top + H - ((v - lo) / (hi - lo)) * H;
    // Axes: zero line, y extremes, time ticks.
    g.font = `${10 * d}px system-ui, sans-serif`; g.fillStyle = '#555'; g.strokeStyle = '#ddd'; g.lineWidth = d;
    g.textAlign = 'right'; g.textBaseline = 'middle';
    for (const v of [lo + pad, hi - pad, ...(lo < 0 && hi > 0 ? [0] : [])]) {
      g.beginPath(); g.moveTo(this.left, Y(v)); g.lineTo(c.width, Y(v)); g.stroke();
      g.fillText(Math.abs(v) >= 100 ? v.toFixed(0) : v.toFixed(2), this.left - 4 * d, Y(v));
    }
    g.textAlign = 'center'; g.textBaseline = 'top';
    const step = niceStep(this.end / 6);
    for (let s = 0; s <= this.end + 1e-9; s += step) {
      const x = this.left + (s / this.end) * W;
      g.beginPath(); g.moveTo(x, top); g.lineTo(x, top + H); g.stroke();
      g.fillText(`${s.toFixed(stepDecimals(step))} s`, Math.min(x, c.width - 14 * d), top + H + 2 * d);
    }
    this.series.forEach((s, j) => {
      g.strokeStyle = s.colour; g.lineWidth = 1.5 * d; g.beginPath();
      let started = false;
      for (let col = 0; col < cols; col += 1) {
        const a = mins[col * k + j]; const b = maxs[col * k + j];
        if (a === Infinity) continue;
        const x = this.left + col + 0.5;
        if (!started) { g.moveTo(x, Y(a)); started = true; } else g.lineTo(x, Y(a));
        if (b !== a) g.lineTo(x, Y(b));
      }
      g.stroke();
    });
    // Legend.
    g.textAlign = 'left'; g.textBaseline = 'top'; g.font = `${11 * d}px system-ui, sans-serif`;
    let lx = this.left + 6 * d;
    for (const s of this.series) {
      g.fillStyle = s.colour; g.fillRect(lx, top + 4 * d, 10 * d, 3 * d);
      g.fillStyle = '#222'; g.fillText(s.name, lx + 13 * d, top);
      lx += g.measureText(s.name).width + 26 * d;
    }
  }

  draw(time) {
    const g = this.canvas.getContext('2d'); const d = this.dpr;
    g.drawImage(this.layer, 0, 0);
    const x = this.left + (time / this.end) * (this.canvas.width - this.left);
    g.strokeStyle = PALETTE.black; g.lineWidth = 1.5 * d;
    g.beginPath(); g.moveTo(x, 0); g.lineTo(x, this.canvas.height); g.stroke();
  }
}

/** The smallest of 1, 2, 5 × 10^k at least `raw`: the step between an axis's ticks. */
export function niceStep(raw) {
  const k = 10 ** Math.floor(Math.log10(Math.max(raw, 1e-6)));
  return [1, 2, 5, 10].map((m) => m * k).find((s) => s >= raw) || k;
}

/** The decimals that tell ticks `step` apart (0.02 → 2, 5 → 0). */
export function stepDecimals(step) {
  return Math.max(0, -Math.floor(Math.log10(step) + 1e-9));
}
