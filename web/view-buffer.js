// The LLU buffer as a grid of thumbnails with status filters, and the caption editor
// beside it: long and short captions, the teacher's suggestion prefilled with its
// source, accept / edit / reject, and keyboard shortcuts (j/k, a, e, r, Esc).
import { getBlob, getJson, getOperatorName, hasRoute, request, sendJson } from './api.js';
import { badge, clear, fill, fmtTime, gate, h, notify, routeNotice, showError } from './ui.js';

const STATUSES = ['all', 'buffered', 'captioned', 'trained', 'rejected'];
const PAGE = 48;

// Object URLs of thumbnails, by image id, shared with the captions view.
const thumbs = new Map();
export function imageUrl(id) {
  if (!thumbs.has(id)) {
    thumbs.set(id, getBlob(`/v1/images/${id}/content`).then((b) => URL.createObjectURL(b)));
    thumbs.get(id).catch(() => thumbs.delete(id));
  }
  return thumbs.get(id);
}
export function thumbImg(id, alt, cls = 'thumb-img') {
  const img = h('img', { class: cls, alt, loading: 'lazy' });
  imageUrl(id).then((u) => { img.src = u; }, () => { img.alt = `${alt} (image unavailable)`; img.classList.add('broken'); });
  return img;
}

// The caption to show for an image: a pending suggestion first, else the accepted one.
function pickCaption(list) {
  return list.find((c) => c.status === 'pending') || list.find((c) => c.status === 'accepted') || list[0] || null;
}

export async function render(main, param) {
  let status = sessionStorage.getItem('olivia.buffer.status') || 'buffered';
  let images = [];
  let cursor = null;
  let selected = param ? Number(param) : null;
  let current = null;  // {image, caption, captions}
  const abort = new AbortController();

  const grid = h('ul', { class: 'grid', 'aria-label': 'Buffered images' });
  const more = h('button', { class: 'more', onclick: () => load(false) }, 'Load more');
  const count = h('span', { class: 'muted', 'aria-live': 'polite' });
  const editor = h('aside', { class: 'editor', 'aria-label': 'Caption editor' });
  const listError = h('div');

  const filters = h('div', { class: 'filters', role: 'radiogroup', 'aria-label': 'Image status' },
    STATUSES.map((st) => h('button', {
      role: 'radio', 'aria-checked': String(st === status), class: 'chip', dataset: { status: st },
      onclick: () => { status = st; sessionStorage.setItem('olivia.buffer.status', st); syncFilters(); load(true); },
    }, st)));
  function syncFilters() {
    for (const b of filters.children) b.setAttribute('aria-checked', String(b.dataset.status === status));
  }

  const upload = h('input', { type: 'file', id: 'upload-input', multiple: true, accept: 'image/png,image/jpeg', class: 'visually-hidden', onchange: () => uploadFiles(upload.files) });
  const uploadLabel = h('label', { for: 'upload-input', class: 'button' }, 'Upload images…');
  gate(upload, 'POST', '/v1/images');
  if (upload.disabled) uploadLabel.classList.add('gated');

  main.append(h('section', { class: 'view view-buffer' },
    h('div', { class: 'toolbar' }, h('h1', {}, 'Buffer'), filters, count, h('span', { class: 'spacer' }), uploadLabel, upload),
    h('p', { class: 'hint' }, 'Keys: ', h('kbd', {}, 'j'), '/', h('kbd', {}, 'k'), ' next/previous image · ',
      h('kbd', {}, 'a'), ' accept · ', h('kbd', {}, 'e'), ' edit · ', h('kbd', {}, 'r'), ' reject · ',
      h('kbd', {}, 'Ctrl'), '+', h('kbd', {}, 'Enter'), ' accept while typing · ', h('kbd', {}, 'Esc'), ' stop typing'),
    listError,
    h('div', { class: 'buffer-layout' }, h('div', { class: 'grid-wrap' }, grid, more), editor)));

  const notice = routeNotice('GET', '/v1/images');
  if (notice) {
    listError.append(notice);
    more.hidden = true;
    editor.hidden = true;
    return () => abort.abort();
  }

  async function load(reset) {
    if (reset) { images = []; cursor = null; clear(grid); }
    clear(listError);
    try {
      const j = await getJson('/v1/images', { status: status === 'all' ? '' : status, limit: PAGE, cursor });
      const page = j.images || [];
      images.push(...page);
      cursor = j.next_cursor ?? null;
      for (const img of page) grid.append(card(img));
      more.hidden = !cursor;
      count.textContent = `${images.length}${cursor ? '+' : ''} image${images.length === 1 ? '' : 's'}`;
      if (!images.length) grid.append(h('li', { class: 'empty' }, status === 'all' ? 'The buffer is empty. Plans with store: true and uploads land here.' : `No ${status} images.`));
      if (selected && reset) select(selected, false);
    } catch (e) {
      showError(e, listError);
    }
  }

  function card(img) {
    const li = h('li', { class: 'card', dataset: { id: img.id } },
      h('button', { class: 'card-button', 'aria-label': `Image ${img.id}, ${img.status}`, onclick: () => select(img.id, true) },
        thumbImg(img.id, `Image ${img.id}`),
        h('span', { class: 'card-meta' }, `#${img.id}`, badge(img.status), img.robot_id ? h('span', { class: 'muted' }, img.robot_id) : null)));
    return li;
  }

  function markSelected() {
    for (const li of grid.querySelectorAll('.card')) {
      const on = Number(li.dataset.id) === selected;
      li.classList.toggle('selected', on);
      li.querySelector('button').setAttribute('aria-pressed', String(on));
    }
  }

  async function select(id, pushHash) {
    selected = id;
    markSelected();
    if (pushHash && location.hash !== `#/buffer/${id}`) history.replaceState(null, '', `#/buffer/${id}`);
    const li = grid.querySelector(`.card[data-id="${id}"]`);
    if (li) li.scrollIntoView({ block: 'nearest' });
    fill(editor, h('p', { class: 'muted' }, `Loading image ${id}…`));
    try {
      const image = await getJson(`/v1/images/${id}`);
      let captions = Array.isArray(image.captions) ? image.captions : [];
      if (!Array.isArray(image.captions) && hasRoute('GET', '/v1/captions')) {
        const j = await getJson('/v1/captions', { image_id: id, limit: 50 });
        captions = (j.captions || []).filter((c) => Number(c.image_id) === Number(id));
      }
      current = { image, captions, caption: pickCaption(captions) };
      if (selected === id) drawEditor();
    } catch (e) {
      showError(e, editor);
    }
  }

  // After an accept or a reject: on to the next image, unless the operator has moved
  // elsewhere while the answer was on its way (their j/k or click wins over a late step).
  function advanceFrom(id) {
    if (selected === id) step(1);
  }

  function step(delta) {
    if (!images.length) return;
    let i = images.findIndex((im) => im.id === selected);
    i = i < 0 ? 0 : Math.max(0, Math.min(images.length - 1, i + delta));
    select(images[i].id, true);
  }

  function drawEditor() {
    const { image, caption, captions } = current;
    const longBox = h('textarea', { id: 'caption-long', rows: '5', value: caption ? caption.long : '', 'aria-describedby': 'caption-source' });
    const shortBox = h('input', { id: 'caption-short', type: 'text', value: caption ? caption.short : '', 'aria-describedby': 'caption-source' });
    const source = caption
      ? h('p', { id: 'caption-source', class: 'source' },
        caption.status === 'pending' ? 'Suggested by ' : caption.status === 'accepted' ? 'Accepted caption from ' : 'Rejected caption from ',
        h('strong', {}, caption.source), ' ', badge(caption.status), caption.revision > 1 ? ` · revision ${caption.revision}` : '',
        caption.reviewer ? ` · reviewed by ${caption.reviewer}` : '')
      : h('p', { id: 'caption-source', class: 'source muted' }, 'No caption yet: write one; it is stored as accepted, from ', h('strong', {}, `operator:${getOperatorName()}`), '.');
    const result = h('div', { 'aria-live': 'polite' });
    const patchRoute = ['PATCH', '/v1/captions/{id}'];
    const accept = h('button', { class: 'primary', id: 'accept', onclick: () => doAccept() }, 'Accept ', h('kbd', {}, 'a'));
    const edit = h('button', { id: 'edit', onclick: () => longBox.focus() }, 'Edit ', h('kbd', {}, 'e'));
    const reject = h('button', { class: 'danger', id: 'reject', onclick: () => doReject() }, 'Reject ', h('kbd', {}, 'r'));
    if (caption) gate(accept, ...patchRoute); else gate(accept, 'POST', '/v1/images/{id}/captions');
    gate(edit, ...(caption ? patchRoute : ['POST', '/v1/images/{id}/captions']));
    gate(reject, ...patchRoute);
    if (!caption || caption.status === 'rejected') reject.disabled = true;
    for (const box of [longBox, shortBox]) {
      box.addEventListener('keydown', (e) => {
        if (e.key === 'Enter' && (e.ctrlKey || e.metaKey)) { e.preventDefault(); doAccept(); }
        if (e.key === 'Escape') { e.preventDefault(); box.blur(); }
      });
    }

    const others = captions.filter((c) => c !== caption);
    fill(editor, 
      h('h2', {}, `Image #${image.id} `, badge(image.status)),
      h('div', { class: 'editor-image' }, thumbImg(image.id, `Image ${image.id}`, 'editor-img')),
      h('dl', { class: 'meta' },
        h('dt', {}, 'size'), h('dd', {}, `${image.width}×${image.height} · ${Math.round((image.bytes || 0) / 1024)} KiB · ${image.mime || ''}`),
        h('dt', {}, 'from'), h('dd', {}, `${image.origin || '—'}${image.robot_id ? ` · ${image.robot_id}` : ''} · ${fmtTime(image.created_at)}`),
        h('dt', {}, 'sha256'), h('dd', { class: 'mono' }, (image.sha256 || '').slice(0, 16) + '…')),
      source,
      h('label', { for: 'caption-long' }, 'Long caption (T', h('sub', {}, 'l'), ')'), longBox,
      h('label', { for: 'caption-short' }, 'Short caption (T', h('sub', {}, 's'), ')'), shortBox,
      h('div', { class: 'actions' }, accept, edit, reject),
      result,
      others.length ? h('details', {}, h('summary', {}, `${others.length} other caption${others.length > 1 ? 's' : ''}`),
        h('ul', { class: 'other-captions' }, others.map((c) => h('li', {}, badge(c.status), ` ${c.source}: `, c.long)))) : null);
    editor.dataset.imageId = image.id;

    async function doAccept() {
      const long = longBox.value.trim();
      const short = shortBox.value.trim();
      if (!long || !short) {
        fill(result, h('p', { class: 'inline-error', role: 'alert' }, 'Both the long and the short caption are needed.'));
        return;
      }
      try {
        if (!caption) {
          await sendJson('POST', `/v1/images/${image.id}/captions`, { long, short, source: `operator:${getOperatorName()}` });
        } else if (long !== caption.long || short !== caption.short) {
          await sendJson('PATCH', `/v1/captions/${caption.id}`, { long, short, status: 'accepted' });
        } else if (caption.status !== 'accepted') {
          await sendJson('PATCH', `/v1/captions/${caption.id}`, { status: 'accepted' });
        }
        notify('ok', `Image #${image.id}: caption accepted.`);
        await refreshCard(image.id);
        advanceFrom(image.id);
      } catch (e) {
        showError(e, result);
      }
    }
    async function doReject() {
      if (!caption) return;
      try {
        await sendJson('PATCH', `/v1/captions/${caption.id}`, { status: 'rejected' });
        notify('ok', `Image #${image.id}: caption rejected.`);
        await refreshCard(image.id);
        advanceFrom(image.id);
      } catch (e) {
        showError(e, result);
      }
    }
  }

  async function refreshCard(id) {
    try {
      const img = await getJson(`/v1/images/${id}`);
      const i = images.findIndex((im) => im.id === id);
      if (i >= 0) images[i] = img;
      const old = grid.querySelector(`.card[data-id="${id}"]`);
      if (old) old.replaceWith(card(img));
      markSelected();
    } catch {
      // the grid keeps the old badge; the next load corrects it
    }
  }

  async function uploadFiles(files) {
    if (!files || !files.length) return;
    const form = new FormData();
    for (const f of files) form.append('image', f, f.name);
    try {
      const res = await request('POST', '/v1/images', { body: form });
      const j = await res.json().catch(() => ({}));
      const n = (j.images || []).length || files.length;
      notify('ok', `Uploaded ${n} image${n === 1 ? '' : 's'}.`);
      upload.value = '';
      await load(true);
    } catch (e) {
      showError(e);
    }
  }

  function onKey(e) {
    if (e.target.closest && e.target.closest('input, textarea, select, [contenteditable]')) return;
    if (e.ctrlKey || e.metaKey || e.altKey) return;
    const click = (id) => { const b = editor.querySelector(`#${id}`); if (b && !b.disabled) { e.preventDefault(); b.click(); } };
    switch (e.key) {
      case 'j': e.preventDefault(); step(1); break;
      case 'k': e.preventDefault(); step(-1); break;
      case 'a': click('accept'); break;
      case 'r': click('reject'); break;
      case 'e': click('edit'); break;
      default: break;
    }
  }
  document.addEventListener('keydown', onKey);

  if (!selected) editor.append(h('p', { class: 'muted' }, 'Select an image (click, or press j) to review its caption.'));
  await load(true);
  return () => {
    abort.abort();
    document.removeEventListener('keydown', onKey);
  };
}
