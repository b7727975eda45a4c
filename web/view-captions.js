// The review queue (captions by status and source) and JSONL import and export.
import { getJson, request } from './api.js';
import { thumbImg } from './view-buffer.js';
import { badge, clear, fmtTime, gate, h, notify, routeNotice, showError } from './ui.js';

const STATUSES = ['pending', 'accepted', 'rejected', 'all'];

export async function render(main) {
  let status = 'pending';
  let source = '';
  let cursor = null;
  const rows = h('tbody');
  const listError = h('div');
  const more = h('button', { class: 'more', hidden: true, onclick: () => load(false) }, 'Load more');

  const filters = h('div', { class: 'filters', role: 'radiogroup', 'aria-label': 'Caption status' },
    STATUSES.map((st) => h('button', {
      role: 'radio', class: 'chip', 'aria-checked': String(st === status), dataset: { status: st },
      onclick: () => { status = st; for (const b of filters.children) b.setAttribute('aria-checked', String(b.dataset.status === st)); load(true); },
    }, st)));
  const sourceInput = h('input', { type: 'search', id: 'source-filter', placeholder: 'teacher:gpt-4o', onchange: () => { source = sourceInput.value.trim(); load(true); } });

  const queue = h('section', { class: 'panel', 'aria-labelledby': 'queue-title' },
    h('div', { class: 'toolbar' }, h('h2', { id: 'queue-title' }, 'Review queue'), filters,
      h('label', { for: 'source-filter' }, 'Source'), sourceInput),
    listError,
    h('table', { class: 'table captions-table' },
      h('thead', {}, h('tr', {}, h('th', {}, 'Image'), h('th', {}, 'Long caption'), h('th', {}, 'Short'), h('th', {}, 'Source'), h('th', {}, 'Status'), h('th', {}, 'Updated'))),
      rows),
    more);

  main.append(h('section', { class: 'view view-captions' }, h('h1', {}, 'Captions'), queue, importExportPanel()));

  const notice = routeNotice('GET', '/v1/captions');
  if (notice) { listError.append(notice); return null; }

  async function load(reset) {
    if (reset) { cursor = null; clear(rows); }
    clear(listError);
    try {
      const j = await getJson('/v1/captions', { status: status === 'all' ? '' : status, source, limit: 50, cursor });
      for (const c of j.captions || []) {
        rows.append(h('tr', {},
          h('td', {}, h('a', { href: `#/buffer/${c.image_id}`, 'aria-label': `Review image ${c.image_id}` }, thumbImg(c.image_id, `Image ${c.image_id}`, 'row-thumb'))),
          h('td', { class: 'wrap' }, c.long), h('td', {}, c.short), h('td', {}, c.source), h('td', {}, badge(c.status)),
          h('td', { class: 'nowrap' }, fmtTime(c.updated_at || c.created_at))));
      }
      cursor = j.next_cursor ?? null;
      more.hidden = !cursor;
      if (!rows.children.length) rows.append(h('tr', {}, h('td', { colspan: '6', class: 'empty' }, `No ${status === 'all' ? '' : status + ' '}captions.`)));
    } catch (e) {
      showError(e, listError);
    }
  }
  await load(true);
  return null;
}

function importExportPanel() {
  const file = h('input', { type: 'file', id: 'import-file', accept: '.jsonl,.ndjson,.json,application/x-ndjson,text/plain' });
  const text = h('textarea', { id: 'import-text', rows: '5', spellcheck: 'false', class: 'mono',
    placeholder: '{"image_sha256": "…", "long": "…", "short": "…", "source": "teacher:gpt-4o"}' });
  const results = h('div', { class: 'import-results', 'aria-live': 'polite' });
  const importButton = gate(h('button', { class: 'primary', id: 'import-button', onclick: doImport }, 'Import'), 'POST', '/v1/captions:import');
  const exportStatus = h('select', { id: 'export-status' }, ['all', 'accepted', 'pending', 'rejected'].map((s) => h('option', { value: s }, s)));
  const exportButton = gate(h('button', { id: 'export-button', onclick: doExport }, 'Export JSONL'), 'GET', '/v1/captions:export');
  const exportResult = h('div', { 'aria-live': 'polite' });

  file.addEventListener('change', async () => {
    if (file.files[0]) text.value = await file.files[0].text();
  });

  async function doImport() {
    const body = text.value.trim();
    clear(results);
    if (!body) { results.append(h('p', { class: 'inline-error', role: 'alert' }, 'Choose a JSONL file or paste lines first.')); return; }
    try {
      const res = await request('POST', '/v1/captions:import', { body: body + '\n', contentType: 'application/x-ndjson' });
      const j = await res.json();
      const lines = j.results || j.lines || [];
      const ok = lines.filter((l) => !l.error).length;
      results.append(h('p', {}, `${lines.length} line${lines.length === 1 ? '' : 's'}: ${ok} imported or already present, ${lines.length - ok} refused.`));
      results.append(h('table', { class: 'table' },
        h('thead', {}, h('tr', {}, h('th', {}, 'Line'), h('th', {}, 'Result'), h('th', {}, 'Caption'), h('th', {}, 'Detail'))),
        h('tbody', {}, lines.map((l, i) => h('tr', { class: l.error ? 'row-error' : '' },
          h('td', {}, l.line ?? i + 1),
          h('td', {}, l.error ? badge('error', 'rejected') : badge(l.status || 'ok', l.status || 'accepted')),
          h('td', {}, l.caption_id ?? (l.caption && l.caption.id) ?? '—'),
          h('td', { class: 'wrap' }, l.error ? (l.error.message || String(l.error)) : (l.created === false ? 'already imported' : '')))))));
      notify('ok', `Import finished: ${ok} of ${lines.length} lines.`);
    } catch (e) {
      showError(e, results);
    }
  }

  async function doExport() {
    clear(exportResult);
    try {
      const st = exportStatus.value;
      const res = await request('GET', '/v1/captions:export', { query: { status: st === 'all' ? '' : st } });
      const blob = await res.blob();
      const n = (await blob.text()).split('\n').filter((l) => l.trim()).length;
      const url = URL.createObjectURL(blob);
      const name = `captions-${new Date().toISOString().slice(0, 19).replace(/[:T]/g, '-')}.jsonl`;
      const link = h('a', { href: url, download: name, id: 'export-link' }, `Download ${name}`);
      exportResult.append(h('p', {}, `${n} caption${n === 1 ? '' : 's'} exported with provenance. `, link));
      link.focus();
    } catch (e) {
      showError(e, exportResult);
    }
  }

  return h('section', { class: 'panel', 'aria-labelledby': 'io-title' },
    h('h2', { id: 'io-title' }, 'Import and export (JSONL)'),
    h('div', { class: 'io-grid' },
      h('div', {},
        h('p', { class: 'muted' }, 'One JSON object a line: ', h('code', {}, 'image_sha256'), ' or ', h('code', {}, 'image_id'),
          ', ', h('code', {}, 'long'), ', ', h('code', {}, 'short'), ', ', h('code', {}, 'source'), '. Importing twice changes nothing.'),
        h('label', { for: 'import-file' }, 'JSONL file'), file,
        h('label', { for: 'import-text' }, 'or lines'), text,
        h('div', { class: 'actions' }, importButton), results),
      h('div', {},
        h('p', { class: 'muted' }, 'Every caption with its image sha256, source, status and revision.'),
        h('label', { for: 'export-status' }, 'Status'), exportStatus,
        h('div', { class: 'actions' }, exportButton), exportResult)));
}
