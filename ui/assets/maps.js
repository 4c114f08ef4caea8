// Free places on a map file the page can read itself (the text form and Moving AI .map): a map
// without problems gets the page's start and goal, and a start in a wall is refused, so the page
// moves each to the nearest cell centre where the robot's body fits, and says so. The frames are
// the importer's (src/import/mod.rs): the lower-left corner at (0, 0), the top row first.

const MOVINGAI_PASSABLE = new Set(['.', 'G', 'S']);

/** The grid of a text-form or Moving AI map ({ rows: [[free…]…], cell }), or null for another. */
export function readGrid(text, cell = 1) {
  const lines = text.replace(/\r/g, '').split('\n');
  const head = lines[0].trim().split(/\s+/);
  if (head.length === 3 && head.every((t) => Number.isFinite(Number(t)))) { // text: `W H cell_m`
    const [w, h, c] = head.map(Number);
    const rows = lines.slice(1, 1 + h).map((r) => [...r.slice(0, w)].map((ch) => ch === '.'));
    return rows.length === h && rows.every((r) => r.length === w) ? { rows, cell: c } : null;
  }
  if (head[0] === 'type') { // Moving AI: `type`, `height`, `width`, `map`, then the rows
    const at = lines.findIndex((l) => l.trim() === 'map');
    const h = Number(lines.find((l) => l.startsWith('height'))?.split(/\s+/)[1]);
    if (at < 0 || !(h > 0)) return null;
    const rows = lines.slice(at + 1, at + 1 + h).map((r) => [...r.trimEnd()].map((ch) => MOVINGAI_PASSABLE.has(ch)));
    return rows.length === h ? { rows, cell } : null;
  }
  return null;
}

/** Cell centres looked at before giving up (the service then says what is wrong). */
const MAX_TRIED = 200_000;

/**
 * (x, y) itself if a disc of radius `r` there lies on free cells inside the map; else the nearest
 * cell centre where one does (searched ring by ring around (x, y)); null if none is found.
 */
export function nearestFree(grid, x, y, r) {
  const { rows, cell } = grid;
  const H = rows.length; const W = Math.max(...rows.map((row) => row.length));
  const free = (c, row) => row >= 0 && row < H && c >= 0 && c < rows[row].length && rows[row][c];
  const reach = Math.ceil(r / cell);
  const fits = (px, py) => {
    if (px - r < 0 || py - r < 0 || px + r > W * cell || py + r > H * cell) return false;
    const c0 = Math.floor(px / cell); const r0 = H - 1 - Math.floor(py / cell);
    for (let row = r0 - reach; row <= r0 + reach; row += 1) {
      for (let c = c0 - reach; c <= c0 + reach; c += 1) {
        if (free(c, row)) continue;
        const x0 = c * cell; const y0 = (H - row - 1) * cell;
        const dx = Math.max(x0 - px, 0, px - x0 - cell); const dy = Math.max(y0 - py, 0, py - y0 - cell);
        if (dx * dx + dy * dy < r * r) return false;
      }
    }
    return true;
  };
  if (fits(x, y)) return [x, y];
  const c0 = Math.min(W - 1, Math.max(0, Math.floor(x / cell)));
  const r0 = Math.min(H - 1, Math.max(0, H - 1 - Math.floor(y / cell)));
  let best = null; let bestD = Infinity; let tried = 0;
  for (let k = 0; k < Math.max(W, H) && tried < MAX_TRIED; k += 1) {
    if ((k - 1) * cell > bestD) break; // every cell of this ring is farther than the best
    for (let row = r0 - k; row <= r0 + k; row += 1) {
      for (let c = c0 - k; c <= c0 + k; c += 1) {
        if (Math.max(Math.abs(row - r0), Math.abs(c - c0)) !== k || !free(c, row)) continue;
        tried += 1;
        const cx = (c + 0.5) * cell; const cy = (H - row - 0.5) * cell;
        const d = Math.hypot(cx - x, cy - y);
        if (d < bestD && fits(cx, cy)) { bestD = d; best = [cx, cy]; }
      }
    }
  }
  return best;
}
