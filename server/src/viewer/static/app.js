// The Pommerman viewer: one page, routed by its path. Plain JS, no build step.
// Pages: /viewer/ladder (leaderboard), /viewer/ladder/entrants/NAME, /viewer/matches,
// /viewer/match/ID (live through /spectate/ID, or the replay), /viewer/agents,
// /viewer/play (a person plays with the keyboard against hosted agents).
'use strict';

const app = document.getElementById('app');
const CELL = 40;
const ITEM = { passage: 0, rigid: 1, wood: 2, bomb: 3, flames: 4, fog: 5, extraBomb: 6, incrRange: 7, kick: 8 };
const TEAM_COLOURS = ['#c0392b', '#2c6bd6'];

function esc(s) {
  return String(s).replace(/[&<>"']/g, (c) => ({ '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;', "'": '&#39;' })[c]);
}
function fmt(x, d = 2) { return typeof x === 'number' ? x.toFixed(d) : '-'; }
function when(ms) { return ms ? new Date(ms).toLocaleString() : '-'; }
async function getJson(url) {
  const r = await fetch(url, { headers: { Accept: 'application/json' } });
  const body = await r.json().catch(() => ({}));
  if (!r.ok) throw new Error(body.error || `${url}: HTTP ${r.status}`);
  return body;
}
function wsUrl(path) {
  return (location.protocol === 'https:' ? 'wss://' : 'ws://') + location.host + path;
}
function entrantLink(name) {
  return `<a href="/viewer/ladder/entrants/${encodeURIComponent(name)}">${esc(name)}</a>`;
}
function matchLink(id) { return `<a href="/viewer/match/${encodeURIComponent(id)}">${esc(id)}</a>`; }

// ---------------------------------------------------------------- the board

// Draws a view ({size, board: ids row by row, agents, bombs, flames}) on `canvas`.
function drawBoard(canvas, v) {
  const n = v.size;
  canvas.width = canvas.height = n * CELL;
  const g = canvas.getContext('2d');
  for (let r = 0; r < n; r++) {
    for (let c = 0; c < n; c++) {
      const id = v.board[r * n + c];
      const x = c * CELL, y = r * CELL;
      g.fillStyle = id === ITEM.rigid ? '#4a4a4a' : id === ITEM.wood ? '#a0703c' : id === ITEM.fog ? '#9a9a9a' : '#ece8dc';
      g.fillRect(x, y, CELL, CELL);
      g.strokeStyle = 'rgba(0,0,0,0.12)';
      g.strokeRect(x + 0.5, y + 0.5, CELL - 1, CELL - 1);
      if (id === ITEM.wood) {
        g.strokeStyle = '#7a5229';
        g.strokeRect(x + 5.5, y + 5.5, CELL - 11, CELL - 11);
      } else if (id === ITEM.flames) {
        g.fillStyle = '#ff8c1a';
        g.fillRect(x + 2, y + 2, CELL - 4, CELL - 4);
        g.fillStyle = '#ffd84d';
        g.fillRect(x + 10, y + 10, CELL - 20, CELL - 20);
      } else if (id >= ITEM.extraBomb && id <= ITEM.kick) {
        const label = { 6: '+B', 7: 'R', 8: 'K' }[id];
        g.fillStyle = { 6: '#5b7cfa', 7: '#e6b800', 8: '#27ae60' }[id];
        g.beginPath();
        g.arc(x + CELL / 2, y + CELL / 2, CELL / 3, 0, 2 * Math.PI);
        g.fill();
        g.fillStyle = '#fff';
        g.font = 'bold 13px sans-serif';
        g.textAlign = 'center';
        g.textBaseline = 'middle';
        g.fillText(label, x + CELL / 2, y + CELL / 2 + 1);
      }
    }
  }
  for (const b of v.bombs || []) {
    const x = b.col * CELL + CELL / 2, y = b.row * CELL + CELL / 2;
    g.fillStyle = '#111';
    g.beginPath();
    g.arc(x, y, CELL / 2.8, 0, 2 * Math.PI);
    g.fill();
    g.fillStyle = b.life <= 3 ? '#ff5a36' : '#fff';
    g.font = 'bold 14px sans-serif';
    g.textAlign = 'center';
    g.textBaseline = 'middle';
    g.fillText(String(b.life), x, y + 1);
  }
  for (const a of v.agents || []) {
    if (!a.alive) continue;
    const x = a.col * CELL + CELL / 2, y = a.row * CELL + CELL / 2;
    g.fillStyle = TEAM_COLOURS[a.seat % 2];
    g.strokeStyle = '#fff';
    g.lineWidth = 2;
    g.beginPath();
    g.arc(x, y, CELL / 2.6, 0, 2 * Math.PI);
    g.fill();
    g.stroke();
    g.lineWidth = 1;
    g.fillStyle = '#fff';
    g.font = 'bold 15px sans-serif';
    g.textAlign = 'center';
    g.textBaseline = 'middle';
    g.fillText(String(a.seat), x, y + 1);
  }
  canvas.dataset.step = String(v.step);
}

// The seats beside the board; in radio games each with the words it sent last
// (`v.radio`, [w1, w2] per seat; 0 0 is silence), which its teammate sees next.
function agentsList(v, seats) {
  const said = (seat) => {
    const m = v.radio && v.radio[seat];
    if (!m) return '';
    const text = m[0] === 0 && m[1] === 0 ? 'silent' : `says ${m[0]} ${m[1]}`;
    return ` <span class="radio" data-seat="${seat}">· ${text}</span>`;
  };
  return '<ul>' + (v.agents || []).map((a) => `<li class="team${a.seat % 2}">seat ${a.seat}` +
    (seats && seats[a.seat] ? ` (${esc(seats[a.seat])})` : '') +
    `: ${a.alive ? `ammo ${a.ammo}, blast ${a.blast}${a.kick ? ', kick' : ''}` : 'dead'}${said(a.seat)}</li>`).join('') + '</ul>';
}

// ---------------------------------------------------------------- pages

async function leaderboard() {
  const l = await getJson('/ladder');
  const rows = l.entrants.map((e, i) => `<tr data-entrant="${esc(e.name)}"><td class="num">${i + 1}</td>` +
    `<td>${entrantLink(e.name)}</td><td>${esc(e.kind)}${e.kind === 'remote' ? (e.connected ? ' (connected)' : '') : ''}</td>` +
    `<td class="num">${fmt(e.score)}</td><td class="num">${fmt(e.rating)}</td><td class="num">${fmt(e.uncertainty)}</td>` +
    `<td class="num">${e.games}</td><td class="num">${e.wins}</td><td class="num">${e.losses}</td><td class="num">${e.ties}</td></tr>`).join('');
  const recent = l.recent.map((m) => `<tr><td>${matchLink(m.match_id)}</td>` +
    `<td class="team0">${esc(m.sides[0])}</td><td class="team1">${esc(m.sides[1])}</td>` +
    `<td>${m.result === 'tie' ? 'tie' : m.result === 'side0' ? esc(m.sides[0]) + ' won' : esc(m.sides[1]) + ' won'}</td>` +
    `<td class="num">${m.steps ?? '-'}</td></tr>`).join('');
  app.innerHTML = `<h1>Ladder</h1>
    <p>${l.matches} ladder matches recorded; ${l.running} running (concurrency ${l.concurrency}).
    Ratings: Weng-Lin; score = rating − 3 × uncertainty.</p>
    <table id="leaderboard"><thead><tr><th class="num">#</th><th>entrant</th><th>kind</th><th class="num">score</th>
    <th class="num">rating</th><th class="num">uncertainty</th><th class="num">games</th><th class="num">wins</th>
    <th class="num">losses</th><th class="num">ties</th></tr></thead><tbody>${rows}</tbody></table>
    <h2>Recent ladder matches</h2>
    <table id="recent"><thead><tr><th>match</th><th>side 0 (seats 0, 2)</th><th>side 1 (seats 1, 3)</th><th>result</th><th class="num">steps</th></tr></thead>
    <tbody>${recent}</tbody></table>`;
}

async function entrantPage(name) {
  const e = await getJson('/ladder/entrants/' + encodeURIComponent(name));
  const rows = e.history.map((h) => `<tr><td>${matchLink(h.match_id)}</td><td>${entrantLink(h.opponent)}</td>` +
    `<td class="team${h.side}">side ${h.side}</td><td class="${h.outcome}">${h.outcome}</td>` +
    `<td class="num">${fmt(h.rating_before)} → ${fmt(h.rating_after)}</td><td class="num">${h.steps ?? '-'}</td>` +
    `<td><a href="${esc(h.replay)}">replay JSON</a></td><td>${when(h.finished_at_ms)}</td></tr>`).join('');
  app.innerHTML = `<h1>${esc(e.name)}</h1>
    <p>${esc(e.kind)}${e.agent ? ` — agent <code>${esc(e.agent)}</code> version <code>${esc(e.version)}</code>` : ''}.
    Rating ${fmt(e.rating)} ± ${fmt(e.uncertainty)} (score ${fmt(e.score)}); ${e.games} games: ${e.wins} wins, ${e.losses} losses, ${e.ties} ties.</p>
    <table id="history"><thead><tr><th>match</th><th>opponent</th><th>side</th><th>outcome</th><th class="num">rating</th>
    <th class="num">steps</th><th>replay</th><th>finished</th></tr></thead><tbody>${rows}</tbody></table>`;
}

async function matchesPage() {
  const { matches } = await getJson('/matches?limit=100');
  const row = (m) => `<tr data-status="${esc(m.status)}"><td>${matchLink(m.id)}</td><td>${esc(m.source)}</td><td>${esc(m.status)}` +
    `${m.step !== undefined ? ' (step ' + m.step + ')' : ''}</td><td>${m.seats.map((s, i) => `<span class="team${i % 2}">${esc(s)}</span>`).join(', ')}</td>` +
    `<td>${esc(m.result ?? '-')}${m.winners && m.winners.length ? ' ' + esc(m.winners.join(',')) : ''}</td><td class="num">${m.steps ?? '-'}</td><td>${when(m.created_at_ms)}</td></tr>`;
  const live = matches.filter((m) => m.status === 'running');
  const head = '<thead><tr><th>match</th><th>source</th><th>status</th><th>seats</th><th>result</th><th class="num">steps</th><th>created</th></tr></thead>';
  app.innerHTML = `<h1>Live matches</h1><table id="live">${head}<tbody>${live.map(row).join('')}</tbody></table>
    <h1>Recent matches</h1><table id="matches">${head}<tbody>${matches.map(row).join('')}</tbody></table>`;
}

async function agentsPage() {
  const { agents } = await getJson('/agents');
  app.innerHTML = `<h1>Hosted agents</h1><table id="agents"><thead><tr><th>agent</th><th>kind</th><th>version</th><th></th></tr></thead><tbody>` +
    agents.map((a) => `<tr><td><code>${esc(a.name)}</code></td><td>${esc(a.kind)}</td><td><code>${esc(a.version)}</code></td>` +
      `<td><a href="/viewer/play?agent=${encodeURIComponent(a.name)}">play against it</a></td></tr>`).join('') + '</tbody></table>';
}

function matchShell(m) {
  app.innerHTML = `<h1>Match ${esc(m ? m.id : '')}</h1>
    <p id="summary">${m ? `${esc(m.env)}, ${esc(m.source)}, seats ${m.seats.map((s, i) => `<span class="team${i % 2}">${esc(s)}</span>`).join(', ')}` : ''}</p>
    <div class="board-wrap"><div><canvas id="board" width="440" height="440"></canvas>
    <div class="controls" id="controls"></div></div>
    <div class="side"><p>Step <span id="step">-</span> · <span id="status" class="status"></span></p><div id="agents"></div></div></div>`;
}

async function matchPage(id) {
  let m = null;
  try { m = await getJson('/matches/' + encodeURIComponent(id)); } catch (e) { /* shown below */ }
  matchShell(m);
  if (!m) { document.getElementById('status').textContent = `no match '${id}'`; return; }
  if (m.status === 'running') return live(m);
  if (m.status === 'finished') return replay(m);
  document.getElementById('status').textContent = m.status;
}

function live(m) {
  const canvas = document.getElementById('board');
  const status = document.getElementById('status');
  status.textContent = 'live';
  const ws = new WebSocket(wsUrl('/spectate/' + encodeURIComponent(m.id)));
  ws.onmessage = (ev) => {
    const msg = JSON.parse(ev.data);
    if (msg.type === 'state') {
      drawBoard(canvas, msg.state);
      document.getElementById('step').textContent = msg.state.step;
      document.getElementById('agents').innerHTML = agentsList(msg.state, m.seats);
    } else if (msg.type === 'end') {
      const f = msg.match;
      status.textContent = f ? `${f.status}: ${f.result ?? ''} ${f.winners ? 'winners ' + f.winners.join(',') : ''} — replay below` : 'over';
      ws.close();
      if (f && f.status === 'finished') setTimeout(() => replay(f), 300);
    } else if (msg.type === 'error') {
      status.textContent = msg.error;
    }
  };
}

async function replay(m) {
  const status = document.getElementById('status');
  const data = await getJson('/replays/' + encodeURIComponent(m.id) + '/states');
  const states = data.states;
  const canvas = document.getElementById('board');
  status.textContent = `replay: ${data.result}${data.winners.length ? ', winners ' + data.winners.join(',') : ''}`;
  const controls = document.getElementById('controls');
  controls.innerHTML = `<button id="back" title="step back">◀</button><button id="play">play</button>
    <button id="fwd" title="step forward">▶</button>
    <input id="slider" type="range" min="0" max="${states.length - 1}" value="0">
    <label>speed <select id="speed"><option value="0.25">¼×</option><option value="1" selected>1×</option>
    <option value="2">2×</option><option value="4">4×</option><option value="10">10×</option></select></label>`;
  const slider = document.getElementById('slider');
  const play = document.getElementById('play');
  let at = 0, timer = null;
  const show = (i) => {
    at = Math.max(0, Math.min(states.length - 1, i));
    slider.value = String(at);
    drawBoard(canvas, states[at]);
    document.getElementById('step').textContent = states[at].step;
    document.getElementById('agents').innerHTML = agentsList(states[at], data.agents);
  };
  const stop = () => { clearInterval(timer); timer = null; play.textContent = 'play'; };
  const start = () => {
    const speed = Number(document.getElementById('speed').value);
    clearInterval(timer);
    timer = setInterval(() => { if (at >= states.length - 1) stop(); else show(at + 1); }, 100 / speed);
    play.textContent = 'pause';
  };
  play.onclick = () => (timer ? stop() : start());
  document.getElementById('speed').onchange = () => { if (timer) start(); };
  document.getElementById('back').onclick = () => { stop(); show(at - 1); };
  document.getElementById('fwd').onclick = () => { stop(); show(at + 1); };
  slider.oninput = () => { stop(); show(Number(slider.value)); };
  show(0);
}

// ---------------------------------------------------------------- playing

const KEYS = { ArrowUp: 1, ArrowDown: 2, ArrowLeft: 3, ArrowRight: 4, ' ': 5, Spacebar: 5 };

// An observation (the reference's dict, as the WebSocket protocol sends it) as a view.
function obsView(o, step) {
  const n = o.board.length;
  const board = o.board.flat();
  const bombs = [];
  const agents = [];
  for (let r = 0; r < n; r++) {
    for (let c = 0; c < n; c++) {
      const life = o.bomb_life[r][c];
      if (life > 0) bombs.push({ row: r, col: c, life: Math.round(life), blast: o.bomb_blast_strength[r][c] });
      const id = o.board[r][c];
      if (id >= 10 && id <= 13) agents.push({ seat: id - 10, alive: true, row: r, col: c, ammo: '?', blast: '?' });
    }
  }
  return { size: n, board, bombs, agents, flames: [], step };
}

async function gunzip(buf) {
  const stream = new Blob([buf]).stream().pipeThrough(new DecompressionStream('gzip'));
  return new Response(stream).text();
}

async function playPage() {
  const params = new URLSearchParams(location.search);
  const { agents } = await getJson('/agents');
  const chosen = params.get('agent') || 'static';
  app.innerHTML = `<h1>Play</h1>
    <p>You play seat 0 (red) against three hosted agents. Keys: <kbd>←</kbd> <kbd>↑</kbd> <kbd>→</kbd> <kbd>↓</kbd> move,
    <kbd>space</kbd> lays a bomb; with no key a step plays Stop.</p>
    <div class="controls"><label>against <select id="opponent">${agents.map((a) =>
      `<option ${a.name === chosen ? 'selected' : ''}>${esc(a.name)}</option>`).join('')}</select></label>
    <label>ms per step <input id="pace" type="number" min="100" max="5000" value="${esc(params.get('pace') || 500)}"></label>
    <button id="start">start</button></div>
    <div class="board-wrap"><canvas id="board" width="440" height="440"></canvas>
    <div class="side"><p>Step <span id="step">-</span> · <span id="status" class="status">not started</span></p>
    <p>You are at <span id="me">-</span>; ammo <span id="ammo">-</span>, blast <span id="blast">-</span></p></div></div>`;
  document.getElementById('start').onclick = () => startPlaying(
    document.getElementById('opponent').value, Number(document.getElementById('pace').value) || 500);
}

function startPlaying(agent, pace) {
  const status = document.getElementById('status');
  const canvas = document.getElementById('board');
  // The per-move deadline relaxed for a person (a room option): the page answers within
  // `pace` ms, the server waits up to deadline_ms.
  const deadline = Math.min(60000, Math.max(2000, pace * 4));
  const ws = new WebSocket(wsUrl('/'));
  ws.binaryType = 'arraybuffer';
  let playerId = null, matchId = null, turn = null, timer = null, queued = null, steps = 0;
  const send = (act) => {
    if (turn === null) return;
    ws.send(JSON.stringify({ intent: 5, player_id: playerId, act, match_id: matchId, turn_id: turn }));
    turn = null;
    queued = null;
    clearTimeout(timer);
  };
  document.onkeydown = (ev) => {
    const act = KEYS[ev.key];
    if (act === undefined) return;
    ev.preventDefault();
    if (turn !== null) send(act); else queued = act;
  };
  let chain = Promise.resolve();
  ws.onopen = () => ws.send(JSON.stringify({ intent: 3, room: `vs:${agent}?deadline_ms=${deadline}` }));
  ws.onmessage = (ev) => {
    chain = chain.then(async () => {
      if (typeof ev.data === 'string') {
        const m = JSON.parse(ev.data);
        if (m.intent === 13) { playerId = m.player_id; status.textContent = 'waiting for the match'; }
        else if (m.intent === 4) { matchId = m.match_id; status.textContent = 'playing'; }
        else if (m.intent === 6) {
          status.textContent = m.reward > 0 ? 'you won' : m.reward < 0 ? 'you lost' : 'a tie';
          status.dataset.over = 'true';
          document.onkeydown = null;
          ws.close();
        } else if (m.intent === 11) status.textContent = 'refused: ' + (m.error || '');
        else if (m.intent === 12) status.textContent = 'the server is full';
        return;
      }
      const frame = JSON.parse(await gunzip(ev.data));
      if (frame.d) { status.textContent = 'you are dead; the match goes on'; return; }
      const o = frame.o;
      steps += 1;
      drawBoard(canvas, obsView(o, steps));
      document.getElementById('step').textContent = steps;
      document.getElementById('me').textContent = o.position.join(',');
      document.getElementById('ammo').textContent = o.ammo;
      document.getElementById('blast').textContent = o.blast_strength;
      turn = frame.i;
      if (queued !== null) send(queued);
      else timer = setTimeout(() => send(0), pace);
    });
  };
  ws.onclose = () => { if (!status.dataset.over) status.textContent += ' (disconnected)'; };
}

// ---------------------------------------------------------------- routing

async function route() {
  const path = decodeURIComponent(location.pathname.replace(/^\/viewer/, '').replace(/\/+$/, ''));
  try {
    let m;
    if (path === '' || path === '/ladder') await leaderboard();
    else if ((m = path.match(/^\/ladder\/entrants\/(.+)$/))) await entrantPage(m[1]);
    else if (path === '/matches') await matchesPage();
    else if ((m = path.match(/^\/match\/(.+)$/))) await matchPage(m[1]);
    else if (path === '/agents') await agentsPage();
    else if (path === '/play') await playPage();
    else app.innerHTML = `<p class="error">No page ${esc(path)}.</p>`;
  } catch (e) {
    app.innerHTML = `<p class="error">${esc(e.message)}</p>`;
  }
  document.body.dataset.ready = 'true';
}

route();
