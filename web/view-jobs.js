// Jobs: the list with progress, "trigger update" (an llu_update job), and one job's
// live progress over server-sent events with its loss curve.
import { getJson, hasRoute, sendJson, streamEvents } from './api.js';
import { lineChart, lossSeriesFromMetrics } from './chart.js';
import { badge, clear, fill, fmtNum, fmtTime, gate, h, notify, progressBar, routeNotice, showError } from './ui.js';

const FINISHED = new Set(['succeeded', 'failed', 'cancelled']);
const progressOf = (job) => (job && typeof job.progress === 'object' && job.progress) || { fraction: Number(job && job.progress) || 0 };

export async function render(main, param) {
  const abort = new AbortController();
  const timers = [];
  const section = h('section', { class: 'view view-jobs' });
  main.append(section);

  const trigger = gate(h('button', { class: 'primary', id: 'trigger-update', onclick: () => create('llu_update') }, 'Trigger update (llu_update)'), 'POST', '/v1/jobs');
  const rebuild = gate(h('button', { id: 'trigger-rebuild', onclick: () => create('rebuild_bank') }, 'Rebuild text bank'), 'POST', '/v1/jobs');
  const listArea = h('div');
  const detail = h('div', { class: 'job-detail' });
  section.append(
    h('div', { class: 'toolbar' }, h('h1', {}, 'Jobs'), h('span', { class: 'spacer' }), rebuild, trigger),
    h('p', { class: 'muted' }, 'An llu_update fine-tunes the encoders on the captioned buffer, gates the result on the batch and a probe set, ',
      'writes a new model version, rebuilds D', h('sub', {}, 'T'), ' and activates it. The daemon also queues one by itself when the buffer holds enough accepted captions.'),
    h('div', { class: 'jobs-layout' }, listArea, detail));

  async function create(kind) {
    try {
      const job = await sendJson('POST', '/v1/jobs', { kind, params: {} });
      const id = job.id ?? (job.job && job.job.id);
      notify('ok', `Job ${id} (${kind}) queued.`);
      location.hash = `#/jobs/${id}`;
    } catch (e) {
      showError(e);
    }
  }

  const notice = routeNotice('GET', '/v1/jobs');
  if (notice) {
    listArea.append(notice);
  } else {
    await refreshList();
    timers.push(setInterval(() => { if (!document.hidden) refreshList(); }, 3000));
  }

  async function refreshList() {
    try {
      const j = await getJson('/v1/jobs', { limit: 30 });
      const jobs = j.jobs || [];
      const table = h('table', { class: 'table jobs-table' },
        h('thead', {}, h('tr', {}, h('th', {}, 'Job'), h('th', {}, 'Kind'), h('th', {}, 'State'), h('th', {}, 'Progress'), h('th', {}, 'Step'), h('th', {}, 'Loss'), h('th', {}, 'Created'))),
        h('tbody', {}, jobs.length ? jobs.map((job) => {
          const p = progressOf(job);
          return h('tr', { class: String(job.id) === param ? 'selected' : '', dataset: { jobId: job.id } },
            h('td', {}, h('a', { href: `#/jobs/${job.id}` }, `#${job.id}`)), h('td', {}, job.kind), h('td', {}, badge(job.state)),
            h('td', {}, progressBar(p.fraction, `job ${job.id} progress`)), h('td', {}, fmtNum(p.step)), h('td', {}, fmtNum(p.loss, 4)),
            h('td', { class: 'nowrap' }, fmtTime(job.created_at)));
        }) : h('tr', {}, h('td', { colspan: '7', class: 'empty' }, 'No jobs yet.'))));
      fill(listArea, table);
    } catch (e) {
      showError(e, listArea);
    }
  }

  if (param) await showJob(param); else detail.append(h('p', { class: 'muted' }, 'Select a job to follow its progress and loss curve.'));

  async function showJob(id) {
    const losses = [];  // [step, loss] from events
    let job;
    try {
      job = await getJson(`/v1/jobs/${id}`);
    } catch (e) {
      showError(e, detail);
      return;
    }
    const stateEl = h('span');
    const barWrap = h('div');
    const stats = h('dl', { class: 'meta' });
    const chartWrap = h('div', { class: 'chart-wrap' });
    const metricsWrap = h('div');
    const live = h('p', { class: 'muted', 'aria-live': 'polite', id: 'job-live' });
    const cancel = gate(h('button', { class: 'danger', id: 'cancel-job', onclick: doCancel }, 'Cancel'), 'POST', '/v1/jobs/{id}/cancel');
    fill(detail, h('h2', {}, `Job #${id} · ${job.kind} `, stateEl), barWrap, stats, live,
      h('h3', {}, 'Loss'), chartWrap, metricsWrap, h('div', { class: 'actions' }, cancel));

    function draw() {
      const p = progressOf(job);
      if (p.loss !== null && p.loss !== undefined && Number.isFinite(Number(p.step))) {
        const last = losses[losses.length - 1];
        if (!last || last[0] !== Number(p.step)) losses.push([Number(p.step), Number(p.loss)]);
      }
      fill(stateEl, badge(job.state));
      detail.dataset.state = job.state;
      fill(barWrap, progressBar(p.fraction, `job ${id} progress`), h('span', { class: 'muted' }, ` ${Math.round((p.fraction || 0) * 100)}%`));
      fill(stats, 
        h('dt', {}, 'step'), h('dd', {}, fmtNum(p.step)),
        h('dt', {}, 'loss'), h('dd', {}, fmtNum(p.loss, 4)),
        h('dt', {}, 'started'), h('dd', {}, fmtTime(job.started_at)),
        h('dt', {}, 'finished'), h('dd', {}, fmtTime(job.finished_at)),
        job.error ? [h('dt', {}, 'error'), h('dd', { class: 'inline-error' }, job.error)] : null);
      const series = lossSeriesFromMetrics(job.metrics);
      if (losses.length && !series.some((se) => se.points.length >= losses.length)) series.unshift({ name: 'live loss', points: losses });
      fill(chartWrap, lineChart(series, { title: `Job ${id} loss` }));
      const flat = Object.entries(job.metrics || {}).filter(([, v]) => typeof v !== 'object' || v === null);
      fill(metricsWrap, flat.length ? h('table', { class: 'table metrics-table' },
        h('caption', {}, 'Metrics'), h('tbody', {}, flat.map(([k, v]) => h('tr', {}, h('th', {}, k), h('td', {}, fmtNum(v, 4)))))) : null);
      cancel.hidden = FINISHED.has(job.state);
    }
    draw();

    async function doCancel() {
      try {
        await sendJson('POST', `/v1/jobs/${id}/cancel`, {});
        notify('info', `Cancel requested for job ${id}.`);
      } catch (e) {
        showError(e);
      }
    }

    if (FINISHED.has(job.state)) { live.textContent = `Finished ${fmtTime(job.finished_at)}.`; return; }
    if (!hasRoute('GET', '/v1/jobs/{id}/events')) {
      live.textContent = 'Live events are not served by this daemon; polling.';
      timers.push(setInterval(async () => {
        try { job = await getJson(`/v1/jobs/${id}`); draw(); } catch { /* keep the last state */ }
      }, 1000));
      return;
    }
    live.textContent = 'Following live events…';
    try {
      await streamEvents(`/v1/jobs/${id}/events`, (ev) => {
        let d;
        try { d = JSON.parse(ev.data); } catch { return; }
        if (d && typeof d === 'object') {
          if (ev.event === 'end' && !d.kind) { live.textContent = `Event stream ended: ${d.reason || 'done'}.`; return; }
          if (d.id !== undefined && d.kind) job = d;  // a whole job record
          else {
            job = { ...job, ...(d.state ? { state: d.state } : {}), progress: { ...progressOf(job), ...(d.progress && typeof d.progress === 'object' ? d.progress : d) } };
            if (d.metrics) job.metrics = d.metrics;
            if (d.error) job.error = d.error;
          }
          draw();
        }
      }, abort.signal);
      job = await getJson(`/v1/jobs/${id}`);  // the final record (metrics, error)
      draw();
      live.textContent = FINISHED.has(job.state) ? `Finished: ${job.state}.` : 'The event stream ended.';
      refreshList();
    } catch (e) {
      if (e.name !== 'AbortError') showError(e, live);
    }
  }

  return () => {
    abort.abort();
    timers.forEach(clearInterval);
  };
}
