// The fleet's page: the map, each ship with its trail and id, the formation links
// coloured live/lossy/cut, silent and dead ships marked, a ring in its own colour around a
// ship whose safety filter acts, "trailing" by the id of one that trails behind the
// leader, the planned path; live from a
// run (`coordinator run --serve`) or replayed from its telemetry.mcap (`coordinator
// view`). The state shown is also exposed on #status and #ship-list as data attributes.
'use strict';

const $ = (id) => document.getElementById(id);
const TABLEAU = ['#1f77b4', '#ff7f0e', '#2ca02c', '#d62728', '#9467bd', '#8c564b', '#e377c2', '#7f7f7f', '#bcbd22', '#17becf'];
const LINK = { live: '#00963c', lossy: '#f09600', cut: '#dc1414' };
const MODE_RING = { degraded: '#ff7f0e', hold: '#d62728' };
const MAX_TRAIL = 6000;

const S = {
  sc: null,
  map: null,
  frame: null,
  frames: 0,
  first: new Map(),   // ship -> [x, y] when first seen
  trails: new Map(),  // ship -> [[x, y], ...]
  spacing: 1,
  epoch: null,
  conn: 'connecting',
  dirty: true,
  seeking: false,
  view: { scale: 1, ox: 0, oy: 0, dpr: 1 },
};

function colourOf(ship) {
  const sc = S.sc;
  if (ship === sc.leader) return '#111';
  const followers = sc.ships.length - 1;
  if (followers <= TABLEAU.length) return TABLEAU[(ship - 1) % TABLEAU.length];
  const hue = 240 - 240 * (ship - 1) / Math.max(1, followers - 1);
  return `hsl(${hue.toFixed(0)} 70% 42%)`;
}

function loadImage(src) {
  return new Promise((ok, fail) => {
    const img = new Image();
    img.onload = () => ok(img);
    img.onerror = () => fail(new Error(`cannot load ${src}`));
    img.src = src;
  });
}

function resize() {
  const c = $('map');
  const r = c.getBoundingClientRect();
  const dpr = window.devicePixelRatio || 1;
  c.width = Math.max(1, Math.round(r.width * dpr));
  c.height = Math.max(1, Math.round(r.height * dpr));
  const m = S.sc.map;
  const pad = 12 * dpr;
  const scale = Math.min((c.width - 2 * pad) / m.width_m, (c.height - 2 * pad) / m.height_m);
  S.view = {
    scale,
    ox: (c.width - m.width_m * scale) / 2,
    oy: (c.height - m.height_m * scale) / 2,
    dpr,
  };
  S.dirty = true;
}

// World metres (x east, y north) to canvas pixels.
function px(x, y) {
  const v = S.view;
  return [v.ox + x * v.scale, v.oy + (S.sc.map.height_m - y) * v.scale];
}

// Canvas pixels (CSS, from the element's corner) to world metres.
function world(cx, cy) {
  const v = S.view;
  return [(cx * v.dpr - v.ox) / v.scale, S.sc.map.height_m - (cy * v.dpr - v.oy) / v.scale];
}

// lon/lat of world metres on a map from a chart: the server's affine fits of the
// projection, one per tile (S.sc.map.geo, with their stated error), not a projection of
// the page's own.
function lonLat(x, y) {
  const a = S.sc.map.geo;
  const at = (v, len, n) => Math.min(n - 1, Math.max(0, Math.floor(v / len)));
  const f = a.fits[at(y, a.tile_m[1], a.tiles[1]) * a.tiles[0] + at(x, a.tile_m[0], a.tiles[0])];
  return [f[0] + f[1] * x + f[2] * y, f[3] + f[4] * x + f[5] * y];
}

// The pointer's place on the map under the HUD's "cursor": metres, and lat/lon on a chart.
function onPointer(ev) {
  const el = $('cursor');
  const r = $('map').getBoundingClientRect();
  const [x, y] = world(ev.clientX - r.left, ev.clientY - r.top);
  const m = S.sc.map;
  if (x < 0 || y < 0 || x > m.width_m || y > m.height_m) {
    el.textContent = '–';
    el.removeAttribute('data-x');
    return;
  }
  el.dataset.x = x.toFixed(2);
  el.dataset.y = y.toFixed(2);
  let text = `${x.toFixed(0)}, ${y.toFixed(0)} m`;
  if (m.geo) {
    const [lon, lat] = lonLat(x, y);
    el.dataset.lon = lon.toFixed(7);
    el.dataset.lat = lat.toFixed(7);
    text += ` · ${Math.abs(lat).toFixed(5)}°${lat < 0 ? 'S' : 'N'} ${Math.abs(lon).toFixed(5)}°${lon < 0 ? 'W' : 'E'}`;
    el.title = `lat/lon from affine fits of the map's projection, within ${m.geo.max_error_m.toFixed(2)} m`;
  }
  el.textContent = text;
}

// On a chart's map, a scale bar of a round length (1, 2 or 5 times a power of ten metres)
// about a fifth of the map's drawn width, at its lower left.
function drawScale(g) {
  const v = S.view;
  const m = S.sc.map;
  if (!m.geo) return;
  const want = m.width_m / 5;
  const p = 10 ** Math.floor(Math.log10(want));
  const len = [5, 2, 1].map((k) => k * p).find((l) => l <= want) || p;
  const [x0, y0] = [v.ox + 12 * v.dpr, v.oy + m.height_m * v.scale - 14 * v.dpr];
  const w = len * v.scale;
  g.fillStyle = 'rgba(255,255,255,0.8)';
  g.fillRect(x0 - 4 * v.dpr, y0 - 16 * v.dpr, w + 8 * v.dpr, 24 * v.dpr);
  g.strokeStyle = '#222';
  g.lineWidth = 2 * v.dpr;
  g.beginPath();
  g.moveTo(x0, y0 - 4 * v.dpr);
  g.lineTo(x0, y0);
  g.lineTo(x0 + w, y0);
  g.lineTo(x0 + w, y0 - 4 * v.dpr);
  g.stroke();
  g.fillStyle = '#222';
  g.font = `${Math.round(11 * v.dpr)}px system-ui, sans-serif`;
  g.fillText(len >= 1000 ? `${len / 1000} km` : `${len} m`, x0, y0 - 6 * v.dpr);
  $('status').dataset.scaleM = len;
}

function shipSize() {
  return Math.max(4, Math.min(9, 600 / Math.sqrt(S.sc.ships.length * 40))) * S.view.dpr;
}

function draw() {
  requestAnimationFrame(draw);
  if (!S.dirty || !S.sc) return;
  S.dirty = false;
  const began = performance.now();
  const c = $('map');
  const g = c.getContext('2d');
  const v = S.view;
  const m = S.sc.map;
  g.setTransform(1, 0, 0, 1, 0, 0);
  g.clearRect(0, 0, c.width, c.height);
  g.imageSmoothingEnabled = false;
  g.drawImage(S.map, v.ox, v.oy, m.width_m * v.scale, m.height_m * v.scale);
  g.strokeStyle = '#9aa5b1';
  g.lineWidth = 1;
  g.strokeRect(v.ox, v.oy, m.width_m * v.scale, m.height_m * v.scale);
  drawPath(g);
  drawTrails(g);
  if (S.frame) {
    drawLinks(g, S.frame);
    drawShips(g, S.frame);
  }
  drawScale(g);
  // How long a redraw takes, for anyone checking that a large fleet stays smooth.
  const ms = performance.now() - began;
  S.draws = (S.draws || 0) + 1;
  S.drawTotal = (S.drawTotal || 0) + ms;
  S.drawMax = Math.max(S.drawMax || 0, ms);
  const st = $('status');
  st.dataset.draws = S.draws;
  st.dataset.drawMeanMs = (S.drawTotal / S.draws).toFixed(2);
  st.dataset.drawMaxMs = S.drawMax.toFixed(2);
}

function drawPath(g) {
  const path = S.sc.path;
  if (path.length < 2) return;
  g.save();
  g.strokeStyle = '#dc00c8';
  g.lineWidth = 2 * S.view.dpr;
  g.setLineDash([8 * S.view.dpr, 6 * S.view.dpr]);
  g.beginPath();
  path.forEach(([x, y], i) => (i ? g.lineTo(...px(x, y)) : g.moveTo(...px(x, y))));
  g.stroke();
  g.restore();
  const [gx, gy] = px(...S.sc.goal);
  const r = 7 * S.view.dpr;
  g.save();
  g.strokeStyle = '#dc1414';
  g.lineWidth = 3 * S.view.dpr;
  g.beginPath();
  g.moveTo(gx - r, gy - r); g.lineTo(gx + r, gy + r);
  g.moveTo(gx + r, gy - r); g.lineTo(gx - r, gy + r);
  g.stroke();
  g.restore();
}

function drawTrails(g) {
  g.save();
  g.lineWidth = 1.5 * S.view.dpr;
  g.globalAlpha = 0.75;
  for (const [ship, pts] of S.trails) {
    if (pts.length < 2) continue;
    g.strokeStyle = colourOf(ship);
    g.beginPath();
    pts.forEach(([x, y], i) => (i ? g.lineTo(...px(x, y)) : g.moveTo(...px(x, y))));
    g.stroke();
  }
  g.restore();
}

function drawLinks(g, f) {
  const at = new Map(f.ships.map((s) => [s.ship, s]));
  const dpr = S.view.dpr;
  g.save();
  for (const l of f.links) {
    const a = at.get(l.from);
    const b = at.get(l.to);
    if (!a || !b) continue;
    const [x0, y0] = px(a.x, a.y);
    const [x1, y1] = px(b.x, b.y);
    g.strokeStyle = LINK[l.state] || '#888';
    g.lineWidth = (l.state === 'cut' ? 1.5 : 1.5) * dpr;
    g.setLineDash(l.state === 'lossy' ? [6 * dpr, 4 * dpr] : l.state === 'cut' ? [2 * dpr, 4 * dpr] : []);
    g.beginPath();
    g.moveTo(x0, y0);
    g.lineTo(x1, y1);
    g.stroke();
    // An arrowhead two thirds of the way, pointing at the receiver.
    const len = Math.hypot(x1 - x0, y1 - y0);
    if (len > 20 * dpr) {
      const ux = (x1 - x0) / len;
      const uy = (y1 - y0) / len;
      const hx = x0 + (x1 - x0) * 0.66;
      const hy = y0 + (y1 - y0) * 0.66;
      const s = 5 * dpr;
      g.setLineDash([]);
      g.fillStyle = g.strokeStyle;
      g.beginPath();
      g.moveTo(hx + ux * s, hy + uy * s);
      g.lineTo(hx - ux * s - uy * s * 0.7, hy - uy * s + ux * s * 0.7);
      g.lineTo(hx - ux * s + uy * s * 0.7, hy - uy * s - ux * s * 0.7);
      g.closePath();
      g.fill();
    }
  }
  g.restore();
}

function drawShips(g, f) {
  const r = shipSize();
  const dpr = S.view.dpr;
  const labels = f.ships.length <= 80;
  g.save();
  g.font = `${Math.round(11 * dpr)}px system-ui, sans-serif`;
  g.textBaseline = 'bottom';
  for (const s of f.ships) {
    const [x, y] = px(s.x, s.y);
    const colour = colourOf(s.ship);
    if (s.status === 'dead') {
      g.strokeStyle = '#777';
      g.lineWidth = 3 * dpr;
      g.beginPath();
      g.moveTo(x - r, y - r); g.lineTo(x + r, y + r);
      g.moveTo(x + r, y - r); g.lineTo(x - r, y + r);
      g.stroke();
    } else if (s.status === 'silent') {
      g.fillStyle = '#fff';
      g.strokeStyle = '#999';
      g.lineWidth = 2 * dpr;
      g.beginPath();
      g.arc(x, y, r, 0, 2 * Math.PI);
      g.fill();
      g.stroke();
    } else if (s.mode === 'stopped') {
      g.fillStyle = '#999';
      g.fillRect(x - r, y - r, 2 * r, 2 * r);
    } else {
      g.fillStyle = colour;
      g.beginPath();
      g.arc(x, y, r, 0, 2 * Math.PI);
      g.fill();
      // Heading: a short line along the velocity.
      const sp = Math.hypot(s.vx, s.vy);
      if (sp > 0.05) {
        g.strokeStyle = colour;
        g.lineWidth = 2 * dpr;
        g.beginPath();
        g.moveTo(x, y);
        g.lineTo(x + (s.vx / sp) * r * 2.2, y - (s.vy / sp) * r * 2.2);
        g.stroke();
      }
      const ring = MODE_RING[s.mode];
      if (ring) {
        g.strokeStyle = ring;
        g.lineWidth = 3 * dpr;
        g.beginPath();
        g.arc(x, y, r + 3 * dpr, 0, 2 * Math.PI);
        g.stroke();
      }
    }
    const alive = s.status === 'alive';
    if (alive && s.safety_engaged) {
      // Outside the mode's ring, with a gap, in the ship's own colour.
      g.strokeStyle = colour;
      g.lineWidth = 2 * dpr;
      g.beginPath();
      g.arc(x, y, r + 7 * dpr, 0, 2 * Math.PI);
      g.stroke();
    }
    if (labels) {
      let text = String(s.ship);
      if (!alive) text += ` (${s.status})`;
      else if (s.trailing) text += ' (trailing)';
      g.fillStyle = '#000';
      g.fillText(text, x + r + 2 * dpr, y - r * 0.4);
    }
  }
  g.restore();
}

function setTrails(t) {
  S.epoch = t.epoch;
  S.spacing = t.spacing;
  S.trails = new Map(Object.entries(t.ships).map(([k, v]) => [Number(k), v]));
  S.dirty = true;
}

async function refetchTrails() {
  try {
    setTrails(await (await fetch('/api/trails')).json());
  } catch (e) {
    // The trails are a nicety: the frames carry on without them.
  }
}

function extendTrails(f) {
  for (const s of f.ships) {
    let t = S.trails.get(s.ship);
    if (!t) { t = []; S.trails.set(s.ship, t); }
    const last = t[t.length - 1];
    if (!last || Math.hypot(s.x - last[0], s.y - last[1]) >= S.spacing) t.push([s.x, s.y]);
    if (t.length > MAX_TRAIL) S.trails.set(s.ship, t.filter((_, i) => i % 2 === 0));
  }
}

function fmt(n, digits) {
  return n == null || !isFinite(n) ? '–' : n.toFixed(digits);
}

function onFrame(f) {
  S.frames += 1;
  if (f.epoch !== S.epoch) {
    S.epoch = f.epoch;
    S.trails = new Map();
    refetchTrails();
  }
  for (const s of f.ships) if (!S.first.has(s.ship)) S.first.set(s.ship, [s.x, s.y]);
  extendTrails(f);
  S.frame = f;
  S.dirty = true;
  const alive = f.ships.filter((s) => s.status === 'alive').length;
  const silent = f.ships.filter((s) => s.status === 'silent').length;
  const dead = f.ships.filter((s) => s.status === 'dead').length;
  const filtered = f.ships.filter((s) => s.status === 'alive' && s.safety_engaged).length;
  $('step').textContent = f.step;
  $('time').textContent = `${fmt(f.t, 1)} s`;
  $('rate').textContent = fmt(f.link_msgs_per_s, 0);
  $('heard').textContent = fmt(f.heard_per_s, 0);
  $('lost').textContent = f.lost;
  $('alive').textContent = `${alive} alive` + (silent ? `, ${silent} silent` : '') + (dead ? `, ${dead} dead` : '') + (filtered ? `, ${filtered} filter acting` : '');
  if (f.ended) {
    if (S.conn !== 'ended') setConn('ended', `ended: ${f.ended.replace(/_/g, ' ')}`);
  } else if (S.conn !== 'running') {
    setConn('running', S.sc.mode === 'replay' ? 'replaying' : 'running');
  }
  if (f.replay) showReplay(f.replay);
  updateShipList(f);
  updateStatus(f, alive, silent, dead);
}

function updateShipList(f) {
  const ul = $('ship-list');
  for (const s of f.ships) {
    let li = ul.querySelector(`li[data-ship="${s.ship}"]`);
    if (!li) {
      li = document.createElement('li');
      li.dataset.ship = s.ship;
      li.innerHTML = '<span class="id"></span><span class="where"></span><span class="what"></span>';
      li.querySelector('.id').style.color = colourOf(s.ship);
      li.querySelector('.id').textContent = s.ship === S.sc.leader ? `${s.ship}★` : s.ship;
      const after = [...ul.children].find((c) => Number(c.dataset.ship) > s.ship);
      ul.insertBefore(li, after || null);
    }
    li.dataset.x = s.x.toFixed(2);
    li.dataset.y = s.y.toFixed(2);
    li.dataset.mode = s.mode;
    li.dataset.status = s.status;
    li.dataset.hops = s.leader_hops;
    li.dataset.safety = s.safety_engaged ? 'engaged' : '';
    li.dataset.trailing = s.trailing ? 'true' : '';
    li.querySelector('.where').textContent = `${s.x.toFixed(0)}, ${s.y.toFixed(0)}`;
    const what = li.querySelector('.what');
    const flags = [s.safety_engaged && 'filter', s.trailing && 'trailing'].filter(Boolean);
    const notes = s.mode === 'normal' && flags.length ? flags : [s.mode, ...flags];
    what.textContent = s.status !== 'alive' ? s.status : notes.join(', ');
    what.className = `what st-${s.status}`;
  }
}

function updateStatus(f, alive, silent, dead) {
  const st = $('status');
  const moved = f.ships.filter((s) => {
    const p = S.first.get(s.ship);
    return p && Math.hypot(s.x - p[0], s.y - p[1]) > 1.0;
  }).length;
  st.dataset.state = S.conn;
  st.dataset.frames = S.frames;
  st.dataset.step = f.step;
  st.dataset.t = f.t;
  st.dataset.ships = f.ships.length;
  st.dataset.shipIds = f.ships.map((s) => s.ship).join(',');
  st.dataset.moved = moved;
  st.dataset.alive = alive;
  st.dataset.silent = silent;
  st.dataset.dead = dead;
  // As drawn: a ship that is not alive shows neither.
  st.dataset.engaged = f.ships.filter((s) => s.status === 'alive' && s.safety_engaged).length;
  st.dataset.trailing = f.ships.filter((s) => s.status === 'alive' && s.trailing).length;
  st.dataset.links = f.links.length;
  st.dataset.cut = f.links.filter((l) => l.state === 'cut').length;
  st.dataset.lossy = f.links.filter((l) => l.state === 'lossy').length;
  st.dataset.ended = f.ended || '';
  st.dataset.then = f.then || '';
  if (f.replay) {
    st.dataset.playing = f.replay.playing;
    st.dataset.speed = f.replay.speed;
    st.dataset.at = f.replay.at;
    st.dataset.duration = f.replay.duration;
  }
}

function setConn(kind, text) {
  S.conn = kind;
  const c = $('conn');
  c.textContent = text;
  c.className = `badge conn ${kind}`;
  const banner = $('banner');
  banner.hidden = kind !== 'ended' && kind !== 'lost';
  banner.textContent = kind === 'lost' ? 'connection lost: showing the last state received' : text;
  $('status').dataset.state = kind;
}

function showReplay(r) {
  $('play').textContent = r.playing ? 'pause' : 'play';
  const seek = $('seek');
  seek.max = r.duration;
  if (!S.seeking) seek.value = r.at;
  $('at').textContent = `${r.at.toFixed(1)} / ${r.duration.toFixed(1)} s`;
  const sp = $('speed');
  if (document.activeElement !== sp && Number(sp.value) !== r.speed) {
    if (![...sp.options].some((o) => Number(o.value) === r.speed)) sp.add(new Option(String(r.speed)));
    sp.value = String(r.speed);
  }
}

async function control(body) {
  await fetch('/api/control', { method: 'POST', headers: { 'content-type': 'application/json' }, body: JSON.stringify(body) });
}

// The run is over and this address will replay it (`run --keep-serving`): say so, and
// offer the replay once it is served; the last picture stays until then.
async function awaitReplay() {
  const banner = $('banner');
  banner.textContent = `${$('conn').textContent}: the replay of the run follows at this address`;
  for (;;) {
    await new Promise((ok) => setTimeout(ok, 1000));
    try {
      const sc = await (await fetch('/api/scenario', { cache: 'no-store' })).json();
      if (sc.mode === 'replay') break;
    } catch (e) {
      // Between the live view and the replay: try again.
    }
  }
  banner.textContent = `${$('conn').textContent}: `;
  const a = document.createElement('a');
  a.href = '/';
  a.textContent = 'watch the replay';
  banner.append(a);
  $('status').dataset.replayReady = 'true';
}

function connect() {
  const es = new EventSource('/api/stream');
  es.addEventListener('frame', (e) => onFrame(JSON.parse(e.data)));
  es.onerror = () => {
    if (S.frame && S.frame.ended && S.sc.mode === 'live') {
      // The run is over and its stream with it: keep the final state.
      es.close();
      if (S.frame.then === 'replay') awaitReplay();
    } else if (S.conn !== 'connecting') {
      setConn('lost', 'connection lost');
    }
  };
}

// What the server wrote into the page: the scenario, the latest frame and the trails.
function bootData() {
  const el = $('boot');
  try {
    return el ? JSON.parse(el.textContent) : null;
  } catch (e) {
    return null;
  }
}

// The land picture: the page's own <img>, which the load event waits for.
function landImage() {
  const img = $('land');
  if (!img) return loadImage(S.sc.map.png);
  if (img.complete && img.naturalWidth) return Promise.resolve(img);
  return new Promise((ok, fail) => {
    img.addEventListener('load', () => ok(img), { once: true });
    img.addEventListener('error', () => fail(new Error(`cannot load ${img.src}`)), { once: true });
  });
}

async function main() {
  // The page shows its first picture from what it was served with, before its load event
  // fires; the stream then only brings what changed. (Fetching the scenario, then the
  // map, and only then opening the stream left it at "connecting" for anything that
  // looked once the page had loaded.)
  const boot = bootData();
  S.sc = boot ? boot.scenario : await (await fetch('/api/scenario')).json();
  document.title = `${S.sc.name} · shoal ${S.sc.mode}`;
  $('name').textContent = S.sc.name;
  const mode = $('mode');
  mode.textContent = S.sc.mode;
  mode.className = `badge ${S.sc.mode}`;
  if (S.sc.mode !== 'live') $('heard-label').title = 'not measured in a replay';
  $('status').dataset.mode = S.sc.mode;
  $('status').dataset.expected = S.sc.ships.length;
  if (S.sc.mode === 'replay') {
    $('controls').hidden = false;
    $('play').onclick = () => control({ play: $('play').textContent === 'play' });
    $('speed').onchange = (e) => control({ speed: Number(e.target.value) });
    const seek = $('seek');
    seek.oninput = () => { S.seeking = true; $('at').textContent = `${Number(seek.value).toFixed(1)} s`; };
    seek.onchange = async () => { await control({ seek: Number(seek.value) }); S.seeking = false; };
  }
  if (boot && boot.trails) setTrails(boot.trails);
  if (boot && boot.frame) onFrame(boot.frame);
  else if (S.sc.mode === 'live') setConn('connecting', 'waiting for the run');
  S.map = await landImage();
  resize();
  draw();
  window.addEventListener('resize', resize);
  $('map').addEventListener('mousemove', onPointer);
  connect();
}

main().catch((e) => {
  setConn('lost', `cannot load the view: ${e.message}`);
});
