"""The operator page served at ``/`` (one self-contained HTML document)."""

from __future__ import annotations

import html

__all__ = ["render_page"]


def render_page(channels: dict[str, str | None]) -> str:
    """The page with one button per channel (``name -> None`` if available, else why not).

    Unavailable channels get a disabled button whose tooltip says what is missing.
    """
    buttons = []
    for name, missing in channels.items():
        n = html.escape(name, quote=True)
        if missing is None:
            buttons.append(f'<button data-channel="{n}" id="btn-{n}">{n.upper()}</button>')
        else:
            buttons.append(f'<button data-channel="{n}" id="btn-{n}" disabled class="missing" '
                           f'title="{html.escape(missing, quote=True)}">{n.upper()}</button>')
    return _PAGE.replace("{{CHANNEL_BUTTONS}}", "".join(buttons))


_PAGE = r"""<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>steadyframe live</title>
<style>
  :root { --bg:#0f1418; --panel:#182127; --line:#27343d; --text:#e6edf1; --dim:#8da1ad;
          --accent:#38bdf8; --ok:#34d399; --warn:#fbbf24; --bad:#f87171; }
  * { box-sizing: border-box; }
  body { margin:0; background:var(--bg); color:var(--text);
         font:14px/1.4 system-ui, -apple-system, "Segoe UI", Roboto, "DejaVu Sans", sans-serif; }
  header { display:flex; align-items:center; gap:14px; padding:10px 18px;
           border-bottom:1px solid var(--line); background:#121a1f; }
  header h1 { font-size:17px; margin:0; font-weight:600; letter-spacing:.3px; }
  header h1 span { color:var(--accent); }
  #src { color:var(--dim); font-family:ui-monospace, "DejaVu Sans Mono", monospace; font-size:12px;
         overflow:hidden; text-overflow:ellipsis; white-space:nowrap; max-width:45vw; }
  .pill { margin-left:auto; padding:3px 10px; border-radius:999px; font-size:12px; font-weight:600;
          background:#1f2d35; color:var(--dim); border:1px solid var(--line); }
  .pill.running { color:var(--ok); border-color:#1f5b47; }
  .pill.reconnecting { color:var(--warn); border-color:#6b5416; }
  .pill.failed, .pill.ended, .pill.closed, .pill.offline { color:var(--bad); border-color:#6b2a2a; }
  main { padding:14px 18px; display:grid; gap:14px; }
  .views { display:grid; grid-template-columns:1fr 1fr; gap:14px; }
  figure { margin:0; background:var(--panel); border:1px solid var(--line); border-radius:8px; overflow:hidden; }
  figcaption { display:flex; justify-content:space-between; padding:7px 12px; font-size:12px;
               color:var(--dim); border-bottom:1px solid var(--line); text-transform:uppercase; letter-spacing:.8px; }
  figcaption b { color:var(--text); font-weight:600; }
  .frame { aspect-ratio:16/9; background:#000 center/contain no-repeat; display:flex; align-items:center;
           justify-content:center; }
  .frame img { width:100%; height:100%; object-fit:contain; display:block; }
  .figures { display:grid; grid-template-columns:repeat(auto-fit, minmax(104px, 1fr)); gap:10px; }
  .fig { background:var(--panel); border:1px solid var(--line); border-radius:8px; padding:8px 12px; }
  .fig .k { color:var(--dim); font-size:11px; text-transform:uppercase; letter-spacing:.7px; }
  .fig .v { font-size:21px; font-weight:600; font-variant-numeric:tabular-nums; margin-top:2px; }
  .fig .v small { font-size:12px; color:var(--dim); font-weight:400; }
  .i-low { color:var(--ok); } .i-medium { color:var(--warn); } .i-high { color:var(--bad); }
  .controls { display:flex; flex-wrap:wrap; gap:22px; align-items:center; background:var(--panel);
              border:1px solid var(--line); border-radius:8px; padding:10px 14px; }
  .controls .label { color:var(--dim); font-size:12px; text-transform:uppercase; letter-spacing:.7px; margin-right:8px; }
  .seg { display:inline-flex; border:1px solid var(--line); border-radius:6px; overflow:hidden; }
  .seg button { background:transparent; color:var(--text); border:0; border-right:1px solid var(--line);
                padding:6px 14px; font:inherit; cursor:pointer; }
  .seg button:last-child { border-right:0; }
  .seg button.active { background:var(--accent); color:#04202e; font-weight:600; }
  .seg button.missing { color:var(--dim); cursor:not-allowed; text-decoration:line-through; }
  input[type=range] { width:180px; vertical-align:middle; accent-color:var(--accent); }
  #strengthValue { display:inline-block; width:2.4em; text-align:right; font-variant-numeric:tabular-nums; }
  .apply { margin-left:10px; background:#23323b; color:var(--text); border:1px solid var(--line); border-radius:6px;
           padding:6px 12px; font:inherit; cursor:pointer; }
  #msg { color:var(--dim); font-size:12px; margin-left:auto; }
  #msg.err { color:var(--bad); }
  @media (max-width: 900px) { .views { grid-template-columns:1fr; } }
</style>
</head>
<body>
<header>
  <h1>steady<span>frame</span> live</h1>
  <div id="src">connecting&hellip;</div>
  <div id="state" class="pill">connecting</div>
</header>
<main>
  <section class="views">
    <figure><figcaption><span>Raw</span><b id="rawInfo">camera</b></figcaption>
      <div class="frame"><img id="raw" alt="raw stream"></div></figure>
    <figure><figcaption><span>Stabilized</span><b id="stabInfo">&nbsp;</b></figcaption>
      <div class="frame"><img id="stab" alt="stabilized stream"></div></figure>
  </section>
  <section class="figures">
    <div class="fig"><div class="k">fps in</div><div class="v" id="fpsIn">&ndash;</div></div>
    <div class="fig"><div class="k">fps out</div><div class="v" id="fpsOut">&ndash;</div></div>
    <div class="fig"><div class="k">latency</div><div class="v" id="latency">&ndash;</div></div>
    <div class="fig"><div class="k">inliers</div><div class="v" id="inliers">&ndash;</div></div>
    <div class="fig"><div class="k">intensity</div><div class="v" id="intensity">&ndash;</div></div>
    <div class="fig"><div class="k">channel</div><div class="v" id="channel">&ndash;</div></div>
    <div class="fig"><div class="k">strength</div><div class="v" id="strength">&ndash;</div></div>
    <div class="fig"><div class="k">dropped</div><div class="v" id="drops">&ndash;</div></div>
    <div class="fig"><div class="k">frames</div><div class="v" id="frames">&ndash;</div></div>
    <div class="fig"><div class="k">reconnects</div><div class="v" id="reconnects">&ndash;</div></div>
  </section>
  <section class="controls">
    <div><span class="label">Channel</span><span class="seg" id="channels">
      {{CHANNEL_BUTTONS}}
    </span></div>
    <div><span class="label">Smoothing strength</span>
      <input type="range" id="strengthRange" min="0" max="60" step="1" value="10">
      <span id="strengthValue">10</span> frames
      <button class="apply" id="applyStrength">Apply</button></div>
    <div id="msg"></div>
  </section>
</main>
<script>
(function () {
  "use strict";
  // The token (if the page was opened with ?token=...) is now in an HttpOnly cookie: take it out of
  // the address bar so that it is not bookmarked or shared; every request below carries the cookie.
  var params = new URLSearchParams(location.search);
  if (params.has("token")) {
    var rest = new URLSearchParams(location.search); rest.delete("token");
    history.replaceState(null, "", location.pathname + (rest.toString() ? "?" + rest.toString() : ""));
  }
  function $(id) { return document.getElementById(id); }
  function msg(text, err) { var m = $("msg"); m.textContent = text; m.className = err ? "err" : ""; }

  function post(body) {
    return fetch("/api/settings", {method: "POST", headers: {"Content-Type": "application/json"},
                                   body: JSON.stringify(body), credentials: "same-origin"})
      .then(function (r) { return r.json().then(function (j) { if (!r.ok) throw new Error(j.error || r.status); return j; }); })
      .then(function (j) {
        msg("now " + j.channel + ", strength " + j.strength);
        $("channel").textContent = j.channel;
        buttons.forEach(function (b) { b.classList.toggle("active", b.dataset.channel === j.channel); });
        return j;
      })
      .catch(function (e) { msg(String(e.message || e), true); });
  }
  window.setChannel = function (name) { return post({channel: name}); };
  window.setStrength = function (n) { return post({strength: parseInt(n, 10)}); };

  var buttons = document.querySelectorAll("#channels button");
  buttons.forEach(function (b) { b.addEventListener("click", function () { setChannel(b.dataset.channel); }); });
  $("strengthRange").addEventListener("input", function () { $("strengthValue").textContent = this.value; });
  $("applyStrength").addEventListener("click", function () { setStrength($("strengthRange").value); });

  function fmt(v, digits, unit) {
    if (v === null || v === undefined) return "\u2013";
    var s = typeof v === "number" ? v.toFixed(digits) : String(v);
    return unit ? s + " <small>" + unit + "</small>" : s;
  }
  var touched = false;
  $("strengthRange").addEventListener("change", function () { touched = true; });
  function show(s) {
    $("fpsIn").innerHTML = fmt(s.capture_fps, 1);
    $("fpsOut").innerHTML = fmt(s.fps_out, 1);
    $("latency").innerHTML = fmt(s.latency_ms_mean, 1, "ms");
    $("inliers").innerHTML = fmt(s.inliers, 0);
    var it = $("intensity"); it.textContent = s.motion_intensity || "\u2013"; it.className = "v i-" + (s.motion_intensity || "");
    $("channel").textContent = s.channel;
    $("strength").innerHTML = fmt(s.strength, 0, "frames");
    $("drops").innerHTML = fmt(s.dropped, 0);
    $("frames").innerHTML = fmt(s.frames_processed, 0);
    $("reconnects").innerHTML = fmt(s.reconnects, 0);
    var st = $("state"); st.textContent = s.state; st.className = "pill " + s.state;
    $("src").textContent = s.source + (s.width ? "  \u00b7  " + s.width + "\u00d7" + s.height : "");
    $("stabInfo").textContent = s.channel + " \u00b7 " + s.smoother + " " + s.strength + " \u00b7 lookahead " + s.latency_frames;
    $("rawInfo").textContent = s.error ? s.error : (s.capture_fps ? s.capture_fps.toFixed(1) + " fps" : "source");
    buttons.forEach(function (b) { b.classList.toggle("active", b.dataset.channel === s.channel); });
    if (!touched) { $("strengthRange").value = s.strength; $("strengthValue").textContent = s.strength; }
  }
  function offline() { var st = $("state"); st.textContent = "offline"; st.className = "pill offline"; }
  // live figures arrive over a WebSocket (pushed every 500 ms); reconnect with a growing pause
  var wait = 500;
  function connect() {
    var ws = new WebSocket((location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/ws");
    ws.onmessage = function (ev) { wait = 500; try { show(JSON.parse(ev.data)); } catch (e) { /* ignore */ } };
    ws.onclose = function () { offline(); setTimeout(connect, wait); wait = Math.min(wait * 2, 8000); };
  }
  $("raw").src = "/stream/raw.mjpg";
  $("stab").src = "/stream/stabilized.mjpg";
  connect();
  // test hooks: ?autoswitch=orb presses that channel's button, ?autostrength=N applies a strength
  if (params.get("autoswitch")) {
    setTimeout(function () { var b = $("btn-" + params.get("autoswitch")); if (b) b.click(); }, 300);
  }
  if (params.get("autostrength")) {
    setTimeout(function () { $("strengthRange").value = params.get("autostrength"); $("applyStrength").click(); }, 400);
  }
})();
</script>
</body>
</html>
"""
