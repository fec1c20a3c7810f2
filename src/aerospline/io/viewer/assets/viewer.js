/* aerospline run viewer: one mission-time cursor over a map and strip charts.
 * Plain JavaScript on canvases, no library, no network. Local frame: x north, y east (m),
 * heading clockwise from north. Scripting contract: window.aerospline.seek(t_s) and
 * window.aerospline.state() (see the README). */
(function () {
  'use strict';
  var D = JSON.parse(document.getElementById('aerospline-data').textContent);
  var T0 = D.time.start_s, T1 = D.time.end_s;
  var IDS = D.vehicles;
  var M = D.mission;
  var LIM = (M && M.vehicles) || {};
  var TRAIL_S = 60;
  var cursor = T0, playing = false, speed = 10, lastWall = null;
  var $ = function (id) { return document.getElementById(id); };

  // ---------------------------------------------------------------- interpolation
  function lower(arr, t) {  // i with arr[i] <= t < arr[i + 1], clamped to [0, n - 2]
    var lo = 0, hi = arr.length - 1;
    if (hi <= 0 || t <= arr[0]) return 0;
    if (t >= arr[hi]) return hi - 1;
    while (hi - lo > 1) { var m = (lo + hi) >> 1; if (arr[m] <= t) lo = m; else hi = m; }
    return lo;
  }
  function lerp(a, b, w) { return a + (b - a) * w; }
  function angleLerp(a, b, w) {
    var d = ((b - a) % 360 + 540) % 360 - 180;
    return ((a + d * w) % 360 + 360) % 360;
  }
  function at(vid, t) {
    var L = D.logs[vid], ts = L.t, n = ts.length;
    var tc = Math.min(Math.max(t, ts[0]), ts[n - 1]);
    var i = lower(ts, tc), j = Math.min(i + 1, n - 1);
    var w = ts[j] > ts[i] ? (tc - ts[i]) / (ts[j] - ts[i]) : 0;
    function col(k) { return L[k] ? lerp(L[k][i], L[k][j], w) : null; }
    return {
      north_m: col('n'), east_m: col('e'),
      heading_deg: L.hdg ? angleLerp(L.hdg[i], L.hdg[j], w) : null,
      bank_deg: col('bank'), speed_mps: col('spd'), cross_track_m: col('xt'),
      phase: L.phase ? L.phase[w < 0.5 ? i : j] : null,
      active: t >= ts[0] && t <= ts[n - 1], i: i, w: w
    };
  }
  function state() {
    var v = {};
    IDS.forEach(function (id) {
      var s = at(id, cursor);
      v[id] = {north_m: s.north_m, east_m: s.east_m, heading_deg: s.heading_deg,
        bank_deg: s.bank_deg};
    });
    return {time_s: cursor, vehicles: v};
  }

  // ---------------------------------------------------------------- header
  function fmt(x, nd, unit) { return x === null || x === undefined ? '-' : x.toFixed(nd) + (unit ? ' ' + unit : ''); }
  $('title').textContent = D.title + ' (' + D.kind + ')';
  (function () {
    var s = D.summary, parts = [];
    if (s.targets_present !== undefined) parts.push(s.targets_confirmed + '/' + s.targets_present + ' targets confirmed');
    if (s.mission_time_s !== undefined) parts.push('mission time ' + fmt(s.mission_time_s, 1, 's'));
    if (s.seed !== undefined) parts.push('seed ' + s.seed);
    if (s.cross_track_rms_m !== undefined) parts.push('cross-track rms ' + fmt(s.cross_track_rms_m, 2, 'm') + ', max ' + fmt(s.cross_track_max_m, 2, 'm'));
    if (s.coordination_error_max_s !== undefined) parts.push('coordination error max ' + fmt(s.coordination_error_max_s, 2, 's'));
    if (D.team && D.team.least_separation) {
      var ls = D.team.least_separation;
      parts.push('least separation ' + fmt(ls.value_m, 1, 'm') + ' at ' + fmt(ls.time_s, 1, 's') + ' (' + ls.vehicles.join('-') + ')');
    }
    $('summary').textContent = parts.join(' \u00b7 ');
  })();

  // ---------------------------------------------------------------- map
  var map = $('map'), mctx = map.getContext('2d');
  var base = document.createElement('canvas'), bctx = base.getContext('2d');
  var W = 0, H = 0, DPR = 1;
  var view = {cn: 0, ce: 0, s: 1};
  var layers = {area: true, zones: true, locations: true, targets: true, sent: true,
    segments: true, tracks: true, orbits: true, detections: true, footprints: true, trails: true};
  function fitView() {
    var b = D.bounds, dn = Math.max(b[1] - b[0], 100), de = Math.max(b[3] - b[2], 100);
    view.cn = (b[0] + b[1]) / 2; view.ce = (b[2] + b[3]) / 2;
    view.s = 0.92 * Math.min(W / de, H / dn);
  }
  function px(n, e) { return [W / 2 + (e - view.ce) * view.s, H / 2 - (n - view.cn) * view.s]; }
  function world(x, y) { return [view.cn - (y - H / 2) / view.s, view.ce + (x - W / 2) / view.s]; }
  function poly(ctx, pts, close) {
    ctx.beginPath();
    for (var k = 0; k < pts.length; k++) {
      var p = px(pts[k][0], pts[k][1]);
      if (k === 0) ctx.moveTo(p[0], p[1]); else ctx.lineTo(p[0], p[1]);
    }
    if (close) ctx.closePath();
  }
  function line(ctx, ns, es, i0, i1) {
    ctx.beginPath();
    var first = true;
    for (var k = i0; k < i1; k++) {
      var p = px(ns[k], es[k]);
      if (first) { ctx.moveTo(p[0], p[1]); first = false; } else ctx.lineTo(p[0], p[1]);
    }
  }
  function color(id) { return D.colors[id] || '#333'; }
  function grid(ctx) {
    var span = W / view.s, step = Math.pow(10, Math.floor(Math.log10(span / 4)));
    if (span / step > 12) step *= 5; else if (span / step > 6) step *= 2;
    var tl = world(0, 0), br = world(W, H);
    ctx.strokeStyle = '#eceff1'; ctx.lineWidth = 1; ctx.fillStyle = '#90a4ae';
    ctx.font = '10px system-ui, sans-serif';
    for (var e = Math.ceil(tl[1] / step) * step; e <= br[1]; e += step) {
      var x = px(0, e)[0]; ctx.beginPath(); ctx.moveTo(x, 0); ctx.lineTo(x, H); ctx.stroke();
      ctx.fillText('E ' + Math.round(e) + ' m', x + 2, H - 16);
    }
    for (var n = Math.ceil(br[0] / step) * step; n <= tl[0]; n += step) {
      var y = px(n, 0)[1]; ctx.beginPath(); ctx.moveTo(0, y); ctx.lineTo(W, y); ctx.stroke();
      ctx.fillText('N ' + Math.round(n) + ' m', 2, y - 2);
    }
    // north arrow
    ctx.fillStyle = '#455a64'; ctx.beginPath(); ctx.moveTo(20, 12); ctx.lineTo(14, 30);
    ctx.lineTo(26, 30); ctx.closePath(); ctx.fill(); ctx.fillText('N', 16, 42);
  }
  function drawBase() {
    var ctx = bctx;
    ctx.setTransform(DPR, 0, 0, DPR, 0, 0);
    ctx.fillStyle = '#ffffff'; ctx.fillRect(0, 0, W, H);
    grid(ctx);
    ctx.font = '11px system-ui, sans-serif';
    if (M && layers.area) {
      poly(ctx, M.area, true); ctx.fillStyle = 'rgba(139,195,74,0.10)'; ctx.fill();
      ctx.strokeStyle = '#689f38'; ctx.lineWidth = 1.5; ctx.stroke();
    }
    if (M && layers.zones) {
      M.zones.forEach(function (z) {
        poly(ctx, z.buffered, true); ctx.fillStyle = 'rgba(229,57,53,0.10)'; ctx.fill();
        ctx.setLineDash([4, 3]); ctx.strokeStyle = '#e53935'; ctx.lineWidth = 1; ctx.stroke();
        ctx.setLineDash([]);
        poly(ctx, z.polygon, true); ctx.fillStyle = 'rgba(229,57,53,0.35)'; ctx.fill();
        var c = px(z.polygon[0][0], z.polygon[0][1]);
        ctx.fillStyle = '#b71c1c'; ctx.fillText(z.name, c[0] + 4, c[1] - 4);
      });
    }
    if (M && layers.locations) {
      M.targets.forEach(function (t) {
        t.locations.forEach(function (loc, k) {
          var lab = t.id + '.' + (k + 1);
          ctx.strokeStyle = '#f9a825'; ctx.fillStyle = '#f9a825';
          if (loc.length > 1) {
            poly(ctx, loc, false); ctx.lineWidth = 4; ctx.globalAlpha = 0.7; ctx.stroke();
            ctx.globalAlpha = 1;
          } else {
            var p = px(loc[0][0], loc[0][1]);
            ctx.beginPath(); ctx.arc(p[0], p[1], 5, 0, 2 * Math.PI); ctx.lineWidth = 2; ctx.stroke();
          }
          var q = px(loc[0][0], loc[0][1]);
          ctx.fillStyle = '#8d6e00'; ctx.fillText(lab, q[0] + 7, q[1] + 4);
        });
      });
    }
    if (layers.sent) {
      D.legs.forEach(function (g) {
        ctx.strokeStyle = color(g.vehicle); ctx.lineWidth = 1; ctx.globalAlpha = 0.55;
        ctx.setLineDash(g.kind === 'orbit' ? [2, 3] : [6, 4]);
        line(ctx, g.n, g.e, 0, g.n.length); ctx.stroke();
        ctx.setLineDash([]); ctx.globalAlpha = 1;
        if (g.phase > 0) {
          var q0 = px(g.n[0], g.e[0]);
          ctx.fillStyle = color(g.vehicle); ctx.font = '9px system-ui, sans-serif';
          ctx.fillText('p' + g.phase, q0[0] + 4, q0[1] + 10); ctx.font = '11px system-ui, sans-serif';
        }
        if (layers.segments) {
          ctx.fillStyle = color(g.vehicle);
          for (var k = 0; k < g.segments.n.length; k++) {
            var p = px(g.segments.n[k], g.segments.e[k]);
            ctx.fillRect(p[0] - 2, p[1] - 2, 4, 4);
          }
        }
      });
    }
    if (layers.tracks) {
      IDS.forEach(function (id) {
        var L = D.logs[id];
        ctx.strokeStyle = color(id); ctx.lineWidth = 1.3; ctx.globalAlpha = 0.35;
        line(ctx, L.n, L.e, 0, L.n.length); ctx.stroke(); ctx.globalAlpha = 1;
        var lim = LIM[id];
        if (lim) {
          var s = px(lim.start[0], lim.start[1]);
          ctx.strokeStyle = color(id); ctx.lineWidth = 1.5; ctx.strokeRect(s[0] - 4, s[1] - 4, 8, 8);
        }
      });
    }
    if (layers.orbits) {
      D.orbits.forEach(function (o) {
        if (o.center[0] === null || o.radius_m === null) return;
        var c = px(o.center[0], o.center[1]);
        ctx.beginPath(); ctx.arc(c[0], c[1], o.radius_m * view.s, 0, 2 * Math.PI);
        ctx.setLineDash([3, 3]); ctx.strokeStyle = '#6a1b9a'; ctx.lineWidth = 1; ctx.stroke();
        ctx.setLineDash([]);
      });
    }
    if (layers.detections) {
      D.detections.forEach(function (d) {
        var a = px(d.at[0], d.at[1]);
        ctx.strokeStyle = color(d.vehicle); ctx.lineWidth = 1.5;
        ctx.beginPath(); ctx.moveTo(a[0], a[1] - 6); ctx.lineTo(a[0] + 6, a[1]);
        ctx.lineTo(a[0], a[1] + 6); ctx.lineTo(a[0] - 6, a[1]); ctx.closePath(); ctx.stroke();
        if (d.target_ne[0] !== null) {
          var b = px(d.target_ne[0], d.target_ne[1]);
          ctx.setLineDash([2, 2]); ctx.beginPath(); ctx.moveTo(a[0], a[1]); ctx.lineTo(b[0], b[1]);
          ctx.stroke(); ctx.setLineDash([]);
        }
      });
    }
    if (M && layers.targets) {
      M.targets.forEach(function (t) {
        if (!t.true) return;
        var p = px(t.true[0], t.true[1]);
        ctx.strokeStyle = '#000'; ctx.lineWidth = 2;
        ctx.beginPath(); ctx.moveTo(p[0] - 5, p[1] - 5); ctx.lineTo(p[0] + 5, p[1] + 5);
        ctx.moveTo(p[0] + 5, p[1] - 5); ctx.lineTo(p[0] - 5, p[1] + 5); ctx.stroke();
        ctx.fillStyle = '#000'; ctx.fillText(t.id, p[0] + 7, p[1] - 6);
      });
    }
  }
  function drawAircraft(ctx, id, s) {
    var p = px(s.north_m, s.east_m), h = (s.heading_deg || 0) * Math.PI / 180;
    var lim = LIM[id], c = color(id);
    ctx.globalAlpha = s.active ? 1 : 0.45;
    if (layers.footprints && lim && lim.footprint_m) {
      ctx.beginPath(); ctx.arc(p[0], p[1], lim.footprint_m * view.s, 0, 2 * Math.PI);
      ctx.fillStyle = c; ctx.globalAlpha *= 0.15; ctx.fill();
      ctx.globalAlpha = s.active ? 0.8 : 0.35; ctx.strokeStyle = c; ctx.lineWidth = 1; ctx.stroke();
      ctx.globalAlpha = s.active ? 1 : 0.45;
    }
    ctx.save(); ctx.translate(p[0], p[1]); ctx.rotate(h);
    ctx.beginPath(); ctx.moveTo(0, -11); ctx.lineTo(7, 8); ctx.lineTo(0, 4); ctx.lineTo(-7, 8);
    ctx.closePath(); ctx.fillStyle = c; ctx.fill(); ctx.strokeStyle = '#fff'; ctx.lineWidth = 1;
    ctx.stroke(); ctx.restore();
    ctx.fillStyle = c; ctx.font = 'bold 11px system-ui, sans-serif';
    ctx.fillText(id, p[0] + 10, p[1] - 8);
    ctx.globalAlpha = 1;
  }
  function drawMap() {
    if (!base.width || !base.height) return;  // not laid out (yet): nothing to draw on
    mctx.setTransform(1, 0, 0, 1, 0, 0);
    mctx.drawImage(base, 0, 0);
    mctx.setTransform(DPR, 0, 0, DPR, 0, 0);
    if (layers.sent) {  // the trajectory each vehicle is flying at the cursor
      D.legs.forEach(function (g) {
        var end = g.end_s === null ? g.start_s + g.duration_s : g.end_s;
        if (cursor < g.start_s || cursor >= end) return;
        mctx.strokeStyle = color(g.vehicle); mctx.lineWidth = 2; mctx.globalAlpha = 0.8;
        mctx.setLineDash(g.kind === 'orbit' ? [2, 3] : [6, 4]);
        line(mctx, g.n, g.e, 0, g.n.length); mctx.stroke();
        mctx.setLineDash([]); mctx.globalAlpha = 1;
      });
    }
    IDS.forEach(function (id) {
      var L = D.logs[id], s = at(id, cursor);
      if (layers.trails) {
        var i0 = lower(L.t, cursor - TRAIL_S), i1 = s.i + 1;
        if (cursor >= L.t[0]) {
          mctx.strokeStyle = color(id); mctx.lineWidth = 2.5;
          line(mctx, L.n, L.e, i0, i1);
          var p = px(s.north_m, s.east_m); mctx.lineTo(p[0], p[1]); mctx.stroke();
        }
      }
      drawAircraft(mctx, id, s);
    });
  }
  function layerToggles() {
    var box = $('layers'), names = [['area', 'area'], ['zones', 'no-fly zones + buffers'],
      ['locations', 'probable locations'], ['targets', 'true targets'],
      ['sent', 'sent trajectories'], ['segments', 'segment boundaries'],
      ['tracks', 'flown tracks'], ['orbits', 'orbits'], ['detections', 'detections'],
      ['footprints', 'sensor footprints'], ['trails', 'last-minute trails']];
    IDS.forEach(function (id) {
      var d = document.createElement('div');
      d.innerHTML = '<span class="swatch"></span>' + id;
      d.firstChild.style.background = color(id); box.appendChild(d);
    });
    names.forEach(function (nm) {
      var l = document.createElement('label'), c = document.createElement('input');
      c.type = 'checkbox'; c.checked = layers[nm[0]]; c.dataset.layer = nm[0];
      c.addEventListener('change', function () { layers[nm[0]] = c.checked; drawBase(); drawMap(); });
      l.appendChild(c); l.appendChild(document.createTextNode(' ' + nm[1])); box.appendChild(l);
    });
  }
  function latlon(n, e) {
    var g = D.geo; if (!g) return null;
    var x = n / 1000, y = e / 1000, b = [1, x, y, x * x, x * y, y * y, x * x * x, x * x * y, x * y * y, y * y * y];
    var la = g.lat0_deg, lo = g.lon0_deg;
    for (var k = 0; k < b.length; k++) { la += g.lat[k] * b[k]; lo += g.lon[k] * b[k]; }
    return [la, lo];
  }
  var drag = null;
  map.addEventListener('mousemove', function (ev) {
    var r = map.getBoundingClientRect(), w = world(ev.clientX - r.left, ev.clientY - r.top);
    if (drag) {
      view.ce = drag.ce - (ev.clientX - drag.x) / view.s;
      view.cn = drag.cn + (ev.clientY - drag.y) / view.s;
      drawBase(); drawMap();
    }
    var txt = 'N ' + w[0].toFixed(0) + ' m, E ' + w[1].toFixed(0) + ' m';
    var g = latlon(w[0], w[1]);
    if (g) txt += ' \u00b7 ' + g[0].toFixed(6) + '\u00b0, ' + g[1].toFixed(6) + '\u00b0';
    $('hover').textContent = txt;
  });
  map.addEventListener('mousedown', function (ev) {
    drag = {x: ev.clientX, y: ev.clientY, cn: view.cn, ce: view.ce};
  });
  window.addEventListener('mouseup', function () { drag = null; });
  map.addEventListener('dblclick', function () { fitView(); drawBase(); drawMap(); });
  map.addEventListener('wheel', function (ev) {
    ev.preventDefault();
    var r = map.getBoundingClientRect(), x = ev.clientX - r.left, y = ev.clientY - r.top;
    var w0 = world(x, y), f = Math.exp(-ev.deltaY * 0.0015);
    view.s *= f;
    var w1 = world(x, y);
    view.cn += w0[0] - w1[0]; view.ce += w0[1] - w1[1];
    drawBase(); drawMap();
  }, {passive: false});

  // ---------------------------------------------------------------- strip charts
  var charts = [];
  var PANEL_H = 78, LEFT = 54, RIGHT = 10, TOP = 6, GAP = 14, AXIS = 18;
  function makeChart(title, panels) {
    var box = document.createElement('div'); box.className = 'chart';
    var h3 = document.createElement('h3'); h3.textContent = title; box.appendChild(h3);
    var cv = document.createElement('canvas'), ov = document.createElement('canvas');
    ov.className = 'overlay'; box.appendChild(cv); box.appendChild(ov);
    $('charts').appendChild(box);
    var ch = {box: box, cv: cv, ov: ov, panels: panels, h: TOP + panels.length * (PANEL_H + GAP) + AXIS};
    cv.style.height = ch.h + 'px'; ov.style.height = ch.h + 'px';
    box.addEventListener('click', function (ev) {
      var r = cv.getBoundingClientRect(), x = ev.clientX - r.left;
      var w = r.width - LEFT - RIGHT;
      if (x >= LEFT && x <= LEFT + w) seek(T0 + (x - LEFT) / w * (T1 - T0));
    });
    charts.push(ch);
    return ch;
  }
  function tx(ch, t) { return LEFT + (t - T0) / Math.max(T1 - T0, 1e-9) * (ch.w - LEFT - RIGHT); }
  function drawChart(ch) {
    var W2 = ch.cv.clientWidth; ch.w = W2;
    [ch.cv, ch.ov].forEach(function (c) { c.width = Math.round(W2 * DPR); c.height = Math.round(ch.h * DPR); });
    var ctx = ch.cv.getContext('2d'); ctx.setTransform(DPR, 0, 0, DPR, 0, 0);
    ctx.fillStyle = '#fff'; ctx.fillRect(0, 0, W2, ch.h);
    ctx.font = '10px system-ui, sans-serif';
    ch.panels.forEach(function (p, k) {
      var y0 = TOP + k * (PANEL_H + GAP), lo = Infinity, hi = -Infinity;
      p.series.forEach(function (s) { s.y.forEach(function (v) { if (v !== null) { if (v < lo) lo = v; if (v > hi) hi = v; } }); });
      (p.limits || []).forEach(function (l) { lo = Math.min(lo, l.y); hi = Math.max(hi, l.y); });
      if (!isFinite(lo)) { lo = 0; hi = 1; }
      if (hi - lo < 1e-9) { hi += 1; lo -= 1; }
      var pad = 0.08 * (hi - lo); lo -= pad; hi += pad;
      if (p.floor !== undefined) lo = Math.max(lo, p.floor);
      p.lo = lo; p.hi = hi; p.y0 = y0;
      var ty = function (v) { return y0 + PANEL_H - (v - lo) / (hi - lo) * PANEL_H; };
      ctx.strokeStyle = '#cfd8dc'; ctx.lineWidth = 1; ctx.strokeRect(LEFT, y0, W2 - LEFT - RIGHT, PANEL_H);
      ctx.fillStyle = '#455a64';
      ctx.fillText(p.label, 4, y0 + 10);
      ctx.fillText(hi.toFixed(1), 4, y0 + 22); ctx.fillText(lo.toFixed(1), 4, y0 + PANEL_H);
      if (p.band) {
        ctx.fillStyle = 'rgba(76,175,80,0.10)';
        ctx.fillRect(LEFT, ty(p.band[1]), W2 - LEFT - RIGHT, ty(p.band[0]) - ty(p.band[1]));
      }
      (p.limits || []).forEach(function (l) {
        ctx.strokeStyle = l.color || '#e53935'; ctx.setLineDash([5, 3]); ctx.beginPath();
        ctx.moveTo(LEFT, ty(l.y)); ctx.lineTo(W2 - RIGHT, ty(l.y)); ctx.stroke(); ctx.setLineDash([]);
        ctx.fillStyle = l.color || '#e53935'; ctx.fillText(l.label, W2 - RIGHT - 90, ty(l.y) - 2);
      });
      ctx.save(); ctx.beginPath(); ctx.rect(LEFT, y0, W2 - LEFT - RIGHT, PANEL_H); ctx.clip();
      p.series.forEach(function (s) {
        ctx.strokeStyle = s.color; ctx.lineWidth = s.width || 1.2; ctx.beginPath();
        var pen = false;
        for (var i = 0; i < s.t.length; i++) {
          if (s.y[i] === null) { pen = false; continue; }
          var x = tx(ch, s.t[i]), y = ty(s.y[i]);
          if (pen) ctx.lineTo(x, y); else { ctx.moveTo(x, y); pen = true; }
        }
        ctx.stroke();
      });
      ctx.restore();
    });
    // time axis
    var yA = TOP + ch.panels.length * (PANEL_H + GAP) - GAP + 12, span = T1 - T0;
    var step = Math.pow(10, Math.floor(Math.log10(Math.max(span, 1) / 5)));
    if (span / step > 10) step *= 2;
    if (span / step > 10) step *= 2.5;
    ctx.fillStyle = '#455a64';
    for (var t = Math.ceil(T0 / step) * step; t <= T1; t += step) ctx.fillText(t.toFixed(0) + ' s', tx(ch, t) - 8, yA);
  }
  function drawCursor(ch) {
    var ctx = ch.ov.getContext('2d'); ctx.setTransform(DPR, 0, 0, DPR, 0, 0);
    ctx.clearRect(0, 0, ch.w, ch.h);
    var x = tx(ch, cursor);
    ctx.strokeStyle = '#ff6f00'; ctx.lineWidth = 1.5; ctx.beginPath();
    ctx.moveTo(x, TOP); ctx.lineTo(x, ch.h - AXIS); ctx.stroke();
  }
  IDS.forEach(function (id) {
    var L = D.logs[id], lim = LIM[id] || {}, c = color(id), panels = [];
    if (L.bank) {
      var lb = lim.max_bank_deg !== undefined ? [{y: lim.max_bank_deg, label: '+\u03c6max ' + lim.max_bank_deg.toFixed(0) + '\u00b0'},
        {y: -lim.max_bank_deg, label: '\u2212\u03c6max'}] : [];
      panels.push({label: 'bank \u00b0', series: [{t: L.t, y: L.bank, color: c}], limits: lb});
    }
    if (L.spd) {
      var ss = [];
      if (L.cmd) ss.push({t: L.t, y: L.cmd, color: '#9e9e9e', width: 1});
      ss.push({t: L.t, y: L.spd, color: c});
      var band = lim.min_speed_mps !== undefined ? [lim.min_speed_mps, lim.max_speed_mps] : null;
      var ll = band ? [{y: band[0], label: 'min ' + band[0].toFixed(1) + ' m/s', color: '#43a047'},
        {y: band[1], label: 'max ' + band[1].toFixed(1) + ' m/s', color: '#43a047'}] : [];
      panels.push({label: 'speed m/s', series: ss, limits: ll, band: band});
    }
    if (L.xt) panels.push({label: 'cross-track m', series: [{t: L.t, y: L.xt, color: c}], limits: [{y: 0, label: '', color: '#b0bec5'}]});
    var title = id + (lim.airframe ? ' (' + lim.airframe + ')' : '') + ': bank against \u03c6max, speed against its band (grey: command), cross-track error';
    if (panels.length) makeChart(title, panels);
  });
  if (D.team) {
    var tp = [{label: 'separation m', series: [{t: D.team.t, y: D.team.separation_m, color: '#37474f'}], limits: [], floor: 0}];
    if (D.team.coordination_error_s) tp.push({label: 'max|\u03bei\u2212\u03bej| s', series: [{t: D.team.t, y: D.team.coordination_error_s, color: '#6a1b9a'}], limits: []});
    makeChart('team: least separation between aircraft' + (D.team.coordination_error_s ? ', coordination error' : ''), tp);
  }

  // ---------------------------------------------------------------- events and state table
  var evItems = [];
  (function () {
    var ol = $('events');
    D.events.forEach(function (e) {
      var li = document.createElement('li'), d = e.data || {}, extra = [];
      ['target', 'reason', 'trigger', 'phase', 'segment'].forEach(function (k) {
        if (d[k] !== undefined && d[k] !== null) extra.push(k + ' ' + d[k]);
      });
      li.innerHTML = '<span class="t"></span> <span class="v"></span> <span class="k"></span> <span class="x"></span>';
      li.children[0].textContent = e.time_s.toFixed(1) + ' s';
      li.children[1].textContent = e.vehicle || 'team';
      li.children[2].textContent = e.kind;
      li.children[3].textContent = extra.join(', ');
      li.dataset.t = e.time_s; li.dataset.kind = e.kind;
      li.addEventListener('click', function () { pause(); seek(e.time_s); });
      ol.appendChild(li); evItems.push({li: li, t: e.time_s, seg: e.kind === 'segment_started'});
    });
    var box = $('segstarts');
    function filter() { evItems.forEach(function (it) { if (it.seg) it.li.hidden = !box.checked; }); }
    box.addEventListener('change', filter);
    filter();
  })();
  function updateEvents() {
    var cur = -1;
    for (var k = 0; k < evItems.length; k++) if (evItems[k].t <= cursor + 1e-9 && !evItems[k].li.hidden) cur = k;
    for (k = 0; k < evItems.length; k++) {
      evItems[k].li.className = (k === cur ? 'current' : (k < cur ? 'past' : '')) + (evItems[k].seg ? ' seg' : '');
    }
  }
  function updateState() {
    var rows = ['<tr><th></th><th>N m</th><th>E m</th><th>hdg \u00b0</th><th>bank \u00b0</th><th>V m/s</th><th>xt m</th></tr>'];
    IDS.forEach(function (id) {
      var s = at(id, cursor);
      rows.push('<tr><td><span class="swatch" style="background:' + color(id) + '"></span>' + id + (s.active ? '' : ' \u2013') +
        '</td><td>' + fmt(s.north_m, 0) + '</td><td>' + fmt(s.east_m, 0) + '</td><td>' + fmt(s.heading_deg, 0) +
        '</td><td>' + fmt(s.bank_deg, 1) + '</td><td>' + fmt(s.speed_mps, 1) + '</td><td>' + fmt(s.cross_track_m, 1) + '</td></tr>');
    });
    $('state').innerHTML = rows.join('');
  }

  // ---------------------------------------------------------------- time
  var slider = $('slider');
  slider.min = T0; slider.max = T1; slider.value = T0;
  function render() {
    drawMap();
    charts.forEach(drawCursor);
    updateEvents(); updateState();
    slider.value = cursor;
    $('clock').textContent = 't = ' + cursor.toFixed(1) + ' s / ' + T1.toFixed(0) + ' s';
  }
  function seek(t) {
    t = Number(t);
    if (!isFinite(t)) throw new Error('seek: t_s must be a finite number, got ' + t);
    cursor = Math.min(Math.max(t, T0), T1);
    render();
    return cursor;
  }
  function frame(now) {
    if (!playing) return;
    if (lastWall !== null) cursor = Math.min(T1, cursor + (now - lastWall) / 1000 * speed);
    lastWall = now;
    render();
    if (cursor >= T1) { pause(); return; }
    window.requestAnimationFrame(frame);
  }
  function play() {
    if (playing) return;
    if (cursor >= T1) cursor = T0;
    playing = true; lastWall = null; $('play').innerHTML = '&#10074;&#10074;';
    window.requestAnimationFrame(frame);
  }
  function pause() { playing = false; $('play').innerHTML = '&#9654;'; }
  $('play').addEventListener('click', function () { if (playing) pause(); else play(); });
  $('speed').addEventListener('change', function () { speed = Number($('speed').value); });
  slider.addEventListener('input', function () { seek(slider.value); });
  document.addEventListener('keydown', function (ev) {
    if (ev.key === ' ' && ev.target.tagName !== 'INPUT' && ev.target.tagName !== 'SELECT') {
      ev.preventDefault(); if (playing) pause(); else play();
    }
  });

  function resize() {
    DPR = window.devicePixelRatio || 1;
    if (!map.clientWidth || !map.clientHeight) return;
    var first = W === 0;
    W = map.clientWidth; H = map.clientHeight;
    map.width = Math.round(W * DPR); map.height = Math.round(H * DPR);
    base.width = map.width; base.height = map.height;
    if (first) fitView();
    drawBase();
    charts.forEach(drawChart);
    render();
  }
  window.addEventListener('resize', resize);
  layerToggles();
  resize();

  window.aerospline = {
    seek: seek, state: state, play: play, pause: pause,
    setSpeed: function (x) { speed = Number(x); $('speed').value = String(x); },
    time: function () { return cursor; }, range: [T0, T1], data: D,
    readyMs: window.performance.now(), firstFrameMs: null
  };
  window.requestAnimationFrame(function () { window.aerospline.firstFrameMs = window.performance.now(); });
})();
