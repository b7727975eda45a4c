// Model versions with their metrics and cards; activate (hot swap) and roll back.
import { getJson, sendJson } from './api.js';
import { badge, clear, fill, fmtNum, fmtTime, gate, h, notify, routeNotice, showError } from './ui.js';

function metricCells(metrics) {
  const flat = Object.entries(metrics || {}).filter(([, v]) => typeof v !== 'object' || v === null);
  if (!flat.length) return h('span', { class: 'muted' }, '—');
  return h('dl', { class: 'metrics-inline' }, flat.slice(0, 8).map(([k, v]) => [h('dt', {}, k), h('dd', {}, fmtNum(v, 3))]));
}

export async function render(main) {
  const area = h('div');
  main.append(h('section', { class: 'view view-models' },
    h('div', { class: 'toolbar' }, h('h1', {}, 'Models')),
    h('p', { class: 'muted' }, 'Activating swaps the serving model at once; plans already running finish on the old one. ',
      'Rolling back is activating an older version.'),
    area));

  const notice = routeNotice('GET', '/v1/models');
  if (notice) { area.append(notice); return null; }

  async function load() {
    try {
      const j = await getJson('/v1/models');
      const models = j.models || [];
      const active = models.find((m) => m.active);
      const activeIndex = models.indexOf(active);
      if (!models.length) { fill(area, h('p', { class: 'empty' }, 'No model versions in the store yet.')); return; }
      fill(area, h('table', { class: 'table models-table' },
        h('thead', {}, h('tr', {}, h('th', {}, 'Version'), h('th', {}, 'Parent'), h('th', {}, 'Created'), h('th', {}, 'Metrics'), h('th', {}, 'Card'), h('th', {}, ''))),
        h('tbody', {}, models.map((m, i) => {
          const older = active && activeIndex >= 0 && m.created_at && active.created_at ? m.created_at < active.created_at : i > activeIndex;
          const action = m.active ? badge('active')
            : gate(h('button', { class: older ? '' : 'primary', dataset: { version: m.version }, onclick: () => activate(m.version, older) },
              older ? `Roll back to ${m.version}` : `Activate ${m.version}`), 'POST', '/v1/models/{version}/activate');
          const card = m.card || {};
          const cardText = [card.description, card.trained_on, card.notes].filter(Boolean).join(' · ');
          return h('tr', { class: m.active ? 'selected' : '', dataset: { version: m.version } },
            h('td', { class: 'mono' }, m.version), h('td', { class: 'mono' }, m.parent || '—'), h('td', { class: 'nowrap' }, fmtTime(m.created_at)),
            h('td', {}, metricCells(m.metrics || card.metrics)),
            h('td', { class: 'wrap' }, cardText || h('span', { class: 'muted' }, '—')),
            h('td', {}, action));
        }))));
    } catch (e) {
      showError(e, area);
    }
  }

  async function activate(version, rollback) {
    const what = rollback ? `Roll back the serving model to ${version}?` : `Activate ${version} for every robot now?`;
    if (!window.confirm(what)) return;
    try {
      await sendJson('POST', `/v1/models/${encodeURIComponent(version)}/activate`, {});
      notify('ok', `${version} is now active.`);
      await load();
    } catch (e) {
      showError(e);
    }
  }

  await load();
  return null;
}
