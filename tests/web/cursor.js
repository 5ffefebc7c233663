// Open the coordinator's web view in headless Chromium, point at places on the map and
// report what the page shows under "cursor" there.
//   node cursor.js URL FX,FY [FX,FY ...]   (fractions of the canvas's width and height)
// Prints one JSON object: for each place the #cursor element's text and data attributes,
// the page's lon/lat fit (S.sc.map.geo) and the scale bar's length; exits non-zero when
// the map is never drawn.
'use strict';
const { chromium } = require('playwright-core');

const [url, ...spots] = process.argv.slice(2);
const browserPath = process.env.CHROMIUM || '/usr/bin/chromium';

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
  page.on('console', (m) => { if (m.type() === 'error') errors.push(m.text()); });
  try {
    await page.goto(url);
    await page.waitForFunction(() => Number(document.getElementById('status').dataset.draws || 0) > 0, null, { timeout: 30000 });
    const box = await page.locator('#map').boundingBox();
    const points = [];
    for (const spot of spots) {
      const [fx, fy] = spot.split(',').map(Number);
      await page.mouse.move(box.x + fx * box.width, box.y + fy * box.height);
      await page.waitForTimeout(50);
      points.push(await page.evaluate(() => {
        const el = document.getElementById('cursor');
        return { text: el.textContent, ...el.dataset };
      }));
    }
    const geo = await page.evaluate(() => S.sc.map.geo || null);
    const scale = await page.evaluate(() => document.getElementById('status').dataset.scaleM || null);
    console.log(JSON.stringify({ ok: true, points, geo, scale_m: scale ? Number(scale) : null, errors }));
  } catch (e) {
    console.log(JSON.stringify({ ok: false, error: String(e), errors }));
    process.exitCode = 1;
  } finally {
    await browser.close();
    require('fs').rmSync(userData, { recursive: true, force: true });
  }
})();
