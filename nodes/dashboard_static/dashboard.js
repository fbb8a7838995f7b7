// kinestream dashboard: live plots from the node's Server-Sent Events (/events).
// A reconnect (the browser's EventSource does it by itself) brings a fresh snapshot.
'use strict';

const TITLES = {
  ride: 'Seat acceleration (a - g, passenger axes) against the envelope, g',
  angles: 'Joint angles, rad',
  torques: 'Joint torques, N m',
  muscles: 'Muscle forces, N',
  activations: 'Predicted activations',
  emg: 'EMG envelopes (live, normalised)',
};
const COLOURS = ['#1f77b4', '#2ca02c', '#9467bd', '#8c564b', '#e377c2', '#17becf',
                 '#bcbd22', '#ff7f0e', '#7f7f7f', '#393b79', '#637939', '#843c39'];
const LEVELS = ['OK', 'WARN', 'ERROR'];
const plots = {};  // stream -> {plot, rows, labels}
let history = 2000;  // rows kept per plot: the node's own setting, from its snapshots

function seriesOf(stream, labels) {
  return labels.map((label, k) => {
    let stroke = COLOURS[k % COLOURS.length];
    if (stream === 'ride') {
      stroke = k < 3 ? ['#000000', '#1f77b4', '#2ca02c'][k] : '#d62728';
    }
    return { label, stroke, width: 1, spanGaps: false };
  });
}

function columns(rows, width) {
  const data = [];
  for (let c = 0; c < width; c++) {
    data.push(rows.map((row) => row[c]));
  }
  return data;
}

function make(stream, labels) {
  const holder = document.createElement('section');
  holder.className = 'plot';
  holder.id = 'plot-' + stream;
  const title = document.createElement('h2');
  title.textContent = TITLES[stream] || stream;
  holder.appendChild(title);
  document.getElementById('plots').appendChild(holder);
  const options = {
    width: Math.max(600, window.innerWidth - 60),
    height: 220,
    scales: { x: { time: false } },
    axes: [{ label: 'time, s' }, {}],
    series: [{ label: 't' }, ...seriesOf(stream, labels)],
    legend: { show: labels.length <= 12 },
  };
  const plot = new uPlot(options, columns([], labels.length + 1), holder);
  return { plot, rows: [], labels, holder };
}

function show(stream, labels, rows, reset) {
  let entry = plots[stream];
  if (entry && (reset || entry.labels.join('|') !== labels.join('|'))) {
    entry.plot.destroy();
    entry.holder.remove();
    delete plots[stream];
    entry = undefined;
  }
  if (!entry) {
    if (!labels.length) return;
    entry = plots[stream] = make(stream, labels);
  }
  entry.rows = entry.rows.concat(rows);
  if (entry.rows.length > history) entry.rows.splice(0, entry.rows.length - history);
  entry.plot.setData(columns(entry.rows, labels.length + 1));
  entry.holder.dataset.points = String(entry.rows.length);
  document.body.dataset.points = String(
    Object.values(plots).reduce((total, e) => total + e.rows.length, 0));
}

function state(content) {
  const badge = document.getElementById('safety');
  if (content.level === null || content.level === undefined) return;
  badge.className = 'level-' + content.level;
  badge.dataset.level = String(content.level);
  badge.textContent = (content.stale ? 'STALE ' : '') + LEVELS[content.level];
  const seen = Number(document.body.dataset.worst || -1);
  document.body.dataset.worst = String(Math.max(seen, content.level));
  const levels = new Set((document.body.dataset.levels || '').split(',').filter((s) => s));
  levels.add(String(content.level));
  document.body.dataset.levels = Array.from(levels).sort().join(',');
  document.getElementById('message').textContent = content.message;
}

function connect() {
  const source = new EventSource('/events');
  const status = document.getElementById('connection');
  source.onopen = () => { status.textContent = 'live'; document.body.dataset.connected = 'yes'; };
  source.onerror = () => { status.textContent = 'reconnecting'; document.body.dataset.connected = 'no'; };
  source.addEventListener('snapshot', (event) => {
    const content = JSON.parse(event.data);
    if (content.history) history = content.history;
    show(content.stream, content.labels, content.rows, true);
  });
  source.addEventListener('update', (event) => {
    const content = JSON.parse(event.data);
    show(content.stream, content.labels, content.rows, content.reset);
  });
  source.addEventListener('state', (event) => state(JSON.parse(event.data)));
}

connect();
