// Drives tether-device-webxr's page in Debian's Chromium (headless) with Meta's IWER presenting
// an emulated Quest 3 to it: the person's scripted session (tests/webxr/README.md). It does not
// judge anything: the test that runs it reads the bus.
//   node tests/webxr/drive.mjs --url https://127.0.0.1:PORT/ [--screenshot F] [--scenario full|stream]
//                              [--seconds S] [--modules DIR]
// Every step is printed as one JSON line: {"t": <ms since start>, "step": ...}.
import fs from 'fs';
import path from 'path';

const args = Object.fromEntries(
  process.argv.slice(2).reduce((acc, a, i, all) => (a.startsWith('--') ? [...acc, [a.slice(2), all[i + 1]]] : acc), []));
const modules = args.modules || process.env.TETHER_WEBXR_NODE_MODULES;
if (!args.url || !modules) {
  console.error('usage: drive.mjs --url URL --modules NODE_MODULES_DIR [--screenshot F] [--scenario full|stream] [--seconds S]');
  process.exit(2);
}
const { chromium } = await import(path.join(modules, 'playwright-core', 'index.mjs'));
const iwer = fs.readFileSync(path.join(modules, 'iwer', 'build', 'iwer.min.js'), 'utf8');
const t0 = Date.now();
const step = (name, extra = {}) => console.log(JSON.stringify({ t: Date.now() - t0, step: name, ...extra }));

// The person's hands, inside the page: IWER's controllers, moved smoothly (smoothstep) on the
// page's own timers so the motion does not depend on this process's round trips.
const helpers = `
window.__xr = new IWER.XRDevice(IWER.metaQuest3);
window.__xr.installRuntime({ forceInstall: true });
window.__tether = {
  place(hand, p) { __xr.controllers[hand].position.set(p[0], p[1], p[2]); },
  move(hand, d, seconds) {
    return new Promise((done) => {
      const c = __xr.controllers[hand], p0 = [c.position.x, c.position.y, c.position.z], start = performance.now();
      const tick = () => {
        const u = Math.min(1, (performance.now() - start) / (seconds * 1000)), s = u * u * (3 - 2 * u);
        c.position.set(p0[0] + d[0] * s, p0[1] + d[1] * s, p0[2] + d[2] * s);
        if (u < 1) setTimeout(tick, 5); else done();
      };
      tick();
    });
  },
  button(hand, id, value) { __xr.controllers[hand].updateButtonValue(id, value); },
  // IWER marks every space's pose emulatedPosition; a real controller tracks position.
  emulated(hand, on) {
    const g = __xr.controllers[hand].inputSource.gripSpace;
    const key = Object.getOwnPropertySymbols(g).find((s) => s.description === '@iwer/xr-space');
    g[key].emulated = on;
  },
  connected(hand, on) { __xr.controllers[hand].connected = on; },
  freeze(ms) { const end = performance.now() + ms; while (performance.now() < end) {} },
};`;

const browser = await chromium.launch({
  executablePath: process.env.TETHER_CHROMIUM || '/usr/bin/chromium',
  args: ['--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run', '--disable-background-networking',
         '--disable-component-update', '--disable-sync', '--enable-unsafe-swiftshader', '--use-angle=swiftshader',
         '--ignore-certificate-errors'],  // the service's self-signed certificate (a headset is told to trust it)
});
let code = 0;
try {
  const page = await browser.newPage({ viewport: { width: 900, height: 520 } });
  page.on('console', (m) => { if (m.type() === 'error' && !m.text().includes('GL Driver')) step('console', { text: m.text() }); });
  page.on('pageerror', (e) => step('pageerror', { text: String(e) }));
  await page.addInitScript(iwer + helpers);
  // Who may connect: a wrong pairing code, and the right one from another origin (a page on
  // https://localhost:PORT asking for wss://127.0.0.1:PORT), must both be refused. A WebSocket
  // refused at the handshake closes without ever opening.
  const url = new URL(args.url);
  const attempt = (p, wsUrl) => p.evaluate((u) => new Promise((done) => {
    const ws = new WebSocket(u, 'tether-webxr');
    ws.onopen = () => { ws.close(); done('opened'); };
    ws.onclose = () => done('refused');
  }), wsUrl);
  if (args.scenario !== 'stream') {
    // From documents without the page's script (a 404 of each origin), so no other socket holds
    // the one-page slot: a refusal here is the gate's, not "a second page".
    const ws = (pair, host = url.host) => `wss://${host}/?pair=${pair}`;
    const probe = await browser.newPage();
    await probe.goto(url.origin + '/no-such-page').catch(() => {});
    step('wrong_pair', { result: await attempt(probe, ws('WRONGCOD')) });
    const foreign = await browser.newPage();
    await foreign.goto(`https://${url.host.replace('127.0.0.1', 'localhost')}/no-such-page`).catch(() => {});
    step('cross_origin', { result: await attempt(foreign, ws(url.searchParams.get('pair'))) });
    await probe.close();
    await foreign.close();
  }
  await page.goto(args.url);
  await page.waitForSelector('#enter-vr:not([disabled])', { timeout: 10000 });
  const H = [0.0, 1.1, -0.3];  // the lead hand at rest: chest height, 30 cm in front (local-floor)
  const x = (f, ...a) => page.evaluate(f, a);
  await x(([h]) => { __tether.place('right', h); __tether.emulated('right', false); __tether.emulated('left', false); }, H);
  await page.click('#enter-vr');
  step('session');
  const wait = (s) => page.waitForTimeout(s * 1000);
  const press = async (id, hand = 'right') => {
    await x(([h, b]) => __tether.button(h, b, 1), hand, id);
    await wait(0.15);
    await x(([h, b]) => __tether.button(h, b, 0), hand, id);
  };
  const squeeze = (v) => x(([v]) => __tether.button('right', 'squeeze', v), v);
  const move = (d, s) => x(([d, s]) => __tether.move('right', d, s), d, s);

  if (args.scenario === 'stream') {  // the benchmark's: hold still, stream for --seconds
    await wait(Number(args.seconds || 10));
  } else {
    await wait(1.5);  // the clock estimate needs its first exchanges
    step('ack');
    await press('a-button');
    await wait(0.5);
    // Three strokes, one per WebXR axis, each a clutch of its own; between them the hand goes
    // back to rest with the clutch released (the arm must not follow).
    const strokes = [['x', [0.08, 0, 0]], ['-z', [0, 0, -0.08]], ['y', [0, 0.06, 0]]];
    for (const [axis, d] of strokes) {
      step('engage', { axis });
      await squeeze(1);
      await wait(0.4);
      step('stroke', { axis, d });
      await move(d, 1.0);
      await wait(0.8);
      step('release', { axis });
      await squeeze(0);
      await wait(0.4);
      await move(d.map((v) => -v), 0.6);  // back to rest, unclutched
      await wait(0.6);
    }
    step('limited');  // orientation-only tracking for a moment, while clutched
    await squeeze(1);
    await wait(0.4);
    await x(() => __tether.emulated('right', true));
    await wait(0.6);
    await x(() => __tether.emulated('right', false));
    await wait(0.6);
    step('lost');  // the controller drops out while clutched and moving
    const going = move([0.05, 0, 0], 1.0);
    await wait(0.3);
    await x(() => __tether.connected('right', false));
    await going;
    await wait(1.0);
    await squeeze(0);
    await x(() => __tether.connected('right', true));
    await wait(0.6);
    step('rearm');
    await press('a-button');
    await wait(0.8);
    step('freeze');  // the page's thread stops (a hung tab): no frames, no pongs
    await squeeze(1);
    await wait(0.4);
    await x(() => __tether.freeze(1200));
    await wait(0.8);
    await squeeze(0);
    await wait(0.5);
    step('rearm2');
    await press('a-button');
    await wait(0.8);
  }
  if (args.screenshot) await page.screenshot({ path: args.screenshot });
  step('overlay', { text: await page.textContent('#overlay') });
  step('done');
} catch (e) {
  step('error', { text: String(e && e.stack || e) });
  code = 1;
} finally {
  await browser.close();
}
process.exit(code);
