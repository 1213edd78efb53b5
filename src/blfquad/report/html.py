"""The self-contained ``report.html`` of a :class:`~blfquad.report.content.Reproduction`.

One file, no network: CSS inline, figures as base64 PNG data URIs, the 3D flight views drawn by
plotly.js (the copy the ``plotly`` package ships, embedded once in ``<script id="plotly-bundle">``)
from each scene's Plotly figure as JSON.  Every number of a results table carries its
full-precision value (``data-value``) and its place in the results file (``data-csv``,
``data-csv-row``, ``data-col``), so the page can be checked against the files.

On load the page checks itself and writes the result into ``<pre id="selfcheck">`` (JSON: how
many figures and 3D views drew non-blank pixels, every resource loaded from outside the page,
and every script error or ``console.error``);
the tests read it from a headless browser.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..scenarios.world import plane_basis
from .content import tally
from .markup import BADGE, el, esc, figure, png_uri, section, verdict_item
from .results_table import ended_from_summary, not_compared, table_html, tolerance
from .sections import (
    baselines_html,
    chapter4_html,
    future_work_html,
    map_html,
    nested_html,
    world_tables_html,
)

__all__ = ["build_html", "ended_from_summary", "mission_scene", "not_compared", "table_html",
           "write_report"]



# --- the 3D scene ----------------------------------------------------------------------------
# Plotly figure dicts (``data``, ``layout``, ``frames``), drawn in the page by the plotly.js
# bundle that ships with the ``plotly`` package (embedded once, offline).
_FRAMES = 80  # time-slider steps of each scene
_OBSTACLE = dict(color="#8a8a8a", opacity=0.28, flatshading=True, hoverinfo="name",
                 showlegend=True, lighting=dict(ambient=0.7, diffuse=0.6))


def _dash(ls) -> str:
    """A matplotlib line style as a Plotly 3D line dash."""
    if ls in ("--", "-."):
        return "dash" if ls == "--" else "dashdot"
    if ls == ":":
        return "dot"
    if isinstance(ls, tuple) and len(ls) == 2 and ls[1]:
        return "dash"
    return "solid"


def _circle(c, n, r, k=48) -> np.ndarray:
    u, v = plane_basis(n)
    th = np.linspace(0.0, 2 * np.pi, k + 1)
    return np.asarray(c, float)[None] + r * (np.outer(np.cos(th), u) + np.outer(np.sin(th), v))


def _r(pts) -> list:
    return np.round(np.asarray(pts, float), 3).tolist()


def _downsample_idx(n: int, k: int = 1500) -> np.ndarray:
    if n <= k:
        return np.arange(n)
    return np.unique(np.r_[np.linspace(0, n - 1, k).astype(int), n - 1])


def _xyz(pts) -> dict:
    p = np.asarray(pts, float).reshape(-1, 3)
    return dict(x=_r(p[:, 0]), y=_r(p[:, 1]), z=_r(p[:, 2]))


def _line(pts, name, color, width=2.0, dash="solid", group=None, legend=False, hover=None):
    tr = dict(type="scatter3d", mode="lines", name=name, **_xyz(pts),
              line=dict(color=color, width=width, dash=dash), showlegend=legend,
              hoverinfo="name" if hover is None else "text")
    if hover is not None:
        tr["text"] = hover
    if group:
        tr["legendgroup"] = group
    return tr


def _grid_mesh(xyz: np.ndarray, name: str, closed_u: bool = True, **style) -> dict:
    """A Mesh3d of a (nu, nv, 3) grid of points (quads split into two triangles)."""
    nu, nv = xyz.shape[:2]
    idx = np.arange(nu * nv).reshape(nu, nv)
    ii, jj, kk = [], [], []
    for a in range(nu if closed_u else nu - 1):
        b = (a + 1) % nu
        for c in range(nv - 1):
            p, q, r, s = idx[a, c], idx[b, c], idx[b, c + 1], idx[a, c + 1]
            ii += [p, p]
            jj += [q, r]
            kk += [r, s]
    tr = dict(type="mesh3d", name=name, **_xyz(xyz.reshape(-1, 3)),
              i=[int(v) for v in ii], j=[int(v) for v in jj], k=[int(v) for v in kk],
              **{**_OBSTACLE, **style})
    return tr


def _obstacle_traces(obstacles, lo, hi) -> list:
    """The obstacles as surfaces (the ground as a plane over ``lo .. hi``, m)."""
    from ..scenarios import world as W

    traces: list = []
    for ob in obstacles:
        if isinstance(ob, W.Pipe):
            a = np.asarray(ob.axis_direction, float)
            s0 = np.asarray(ob.start, float)
            u, v = plane_basis(a)
            th = np.linspace(0, 2 * np.pi, 36, endpoint=False)
            ring = np.outer(np.cos(th), u) + np.outer(np.sin(th), v)
            for r, op in ((ob.inner_radius, 0.22), (ob.outer_radius, 0.12)):
                grid = np.stack([s0 + r * ring, s0 + a * ob.length + r * ring], axis=1)
                traces.append(_grid_mesh(grid, f"{ob.name} (pipe)", opacity=op,
                                         legendgroup=ob.name, showlegend=r == ob.inner_radius))
            for s in (0.0, ob.length):
                traces.append(_line(_circle(s0 + s * a, a, ob.inner_radius), ob.name, "#555555",
                                    width=3, group=ob.name))
        elif isinstance(ob, W.Ring):
            c, n = np.asarray(ob.center, float), np.asarray(ob.normal, float)
            n = n / np.linalg.norm(n)
            u, v = plane_basis(n)
            R, rt = ob.centerline_radius, ob.tube_radius
            ph = np.linspace(0, 2 * np.pi, 48, endpoint=False)
            ps = np.linspace(0, 2 * np.pi, 13)
            radial = np.cos(ph)[:, None, None] * u + np.sin(ph)[:, None, None] * v
            grid = (c + R * radial + rt * (np.cos(ps)[None, :, None] * radial
                                           + np.sin(ps)[None, :, None] * n))
            traces.append(_grid_mesh(grid, f"{ob.name} (ring)", color="#555555", opacity=0.6))
        elif isinstance(ob, W.Box):
            c, h = np.asarray(ob.center, float), np.asarray(ob.size, float) / 2
            corners = np.array([c + h * np.array([sx, sy, sz]) for sx in (-1, 1)
                                for sy in (-1, 1) for sz in (-1, 1)])
            faces = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
                     (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]
            traces.append(dict(type="mesh3d", name=f"{ob.name} (box)", **_xyz(corners),
                               i=[f[0] for f in faces], j=[f[1] for f in faces],
                               k=[f[2] for f in faces], **{**_OBSTACLE, "opacity": 0.45}))
        elif isinstance(ob, W.Ground):
            pad = 1.0
            x0, x1 = math.floor(lo[0] - pad), math.ceil(hi[0] + pad)
            y0, y1 = math.floor(lo[1] - pad), math.ceil(hi[1] + pad)
            corners = np.array([[x0, y0, ob.z], [x1, y0, ob.z], [x1, y1, ob.z], [x0, y1, ob.z]])
            traces.append(dict(type="mesh3d", name="ground", **_xyz(corners), i=[0, 0],
                               j=[1, 2], k=[2, 3], **{**_OBSTACLE, "color": "#c9c2b0",
                                                       "opacity": 0.35}))
    return traces


def mission_scene(report) -> dict:
    """The 3D view of a MissionReport as a Plotly figure dict.

    Obstacles are surfaces (``mesh3d``), the reference and each controller's path lines (one
    legend entry per controller toggles its path, vehicle and payload markers; hovering a path
    gives the time, the position error and its bound), drop targets and each payload's release
    and landing points markers, and a time slider (with play/pause) moves each vehicle along its
    path, the title naming the payload events passed.

    Returns
    -------
    dict
        ``data``, ``layout``, ``frames`` as :func:`plotly.graph_objects.Figure` takes them
        (plain JSON-able lists, coordinates in m, world frame, z up) and ``paths`` (``label``,
        ``color`` of each drawn path, for the page's captions).
    """
    from .. import layout as L
    from ..analysis.plots import STYLES

    mission = report.mission
    T = float(mission.spec.duration)
    data: list = []
    paths: list = []
    t_ref = np.linspace(0.0, T, 600)
    ref = np.asarray(mission.reference.evaluate(t_ref))[:, :3]
    data.append(_line(ref, "reference", "#000000", width=2, dash="dot", legend=True,
                      hover=[f"reference, t = {t:.2f} s" for t in t_ref]))
    paths.append(dict(label="reference", color="#000000"))
    allp = [ref]
    vehicles: list = []  # (trace index, t, p)
    events: list = []  # (time, text)
    markers: list = []
    for j, f in enumerate(report.flights):
        colour, ls = STYLES[j % len(STYLES)]
        res = f.result
        t = np.asarray(res.t, float)
        p = np.asarray(res.x[:, L.QX_POS], float)
        ok = np.all(np.isfinite(p), axis=1)
        t, p = t[ok], p[ok]
        e = np.asarray(res.e, float)[ok][:, :3] if getattr(res, "e", None) is not None and \
            np.ndim(res.e) == 2 and res.e.shape[1] >= 3 else np.full((len(t), 3), np.nan)
        bound = np.asarray(getattr(res, "error_upper", [np.nan] * 3), float)[:3]
        if not len(p):
            continue
        allp.append(p)
        k = _downsample_idx(len(p))
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.nanmax(np.abs(e[k]) / bound, axis=1) if np.all(bound > 0) else \
                np.full(len(k), np.nan)
        btxt = ", ".join(f"{b:.3g}" for b in bound)
        cols = np.round(np.column_stack([t[k], e[k], ratio]), 4).tolist()
        cd = [[v if math.isfinite(v) else None for v in row] for row in cols]
        data.append(dict(type="scatter3d", mode="lines", name=f.controller,
                         legendgroup=f.controller, **_xyz(p[k]),
                         line=dict(color=colour, width=4, dash=_dash(ls)), customdata=cd,
                         hovertemplate=(f"<b>{esc(f.controller)}</b><br>"
                                        "t = %{customdata[0]:.2f} s"
                                        "<br>position error (%{customdata[1]:.3f}, "
                                        "%{customdata[2]:.3f}, %{customdata[3]:.3f}) m"
                                        f"<br>bound ±({btxt}) m<br>largest |e|/bound "
                                        "%{customdata[4]:.2f}<extra></extra>")))
        paths.append(dict(label=f.controller, color=colour))
        vehicles.append((len(data), t, p, f.controller, colour))
        data.append(dict(type="scatter3d", mode="markers", name=f"{f.controller} vehicle",
                         legendgroup=f.controller, showlegend=False, **_xyz(p[:1]),
                         marker=dict(size=7, color=colour, symbol="diamond",
                                     line=dict(color="#000000", width=1)),
                         hovertemplate=f"{esc(f.controller)} at the slider's time<extra></extra>"))
        for d in f.drops:
            rt = float(d.release_time)
            events.append((rt, f"{f.controller} releases {d.target}"))
            markers.append(dict(type="scatter3d", mode="markers",
                                name=f"{f.controller}: {d.target}", legendgroup=f.controller,
                                showlegend=False,
                                **_xyz([d.release_position, d.landing.point]),
                                marker=dict(size=[5, 6], color=colour,
                                                           symbol=["circle", "x"]),
                                hovertext=[f"{f.controller}: releases {d.target} at {rt:g} s",
                                           f"{f.controller}: {d.target} lands "
                                           f"{d.miss_distance:.2f} m from the target's centre "
                                           f"({'on' if d.hit else 'off'} target)"],
                                hoverinfo="text"))
            if mission.name == "tray":
                markers.append(_line(_circle(np.asarray(d.surface_center, float), (0, 0, 1), 0.2,
                                             32), f"{f.controller} tray", colour, width=2,
                                     group=f.controller))
    for plan in mission.payloads:
        if plan.target_center is not None:
            c = np.asarray(plan.target_center, float)
            markers.append(_line(_circle(c, (0, 0, 1), plan.target_radius, 32),
                                 f"target {plan.payload.name}", "#e6a000", width=4,
                                 legend=True, group="targets"))
            markers.append(dict(type="scatter3d", mode="markers",
                                name=f"target {plan.payload.name}", legendgroup="targets",
                                showlegend=False, **_xyz([c]),
                                marker=dict(size=4, color="#e6a000", symbol="cross"),
                                hoverinfo="name"))
    every = np.concatenate(allp)
    obstacles = _obstacle_traces(mission.world.obstacles, every.min(axis=0), every.max(axis=0))
    idx = [len(obstacles) + i for i, *_ in vehicles]  # the vehicle traces, after the obstacles
    data = obstacles + data + markers
    events.sort()
    frames, steps = [], []
    for tk in np.linspace(0.0, T, _FRAMES + 1):
        fd = []
        for _, t, p, _, _ in vehicles:
            q = p[min(int(np.searchsorted(t, tk)), len(p) - 1)]
            fd.append(_xyz([q]))
        passed = [txt for te, txt in events if te <= tk + 1e-9]
        title = f"t = {tk:.1f} s" + (" · " + "; ".join(passed) if passed else "")
        name = f"{tk:.1f}"
        frames.append(dict(name=name, data=fd, traces=idx, layout=dict(title=dict(text=title))))
        steps.append(dict(method="animate", label=name,
                          args=[[name], dict(mode="immediate", frame=dict(duration=0, redraw=True),
                                              transition=dict(duration=0))]))
    ax = dict(showbackground=False, gridcolor="#dddddd", zerolinecolor="#aaaaaa")
    layout = dict(
        height=620, margin=dict(l=0, r=0, t=40, b=0), paper_bgcolor="#ffffff",
        title=dict(text="t = 0.0 s", x=0.02, font=dict(size=13)),
        legend=dict(itemclick="toggle", itemdoubleclick="toggleothers", x=0.0, y=0.92),
        uirevision="keep",
        scene=dict(aspectmode="data", xaxis=dict(title=dict(text="x (m)"), **ax),
                   yaxis=dict(title=dict(text="y (m)"), **ax),
                   zaxis=dict(title=dict(text="z (m)"), **ax),
                   camera=dict(eye=dict(x=-1.4, y=-1.4, z=0.9))),
        sliders=[dict(active=0, steps=steps, x=0.08, len=0.9, y=0.02,
                      currentvalue=dict(prefix="time ", suffix=" s"), pad=dict(t=10),
                      font=dict(color="rgba(0,0,0,0)"))],  # one label per step: only the value
        updatemenus=[dict(type="buttons", showactive=False, x=0.0, y=0.08, xanchor="left",
                          direction="left", buttons=[
                              dict(label="▶ play", method="animate",
                                   args=[None, dict(frame=dict(duration=120, redraw=True),
                                                    fromcurrent=True,
                                                    transition=dict(duration=0))]),
                              dict(label="❚❚ pause", method="animate",
                                   args=[[None], dict(mode="immediate",
                                                      frame=dict(duration=0, redraw=False))])])])
    return dict(data=data, layout=layout, frames=frames, paths=paths)


# --- HTML pieces -----------------------------------------------------------------------------
_CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:0;color:#1d1d1d;
  background:#fafafa;line-height:1.45}
main{max-width:1180px;margin:0 auto;padding:1em 1.5em 4em}
h1{font-size:1.6em;margin:.4em 0}h2{border-bottom:2px solid #1f4e9e;padding-bottom:.2em;
  margin-top:2.2em}h3{margin:1.4em 0 .4em}
nav a{margin-right:1em}
.meta{color:#555;font-size:.92em}
table.results{border-collapse:collapse;font-size:.82em;margin:.4em 0 1em;background:#fff}
table.results th,table.results td{border:1px solid #ddd;padding:2px 6px;white-space:nowrap}
table.results th{background:#eef2f8;position:sticky;top:0}
td.num{text-align:right;font-variant-numeric:tabular-nums}
tr.thesis td{background:#f3f3f3;color:#444}
tr.thesis td:first-child{font-style:italic}
td.worse{background:#fde2e1}td.better{background:#dff3e4}td.close{background:#fffbe6}
tr[data-compared="no"] td{color:#555}.note{display:block;font-size:.8em;color:#8a4b00}
p.uncompared{font-size:.88em;color:#8a4b00}
.ratio{font-size:.8em;color:#666;margin-left:.3em}
.scroll{overflow-x:auto}
ul.claims{list-style:none;padding-left:0}ul.claims li{margin:.35em 0}
ul.glance .badge{min-width:0}
.badge{display:inline-block;min-width:7.5em;text-align:center;border-radius:3px;padding:0 .4em;
  margin-right:.5em;font-size:.85em;font-weight:600}
.b-holds{background:#1b9e77;color:#fff}.b-fails{background:#d62728;color:#fff}
.b-partly{background:#e6a000;color:#000}.b-untested{background:#bbb;color:#000}
.evidence{color:#444;font-size:.92em}
figure{margin:1em 0;background:#fff;border:1px solid #e3e3e3;padding:.5em}
figure img{max-width:100%;height:auto;display:block;margin:0 auto}
figcaption{font-size:.9em;color:#444;text-align:center}
.assume{font-family:ui-monospace,Menlo,Consolas,monospace;font-size:.82em;background:#fff;
  border:1px solid #e3e3e3;padding:.5em .8em;white-space:pre-wrap}
.assume .fail{color:#b00}.assume .ok{color:#176b4d}
.scroll{max-width:100%}
table.results th:first-child,table.results td:first-child{position:sticky;left:0;z-index:1;
  background:#fff;box-shadow:1px 0 0 #ccc}
table.results th:first-child{background:#eef2f8;z-index:2}
table.key2 th:first-child,table.key2 td:first-child{width:4.6em;min-width:4.6em;
  max-width:4.6em;box-sizing:border-box}
table.key2 th:nth-child(2),table.key2 td:nth-child(2){position:sticky;left:4.6em;z-index:1;
  background:#fff;box-shadow:1px 0 0 #ccc}
table.key2 th:nth-child(2){background:#eef2f8;z-index:2}
table.results tr.thesis td:first-child,table.key2 tr.thesis td:nth-child(2){background:#f3f3f3}
details.detail{margin:1em 0}details.detail>summary{cursor:pointer;font-weight:600;
  color:#1f4e9e;padding:.3em 0}
.viewer{position:relative;background:#fff;border:1px solid #e3e3e3}
.view3d{width:100%;height:620px}
.hint{font-size:.8em;color:#666;padding:0 .6em .4em}
#selfcheck{display:none}
"""

_HEAD_JS = """
window.__errors=[];
window.addEventListener('error',function(e){window.__errors.push(String(e.message||e));});
(function(){var ce=console.error;console.error=function(){window.__errors.push(
  Array.prototype.join.call(arguments,' '));return ce.apply(console,arguments);};})();
"""

# The 3D views: each <div class="view3d" data-scene="ID"> is drawn by Plotly from the JSON figure
# in the <script type="application/json" id="ID"> block.  The self-check renders each view to a
# PNG (Plotly.toImage) and counts its non-blank pixels, counts the figures' too, and lists every
# resource the page loaded from anywhere but itself.
_VIEWER_JS = r"""
(function(){
function nonblank(cv){
  var ctx=cv.getContext('2d'),d=ctx.getImageData(0,0,cv.width,cv.height).data,n=0;
  for(var i=0;i<d.length;i+=4){if(d[i+3]>0&&(d[i]<245||d[i+1]<245||d[i+2]<245))n++;}
  return n;
}
function imgPixels(src){
  return new Promise(function(ok){var img=new Image();img.onload=function(){
    var cv=document.createElement('canvas');cv.width=img.naturalWidth;cv.height=img.naturalHeight;
    cv.getContext('2d').drawImage(img,0,0);ok(nonblank(cv));};img.onerror=function(){ok(0);};img.src=src;});
}
var pending=[];
window.__views=[];
document.querySelectorAll('div.view3d').forEach(function(div){
  try{
    if(typeof Plotly==='undefined')throw new Error('plotly.js is missing');
    var fig=JSON.parse(document.getElementById(div.dataset.scene).textContent);
    var p=Plotly.newPlot(div,{data:fig.data,layout:fig.layout,frames:fig.frames,
        config:{responsive:true,displaylogo:false,scrollZoom:true}})
      .then(function(){window.__views.push(div);
        return Plotly.toImage(div,{format:'png',width:800,height:500});})
      .then(imgPixels).then(function(n){div.dataset.nonblank=String(n);div.dataset.rendered='yes';})
      .catch(function(err){window.__errors.push('3D view: '+err);});
    pending.push(p);
  }catch(err){window.__errors.push('3D view: '+err);}
});
document.querySelectorAll('details').forEach(function(d){d.addEventListener('toggle',function(){
  if(!d.open||typeof Plotly==='undefined')return;
  d.querySelectorAll('div.view3d.js-plotly-plot').forEach(function(div){Plotly.Plots.resize(div);});});});
window.addEventListener('load',function(){
  var res={figures:0,figures_ok:0,views:0,views_ok:0,network:[],errors:window.__errors};
  document.querySelectorAll('img.figure').forEach(function(img){
    res.figures++;
    try{
      if(!(img.complete&&img.naturalWidth>0))return;
      var w=Math.min(320,img.naturalWidth);
      var h=Math.max(1,Math.round(img.naturalHeight*w/img.naturalWidth));
      var cv=document.createElement('canvas');cv.width=w;cv.height=h;
      var ctx=cv.getContext('2d');ctx.drawImage(img,0,0,w,h);
      var n=nonblank(cv);img.dataset.nonblank=String(n);if(n>0.002*w*h)res.figures_ok++;
    }catch(err){window.__errors.push('figure check: '+err);}
  });
  Promise.all(pending).then(function(){
    document.querySelectorAll('div.view3d').forEach(function(div){
      res.views++;if(div.dataset.rendered==='yes'&&Number(div.dataset.nonblank)>500)res.views_ok++;});
    (performance.getEntriesByType('resource')||[]).forEach(function(e){
      if(!/^(data|blob):/.test(e.name))res.network.push(e.name);});
    var el=document.getElementById('selfcheck');
    el.textContent=JSON.stringify(res);el.dataset.done='yes';
  });
});
})();
"""

def _assumptions_html(items) -> str:
    out = []
    for _, lines in items:
        body = [el("span", ln, cls="fail" if "FAIL" in ln else
                   "ok" if "[ok]" in ln or "hold" in ln else "") for ln in lines]
        out.append(el("div", html="\n".join(body), cls="assume"))
    return "".join(out)


def _legend(scene) -> str:
    names = ", ".join(f'<b style="color:{p["color"]}">{esc(p["label"])}</b>'
                      for p in scene.get("paths", []))
    return ('<div class="hint">Paths: ' + names + ". Click a legend entry to hide or show it "
            "(double-click: only it); drag to rotate, scroll to zoom, right-drag to pan; hover a "
            "path for the time, the position error and its bound. ◆ each vehicle at the slider's "
            "time (▶ play animates it), ● where a payload was released, ✕ where it landed, "
            "orange circles the drop targets.</div>")


def _anchor(s) -> str:
    """A study's section id: its name, with ``-designed`` for the designed reading."""
    return s.name if getattr(s, "reading", "thesis") == "thesis" else f"{s.name}-{s.reading}"


def _study_html(s, out: Path, k: int) -> str:
    th = s.thesis_horizon
    of = (f" of the thesis's {th:g} s" if th is not None and abs(th - s.duration) > tolerance(th)
          else "")
    h = [el("p", cls="meta", html=(
        f"{esc(s.description)} — horizon {s.duration:g} s{esc(of)}, ran in {s.elapsed:.1f} s; "
        f"files in <code>{esc(s.folder.relative_to(out).as_posix())}/</code>"))]
    summary = next((t for t in s.tables if t.key == "summary"), None)
    ended = ended_from_summary(summary.rows, s.duration) if summary is not None else {}
    h.append(el("h3", "The thesis's claims, checked on our run")
             + el("ul", html="".join(verdict_item(v) for v in s.claims), cls="claims"))
    h.append(el("h3", "Outcome of each run") + el("ul", html="".join(
        [el("li", html=f"<b>{esc(lbl)}</b>: {esc(o)}") for lbl, o in s.outcomes]
        + [el("li", d) for d in s.drops])))
    d = [el("summary", "Tables, 3D view, figures and assumption checks of this study")]
    for t in s.tables:
        d.append(el("h3", t.title))
        if t.compare and not any(r.get("source") == "thesis" for r in t.rows):
            d.append(el("p", "The thesis publishes no table for this study."))
        d.append(table_html(t, out, thesis=th, horizon=s.duration, ended=ended))
    if not any(t.compare for t in s.tables):
        d.append(el("p", cls="meta", text="The thesis gives figures, not a table, for this "
                    "study: the table above is ours only."))
    if s.scene is not None:
        sid = f"scene-{k}"
        fig = {k: s.scene[k] for k in ("data", "layout", "frames") if k in s.scene}
        d.append(el("h3", "3D view of each flight") + el("div", cls="viewer", html=(
            el("div", cls="view3d", data_scene=sid, role="img", aria_label="3D paths")
            + _legend(s.scene))))
        d.append(f'<script type="application/json" id="{sid}">'
                 + json.dumps(fig, separators=(",", ":")).replace("</", "<\\/")
                 + "</script>")
    d.append(el("h3", "Figures"))
    d += [figure(cap, png_uri(p), Path(p).name) for cap, p in s.figures]
    d.append(el("h3", "Assumption check of each run"))
    d.append(_assumptions_html(s.assumptions) if s.assumptions else
             el("p", "No check for this study."))
    h.append(el("details", html="".join(d), cls="detail"))
    return section(_anchor(s), s.title, "".join(h))


def _glance_item(s) -> str:
    """A study's line of "At a glance": ``study [reading]:``, each verdict's badge and its
    claims (short name, deciding number), then the reason (:func:`report.terminal.front_lines`
    has the same words as text)."""
    from .content import glance

    label = "thesis values" if s.reading == "thesis" else "designed"
    groups = [el("span", k, cls=f"badge {BADGE.get(k, '')}") + " " + esc(", ".join(
        name + (f" ({num})" if num else "") for name, num in items))
        + (" " + el("span", f"[why: {why}]", cls="evidence") if why else "")
        for k, items, why in glance(s.claims)] or ["no claims"]
    ended = [f"{f['controller']} {f['ended']}" for f in s.flights if f["ended"]
             and not s.reason.startswith(f["controller"] + " ")]
    tail = "; ".join(([s.reason] if s.reason else []) + ended)
    return el("li", html=esc(f"{s.name} [{label}]: ") + "; ".join(groups)
              + ("<br>" + el("span", tail, cls="evidence") if tail else ""))


def build_html(rep) -> str:
    """The report page of a :class:`~blfquad.report.content.Reproduction` as a string."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        v = version("blfquad")
    except PackageNotFoundError:
        v = "(not installed)"
    return _build(rep, v)


def _build(rep, version) -> str:
    out = Path(rep.out)
    counts: dict[str, int] = {}
    for s in rep.studies:
        for v in s.claims:
            counts[v.status] = counts.get(v.status, 0) + 1
    counted = tally(counts)
    mode = ("quick run (shortened horizons: a first look; no table is compared with the "
            "thesis's, and a claim about a part of the mission the run does not reach is not "
            "tested)" if rep.quick else "full horizons")
    nav = "".join(el("a", getattr(s, "key", s.name), href=f"#{_anchor(s)}")
                  for s in rep.studies)
    front = getattr(rep, "front", None) or []
    n_studies = len(rep.studies) if len(front) >= len(rep.studies) else 0
    glance = section("glance", "At a glance", el("p", cls="meta", text=(
        "One line per study and reading: each claim in a few words under its verdict, with "
        "the number that decides it (in brackets); then the proposed controller's outcome and "
        "the number our measurements found decisive. The designed reading: "
        f"{getattr(rep, 'design_rule', '')}.")) + el("ul", cls="claims glance", html="".join(
            [_glance_item(s) for s in rep.studies[:n_studies]]
            + [el("li", line) for line in front[n_studies:]]))) if front else ""
    body = "".join(_study_html(s, out, k) for k, s in enumerate(rep.studies))
    if getattr(rep, "map", None) is not None:
        nav += '<a href="#map">map</a>'
        body += map_html(rep.map, out, png_uri)
    if getattr(rep, "chapter4", None) is not None:
        nav += '<a href="#chapter4">chapter-4 map</a>'
        body += chapter4_html(rep.chapter4, out)
    if getattr(rep, "baselines", None) is not None:
        nav += '<a href="#baselines">baselines</a>'
        tray = getattr(rep, "baselines_tray", None)
        extra = "" if tray is None else nested_html(tray, out, png_uri,
                                                    section_id="baselines-tray")
        body += baselines_html(rep.baselines, out, png_uri=png_uri, extra=extra)
    if getattr(rep, "future_work", None) is not None:
        nav += '<a href="#future-work">future work</a>'
        body += future_work_html(rep.future_work, out, png_uri=png_uri)
    if getattr(rep, "crazyflie", None) is not None:
        nav += '<a href="#crazyflie">crazyflie</a>'
        body += baselines_html(rep.crazyflie, out, png_uri=png_uri, section_id="crazyflie",
                               title="On a Crazyflie: the BLF laws (compiled and as the app's C "
                                     "law) beside the firmware's own controllers",
                               made_by=("CRAZYFLIE_FIRMWARE=PATH blfquad reproduce --only pipe"
                                        + (" --quick" if rep.quick else "") + " --crazyflie"))
    if getattr(rep, "world", None) is not None:
        nav += '<a href="#world">slung load</a>'
        body += baselines_html(rep.world, out, png_uri=png_uri, section_id="world",
                               title="Beyond the thesis: a load on a cable in Dryden turbulence",
                               made_by=("blfquad reproduce --only pipe"
                                        + (" --quick" if rep.quick else "") + " --world"),
                               extra=world_tables_html(rep.world, out, png_uri))
    return (
        "<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\">"
        "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
        "<title>blfquad reproduce: the thesis's studies</title>"
        f"<style>{_CSS}</style><script>{_HEAD_JS}</script></head><body><main>"
        "<h1>The thesis's studies, reproduced with blfquad</h1>"
        f"<p class=\"meta\">blfquad {esc(str(version))}; {mode}; "
        f"{len(rep.studies)} studies in {rep.elapsed:.1f} s; claims: {esc(counted) or 'none'}.</p>"
        "<p class=\"meta\">The thesis's numbers come from Gazebo/RotorS (chapter 3) and a real "
        "quadrotor (chapter 4); ours from this project's simulator. In the tables the thesis's "
        "row of each controller sits above ours (grey); where our flight covered the horizon "
        "the thesis flew, our numbers are marked ×(ours/thesis): "
        "<span style=\"background:#fde2e1\">worse by more than 25 %</span>, "
        "<span style=\"background:#dff3e4\">better by more than 20 %</span>, "
        "<span style=\"background:#fffbe6\">within that</span>. A flight that ended early, or "
        "a shortened horizon, is not compared: its numbers are shown uncoloured, with the "
        "reason (\"ended at t = … s\", \"over 20 s of the thesis's 64 s\").</p>"
        f"{glance}<nav>{nav}</nav>{body}"
        "<pre id=\"selfcheck\"></pre>"
        f'<script id="plotly-bundle">{_plotly_js()}</script>'
        f"<script>{_VIEWER_JS}</script></main></body></html>\n")


def _plotly_js() -> str:
    """plotly.js as the ``plotly`` package ships it (the page's only copy, offline)."""
    from plotly.offline import get_plotlyjs

    return get_plotlyjs()


def write_report(rep, path) -> Path:
    """Write :func:`build_html` of ``rep`` to ``path`` atomically; returns the path."""
    from ..analysis.tables import atomic_write_file

    return atomic_write_file(Path(path), build_html(rep))
