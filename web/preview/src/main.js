// s2h browser preview: pick or upload rigs, pick a motion, retarget, compare source and result side by side.
//
// The source view is the service's own reading of the motion on the source rig (POST /v1/retarget from the
// source rig onto itself, mode "copy", as a GLB), so both views are GLBs with one animation of the same
// frames and play from one clock. The result view is the same request onto the target, in the chosen mode;
// its JSON twin gives the scores. With a target animation picked (`target_animation`), the result is that
// stored animation with its fingers fixed: the frames are its key times (the JSON's `times`) and the source
// holds its last frame past its end, as the service lays it on that timeline.

import { Api, ApiError } from './api.js';
import { applicablePoseSides, describeFile, gltfJson, poseClip } from './motion.js';
import { errorColour, jointErrors, summarise } from './semantic.js';
import { FINGERS, View, handNodes } from './view.js';

const $ = (id) => document.getElementById(id);
const SIDES = ['left', 'right'];
const hook = { state: 'loading', error: null, runs: 0, result: null };
// For tests and for looking closely: hide or show the joint markers (both views).
hook.showMarkers = (visible) => {
  for (const v of Object.values(views)) {
    v.markers.visible = visible;
    v.dirty = true;
    v.render();
  }
};
window.__s2h = hook;

const base = new URL('.', window.location.href);
const keyInput = $('api-key');
keyInput.value = sessionStorage.getItem('s2h-api-key') ?? '';
$('key-form').addEventListener('submit', (e) => e.preventDefault());
keyInput.addEventListener('change', () => {
  sessionStorage.setItem('s2h-api-key', keyInput.value.trim());
  refreshRigs()
    .then(() => setState('idle', rigs.length ? '' : 'No rigs registered yet: upload a source and a target rig.'))
    .catch(fail);
});
const api = new Api(base, () => keyInput.value.trim());

const views = { source: new View($('view-source')), result: new View($('view-result')) };
const cache = { files: new Map(), glb: new Map(), json: new Map() };
let rigs = [];
let poses = null;
let current = null; // {frames, fps, times: (frames,) s | null, pairs, perFrame: [pair][frame][21], summary}
let clock = { t: 0, playing: true, last: performance.now() };

function setState(state, message = '', isError = false) {
  hook.state = state;
  document.body.dataset.state = state;
  const status = $('status');
  status.textContent = message;
  status.classList.toggle('error', isError);
  const busy = state === 'busy';
  $('run').disabled = busy;
  for (const id of ['source-rig', 'target-rig', 'target-animation', 'motion', 'source-file', 'target-file', 'fast', 'live', 'landmark-file']) {
    $(id).disabled = busy;
  }
  document.querySelectorAll('input[name="mode"]').forEach((r) => (r.disabled = busy));
}

function fail(err) {
  hook.error = err instanceof Error ? err.message : String(err);
  setState('error', hook.error, true);
}

function mode() {
  return document.querySelector('input[name="mode"]:checked').value;
}

// the faster setting (mode asrn only: no choice of start, no semantic pass): its label and request field
function fast(m) {
  return m === 'asrn' && $('fast').checked;
}

function rig(id) {
  return rigs.find((r) => r.id === id) ?? null;
}

function sides(r) {
  return SIDES.filter((s) => r?.hands?.[s]);
}

/** The service's default hand mapping (docs/api.md): same side where both have it, else single → single. */
function handPairs(src, dst) {
  const a = sides(src);
  const b = sides(dst);
  const common = a.filter((s) => b.includes(s));
  if (common.length) return common.map((s) => [s, s]);
  if (a.length === 1 && b.length === 1) return [[a[0], b[0]]];
  return [];
}

function rigLabel(r) {
  const hands = sides(r).join('+') || 'no hands';
  return `${r.name} (${r.format}, ${hands})`;
}

function fillRigSelect(select, preferred) {
  const keep = preferred ?? select.value;
  select.replaceChildren(new Option(rigs.length ? '— pick a rig —' : '— no rigs yet: upload one —', ''));
  for (const r of rigs) select.add(new Option(rigLabel(r), r.id));
  if (rigs.some((r) => r.id === keep)) select.value = keep;
}

async function refreshRigs(selectSource, selectTarget) {
  rigs = await api.listRigs();
  fillRigSelect($('source-rig'), selectSource);
  fillRigSelect($('target-rig'), selectTarget);
  refreshTargetAnimations();
  await refreshMotions();
}

/** The target file's stored animations (its record lists them): none picked makes a new animation. */
function refreshTargetAnimations() {
  const select = $('target-animation');
  const keep = select.value;
  const animations = rig($('target-rig').value)?.animations ?? [];
  select.replaceChildren(new Option(animations.length ? '— new (the motion\u2019s own) —' : '— none in the file —', ''));
  for (const a of animations) {
    const fingers = a.hands?.length ? `, fingers: ${a.hands.join('+')}` : '';
    select.add(new Option(`${a.name} (${a.frames} keys, ${Number(a.duration_s).toFixed(2)} s${fingers})`, a.name));
  }
  select.value = animations.some((a) => a.name === keep) ? keep : '';
}

async function sourceInfo(id) {
  if (!cache.files.has(id)) {
    const r = rig(id);
    const buffer = r && r.format !== 'fbx' ? await api.rigFile(id) : null;
    cache.files.set(id, buffer ? describeFile(gltfJson(buffer)) : null);
  }
  return cache.files.get(id);
}

async function refreshMotions() {
  const select = $('motion');
  const keep = select.value;
  const id = $('source-rig').value;
  select.replaceChildren();
  const hint = $('motion-hint');
  hint.textContent = '';
  if (!id) {
    select.add(new Option('— pick a source rig —', ''));
    return;
  }
  const info = await sourceInfo(id);
  const poseSides = applicablePoseSides(poses, info?.rest);
  for (const side of poseSides) {
    const group = document.createElement('optgroup');
    group.label = `fixture poses (${side} hand)`;
    group.append(new Option(`all ${side} poses in sequence`, `sequence:${side}`));
    for (const name of Object.keys(poses.poses[side])) group.append(new Option(name, `pose:${side}:${name}`));
    select.add(group);
  }
  const animations = info ? info.animations : [0];
  if (animations.length) {
    const group = document.createElement('optgroup');
    group.label = 'animations in the source file';
    for (const a of animations) {
      group.append(new Option(typeof a === 'number' ? `animation #${a}` : a, `anim:${JSON.stringify(a)}`));
    }
    select.add(group);
  }
  if (!select.options.length) select.add(new Option('— no motion fits this rig —', ''));
  if ([...select.options].some((o) => o.value === keep)) select.value = keep;
  else {
    const ok = [...select.options].find((o) => o.value.startsWith('pose:') && o.value.endsWith(':OK'));
    if (ok) select.value = ok.value;
  }
  if (!poseSides.length) {
    hint.textContent = 'The fixture poses name the godot-xr hand\u2019s nodes; pick that rig as the source to use them.';
  }
}

async function motionFor(value, sourceId) {
  if (value.startsWith('anim:')) return { animation: JSON.parse(value.slice(5)) };
  const info = await sourceInfo(sourceId);
  if (value.startsWith('sequence:')) {
    const side = value.slice(9);
    return poseClip(Object.values(poses.poses[side]), info.rest);
  }
  const [, side, ...rest] = value.split(':');
  return poseClip([poses.poses[side][rest.join(':')]], info.rest);
}

async function cached(map, key, make) {
  if (!map.has(key)) {
    const promise = make();
    map.set(key, promise);
    promise.catch(() => map.delete(key));
  }
  return map.get(key);
}

async function run() {
  const srcId = $('source-rig').value;
  const dstId = $('target-rig').value;
  const motionValue = $('motion').value;
  if (!srcId || !dstId) throw new ApiError(0, 'pick (or upload) a source rig and a target rig');
  if (!motionValue) throw new ApiError(0, 'pick a motion');
  const src = rig(srcId);
  const dst = rig(dstId);
  const pairs = handPairs(src, dst);
  if (!pairs.length) {
    throw new ApiError(0, `cannot map the source's hands (${sides(src)}) onto the target's (${sides(dst)})`);
  }
  const m = mode();
  const quick = fast(m);
  const targetAnimation = $('target-animation').value || null;
  const label = (quick ? `${m} (fast)` : m) + (targetAnimation ? `, fingers of ${JSON.stringify(targetAnimation)}` : '');
  setState('busy', `retargeting (${label})…`);
  const motion = await motionFor(motionValue, srcId);
  const motionKey = `${srcId}|${motionValue}`;
  const body = {
    source_rig: srcId, target_rig: dstId, motion, mode: m,
    ...(quick ? { semantic_refinement: false } : {}),
    ...(targetAnimation ? { target_animation: targetAnimation } : {}),
  };
  const key = `${motionKey}|${dstId}|${m}|${quick}|${JSON.stringify(targetAnimation)}`;
  const [json, glb, sourceGlb] = await Promise.all([
    cached(cache.json, key, () => api.retargetJson(body)),
    cached(cache.glb, key, () => api.retargetGlb(body)),
    cached(cache.glb, `${motionKey}|self`, () =>
      api.retargetGlb({ source_rig: srcId, target_rig: srcId, motion, mode: 'copy' }),
    ),
  ]);
  setState('busy', 'loading the models…');
  await views.source.load(sourceGlb, new Map(sides(src).map((s) => [s, handNodes(src.hands[s])])));
  await views.result.load(glb, new Map(sides(dst).map((s) => [s, handNodes(dst.hands[s])])));
  const frames = json.frames;
  const times = Array.isArray(json.times) ? json.times : null;
  const perFrame = pairs.map(() => []);
  for (let k = 0; k < frames; k += 1) {
    const t = times ? times[k] : k / json.fps;
    views.source.setTime(t, times !== null);
    views.result.setTime(t);
    pairs.forEach(([s, d], i) => perFrame[i].push(jointErrors(views.source.positions(s), views.result.positions(d))));
  }
  current = { dstId, frames, fps: json.fps, times, pairs, perFrame, summary: perFrame.map(summarise), json, mode: m };
  fillPairs(pairs);
  frameCameras(0);
  renderScores(current, src, dst);
  $('cap-source').textContent = `source: ${src.name} — ${$('motion').selectedOptions[0]?.textContent ?? ''}`;
  $('cap-result').textContent = `result: ${dst.name} — mode ${label}`;
  const scrub = $('scrub');
  scrub.max = String(Math.max(0, frames - 1));
  scrub.disabled = frames < 2;
  $('play').disabled = frames < 2;
  clock = { t: 0, playing: frames > 1, last: performance.now() };
  $('play').textContent = clock.playing ? 'Pause' : 'Play';
  showTime(0);
  hook.runs += 1;
  hook.error = null;
  hook.result = {
    mode: m,
    fast: quick,
    targetAnimation,
    times,
    frames,
    fps: json.fps,
    scores: json.scores,
    warnings: json.warnings,
    pairs,
    jointErrors: current.summary.map((s) => s.joints),
    fingerErrors: current.summary.map((s) => s.fingers),
  };
  const warn = json.warnings?.length ? ` — ${json.warnings.length} warning(s), see below` : '';
  const timing = times ? `${frames} keys over ${times[frames - 1].toFixed(2)} s` : `${frames} frames at ${json.fps} fps`;
  setState('ready', `${timing}, mode ${label}${warn}`);
}

function fillPairs(pairs) {
  const select = $('hand-pair');
  select.replaceChildren(...pairs.map(([s, d], i) => new Option(`view ${s} → ${d}`, String(i))));
  select.hidden = pairs.length < 2;
}

function frameCameras(i) {
  const [s, d] = current.pairs[i];
  views.source.frame(s);
  views.result.frame(d);
}

function fmt(x, digits = 3) {
  return typeof x === 'number' && Number.isFinite(x) ? x.toFixed(digits) : '–';
}

function renderScores(result, src, dst) {
  const el = $('scores');
  const table = document.createElement('table');
  const head = ['hand', 'S_palm ↑', 'S_finger ↑', 'S_finger off-diag ↑', 'contact precision', 'contact recall',
    ...FINGERS.map((f) => `${f} error ↓`), 'hand error ↓'];
  table.innerHTML = `<thead><tr>${head.map((h) => `<th>${h}</th>`).join('')}</tr></thead>`;
  const tbody = document.createElement('tbody');
  result.pairs.forEach(([s, d], i) => {
    const sc = result.json.scores?.[d] ?? {};
    const sum = result.summary[i];
    const cells = [`${s} → ${d}`, fmt(sc.s_palm), fmt(sc.s_finger), fmt(sc.s_finger_offdiag),
      fmt(sc.contact_precision, 2), fmt(sc.contact_recall, 2),
      ...FINGERS.map((f) => fmt(sum.fingers[f])), fmt(sum.hand)];
    const tr = document.createElement('tr');
    tr.dataset.side = d;
    for (const c of cells) {
      const td = document.createElement('td');
      td.textContent = c;
      tr.append(td);
    }
    tbody.append(tr);
  });
  table.append(tbody);
  const note = document.createElement('p');
  note.className = 'warn';
  note.textContent =
    `Scores from the service between ${src.name} and ${dst.name}: mean cosines, \u22121 to 1, where S_palm and ` +
    'S_finger (off-diag.) reach 1 for the source\u2019s own semantics and S_finger, counted as the paper\u2019s code ' +
    'does (zero diagonal), tops out at 0.95; ' +
    'finger/hand errors are the page\u2019s per-joint measure averaged over the clip, in hand sizes.' +
    (result.json.warnings?.length ? ` Warnings: ${result.json.warnings.join(' · ')}` : '');
  el.replaceChildren(table, note);
}

/** The time of frame `k`: a key time of the target animation, else `k / fps`. */
function timeOf(k) {
  return current.times ? current.times[k] : k / current.fps;
}

/** How long one loop of the result plays, in seconds (a key time's last frame is shown for one step). */
function period() {
  const ts = current.times;
  if (!ts) return current.frames / current.fps;
  return ts.length > 1 ? ts[ts.length - 1] + (ts[ts.length - 1] - ts[0]) / (ts.length - 1) : 1 / current.fps;
}

/** The frame shown at `t` seconds: the last key at or before it, else the nearest `k / fps`. */
function frameAt(t) {
  const ts = current.times;
  if (!ts) return current.frames > 1 ? Math.round(t * current.fps) % current.frames : 0;
  let lo = 0;
  let hi = ts.length - 1;
  while (lo < hi) {
    const mid = (lo + hi + 1) >> 1;
    if (ts[mid] <= t + 1e-9) lo = mid;
    else hi = mid - 1;
  }
  return lo;
}

function showTime(t) {
  if (!current) return;
  const k = frameAt(t);
  const time = timeOf(k);
  views.source.setTime(time, current.times !== null);
  views.result.setTime(time);
  const colours = (pairIndexSide) =>
    new Map(current.pairs.map((pair, i) => [pair[pairIndexSide], current.perFrame[i][k].map((e) => (e === null ? null : errorColour(e)))]));
  views.source.updateMarkers(colours(0));
  views.result.updateMarkers(colours(1));
  $('scrub').value = String(k);
  $('frame-label').textContent = `frame ${k + 1} / ${current.frames} (${time.toFixed(2)} s)`;
}

function loop(now) {
  const dt = (now - clock.last) / 1000;
  if (dt >= 1 / 30) {
    clock.last = now;
    if (current && clock.playing) {
      clock.t = (clock.t + Math.min(dt, 0.1)) % period();
      showTime(clock.t);
    }
    views.source.render();
    views.result.render();
  }
  requestAnimationFrame(loop);
}

// -- live: a landmark clip through /v1/stream, one frame at a time ----------------------------------------
// Bones of each layout, as chains of point indices from the wrist (docs/api.md: mediapipe-21, webxr-25).
const CHAINS = {
  'mediapipe-21': [[0, 1, 2, 3, 4], ...[5, 9, 13, 17].map((s) => [0, s, s + 1, s + 2, s + 3])],
  'webxr-25': [[0, 1, 2, 3, 4], ...[5, 10, 15, 20].map((s) => [0, s, s + 1, s + 2, s + 3, s + 4])],
};
const POINTS = { 'mediapipe-21': 21, 'webxr-25': 25 };
const PALM = { 'mediapipe-21': [0, 5, 9, 17], 'webxr-25': [0, 6, 11, 21] }; // wrist, index, middle, pinky knuckles
let dropped = null; // a landmark clip from a file: {layout, side, fps, positions}

/** The clip to stream: a dropped file's, else the last retarget's source hand (its joints as landmarks). */
function liveClip() {
  if (dropped) return { ...dropped, fromFile: true };
  if (!current) throw new ApiError(0, 'retarget a motion first (its source hand plays as landmarks), or pick a landmark clip file');
  const [side] = current.pairs[Number($('hand-pair').value) || 0];
  const positions = [];
  for (let k = 0; k < current.frames; k += 1) {
    views.source.setTime(k / current.fps);
    const joints = views.source.positions(side);
    if (joints.some((p) => !p)) throw new ApiError(0, 'the source hand has no tip nodes, so it has no 21 landmarks: pick a landmark clip file');
    positions.push(joints.map((p) => [p.x, p.y, p.z]));
  }
  return { layout: 'mediapipe-21', side, fps: current.fps, positions, fromFile: false };
}

function readClip(text) {
  const data = JSON.parse(text);
  const clip = data.source_landmarks ?? data;
  if (!POINTS[clip.layout]) throw new ApiError(0, `the clip's "layout" must be "mediapipe-21" or "webxr-25" (got ${JSON.stringify(clip.layout)})`);
  if (!SIDES.includes(clip.side)) throw new ApiError(0, 'the clip needs "side": "left" or "right"');
  const positions = (clip.positions ?? []).filter((f) => Array.isArray(f));
  if (!positions.length) throw new ApiError(0, 'the clip has no frames in "positions"');
  return { layout: clip.layout, side: clip.side, fps: Number(clip.fps) || 30, positions };
}

async function pickClip() {
  const file = $('landmark-file').files?.[0];
  if (!file) return;
  dropped = readClip(await file.text());
  $('landmark-file').value = '';
  setState(hook.state === 'busy' ? 'idle' : hook.state, `landmark clip: ${dropped.positions.length} frames (${dropped.layout}, ${dropped.side}); press Play live`);
}

function streamUrl() {
  const url = new URL('v1/stream', base);
  url.protocol = url.protocol === 'https:' ? 'wss:' : 'ws:';
  return url;
}

function percentile(values, p) {
  const sorted = [...values].sort((a, b) => a - b);
  return sorted.length ? sorted[Math.min(sorted.length - 1, Math.round((p / 100) * (sorted.length - 1)))] : NaN;
}

async function playLive() {
  const dstId = $('target-rig').value;
  const dst = rig(dstId);
  if (!dst) throw new ApiError(0, 'pick (or upload) a target rig');
  const clip = liveClip();
  const targetSides = sides(dst);
  const d = targetSides.includes(clip.side) ? clip.side : targetSides.length === 1 ? targetSides[0] : null;
  if (!d) throw new ApiError(0, `the target has no hand to take a ${clip.side} hand`);
  setState('busy', 'opening the stream…');
  clock.playing = false;
  $('play').textContent = 'Play';
  const hands = new Map(targetSides.map((s) => [s, handNodes(dst.hands[s])]));
  if (!current || current.dstId !== dstId) {
    if (dst.format === 'fbx') throw new ApiError(0, 'an FBX target is shown from a retarget’s GLB: press Retarget once first');
    await views.result.load(await api.rigFile(dstId), hands);
    views.result.frame(d);
  }
  if (clip.fromFile) views.source.clear();
  $('cap-source').textContent = `source: ${clip.fromFile ? 'landmark clip' : 'the source hand'} as ${clip.layout} landmarks (${clip.side}) — live`;
  $('cap-result').textContent = `result: ${dst.name} — mode ${fast(mode()) ? `${mode()} (fast)` : mode()}, live through /v1/stream`;
  views.result.holdAnimation(true);
  const m = mode();
  const key = keyInput.value.trim();
  const start = {
    target_rig: dstId,
    source: { landmarks: { layout: clip.layout, side: clip.side } },
    fps: clip.fps,
    mode: m,
    hands: { [clip.side]: d },
    ...(fast(m) ? { semantic_refinement: false } : {}),
    ...(key ? { api_key: key } : {}),
  };
  const stats = { sent: 0, answered: 0, dropped: 0, errors: 0, latencies: [], frames: clip.positions.length, done: false, moved: false, clip };
  hook.live = stats;
  const sentAt = [];
  let first = null;
  await new Promise((resolve, reject) => {
    const ws = new WebSocket(streamUrl());
    let timer = null;
    let problem = null;
    const finish = () => {
      clearInterval(timer);
      stats.done = true;
      ws.close(1000, 'done');
      resolve();
    };
    const sendNext = () => {
      const k = stats.sent;
      if (k >= clip.positions.length) return clearInterval(timer);
      sentAt[k] = performance.now();
      ws.send(JSON.stringify({ seq: k, positions: clip.positions[k] }));
      stats.sent += 1;
      if (clip.fromFile) views.source.showPoints(clip.positions[k], CHAINS[clip.layout], PALM[clip.layout], clip.side);
      else {
        views.source.setTime(k / clip.fps);
        views.source.updateMarkers();
      }
    };
    ws.addEventListener('open', () => ws.send(JSON.stringify(start)));
    ws.addEventListener('message', (event) => {
      const msg = JSON.parse(event.data);
      if (msg.type === 'ready') {
        setState('busy', `live: streaming ${clip.positions.length} frames at ${clip.fps} fps…`);
        timer = setInterval(sendNext, 1000 / clip.fps);
        sendNext();
        return;
      }
      if (msg.type === 'error') {
        problem = msg;
        return;
      }
      if (msg.dropped) stats.dropped += 1;
      else if (msg.error) stats.errors += 1;
      else {
        stats.answered += 1;
        stats.latencies.push(performance.now() - sentAt[msg.seq]);
        views.result.pose(msg.rotations, msg.translations);
        const q = JSON.stringify(msg.rotations);
        if (first === null) first = q;
        else if (q !== first) stats.moved = true;
      }
      if (stats.answered + stats.dropped + stats.errors >= clip.positions.length) finish();
    });
    ws.addEventListener('close', (event) => {
      clearInterval(timer);
      if (stats.done) return;
      const detail = problem ? `${problem.title}: ${problem.detail}` : `the stream closed (${event.code}${event.reason ? `: ${event.reason}` : ''})`;
      reject(new ApiError(problem?.status ?? 0, detail, problem));
    });
  }).finally(() => views.result.holdAnimation(false));
  const p50 = percentile(stats.latencies, 50);
  const p99 = percentile(stats.latencies, 99);
  setState(
    'ready',
    `live: ${stats.frames} frames at ${clip.fps} fps through /v1/stream — ${stats.answered} answered, ${stats.dropped} dropped` +
      `${stats.errors ? `, ${stats.errors} not retargeted` : ''}; send → answer p50 ${p50.toFixed(1)} ms, p99 ${p99.toFixed(1)} ms`,
  );
}

function guarded(fn) {
  return (...args) => Promise.resolve().then(() => fn(...args)).catch(fail);
}

async function upload(input, which) {
  const file = input.files?.[0];
  if (!file) return;
  setState('busy', `registering ${file.name}…`);
  const registered = await api.uploadRig(file);
  input.value = '';
  await refreshRigs(
    which === 'source' ? registered.id : undefined,
    which === 'target' ? registered.id : undefined,
  );
  const w = registered.warnings?.length ? ` (${registered.warnings.length} warning(s): ${registered.warnings[0]})` : '';
  setState('idle', `registered ${registered.name}${w}`);
}

async function init() {
  poses = await (await fetch(new URL('preview/assets/poses.json', base))).json();
  await refreshRigs();
  const q = new URLSearchParams(window.location.search);
  if (q.get('source') || q.get('target')) {
    await refreshRigs(q.get('source') ?? undefined, q.get('target') ?? undefined);
  }
  if (q.get('motion')) $('motion').value = q.get('motion');
  if (q.get('target_animation')) $('target-animation').value = q.get('target_animation');
  const qm = q.get('mode');
  if (qm) document.querySelectorAll('input[name="mode"]').forEach((r) => (r.checked = r.value === qm));
  $('fast').checked = q.get('fast') === '1';
  setState('idle', rigs.length ? '' : 'No rigs registered yet: upload a source and a target rig.');
  if (q.get('autorun')) await run();
}

$('source-rig').addEventListener('change', guarded(refreshMotions));
$('target-rig').addEventListener('change', refreshTargetAnimations);
$('source-file').addEventListener('change', guarded(() => upload($('source-file'), 'source')));
$('target-file').addEventListener('change', guarded(() => upload($('target-file'), 'target')));
$('run').addEventListener('click', guarded(run));
$('live').addEventListener('click', guarded(playLive));
$('landmark-file').addEventListener('change', guarded(pickClip));
document.querySelectorAll('input[name="mode"], #fast').forEach((r) =>
  r.addEventListener('change', guarded(() => (current ? run() : undefined))),
);
$('play').addEventListener('click', () => {
  clock.playing = !clock.playing;
  clock.last = performance.now();
  $('play').textContent = clock.playing ? 'Pause' : 'Play';
});
$('scrub').addEventListener('input', () => {
  if (!current) return;
  clock.playing = false;
  $('play').textContent = 'Play';
  clock.t = timeOf(Number($('scrub').value));
  showTime(clock.t);
});
$('clay').addEventListener('change', () => {
  for (const v of Object.values(views)) v.setClay($('clay').checked);
});
$('hand-pair').addEventListener('change', () => current && frameCameras(Number($('hand-pair').value)));

requestAnimationFrame(loop);
guarded(init)();
