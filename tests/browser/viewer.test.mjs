// The web viewer in a real browser: headless Chromium (Debian's `chromium`, at
// CHROMIUM or /usr/bin/chromium) driven by Playwright (`playwright-core`, which downloads
// no browser), against the real server binary (POMMER_SERVER_BIN, or
// target/release/server) on a free loopback port with its own data directory and the
// ladder on. Screenshots go to target/browser-artifacts/.
//
//   cargo build --release -p server && (cd tests/browser && npm ci && npm test)

import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { spawn } from 'node:child_process';
import { mkdtempSync, mkdirSync, rmSync } from 'node:fs';
import { createServer } from 'node:net';
import { tmpdir } from 'node:os';
import { join, resolve, dirname } from 'node:path';
import { fileURLToPath } from 'node:url';
import { chromium } from 'playwright-core';

const REPO = resolve(dirname(fileURLToPath(import.meta.url)), '..', '..');
const BIN = process.env.POMMER_SERVER_BIN || join(REPO, 'target', 'release', 'server');
const ARTIFACTS = process.env.BROWSER_ARTIFACTS || join(REPO, 'target', 'browser-artifacts');
const CHROMIUM = process.env.CHROMIUM || '/usr/bin/chromium';

let server, base, browser, dataDir;

function freePort() {
  return new Promise((ok, fail) => {
    const s = createServer();
    s.on('error', fail);
    s.listen(0, '127.0.0.1', () => { const { port } = s.address(); s.close(() => ok(port)); });
  });
}
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

async function json(path, init) {
  const r = await fetch(base + path, init);
  const body = await r.json();
  assert.ok(r.ok, `${path}: ${r.status} ${JSON.stringify(body)}`);
  return body;
}

async function until(what, fn, ms = 30000) {
  const end = Date.now() + ms;
  for (;;) {
    const v = await fn();
    if (v) return v;
    if (Date.now() > end) throw new Error(`timed out waiting for ${what}`);
    await sleep(100);
  }
}

before(async () => {
  mkdirSync(ARTIFACTS, { recursive: true });
  dataDir = mkdtempSync(join(tmpdir(), 'pommer-browser-'));
  const port = await freePort();
  base = `http://127.0.0.1:${port}`;
  server = spawn(BIN, ['--bind', `127.0.0.1:${port}`, '--data-dir', join(dataDir, 'data'),
    '--policies', join(dataDir, 'policies'), '--ladder-concurrency', '1',
    '--ladder-agents', 'static,simple,smart_simple', '--ladder-step-ms', '2'],
  { stdio: ['ignore', 'inherit', 'inherit'], env: { ...process.env, RUST_LOG: 'warn' } });
  server.on('exit', (code) => { if (code !== null && code !== 0) console.error(`server exited ${code}`); });
  await until('the server', async () => { try { return (await fetch(base + '/healthz')).ok; } catch { return false; } });
  browser = await chromium.launch({ executablePath: CHROMIUM, args: ['--no-sandbox'] });
});

after(async () => {
  if (browser) await browser.close();
  if (server) server.kill('SIGTERM');
  if (dataDir) rmSync(dataDir, { recursive: true, force: true });
});

async function page() {
  const p = await browser.newPage({ viewport: { width: 1100, height: 800 } });
  p.on('pageerror', (e) => { throw e; });
  return p;
}

const stepOf = async (p) => Number(await p.textContent('#step'));

test('the leaderboard shows the entrants after ladder matches', async () => {
  await until('3 ladder matches', async () => (await json('/ladder')).matches >= 3);
  const p = await page();
  await p.goto(base + '/viewer/ladder');
  await p.waitForSelector('#leaderboard tbody tr');
  const names = await p.$$eval('#leaderboard tbody tr', (rows) => rows.map((r) => r.dataset.entrant));
  assert.deepEqual([...names].sort(), ['simple', 'smart_simple', 'static']);
  const recent = await p.$$eval('#recent tbody tr', (rows) => rows.length);
  assert.ok(recent >= 3, `${recent} recent matches`);
  await p.screenshot({ path: join(ARTIFACTS, 'leaderboard.png'), fullPage: true });
  // The same page at /ladder for a browser, and an entrant's page with its history.
  await p.goto(base + '/ladder');
  await p.waitForSelector('#leaderboard tbody tr');
  await p.click('#leaderboard a[href$="/static"]');
  await p.waitForSelector('#history tbody tr');
  assert.match(await p.textContent('h1'), /static/);
  await p.screenshot({ path: join(ARTIFACTS, 'entrant.png'), fullPage: true });
  await p.close();
});

test('a live match advances on the page', async () => {
  const m = await json('/matches', {
    method: 'POST', headers: { 'content-type': 'application/json' },
    body: JSON.stringify({ seats: ['simple', 'static', 'simple', 'static'], seed: 11, step_ms: 60 }),
  });
  const p = await page();
  await p.goto(`${base}/viewer/match/${m.id}`);
  await p.waitForFunction(() => document.getElementById('status')?.textContent === 'live');
  await p.waitForFunction(() => Number(document.getElementById('step')?.textContent) > 0);
  const first = await stepOf(p);
  await sleep(800);
  const later = await stepOf(p);
  assert.ok(later > first, `step ${first} then ${later}`);
  assert.ok(Number(await p.getAttribute('#board', 'data-step')) >= later, 'the board is drawn');
  await p.screenshot({ path: join(ARTIFACTS, 'live.png'), fullPage: true });
  // It is listed among the live matches.
  const list = await page();
  await list.goto(base + '/viewer/matches');
  await list.waitForSelector('#live tbody tr');
  assert.ok((await list.textContent('#live')).includes(m.id));
  await list.close();
  await p.close();
});

test('a replay steps forward and back, and plays', async () => {
  const { recent } = await json('/ladder');
  const long = [];
  for (const r of recent) if (r.steps >= 30) long.push(r);
  assert.ok(long.length > 0, 'a ladder match of 30 steps or more');
  const id = long[0].match_id;
  const p = await page();
  await p.goto(`${base}/viewer/match/${id}`);
  await p.waitForSelector('#slider');
  assert.equal(await stepOf(p), 0);
  for (let i = 0; i < 3; i++) await p.click('#fwd');
  assert.equal(await stepOf(p), 3);
  await p.click('#back');
  assert.equal(await stepOf(p), 2);
  await p.$eval('#slider', (s) => { s.value = '25'; s.dispatchEvent(new Event('input')); });
  assert.equal(await stepOf(p), 25);
  assert.equal(await p.getAttribute('#board', 'data-step'), '25');
  await p.screenshot({ path: join(ARTIFACTS, 'replay.png'), fullPage: true });
  await p.selectOption('#speed', '4');
  await p.click('#play');
  await p.waitForFunction(() => Number(document.getElementById('step').textContent) > 30);
  await p.click('#play');
  const paused = await stepOf(p);
  await sleep(300);
  assert.equal(await stepOf(p), paused, 'paused');
  await p.close();
});

test('a radio match shows what each seat said beside the board', async () => {
  const m = await json('/matches', {
    method: 'POST', headers: { 'content-type': 'application/json' },
    body: JSON.stringify({ env: 'radio', seats: ['talker', 'simple', 'talker', 'simple'], seed: 5 }),
  });
  await until('the radio match to end', async () => (await json(`/matches/${m.id}`)).status === 'finished');
  const p = await page();
  await p.goto(`${base}/viewer/match/${m.id}`);
  await p.waitForSelector('#slider');
  // Step 0: nobody has said anything yet.
  assert.equal(await p.textContent('.radio[data-seat="0"]'), '· silent');
  await p.click('#fwd');
  const { states } = await json(`/replays/${m.id}/states`);
  const words = states[1].radio;
  // The talkers' words of step 1, as the replay's states hold them; SimpleAgent is silent.
  assert.equal(await p.textContent('.radio[data-seat="0"]'), `· says ${words[0][0]} ${words[0][1]}`);
  assert.equal(await p.textContent('.radio[data-seat="1"]'), '· silent');
  await p.screenshot({ path: join(ARTIFACTS, 'radio.png'), fullPage: true });
  await p.close();
});

test('the keyboard player moves', async () => {
  const p = await page();
  await p.goto(`${base}/viewer/play?agent=static&pace=400`);
  await p.click('#start');
  await p.waitForFunction(() => document.getElementById('me').textContent !== '-');
  const start = await p.textContent('#me');
  const moved = async (key) => {
    const before = await p.textContent('#me');
    const step = await stepOf(p);
    await p.keyboard.press(key);
    await p.waitForFunction((s) => Number(document.getElementById('step').textContent) > s, step);
    return (await p.textContent('#me')) !== before;
  };
  // Seat 0 starts in a corner whose two neighbours are cleared.
  let any = false;
  for (const key of ['ArrowDown', 'ArrowRight', 'ArrowUp', 'ArrowLeft']) any = (await moved(key)) || any;
  assert.ok(any, `stayed at ${start}`);
  await p.keyboard.press(' ');
  await p.waitForFunction(() => Number(document.getElementById('ammo').textContent) === 0, null, { timeout: 5000 });
  await p.screenshot({ path: join(ARTIFACTS, 'play.png'), fullPage: true });
  const matches = (await json('/matches?limit=20')).matches.filter((m) => m.source === 'vs');
  assert.ok(matches.length >= 1);
  assert.ok(matches[0].deadline_ms >= 2000, `deadline ${matches[0].deadline_ms}`);
  await p.close();
});
