// Open the coordinator's web view in headless Chromium, watch it and report what it saw.
//   node page.js URL SCREENSHOT [--replay | --keep-serving] [--timeout SECONDS]
// Prints one JSON object: the page's #status data attributes at the first sight of every
// ship, then after watching (ships that moved, links, state), and for --replay the
// effect of pause, speed and seek; for a live run, its end, and with --keep-serving the
// replay that follows at the same address, reached from the page's own link. Exits non-zero (with the reason) when the page never
// shows every ship, or they do not move.
'use strict';
const { chromium } = require('playwright-core');

const [url, shot, ...rest] = process.argv.slice(2);
const replay = rest.includes('--replay');
const keepServing = rest.includes('--keep-serving');
const timeoutArg = rest.indexOf('--timeout');
const timeout = 1000 * (timeoutArg >= 0 ? Number(rest[timeoutArg + 1]) : 60);
const browserPath = process.env.CHROMIUM || '/usr/bin/chromium';

function fail(msg, extra) {
  console.log(JSON.stringify({ ok: false, error: msg, ...extra }));
  process.exit(1);
}

async function status(page) {
  try {
    return await page.evaluate(() => {
      const d = { ...document.getElementById('status').dataset };
      d.list = [...document.querySelectorAll('#ship-list li')].map((li) => ({ ...li.dataset }));
      d.banner = document.getElementById('banner').hidden ? '' : document.getElementById('banner').textContent;
      return d;
    });
  } catch (e) {
    // The page is navigating: nothing to read yet.
    return { list: [], navigating: String(e) };
  }
}

async function waitFor(page, what, pred, ms) {
  const end = Date.now() + ms;
  let last = null;
  while (Date.now() < end) {
    last = await status(page);
    if (pred(last)) return last;
    await page.waitForTimeout(100);
  }
  fail(`timed out waiting for ${what}`, { last });
}

async function control(page, body) {
  return page.evaluate(async (b) => {
    const r = await fetch('/api/control', { method: 'POST', headers: { 'content-type': 'application/json' }, body: JSON.stringify(b) });
    return r.status;
  }, body);
}

(async () => {
  const userData = require('fs').mkdtempSync(require('path').join(require('os').tmpdir(), 'shoal-chromium-'));
  const browser = await chromium.launchPersistentContext(userData, {
    executablePath: browserPath,
    headless: true,
    viewport: { width: 1400, height: 800 },
    args: ['--no-sandbox', '--disable-gpu', '--no-first-run', '--disable-background-networking', '--disable-component-update', '--disable-sync'],
  });
  const errors = [];
  const page = browser.pages()[0] || (await browser.newPage());
  page.on('pageerror', (e) => errors.push(String(e)));
  // The one request refused on purpose (a bad speed) is not an error of the page.
  let refusing = false;
  page.on('console', (m) => {
    if (m.type() === 'error' && !(refusing && m.text().includes('status of 400'))) errors.push(m.text());
  });
  // What the page shows when its load event fires: what a screenshot or a DOM dump taken
  // "once the page has loaded" sees (`chromium --headless --screenshot`, `--dump-dom`).
  await page.addInitScript(() => {
    window.addEventListener('load', () => {
      const d = { ...document.getElementById('status').dataset };
      d.list = document.querySelectorAll('#ship-list li').length;
      window.__atLoad = d;
    });
  });
  const out = { ok: true, errors };
  try {
    await page.goto(url, { timeout });
    out.at_load = await page.evaluate(() => window.__atLoad);
    const expected = Number((await waitFor(page, 'the scenario', (s) => s.expected, timeout)).expected);
    out.expected = expected;
    out.first = await waitFor(page, 'every ship', (s) => Number(s.ships) === expected && s.list.length === expected, timeout);
    if (replay) {
      out.moving = await waitFor(page, 'every ship to move', (s) => Number(s.moved) === expected, timeout);
      out.pause = await control(page, { play: false });
      const paused = await waitFor(page, 'the pause', (s) => s.playing === 'false', 5000);
      await page.waitForTimeout(600);
      const still = await status(page);
      out.paused_at = [Number(paused.at), Number(still.at)];
      out.speed = await control(page, { speed: 20 });
      await waitFor(page, 'speed 20', (s) => s.speed === '20', 5000);
      const target = Number(still.duration) * 0.5;
      out.seek = await control(page, { seek: target });
      out.seeked = await waitFor(page, 'the seek', (s) => Math.abs(Number(s.at) - target) < 0.5, 5000);
      refusing = true;
      out.bad_speed = await control(page, { speed: -1 });
      await page.waitForTimeout(100);
      refusing = false;
      out.play = await control(page, { play: true });
      out.after_play = await waitFor(page, 'playing at speed 20', (s) => Number(s.at) > target + 2, 10000);
      // The page's own buttons drive the same controls.
      await page.click('#play');
      out.clicked = await waitFor(page, 'the pause button', (s) => s.playing === 'false', 5000);
    } else {
      out.moving = await waitFor(page, 'every ship to move', (s) => Number(s.moved) === expected, timeout);
      out.final = await waitFor(page, 'the end of the run', (s) => s.state === 'ended', timeout);
      // The page keeps the final state once the coordinator is gone.
      await page.waitForTimeout(1500);
      out.kept = await status(page);
      if (keepServing) {
        // The page says a replay follows, offers it once it is there, and the link opens it.
        out.replay_ready = await waitFor(page, 'the replay to be offered', (s) => s.replayReady === 'true', timeout);
        await page.screenshot({ path: shot.replace(/\.png$/, '-ended.png') });
        await page.click('#banner a');
        out.replayed = await waitFor(page, 'the replay', (s) => s.mode === 'replay' && Number(s.ships) === expected && s.list.length === expected, timeout);
      }
    }
    await page.screenshot({ path: shot });
  } catch (e) {
    try { await page.screenshot({ path: shot }); } catch (_) { /* the page is gone */ }
    fail(String(e && e.stack || e), { errors });
  } finally {
    await browser.close();
  }
  console.log(JSON.stringify(out));
})();
