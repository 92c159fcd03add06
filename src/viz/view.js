// stlc view: 3-D playback of a plan on a 2-D canvas. No library: a perspective camera that
// orbits the scene's centre, painter's order for the region faces, trajectories on top.
(function () {
  "use strict";
  const S = JSON.parse(document.getElementById("plan-data").textContent);
  const cv = document.getElementById("view");
  const ctx = cv.getContext("2d");
  const slider = document.getElementById("time");
  const playBtn = document.getElementById("play");
  const speedSel = document.getElementById("speed");
  const clock = document.getElementById("clock");
  const n = S.agents[0].p.length;
  const tEnd = (n - 1) * S.dt;

  // Scene bounds: the workspace, the regions and every sample.
  const lo = [Infinity, Infinity, Infinity];
  const hi = [-Infinity, -Infinity, -Infinity];
  function grow(p) {
    for (let k = 0; k < 3; k++) {
      lo[k] = Math.min(lo[k], p[k]);
      hi[k] = Math.max(hi[k], p[k]);
    }
  }
  if (S.workspace) { grow(S.workspace.lo); grow(S.workspace.hi); }
  for (const r of S.regions) {
    if (r.kind === "box") { grow(r.lo); grow(r.hi); }
    else {
      grow(r.center.map((c) => c - r.radius));
      grow(r.center.map((c) => c + r.radius));
    }
  }
  for (const a of S.agents) for (const p of a.p) grow(p);
  const center = [0, 1, 2].map((k) => (lo[k] + hi[k]) / 2);
  const size = Math.max(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2], 1e-3);
  const floorZ = S.workspace ? S.workspace.lo[2] : lo[2];

  const home = { az: -2.2, el: 0.55, dist: 1.7 * size };
  const cam = Object.assign({}, home);
  let W = 0, H = 0, focal = 1;
  let basis = null;

  const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
  const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
  const cross = (a, b) => [
    a[1] * b[2] - a[2] * b[1],
    a[2] * b[0] - a[0] * b[2],
    a[0] * b[1] - a[1] * b[0],
  ];
  function unit(a) {
    const l = Math.hypot(a[0], a[1], a[2]) || 1;
    return [a[0] / l, a[1] / l, a[2] / l];
  }

  function setCamera() {
    const ce = Math.cos(cam.el), se = Math.sin(cam.el);
    const f = [-ce * Math.cos(cam.az), -ce * Math.sin(cam.az), -se]; // camera -> target
    const r = unit(cross(f, [0, 0, 1]));
    const u = cross(r, f);
    basis = { f, r, u };
  }

  // Screen position and depth of a world point.
  function project(p) {
    const q = sub(p, center);
    const d = dot(q, basis.f) + cam.dist;
    const s = focal / Math.max(d, 1e-3);
    return [W / 2 + dot(q, basis.r) * s, H / 2 - dot(q, basis.u) * s, d];
  }

  function resize() {
    const dpr = window.devicePixelRatio || 1;
    const bar = document.getElementById("bar").offsetHeight;
    W = window.innerWidth;
    H = Math.max(200, window.innerHeight - bar);
    cv.width = Math.round(W * dpr);
    cv.height = Math.round(H * dpr);
    cv.style.width = W + "px";
    cv.style.height = H + "px";
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    focal = 1.05 * Math.min(W, H);
  }

  function line(a, b, style, width, dash) {
    const p = project(a), q = project(b);
    ctx.strokeStyle = style;
    ctx.lineWidth = width;
    ctx.setLineDash(dash || []);
    ctx.beginPath();
    ctx.moveTo(p[0], p[1]);
    ctx.lineTo(q[0], q[1]);
    ctx.stroke();
  }

  function boxCorners(l, h) {
    const c = [];
    for (let i = 0; i < 8; i++) {
      c.push([i & 1 ? h[0] : l[0], i & 2 ? h[1] : l[1], i & 4 ? h[2] : l[2]]);
    }
    return c;
  }
  const FACES = [[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4], [1, 3, 7, 5]];
  const EDGES = [[0, 1], [2, 3], [4, 5], [6, 7], [0, 2], [1, 3], [4, 6], [5, 7], [0, 4], [1, 5], [2, 6], [3, 7]];

  function drawFloor() {
    const x0 = S.workspace ? S.workspace.lo[0] : lo[0];
    const x1 = S.workspace ? S.workspace.hi[0] : hi[0];
    const y0 = S.workspace ? S.workspace.lo[1] : lo[1];
    const y1 = S.workspace ? S.workspace.hi[1] : hi[1];
    const step = Math.pow(10, Math.floor(Math.log10(size))) / 2;
    for (let x = Math.ceil(x0 / step) * step; x <= x1 + 1e-9; x += step) {
      line([x, y0, floorZ], [x, y1, floorZ], "#d0d7de", 1);
    }
    for (let y = Math.ceil(y0 / step) * step; y <= y1 + 1e-9; y += step) {
      line([x0, y, floorZ], [x1, y, floorZ], "#d0d7de", 1);
    }
    // Axis triad at the low corner.
    const o = [x0, y0, floorZ];
    const len = 0.25 * size;
    const names = ["x", "y", "z"];
    const colors = ["#c82828", "#1e8c3c", "#0000ff"];
    for (let k = 0; k < 3; k++) {
      const e = o.slice();
      e[k] += len;
      line(o, e, colors[k], 2);
      const p = project(e);
      ctx.fillStyle = colors[k];
      ctx.font = "13px sans-serif";
      ctx.fillText(names[k], p[0] + 3, p[1] - 3);
    }
  }

  function drawRegions() {
    const faces = [];
    for (const r of S.regions) {
      if (r.kind === "box") {
        const c = boxCorners(r.lo, r.hi).map(project);
        for (const f of FACES) {
          const d = (c[f[0]][2] + c[f[1]][2] + c[f[2]][2] + c[f[3]][2]) / 4;
          faces.push({ d, draw: () => {
            ctx.beginPath();
            ctx.moveTo(c[f[0]][0], c[f[0]][1]);
            for (let i = 1; i < 4; i++) ctx.lineTo(c[f[i]][0], c[f[i]][1]);
            ctx.closePath();
            ctx.fillStyle = r.fill;
            ctx.fill();
          } });
        }
        faces.push({ d: -Infinity, draw: () => {
          for (const e of EDGES) {
            ctx.strokeStyle = r.stroke;
            ctx.lineWidth = 1.2;
            ctx.setLineDash([]);
            ctx.beginPath();
            ctx.moveTo(c[e[0]][0], c[e[0]][1]);
            ctx.lineTo(c[e[1]][0], c[e[1]][1]);
            ctx.stroke();
          }
        } });
      } else {
        const p = project(r.center);
        const rad = (focal * r.radius) / Math.max(p[2], 1e-3);
        faces.push({ d: p[2], draw: () => {
          const g = ctx.createRadialGradient(p[0] - rad / 3, p[1] - rad / 3, rad / 10, p[0], p[1], rad);
          g.addColorStop(0, r.fill_light);
          g.addColorStop(1, r.fill);
          ctx.fillStyle = g;
          ctx.beginPath();
          ctx.arc(p[0], p[1], rad, 0, 2 * Math.PI);
          ctx.fill();
          ctx.strokeStyle = r.stroke;
          ctx.lineWidth = 1.2;
          ctx.setLineDash([]);
          ctx.stroke();
        } });
      }
    }
    faces.sort((a, b) => b.d - a.d);
    for (const f of faces) f.draw();
    // Region names at their tops.
    ctx.font = "12px sans-serif";
    for (const r of S.regions) {
      const top = r.kind === "box"
        ? [(r.lo[0] + r.hi[0]) / 2, (r.lo[1] + r.hi[1]) / 2, r.hi[2]]
        : [r.center[0], r.center[1], r.center[2] + r.radius];
      const p = project(top);
      ctx.fillStyle = r.stroke;
      ctx.fillText(r.name, p[0] + 4, p[1] - 4);
    }
  }

  function drawWorkspace() {
    if (!S.workspace) return;
    const c = boxCorners(S.workspace.lo, S.workspace.hi);
    for (const e of EDGES) line(c[e[0]], c[e[1]], "#57606a", 1, [4, 4]);
  }

  function at(a, t) {
    const x = Math.min(Math.max(t / S.dt, 0), n - 1);
    const i = Math.min(Math.floor(x), n - 2 < 0 ? 0 : n - 2);
    const w = n > 1 ? x - i : 0;
    const p = a.p[i], q = a.p[Math.min(i + 1, n - 1)];
    return [p[0] + w * (q[0] - p[0]), p[1] + w * (q[1] - p[1]), p[2] + w * (q[2] - p[2])];
  }

  function drawAgents(t) {
    const k = Math.min(Math.floor(t / S.dt), n - 1);
    for (const a of S.agents) {
      // The whole path faint, the flown part strong.
      ctx.setLineDash([]);
      for (const [from, to, alpha, width] of [[0, n - 1, 0.3, 1.5], [0, k, 1.0, 2.5]]) {
        ctx.strokeStyle = a.color;
        ctx.globalAlpha = alpha;
        ctx.lineWidth = width;
        ctx.beginPath();
        for (let j = from; j <= to; j++) {
          const p = project(a.p[j]);
          if (j === from) ctx.moveTo(p[0], p[1]); else ctx.lineTo(p[0], p[1]);
        }
        if (to === k && k < n - 1) {
          const p = project(at(a, t));
          ctx.lineTo(p[0], p[1]);
        }
        ctx.stroke();
      }
      ctx.globalAlpha = 1;
      const s = project(a.p[0]);
      ctx.fillStyle = a.color;
      ctx.fillRect(s[0] - 3, s[1] - 3, 6, 6);
    }
    // Vehicles, far ones first, with a drop line to the floor.
    const now = S.agents.map((a) => ({ a, p: at(a, t) }));
    now.sort((x, y) => project(y.p)[2] - project(x.p)[2]);
    for (const { a, p } of now) {
      line(p, [p[0], p[1], floorZ], a.color, 1, [2, 3]);
      const q = project(p);
      const rad = Math.max(3, (focal * 0.05) / q[2]);
      ctx.beginPath();
      ctx.arc(q[0], q[1], rad, 0, 2 * Math.PI);
      ctx.fillStyle = a.color;
      ctx.fill();
      ctx.strokeStyle = "#000";
      ctx.lineWidth = 1;
      ctx.setLineDash([]);
      ctx.stroke();
      ctx.fillStyle = "#24292f";
      ctx.font = "12px sans-serif";
      ctx.fillText(a.name, q[0] + rad + 3, q[1] - rad);
    }
  }

  let t = 0;
  function draw() {
    setCamera();
    ctx.setLineDash([]);
    ctx.fillStyle = "#f6f8fa";
    ctx.fillRect(0, 0, W, H);
    drawFloor();
    drawWorkspace();
    drawRegions();
    drawAgents(t);
    ctx.fillStyle = "#24292f";
    ctx.font = "14px sans-serif";
    ctx.fillText(S.title, 12, 22);
    ctx.font = "12px sans-serif";
    ctx.fillText("drag: orbit   wheel: zoom   double-click: reset view   space: play/pause", 12, H - 12);
    clock.textContent = "t = " + t.toFixed(2) + " s / " + tEnd.toFixed(2) + " s";
  }

  // Playback.
  let playing = false, last = null;
  function setPlaying(p) {
    playing = p;
    playBtn.textContent = p ? "Pause" : "Play";
    last = null;
    if (p && t >= tEnd) t = 0;
    if (p) requestAnimationFrame(tick);
  }
  function tick(now) {
    if (!playing) return;
    if (last !== null) {
      t += ((now - last) / 1000) * Number(speedSel.value);
      if (t >= tEnd) { t = tEnd; setPlaying(false); }
    }
    last = now;
    slider.value = String(Math.round((t / Math.max(tEnd, 1e-9)) * 1000));
    draw();
    if (playing) requestAnimationFrame(tick);
  }
  playBtn.addEventListener("click", () => setPlaying(!playing));
  slider.addEventListener("input", () => {
    t = (Number(slider.value) / 1000) * tEnd;
    draw();
  });
  window.addEventListener("keydown", (e) => {
    if (e.code === "Space") { e.preventDefault(); setPlaying(!playing); }
  });

  // Orbit and zoom.
  let drag = null;
  cv.addEventListener("pointerdown", (e) => {
    drag = { x: e.clientX, y: e.clientY };
    cv.setPointerCapture(e.pointerId);
  });
  cv.addEventListener("pointermove", (e) => {
    if (!drag) return;
    cam.az -= (e.clientX - drag.x) * 0.008;
    cam.el = Math.min(1.55, Math.max(-1.55, cam.el + (e.clientY - drag.y) * 0.008));
    drag = { x: e.clientX, y: e.clientY };
    draw();
  });
  cv.addEventListener("pointerup", () => { drag = null; });
  cv.addEventListener("wheel", (e) => {
    e.preventDefault();
    cam.dist = Math.min(50 * size, Math.max(0.3 * size, cam.dist * Math.exp(e.deltaY * 0.001)));
    draw();
  }, { passive: false });
  cv.addEventListener("dblclick", () => { Object.assign(cam, home); draw(); });
  window.addEventListener("resize", () => { resize(); draw(); });

  resize();
  draw();
  document.body.setAttribute("data-rendered", "1");
})();
