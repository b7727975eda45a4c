// Inline-SVG line chart for loss curves: one or more series of [x, y] points, axes
// with a few round ticks, no dependencies.
import { s } from './ui.js';

function niceTicks(lo, hi, n = 4) {
  if (!(hi > lo)) { hi = lo + 1; }
  const raw = (hi - lo) / n;
  const mag = 10 ** Math.floor(Math.log10(raw));
  const step = [1, 2, 5, 10].map((m) => m * mag).find((st) => st >= raw) || raw;
  const ticks = [];
  for (let t = Math.ceil(lo / step) * step; t <= hi + step * 1e-9; t += step) ticks.push(Number(t.toPrecision(12)));
  return ticks;
}

// series: [{name, points: [[x, y], ...], cls}]
export function lineChart(series, { width = 560, height = 220, xLabel = 'step', yLabel = 'loss', title = 'Loss curve' } = {}) {
  const pad = { l: 52, r: 12, t: 14, b: 34 };
  const all = series.flatMap((se) => se.points).filter((p) => Number.isFinite(p[0]) && Number.isFinite(p[1]));
  const svg = s('svg', { viewBox: `0 0 ${width} ${height}`, class: 'chart', role: 'img', 'aria-label': `${title}: ${all.length} points` });
  svg.append(s('title', {}, title));
  if (!all.length) {
    svg.append(s('text', { x: width / 2, y: height / 2, 'text-anchor': 'middle', class: 'chart-empty' }, 'no loss values yet'));
    return svg;
  }
  let [x0, x1] = [Math.min(...all.map((p) => p[0])), Math.max(...all.map((p) => p[0]))];
  let [y0, y1] = [Math.min(...all.map((p) => p[1])), Math.max(...all.map((p) => p[1]))];
  if (x1 === x0) x1 = x0 + 1;
  if (y1 === y0) { y0 -= 0.5; y1 += 0.5; }
  const yt = niceTicks(y0, y1);
  y0 = Math.min(y0, yt[0]);
  y1 = Math.max(y1, yt[yt.length - 1]);
  const X = (x) => pad.l + ((x - x0) / (x1 - x0)) * (width - pad.l - pad.r);
  const Y = (y) => height - pad.b - ((y - y0) / (y1 - y0)) * (height - pad.t - pad.b);
  const g = s('g', { class: 'axes' });
  for (const t of yt) {
    g.append(s('line', { x1: pad.l, x2: width - pad.r, y1: Y(t), y2: Y(t), class: 'grid-line' }));
    g.append(s('text', { x: pad.l - 6, y: Y(t) + 4, 'text-anchor': 'end' }, String(t)));
  }
  for (const t of niceTicks(x0, x1, 5)) {
    g.append(s('text', { x: X(t), y: height - pad.b + 16, 'text-anchor': 'middle' }, String(t)));
  }
  g.append(s('line', { x1: pad.l, x2: pad.l, y1: pad.t, y2: height - pad.b, class: 'axis' }));
  g.append(s('line', { x1: pad.l, x2: width - pad.r, y1: height - pad.b, y2: height - pad.b, class: 'axis' }));
  g.append(s('text', { x: (pad.l + width - pad.r) / 2, y: height - 4, 'text-anchor': 'middle', class: 'axis-label' }, xLabel));
  g.append(s('text', { x: 12, y: (pad.t + height - pad.b) / 2, 'text-anchor': 'middle', class: 'axis-label', transform: `rotate(-90 12 ${(pad.t + height - pad.b) / 2})` }, yLabel));
  svg.append(g);
  series.forEach((se, i) => {
    const pts = se.points.filter((p) => Number.isFinite(p[0]) && Number.isFinite(p[1]));
    if (!pts.length) return;
    const d = pts.map((p, j) => `${j ? 'L' : 'M'}${X(p[0]).toFixed(1)},${Y(p[1]).toFixed(1)}`).join(' ');
    svg.append(s('path', { d, class: `series series-${i} ${se.cls || ''}` }, s('title', {}, se.name)));
    if (pts.length === 1) svg.append(s('circle', { cx: X(pts[0][0]), cy: Y(pts[0][1]), r: 3, class: `series-dot series-${i}` }));
  });
  if (series.length > 1) {
    const legend = s('g', { class: 'legend' });
    series.forEach((se, i) => {
      legend.append(s('rect', { x: width - pad.r - 130, y: pad.t + i * 16, width: 10, height: 10, class: `legend-swatch series-${i}` }));
      legend.append(s('text', { x: width - pad.r - 115, y: pad.t + 9 + i * 16 }, se.name));
    });
    svg.append(legend);
  }
  return svg;
}

// Pulls loss series out of a job's metrics in the shapes a trainer may report:
// {loss_curve: [[step, loss], ...]} · {losses: [l0, l1, ...]} · {history: [{step, loss}, ...]}.
export function lossSeriesFromMetrics(metrics) {
  const out = [];
  if (!metrics || typeof metrics !== 'object') return out;
  for (const [key, val] of Object.entries(metrics)) {
    if (!Array.isArray(val) || val.length < 2 || !/loss|history|curve/i.test(key)) continue;
    const pts = val.map((v, i) => {
      if (typeof v === 'number') return [i, v];
      if (Array.isArray(v)) return [Number(v[0]), Number(v[1])];
      if (v && typeof v === 'object') return [Number(v.step ?? i), Number(v.loss ?? v.value)];
      return [NaN, NaN];
    }).filter((p) => Number.isFinite(p[0]) && Number.isFinite(p[1]));
    if (pts.length) out.push({ name: key, points: pts });
  }
  return out;
}
