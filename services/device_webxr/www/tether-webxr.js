// The page on the headset (tether-device-webxr serves it). On every XR frame it sends each
// controller's grip pose in the `local-floor` space (WebXR's own convention: metres, x right,
// y up, -z forward; quaternion x, y, z, w), whether the pose is emulated (orientation-only
// tracking), the gamepad's button values (xr-standard order) and the frame's time on this page's
// clock. It answers the host's clock pings (the four-timestamp exchange: t2 on receipt, t3 on
// reply) and shows the authority state the host sends back, as text and as the XR view's colour.
// All conversion to the robot's frame happens on the host, where it is tested.
'use strict';
(function () {
  const overlay = document.getElementById('overlay');
  const nowUs = () => (performance.timeOrigin + performance.now()) * 1000;  // this page's clock [us]
  let ws = null, session = null, refSpace = null, gl = null;
  let seq = 0, framesThisSecond = 0, fps = 0, lastFpsAt = performance.now();
  let status = null, authorityState = 'REVOKED';
  const colours = { ACTIVE: [0.1, 0.5, 0.1], HOLD: [0.55, 0.45, 0.05], DEGRADED: [0.6, 0.3, 0.05], REVOKED: [0.55, 0.08, 0.08] };

  function send(obj) {
    if (ws && ws.readyState === WebSocket.OPEN) ws.send(JSON.stringify(obj));
  }

  function show() {
    const lines = [];
    if (!ws || ws.readyState !== WebSocket.OPEN) lines.push('not connected to the robot (retrying)');
    if (status) {
      const a = status.authority;
      if (a) {
        authorityState = a.state;
        lines.push('authority ' + a.state + (a.reason ? ' - ' + a.reason : '') + '   scale ' + a.scale.toFixed(2));
        lines.push('sample age ' + a.sample_age_ms.toFixed(1) + ' ms (at the watchdog)');
      } else {
        lines.push('authority: not heard yet');
      }
      lines.push('frame age on arrival <= ' + status.frame_age_ms.toFixed(1) + ' ms; clock ' +
                 (status.clock.valid ? '+-' + status.clock.uncertainty_ms.toFixed(2) + ' ms' : 'not measured yet'));
      if (status.lost) lines.push('LOST: ' + status.lost);
      if (status.follower) lines.push('TCP ' + status.follower.tcp_m.map((v) => v.toFixed(3)).join(' ') + ' m');
    }
    lines.push('XR ' + (session ? 'session, ' + fps + ' frames/s' : 'not started'));
    overlay.textContent = lines.join('\n');
    overlay.className = authorityState;
  }

  // The pairing code the service printed (?pair=CODE in the address it printed), kept for reloads
  // of this tab; without one the page asks for it.
  function pairingCode() {
    const given = new URLSearchParams(location.search).get('pair');
    if (given) sessionStorage.setItem('tether-pair', given.toUpperCase());
    return sessionStorage.getItem('tether-pair') || '';
  }

  function connect() {
    const pair = pairingCode();
    if (!pair) {
      document.getElementById('pairing').hidden = false;
      overlay.textContent = 'enter the pairing code tether-device-webxr printed';
      return;
    }
    ws = new WebSocket((location.protocol === 'https:' ? 'wss://' : 'ws://') + location.host + '/?pair=' +
                       encodeURIComponent(pair), 'tether-webxr');
    ws.onmessage = (ev) => {
      const t2 = nowUs();
      const m = JSON.parse(ev.data);
      if (m.type === 'ping') {
        ws.send(JSON.stringify({ type: 'pong', t1: m.t1, t2: t2, t3: nowUs() }));
      } else if (m.type === 'status') {
        status = m;
        show();
      }
    };
    ws.onopen = () => {
      opened = true;
      send({ type: 'hello', agent: navigator.userAgent, session: session ? session.mode : null });
      show();
    };
    let opened = false;
    ws.onclose = () => {
      if (!opened) {  // refused before it opened: a wrong code (or another page connected); ask, do not guess on
        sessionStorage.removeItem('tether-pair');
        document.getElementById('pairing').hidden = false;
        overlay.textContent = 'the robot refused this page: check the pairing code (or close the other page)';
        return;
      }
      show();
      setTimeout(connect, 1000);
    };
  }

  function controllers(frame) {
    const out = [];
    for (const src of session.inputSources) {
      if (src.hand && !src.gamepad) continue;  // hand tracking: not a controller
      const c = { hand: src.handedness, p: null, q: null, emulated: false, buttons: [] };
      const pose = src.gripSpace ? frame.getPose(src.gripSpace, refSpace) : null;
      if (pose) {
        const t = pose.transform;
        c.p = [t.position.x, t.position.y, t.position.z];
        c.q = [t.orientation.x, t.orientation.y, t.orientation.z, t.orientation.w];
        c.emulated = pose.emulatedPosition;
      }
      if (src.gamepad) c.buttons = Array.from(src.gamepad.buttons, (b) => b.value);
      out.push(c);
    }
    return out;
  }

  function onFrame(time, frame) {
    session.requestAnimationFrame(onFrame);
    send({ type: 'frame', seq: seq++, t: (performance.timeOrigin + time) * 1000, controllers: controllers(frame) });
    const layer = session.renderState.baseLayer;
    const c = colours[authorityState] || colours.REVOKED;
    gl.bindFramebuffer(gl.FRAMEBUFFER, layer.framebuffer);
    gl.clearColor(c[0], c[1], c[2], session.mode === 'immersive-ar' ? 0.35 : 1.0);
    gl.clear(gl.COLOR_BUFFER_BIT);
    framesThisSecond++;
    const now = performance.now();
    if (now - lastFpsAt >= 1000) {
      fps = framesThisSecond;
      framesThisSecond = 0;
      lastFpsAt = now;
      show();
    }
  }

  async function start(mode) {
    const options = { requiredFeatures: ['local-floor'] };
    if (mode === 'immersive-ar') options.optionalFeatures = ['dom-overlay'], options.domOverlay = { root: overlay };
    session = await navigator.xr.requestSession(mode, options);
    session.mode = mode;
    const canvas = document.createElement('canvas');
    gl = canvas.getContext('webgl', { xrCompatible: true });
    session.updateRenderState({ baseLayer: new XRWebGLLayer(session, gl) });
    refSpace = await session.requestReferenceSpace('local-floor');
    refSpace.addEventListener('reset', () => send({ type: 'state', state: 'reset' }));
    session.addEventListener('visibilitychange', () =>
      send({ type: 'state', state: session.visibilityState === 'visible' ? 'visible' : 'hidden' }));
    session.addEventListener('end', () => {
      send({ type: 'state', state: 'ended' });
      session = null;
      document.body.classList.remove('in-xr');
      show();
    });
    session.requestAnimationFrame(onFrame);
    document.body.classList.add('in-xr');
    show();
  }

  document.addEventListener('visibilitychange', () => {
    if (document.visibilityState === 'hidden') send({ type: 'state', state: 'hidden' });
  });
  document.getElementById('pair-go').onclick = () => {
    sessionStorage.setItem('tether-pair', document.getElementById('pair-code').value.trim().toUpperCase());
    document.getElementById('pairing').hidden = true;
    connect();
  };
  document.getElementById('enter-vr').onclick = () => start('immersive-vr').catch((e) => (overlay.textContent = 'VR: ' + e));
  document.getElementById('enter-ar').onclick = () => start('immersive-ar').catch((e) => (overlay.textContent = 'AR: ' + e));
  if (navigator.xr) {
    navigator.xr.isSessionSupported('immersive-vr').then((ok) => (document.getElementById('enter-vr').disabled = !ok));
    navigator.xr.isSessionSupported('immersive-ar').then((ok) => (document.getElementById('enter-ar').disabled = !ok));
  } else {
    overlay.textContent = 'this browser has no WebXR (navigator.xr): open the page in the headset\'s browser, over https';
  }
  connect();
  show();
})();
