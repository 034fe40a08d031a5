(function () {
  "use strict";
  var D = JSON.parse(document.getElementById("fm2plan-data").textContent);
  var TYPES = {f4: Float32Array, f8: Float64Array, i4: Int32Array, u1: Uint8Array,
               i2: Int16Array};
  function arr(spec) {
    var bin = atob(spec.bdata), n = bin.length, buf = new ArrayBuffer(n);
    var u8 = new Uint8Array(buf);
    for (var i = 0; i < n; i++) u8[i] = bin.charCodeAt(i);
    return new TYPES[spec.dtype](buf);
  }
  function hms(s) {
    s = Math.max(0, Math.round(s));
    var h = Math.floor(s / 3600), m = Math.floor(s % 3600 / 60), r = s % 60;
    return h + ":" + (m < 10 ? "0" : "") + m + ":" + (r < 10 ? "0" : "") + r;
  }
  function fix(v, d) { return isFinite(v) ? v.toFixed(d) : "–"; }
  function el(tag, attrs, text) {
    var e = document.createElement(tag);
    for (var k in attrs || {}) e.setAttribute(k, attrs[k]);
    if (text != null) e.textContent = text;
    return e;
  }

  var T = arr(D.anim.t), N = T.length, TS = D.time.scale, T0 = D.time.offset;
  var U = D.anim.uavs.map(function (u) {
    var o = {name: u.uav, x: arr(u.x), y: arr(u.y), z: arr(u.z), agl: arr(u.agl),
             speed: arr(u.speed), vz: arr(u.vz), phases: u.phases || null};
    o.phase = u.phase ? arr(u.phase) : null;
    o.sortie = u.sortie ? arr(u.sortie) : null;
    return o;
  });
  var color = {};
  D.uavs.forEach(function (u) { color[u.name] = u.color; });

  var state = {uav: {}, sortie: {}, layer: {}, k: 0, playing: false, pending: null};
  D.uavs.forEach(function (u) { state.uav[u.name] = true; });
  D.sorties.forEach(function (s) { state.sortie[s] = true; });
  D.layers.forEach(function (l) { state.layer[l.key] = l.on !== false; });

  var gd3 = document.getElementById("view3d"), gdm = document.getElementById("map"),
      gdt = document.getElementById("timeline");
  var slider = document.getElementById("slider"), clock = document.getElementById("clock"),
      play = document.getElementById("play"), speed = document.getElementById("speed");
  var config = {responsive: true, displaylogo: false, scrollZoom: true};

  // ---- header
  (function summary() {
    var s = D.summary, box = document.getElementById("summary");
    var parts = [s.uavs + " UAV" + (s.uavs > 1 ? "s" : ""), "duration " + s.duration];
    if (s.vehicle) parts.unshift(s.vehicle);
    if (s.pos != null) parts.push("POS " + s.pos + " %");
    if (s.min_separation_m != null)
      parts.push("closest approach " + s.min_separation_m.toFixed(1) + " m");
    parts.forEach(function (p) { box.appendChild(el("span", {}, p)); });
    Object.keys(s.checks).forEach(function (k) {
      box.appendChild(el("span", {"class": s.checks[k] ? "ok" : "bad"},
                         k.replace(/_ok$/, "") + (s.checks[k] ? " ✓" : " ✗")));
    });
    (s.warnings || []).forEach(function (w) {
      box.appendChild(el("span", {"class": "warn"}, "⚠ " + w));
    });
    document.getElementById("crs").textContent = s.crs;
    document.getElementById("deviation").textContent = s.deviation_m;
  })();

  // ---- visibility: a trace is shown when its UAV(s), sortie, team and layer are on
  function shown(meta) {
    if (!meta) return true;
    if (meta.layer && !state.layer[meta.layer]) return false;
    if (meta.uav && !state.uav[meta.uav]) return false;
    if (meta.uavs && !meta.uavs.every(function (u) { return state.uav[u]; })) return false;
    if (meta.team && !D.uavs.some(function (u) {
      return u.team === meta.team && state.uav[u.name]; })) return false;
    if (meta.sortie != null && !meta.marker && !state.sortie[meta.sortie]) return false;
    return true;
  }
  var visPending = false;
  function applyVisibility() {        // once a frame, however many boxes changed
    if (visPending) return;
    visPending = true;
    requestAnimationFrame(function () { visPending = false; restyleVisibility(); });
  }
  function restyleVisibility() {
    [gd3, gdm, gdt].forEach(function (gd) {
      var idx = [], vis = [];
      gd.data.forEach(function (tr, i) {
        var v = shown(tr.meta);
        if ((tr.visible !== false) !== v) { idx.push(i); vis.push(v); }
      });
      if (idx.length) Plotly.restyle(gd, {visible: vis}, idx);
    });
  }

  // ---- legend
  function box(checked, onchange) {
    var c = el("input", {type: "checkbox"});
    c.checked = checked;
    c.addEventListener("change", function () { onchange(c.checked); applyVisibility(); });
    return c;
  }
  function uavRow(u, cls) {
    var lab = el("label", {"class": cls || "", "data-uav": u.name});
    lab.appendChild(box(true, function (on) { state.uav[u.name] = on; syncTeams(); }));
    var sw = el("span", {"class": "sw"});
    sw.style.background = u.color;
    lab.appendChild(sw);
    lab.appendChild(document.createTextNode(u.name));
    return lab;
  }
  var teamBoxes = [];
  function syncTeams() {
    teamBoxes.forEach(function (tb) {
      var on = tb.members.filter(function (m) { return state.uav[m]; }).length;
      tb.box.checked = on === tb.members.length;
      tb.box.indeterminate = on > 0 && on < tb.members.length;
    });
  }
  (function legend() {
    var L = document.getElementById("legend");
    L.appendChild(el("h3", {}, D.teams.length ? "Teams and UAVs" : "UAVs"));
    var free = D.uavs.filter(function (u) { return u.team == null; });
    D.teams.forEach(function (team) {
      var members = D.uavs.filter(function (u) { return u.team === team; });
      var lab = el("label", {"class": "team", "data-team": team});
      var names = members.map(function (m) { return m.name; });
      var b = box(true, function (on) {
        names.forEach(function (m) { state.uav[m] = on; });
        L.querySelectorAll("label[data-uav]").forEach(function (x) {
          if (names.indexOf(x.dataset.uav) >= 0) x.querySelector("input").checked = on;
        });
      });
      teamBoxes.push({box: b, members: names});
      lab.appendChild(b);
      lab.appendChild(document.createTextNode("team " + team));
      L.appendChild(lab);
      members.forEach(function (u) { L.appendChild(uavRow(u, "member")); });
    });
    free.forEach(function (u) { L.appendChild(uavRow(u)); });
    if (D.sorties.length) {
      var h = el("h3", {}, "Sorties ");
      var chips = el("div", {"class": "chips"});
      function all(on) {
        return function () {
          D.sorties.forEach(function (s) { state.sortie[s] = on; });
          chips.querySelectorAll("input").forEach(function (c) { c.checked = on; });
          applyVisibility();
        };
      }
      [["all", true], ["none", false]].forEach(function (a) {
        var b = el("button", {type: "button", "class": "mini", "data-sorties": a[0]}, a[0]);
        b.addEventListener("click", all(a[1]));
        h.appendChild(b);
      });
      L.appendChild(h);
      D.sorties.forEach(function (s) {
        var lab = el("label", {"data-sortie": s, title: "sortie " + s});
        lab.appendChild(box(true, function (on) { state.sortie[s] = on; }));
        lab.appendChild(document.createTextNode(String(s)));
        chips.appendChild(lab);
      });
      L.appendChild(chips);
    }
    L.appendChild(el("h3", {}, "Layers"));
    D.layers.forEach(function (l) {
      var lab = el("label", {"data-layer": l.key});
      lab.appendChild(box(state.layer[l.key], function (on) { state.layer[l.key] = on; }));
      lab.appendChild(document.createTextNode(l.label));
      L.appendChild(lab);
    });
  })();

  // ---- readout of every UAV at the slider's time
  var readout = document.getElementById("readout");
  (function () {
    var head = el("tr");
    ["UAV", "alt m", "AGL m", "m/s", "nearest m"].forEach(function (h) {
      head.appendChild(el("th", {}, h));
    });
    readout.appendChild(head);
    U.forEach(function (u) {
      var tr = el("tr", {"data-uav": u.name});
      var td = el("td");
      var sw = el("span", {"class": "sw"});
      sw.style.background = color[u.name];
      td.appendChild(sw);
      td.appendChild(document.createTextNode(" " + u.name));
      tr.appendChild(td);
      for (var i = 0; i < 4; i++) tr.appendChild(el("td"));
      readout.appendChild(tr);
    });
  })();
  function phaseOf(u, k) { return u.phase ? u.phases[u.phase[k]] : null; }
  function updateReadout(k) {
    var rows = readout.querySelectorAll("tr[data-uav]");
    U.forEach(function (u, i) {
      var best = Infinity, who = "";
      U.forEach(function (v, j) {
        if (i === j) return;
        var dx = (u.x[k] - v.x[k]) * 1000, dy = (u.y[k] - v.y[k]) * 1000, dz = u.z[k] - v.z[k];
        var d = Math.sqrt(dx * dx + dy * dy + dz * dz);
        if (d < best) { best = d; who = v.name; }
      });
      var c = rows[i].children, ph = phaseOf(u, k);
      c[0].title = ph ? ph : "";
      c[1].textContent = fix(u.z[k], 0);
      c[2].textContent = fix(u.agl[k], 0);
      c[3].textContent = fix(u.speed[k], 1);
      c[4].textContent = U.length > 1 ? fix(best, 0) : "–";
      c[4].title = who;
    });
  }
  function markerText(u, k) {
    var ph = phaseOf(u, k);
    return hms(T[k]) + (ph ? " · " + ph : "") + (u.sortie ? " · sortie " + u.sortie[k] : "") +
      "<br>altitude " + fix(u.z[k], 0) + " m · over surface " + fix(u.agl[k], 0) + " m" +
      "<br>speed " + fix(u.speed[k], 1) + " m/s · vertical " + fix(u.vz[k], 1) + " m/s";
  }

  // ---- moving the formation
  // the time cursor over the time panels: a line of its own (a layout shape would redraw
  // every series at each step)
  var cursor = document.getElementById("cursor");
  function placeCursor() {
    var fl = gdt._fullLayout, xa = fl && fl.xaxis;
    if (!xa || !xa.l2p) return;
    var px = xa._offset + xa.l2p(T[state.k] * TS + T0);
    cursor.style.left = px + "px";
    cursor.style.top = fl.margin.t + "px";
    cursor.style.height = (fl.height - fl.margin.t - fl.margin.b) + "px";
    cursor.style.display = px < xa._offset || px > xa._offset + xa._length ? "none" : "block";
  }
  // 3D: the UAV and a line down to the surface under it; map: the UAV
  function markerUpdate(k) {
    var m = {x3: [], y3: [], z3: [], t3: [], x: [], y: [], text: []};
    U.forEach(function (u) {
      var x = u.x[k], y = u.y[k], z = u.z[k], g = z - u.agl[k], txt = markerText(u, k);
      m.x3.push([x, x]); m.y3.push([y, y]); m.z3.push([z, isFinite(g) ? g : z]);
      m.t3.push([txt, txt]); m.x.push([x]); m.y.push([y]); m.text.push([txt]);
    });
    return m;
  }
  var ready = false;                 // the panels are plotted (before: nothing to restyle)
  function draw(k) {
    if (!ready) return;
    var m = markerUpdate(k);
    Plotly.restyle(gd3, {x: m.x3, y: m.y3, z: m.z3, text: m.t3}, D.view3d.markers);
    Plotly.restyle(gdm, {x: m.x, y: m.y, text: m.text}, D.map.markers);
    placeCursor();
    updateReadout(k);
  }
  function setStep(k) {
    k = Math.max(0, Math.min(N - 1, k | 0));
    state.k = k;
    slider.value = k;
    clock.textContent = hms(T[k]) + " / " + hms(T[N - 1]);
    if (state.pending == null) {
      state.pending = k;
      requestAnimationFrame(function () { var j = state.pending; state.pending = null; draw(j); });
    } else {
      state.pending = k;
    }
  }
  function stepOfTime(t) {
    var lo = 0, hi = N - 1;
    while (hi - lo > 1) { var mid = (lo + hi) >> 1; if (T[mid] < t) lo = mid; else hi = mid; }
    return (t - T[lo] < T[hi] - t) ? lo : hi;
  }

  var span = T[N - 1] - T[0];
  [1, 10, 30, 60, 120, 300, 600, 1200, 3600].forEach(function (v) {
    var o = el("option", {value: v}, "×" + v);
    speed.appendChild(o);
  });
  var pick = [1, 10, 30, 60, 120, 300, 600, 1200, 3600].filter(function (v) {
    return span / v >= 40; });
  speed.value = pick.length ? pick[pick.length - 1] : 1;
  // playing: the time runs at the chosen speed; the formation is redrawn at most every other
  // frame's duration (a slow software-rendered 3D view still answers the pause)
  var last = null, simT = 0, drawnAt = 0, frame = 16;
  function tick(now) {
    if (!state.playing) return;
    if (last != null) {
      simT += (now - last) / 1000 * Number(speed.value);
      frame = 0.8 * frame + 0.2 * (now - last);
    }
    last = now;
    if (simT >= T[N - 1]) { simT = T[N - 1]; setStep(N - 1); stop(); return; }
    if (now - drawnAt >= Math.min(1000, 2 * frame)) { drawnAt = now; setStep(stepOfTime(simT)); }
    requestAnimationFrame(tick);
  }
  function start() {
    if (state.k >= N - 1) setStep(0);
    state.playing = true; last = null; simT = T[state.k];
    play.innerHTML = "&#10073;&#10073;";
    requestAnimationFrame(tick);
  }
  function stop() { state.playing = false; play.innerHTML = "&#9654;"; }

  slider.max = N - 1;
  slider.addEventListener("input", function () { if (state.playing) simT = T[slider.value | 0];
                                                 setStep(slider.value | 0); });
  play.addEventListener("click", function () { if (state.playing) stop(); else start(); });
  document.addEventListener("keydown", function (e) {
    // space plays or pauses (a focused button or field handles its own keys)
    var own = ["INPUT", "SELECT", "BUTTON", "TEXTAREA"].indexOf(e.target.tagName) >= 0;
    if (e.code === "Space" && !own) {
      e.preventDefault(); if (state.playing) stop(); else start();
    }
  });

  // the markers start at the first step (set before plotting: no redraw)
  (function () {
    var m = markerUpdate(0);
    D.view3d.markers.forEach(function (i, j) {
      var tr = D.view3d.data[i];
      tr.x = m.x3[j]; tr.y = m.y3[j]; tr.z = m.z3[j]; tr.text = m.t3[j];
    });
    D.map.markers.forEach(function (i, j) {
      var tr = D.map.data[i];
      tr.x = m.x[j]; tr.y = m.y[j]; tr.text = m.text[j];
    });
  })();
  performance.mark("fm2plan:data");
  Plotly.newPlot(gdm, D.map.data, D.map.layout, config).then(function () {
    performance.mark("fm2plan:map");
    return Plotly.newPlot(gdt, D.timeline.data, D.timeline.layout, config);
  }).then(function () {
    performance.mark("fm2plan:timeline");
    return Plotly.newPlot(gd3, D.view3d.data, D.view3d.layout, config);
  }).then(function () {
    performance.mark("fm2plan:view3d");
    gdt.on("plotly_click", function (ev) {
      if (!ev.points || !ev.points.length) return;
      var x = ev.points[0].x;
      var t = ((typeof x === "string" ? Date.parse(x.replace(" ", "T") + "Z") : x) - T0) / TS;
      if (isFinite(t)) setStep(stepOfTime(t));
    });
    gdt.on("plotly_relayout", placeCursor);
    gdt.on("plotly_afterplot", placeCursor);
    ready = true;
    if (state.k) draw(state.k);      // the slider was moved while the panels were plotted
    clock.textContent = hms(T[state.k]) + " / " + hms(T[N - 1]);
    placeCursor();
    updateReadout(state.k);
    window.fm2plan = {data: D, setStep: setStep, state: state,
                      graphs: {view3d: gd3, map: gdm, timeline: gdt}};
    performance.mark("fm2plan:ready");
    document.body.setAttribute("data-ready", "1");
  });
})();
