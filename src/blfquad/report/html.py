"""The self-contained ``report.html`` of a :class:`~blfquad.report.reproduce.Reproduction`.

One file, no network: CSS inline, figures as base64 PNG data URIs, the 3D flight view a small
hand-written canvas-2D orbit viewer (drag to rotate, wheel to zoom, double-click to reset)
embedded as a script with its scene data as JSON.  Every number of a results table carries its
full-precision value (``data-value``) and its place in the results file (``data-csv``,
``data-csv-row``, ``data-col``), so the page can be checked against the files.

On load the page checks itself and writes the result into ``<pre id="selfcheck">`` (JSON: how
many figures and 3D views drew non-blank pixels, and every script error or ``console.error``);
the tests read it from a headless browser.
"""

from __future__ import annotations

import base64
import html
import json
import math
from pathlib import Path

import numpy as np

from ..scenarios.world import plane_basis
from .claims import FAILS, HOLDS, PARTLY, UNTESTED, thesis_horizon

_E = html.escape


# --- the 3D scene ----------------------------------------------------------------------------
def _dash(ls) -> list[float]:
    """A matplotlib line style as a canvas dash array (px)."""
    if ls == "-" or ls is None:
        return []
    if ls == "--":
        return [7, 4]
    if ls == "-.":
        return [7, 3, 1.5, 3]
    if ls == ":":
        return [1.5, 2.5]
    if isinstance(ls, tuple) and len(ls) == 2 and ls[1]:
        return [float(v) * 1.5 for v in ls[1]]
    return []


def _circle(c, n, r, k=48) -> list:
    u, v = plane_basis(n)
    th = np.linspace(0.0, 2 * np.pi, k + 1)
    pts = np.asarray(c, float)[None] + r * (np.outer(np.cos(th), u) + np.outer(np.sin(th), v))
    return _r(pts)


def _r(pts) -> list:
    return np.round(np.asarray(pts, float), 3).tolist()


def _downsample(p: np.ndarray, n: int = 1500) -> np.ndarray:
    if len(p) <= n:
        return p
    idx = np.unique(np.r_[np.linspace(0, len(p) - 1, n).astype(int), len(p) - 1])
    return p[idx]


def mission_scene(report) -> dict:
    """The 3D view's data for a MissionReport: world wireframe, paths, drop points.

    Returns
    -------
    dict
        ``lines`` (obstacles, targets: ``pts``, ``color``, ``width``), ``paths`` (reference and
        one per controller: ``label``, ``color``, ``dash``, ``pts``), ``points`` (``p``,
        ``color``, ``label``, ``shape``) — coordinates in m, world frame (z up).
    """
    from .. import layout as L
    from ..analysis.plots import STYLES

    mission = report.mission
    lines, paths, points = [], [], []
    t_ref = np.linspace(0.0, mission.spec.duration, 600)
    ref = np.asarray(mission.reference.evaluate(t_ref))[:, :3]
    paths.append(dict(label="reference", color="#000000", dash=[1.5, 2.5], width=1.0,
                      pts=_r(ref)))
    allp = [ref]
    for j, f in enumerate(report.flights):
        colour, ls = STYLES[j % len(STYLES)]
        p = np.asarray(f.result.x[:, L.QX_POS], float)
        p = p[np.all(np.isfinite(p), axis=1)]
        if len(p):
            allp.append(p)
            paths.append(dict(label=f.controller, color=colour, dash=_dash(ls), width=2.0,
                              pts=_r(_downsample(p))))
        for d in f.drops:
            points.append(dict(p=_r(d.release_position), color=colour, shape="o",
                               label=f"{f.controller}: release {d.target}"))
            points.append(dict(p=_r(d.landing.point), color=colour, shape="x",
                               label=f"{f.controller}: {d.target} lands "
                                     f"({d.miss_distance:.2f} m off)"))
            if mission.name == "tray":
                c = np.asarray(d.surface_center, float)
                lines.append(dict(pts=_circle(c, (0, 0, 1), 0.2, 32), color=colour, width=1.0))
    for plan in mission.payloads:
        if plan.target_center is not None:
            c = np.asarray(plan.target_center, float)
            lines.append(dict(pts=_circle(c, (0, 0, 1), plan.target_radius, 32),
                              color="#e6a000", width=2.0))
            points.append(dict(p=_r(c), color="#e6a000", shape="+",
                               label=f"target {plan.payload.name}"))
    every = np.concatenate(allp)
    lines += _obstacle_lines(mission.world.obstacles, every.min(axis=0), every.max(axis=0))
    return dict(lines=lines, paths=paths, points=points)


def _obstacle_lines(obstacles, lo, hi) -> list:
    """Wireframe lines of the obstacles (the ground as a grid over ``lo .. hi``, m)."""
    from ..scenarios import world as W

    lines: list = []
    for ob in obstacles:
        if isinstance(ob, W.Pipe):
            a = np.asarray(ob.axis_direction, float)
            s0 = np.asarray(ob.start, float)
            for s in np.linspace(0.0, ob.length, 5):
                for r in (ob.inner_radius, ob.outer_radius) if s in (0.0, ob.length) else \
                        (ob.inner_radius,):
                    lines.append(dict(pts=_circle(s0 + s * a, a, r), color="#8a8a8a", width=1.0))
            u, v = plane_basis(a)
            for th in np.linspace(0, 2 * np.pi, 12, endpoint=False):
                p0 = s0 + ob.inner_radius * (u * np.cos(th) + v * np.sin(th))
                lines.append(dict(pts=_r([p0, p0 + ob.length * a]), color="#b0b0b0", width=0.8))
        elif isinstance(ob, W.Ring):
            for r, w in ((ob.centerline_radius, 3.0), (0.5 * ob.diameter, 1.0),
                         (0.5 * ob.diameter + 2 * ob.tube_radius, 1.0)):
                lines.append(dict(pts=_circle(ob.center, ob.normal, r), color="#555555", width=w))
        elif isinstance(ob, W.Box):
            c, h = np.asarray(ob.center, float), np.asarray(ob.size, float) / 2
            corners = [c + h * np.array([sx, sy, sz]) for sx in (-1, 1) for sy in (-1, 1)
                       for sz in (-1, 1)]
            for i in range(8):
                for k in range(i + 1, 8):
                    if (i ^ k).bit_count() == 1:
                        lines.append(dict(pts=_r([corners[i], corners[k]]), color="#777777",
                                          width=1.0))
        elif isinstance(ob, W.Ground):
            pad = 1.0
            xs = np.linspace(math.floor(lo[0] - pad), math.ceil(hi[0] + pad), 9)
            ys = np.linspace(math.floor(lo[1] - pad), math.ceil(hi[1] + pad), 9)
            for x in xs:
                lines.append(dict(pts=_r([[x, ys[0], ob.z], [x, ys[-1], ob.z]]), color="#d8d8d8",
                                  width=0.7))
            for y in ys:
                lines.append(dict(pts=_r([[xs[0], y, ob.z], [xs[-1], y, ob.z]]), color="#d8d8d8",
                                  width=0.7))
    return lines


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
.viewer{position:relative;background:#fff;border:1px solid #e3e3e3}
.viewer canvas{width:100%;height:560px;display:block;cursor:grab}
.legend{font-size:.85em;padding:.3em .6em}.legend span{margin-right:1.2em;white-space:nowrap}
.legend i{display:inline-block;width:2.2em;height:0;border-top-width:3px;vertical-align:middle;
  margin-right:.3em}
.hint{font-size:.8em;color:#666;padding:0 .6em .4em}
#selfcheck{display:none}
"""

_HEAD_JS = """
window.__errors=[];
window.addEventListener('error',function(e){window.__errors.push(String(e.message||e));});
(function(){var ce=console.error;console.error=function(){window.__errors.push(
  Array.prototype.join.call(arguments,' '));return ce.apply(console,arguments);};})();
"""

# The orbit viewer: each <canvas class="view3d" data-scene="ID"> draws the JSON scene in the
# <script type="application/json" id="ID"> block.  Azimuth/elevation orbit about the scene's
# centre with a mild perspective; z is up.
_VIEWER_JS = r"""
(function(){
function View(cv, scene){
  var all=[];scene.paths.forEach(function(p){all=all.concat(p.pts);});
  scene.lines.forEach(function(l){all=all.concat(l.pts);});
  scene.points.forEach(function(p){all.push(p.p);});
  var lo=[1e9,1e9,1e9],hi=[-1e9,-1e9,-1e9];
  all.forEach(function(p){for(var i=0;i<3;i++){lo[i]=Math.min(lo[i],p[i]);hi[i]=Math.max(hi[i],p[i]);}});
  var c=[(lo[0]+hi[0])/2,(lo[1]+hi[1])/2,(lo[2]+hi[2])/2];
  var R=Math.max(hi[0]-lo[0],hi[1]-lo[1],hi[2]-lo[2],1e-3)/2;
  var st={az:-0.6,el:0.45,zoom:1.0};
  function proj(p,W,H){
    var dx=p[0]-c[0],dy=p[1]-c[1],dz=p[2]-c[2];
    var ca=Math.cos(st.az),sa=Math.sin(st.az),ce=Math.cos(st.el),se=Math.sin(st.el);
    var X=dx*ca-dy*sa, Yh=dx*sa+dy*ca;
    var Y=dz*ce-Yh*se, D=Yh*ce+dz*se;
    var f=4*R/(4*R+D), s=st.zoom*0.45*Math.min(W,H)/R;
    return [W/2+s*X*f, H/2-s*Y*f];
  }
  function poly(ctx,pts,W,H){
    ctx.beginPath();
    for(var i=0;i<pts.length;i++){var q=proj(pts[i],W,H);if(i)ctx.lineTo(q[0],q[1]);else ctx.moveTo(q[0],q[1]);}
    ctx.stroke();
  }
  function draw(){
    var dpr=window.devicePixelRatio||1,W=cv.clientWidth||900,H=cv.clientHeight||560;
    cv.width=Math.round(W*dpr);cv.height=Math.round(H*dpr);
    var ctx=cv.getContext('2d');ctx.setTransform(dpr,0,0,dpr,0,0);
    ctx.fillStyle='#ffffff';ctx.fillRect(0,0,W,H);ctx.lineJoin='round';
    scene.lines.forEach(function(l){ctx.setLineDash([]);ctx.strokeStyle=l.color;ctx.lineWidth=l.width;poly(ctx,l.pts,W,H);});
    scene.paths.forEach(function(p){ctx.setLineDash(p.dash);ctx.strokeStyle=p.color;ctx.lineWidth=p.width;poly(ctx,p.pts,W,H);});
    ctx.setLineDash([]);
    scene.points.forEach(function(m){
      var q=proj(m.p,W,H),r=6;ctx.strokeStyle=m.color;ctx.fillStyle=m.color;ctx.lineWidth=2.2;ctx.beginPath();
      if(m.shape==='x'){ctx.moveTo(q[0]-r,q[1]-r);ctx.lineTo(q[0]+r,q[1]+r);ctx.moveTo(q[0]-r,q[1]+r);ctx.lineTo(q[0]+r,q[1]-r);ctx.stroke();}
      else if(m.shape==='+'){ctx.moveTo(q[0]-r,q[1]);ctx.lineTo(q[0]+r,q[1]);ctx.moveTo(q[0],q[1]-r);ctx.lineTo(q[0],q[1]+r);ctx.stroke();}
      else{ctx.arc(q[0],q[1],4,0,2*Math.PI);ctx.fill();}
      ctx.font='11px sans-serif';ctx.fillText(m.label,q[0]+7,q[1]-5);
    });
    // axis triad, bottom left
    var o=[58,H-50],ax=[[1,0,0,'x'],[0,1,0,'y'],[0,0,1,'z']];
    ax.forEach(function(a){
      var q0=proj(c,W,H),q1=proj([c[0]+a[0]*R*0.25,c[1]+a[1]*R*0.25,c[2]+a[2]*R*0.25],W,H);
      var vx=q1[0]-q0[0],vy=q1[1]-q0[1],n=Math.sqrt(vx*vx+vy*vy)||1;
      ctx.strokeStyle='#333';ctx.fillStyle='#333';ctx.lineWidth=1.5;ctx.beginPath();ctx.moveTo(o[0],o[1]);
      ctx.lineTo(o[0]+30*vx/n*Math.min(1,n/30+0.2),o[1]+30*vy/n*Math.min(1,n/30+0.2));ctx.stroke();
      ctx.font='12px sans-serif';ctx.fillText(a[3],o[0]+38*vx/n,o[1]+38*vy/n);
    });
    ctx.font='12px sans-serif';ctx.fillStyle='#555';
    ctx.fillText('azimuth '+(st.az*180/Math.PI).toFixed(0)+'°, elevation '+(st.el*180/Math.PI).toFixed(0)+'°, zoom '+st.zoom.toFixed(2)+'  (axes in m, z up)',10,18);
  }
  var drag=null;
  cv.addEventListener('mousedown',function(e){drag=[e.clientX,e.clientY];cv.style.cursor='grabbing';});
  window.addEventListener('mouseup',function(){drag=null;cv.style.cursor='grab';});
  window.addEventListener('mousemove',function(e){if(!drag)return;
    st.az-=(e.clientX-drag[0])*0.008;st.el=Math.max(-1.55,Math.min(1.55,st.el+(e.clientY-drag[1])*0.008));
    drag=[e.clientX,e.clientY];draw();});
  cv.addEventListener('wheel',function(e){e.preventDefault();st.zoom=Math.max(0.2,Math.min(40,st.zoom*Math.exp(-e.deltaY*0.0015)));draw();},{passive:false});
  cv.addEventListener('dblclick',function(){st.az=-0.6;st.el=0.45;st.zoom=1;draw();});
  var touch=null;
  cv.addEventListener('touchstart',function(e){if(e.touches.length===1)touch=[e.touches[0].clientX,e.touches[0].clientY];},{passive:true});
  cv.addEventListener('touchmove',function(e){if(!touch||e.touches.length!==1)return;e.preventDefault();
    var t=e.touches[0];st.az-=(t.clientX-touch[0])*0.01;st.el=Math.max(-1.55,Math.min(1.55,st.el+(t.clientY-touch[1])*0.01));
    touch=[t.clientX,t.clientY];draw();},{passive:false});
  window.addEventListener('resize',draw);
  draw();
  return {draw:draw,state:st};
}
function nonblank(cv){
  var ctx=cv.getContext('2d'),d=ctx.getImageData(0,0,cv.width,cv.height).data,n=0;
  for(var i=0;i<d.length;i+=4){if(d[i+3]>0&&(d[i]<245||d[i+1]<245||d[i+2]<245))n++;}
  return n;
}
window.__views=[];
document.querySelectorAll('canvas.view3d').forEach(function(cv){
  try{var scene=JSON.parse(document.getElementById(cv.dataset.scene).textContent);
    window.__views.push(View(cv,scene));
    cv.dataset.nonblank=String(nonblank(cv));cv.dataset.rendered='yes';
  }catch(err){window.__errors.push('3D view: '+err);}
});
window.addEventListener('load',function(){
  var res={figures:0,figures_ok:0,views:0,views_ok:0,errors:window.__errors};
  document.querySelectorAll('img.figure').forEach(function(img){
    res.figures++;
    try{
      if(!(img.complete&&img.naturalWidth>0))return;
      var w=Math.min(320,img.naturalWidth),h=Math.max(1,Math.round(img.naturalHeight*w/img.naturalWidth));
      var cv=document.createElement('canvas');cv.width=w;cv.height=h;
      var ctx=cv.getContext('2d');ctx.drawImage(img,0,0,w,h);
      var n=nonblank(cv);img.dataset.nonblank=String(n);if(n>0.002*w*h)res.figures_ok++;
    }catch(err){window.__errors.push('figure check: '+err);}
  });
  document.querySelectorAll('canvas.view3d').forEach(function(cv){
    res.views++;if(cv.dataset.rendered==='yes'&&Number(cv.dataset.nonblank)>500)res.views_ok++;});
  var el=document.getElementById('selfcheck');el.textContent=JSON.stringify(res);el.dataset.done='yes';
});
})();
"""

_BADGE = {HOLDS: "b-holds", FAILS: "b-fails", PARTLY: "b-partly", UNTESTED: "b-untested"}


def _png_uri(path: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(Path(path).read_bytes()).decode("ascii")


def _is_num(v) -> bool:
    return isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool)


def _ratio_mark(ours: float, theirs: float) -> tuple[str, str]:
    """(css class, annotation) marking our number against the thesis's."""
    if not (math.isfinite(ours) and math.isfinite(theirs)):
        return "", ""
    if theirs == 0.0:
        d = ours - theirs
        return ("close" if abs(d) < 1e-3 else "worse"), f"Δ{d:+.3g}"
    r = ours / theirs
    cls = "worse" if r > 1.25 else "better" if r < 0.8 else "close"
    return cls, f"×{r:.3g}"


def _tol(horizon: float) -> float:
    return 1e-3 * abs(horizon) + 1e-6


def ended_from_summary(rows, horizon: float) -> dict[str, str]:
    """``{controller: "ended at t = … s (outcome)"}`` from a mission's summary rows (``flown_s``,
    ``outcome``) for the flights that stopped before ``horizon`` s; the fallback for error rows
    that do not say how long their flight lasted."""
    out = {}
    for r in rows:
        flown, name = r.get("flown_s"), r.get("controller")
        if name is None or not _is_num(flown):
            continue
        if float(flown) < horizon - _tol(horizon):
            out[name] = f"ended at t = {float(flown):.2f} s ({r.get('outcome', 'stopped')})"
    return out


def not_compared(row: dict, horizon: float | None = None, thesis: float | None = None,
                 ended: dict | None = None) -> str:
    """Why our ``row`` is not compared with the thesis's (``""`` when it is).

    A row is compared only if its flight covered the whole horizon and that horizon is the one
    the thesis flew.  Reads the row's ``ended`` (text, ``""`` for a whole flight), ``flown_s`` and
    ``horizon_s``; without them, ``ended`` (controller -> text, e.g. from
    :func:`ended_from_summary`) and ``horizon`` (s) stand in.  ``thesis``: the thesis's horizon,
    s (None: unknown, not checked).
    """
    h_raw = row.get("horizon_s", horizon)
    h = float(h_raw) if h_raw is not None and _is_num(h_raw) else None
    text = row.get("ended")
    if text is None and _is_num(row.get("flown_s")) and h is not None:
        flown = float(row["flown_s"])
        text = f"ended at t = {flown:.2f} s" if flown < h - _tol(h) else ""
    if text is None:
        text = (ended or {}).get(row.get("controller"), "")
    if text:
        return str(text)
    if thesis is not None and h is not None and abs(h - thesis) > _tol(thesis):
        return (f"over {h:g} s of the thesis's {thesis:g} s" if h < thesis else
                f"over {h:g} s; the thesis flew {thesis:g} s")
    return ""


def table_html(table, out: Path, thesis: float | None = None, horizon: float | None = None,
               ended: dict | None = None) -> str:
    """A results table as HTML; for ``compare`` tables the thesis's row of each controller sits
    above ours and our numbers are marked against it (×ratio; red worse by > 25 %, green better
    by > 20 %, yellow within that) — only where our flight covered the thesis's horizon
    (:func:`not_compared`); other rows show their numbers uncoloured, with the reason beside the
    controller (``data-compared="no"``).

    Parameters
    ----------
    thesis : float, optional
        The horizon the thesis flew, s.
    horizon : float, optional
        Our run's horizon, s, for rows without ``horizon_s``.
    ended : dict, optional
        Controller -> "ended at …" for rows without ``ended``/``flown_s``.
    """
    from ..analysis.tables import format_cell

    rel = Path(table.csv).relative_to(out).as_posix()
    rows = list(enumerate(table.rows))
    refs = {}
    if table.compare:
        refs = {r["controller"]: r for _, r in rows if r.get("source") == "thesis"}
        order = []
        for ctrl in dict.fromkeys(r["controller"] for _, r in rows):
            mine = [(i, r) for i, r in rows if r["controller"] == ctrl]
            order += [(i, r) for i, r in mine if r.get("source") == "thesis"]
            order += [(i, r) for i, r in mine if r.get("source") != "thesis"]
        rows = order
    why = {i: not_compared(r, horizon, thesis, ended) for i, r in rows
           if refs and r.get("source", "ours") != "thesis"}
    note_col = next((c.key for c in table.columns if c.key == "controller"),
                    table.columns[0].key if table.columns else None)
    h = []
    skipped = [(table.rows[i].get("controller", "?"), w) for i, w in why.items() if w]
    if skipped:
        h.append('<p class="uncompared">Not compared with the thesis (no colour, no ×ratio): '
                 + "; ".join(f"{_E(str(c))} {_E(w)}" for c, w in skipped) + ".</p>")
    h.append(f'<div class="scroll"><table class="results" data-csv="{_E(rel)}" '
             f'data-table="{_E(table.key)}"><thead><tr>')
    h += [f"<th>{_E(c.header)}</th>" for c in table.columns]
    h.append("</tr></thead><tbody>")
    for i, r in rows:
        src = r.get("source", "ours")
        reason = why.get(i, "")
        attrs = f' data-compared="no" data-note="{_E(reason)}"' if reason else ""
        h.append(f'<tr data-csv-row="{i}" class="{_E(str(src))}"{attrs}>')
        ref = refs.get(r.get("controller")) if src != "thesis" and not reason else None
        for c in table.columns:
            v = r.get(c.key)
            if _is_num(v):
                cls, note, title = ("", "", "")
                if ref is not None and _is_num(ref.get(c.key)):
                    cls, note = _ratio_mark(float(v), float(ref[c.key]))
                    title = f' title="thesis {float(ref[c.key]):g}"' if note else ""
                note_html = f'<span class="ratio">{_E(note)}</span>' if note else ""
                h.append(f'<td class="{_E(("num " + cls).strip())}" data-col="{_E(c.key)}" '
                         f'data-value="{float(v)!r}"{title}><span class="v">'
                         f"{_E(format_cell(v, c.fmt))}</span>{note_html}</td>")
            else:
                note = (f'<span class="note">{_E(reason)}</span>' if reason and c.key == note_col
                        else "")
                h.append(f'<td data-col="{_E(c.key)}"><span class="v">{_E(format_cell(v, c.fmt))}'
                         f"</span>{note}</td>")
        h.append("</tr>")
    h.append("</tbody></table></div>")
    return "".join(h)


def _assumptions_html(items) -> str:
    out = []
    for _, lines in items:
        body = []
        for ln in lines:
            cls = "fail" if "FAIL" in ln else "ok" if "[ok]" in ln or "hold" in ln else ""
            body.append(f'<span class="{cls}">{_E(ln)}</span>')
        out.append('<div class="assume">' + "\n".join(body) + "</div>")
    return "".join(out)


def _legend(scene) -> str:
    parts = []
    for p in scene["paths"]:
        style = "dotted" if p["label"] == "reference" else "dashed" if p["dash"] else "solid"
        parts.append(f'<span><i style="border-top-style:{style};border-top-color:{p["color"]}">'
                     f"</i>{_E(p['label'])}</span>")
    parts.append('<span>● release point</span><span>✕ where the payload landed</span>'
                 '<span style="color:#e6a000">+ ○ drop target</span>')
    return '<div class="legend">' + "".join(parts) + "</div>"


def _study_html(s, out: Path, k: int) -> str:
    folder = _E(s.folder.relative_to(out).as_posix())
    th = thesis_horizon(s.name)
    of = (f" of the thesis's {th:g} s" if th is not None and abs(th - s.duration) > _tol(th)
          else "")
    anchor = s.name if getattr(s, "reading", "thesis") == "thesis" else f"{s.name}-{s.reading}"
    h = [f'<section id="{_E(anchor)}"><h2>{_E(s.title)}</h2>',
         (f'<p class="meta">{_E(s.description)} — horizon {s.duration:g} s{_E(of)}, ran in '
          f"{s.elapsed:.1f} s; files in <code>{folder}/</code></p>")]
    summary = next((t for t in s.tables if t.key == "summary"), None)
    ended = ended_from_summary(summary.rows, s.duration) if summary is not None else {}
    h.append("<h3>The thesis's claims, checked on our run</h3><ul class=\"claims\">")
    for v in s.claims:
        h.append(f'<li><span class="badge {_BADGE.get(v.status, "")}">{_E(v.status)}</span>'
                 f"{_E(v.claim)}<br><span class=\"evidence\">{_E(v.evidence)}"
                 f"{' — ' + _E(v.source) if v.source else ''}</span></li>")
    h.append("</ul><h3>Outcome of each run</h3><ul>")
    h += [f"<li><b>{_E(lbl)}</b>: {_E(o)}</li>" for lbl, o in s.outcomes]
    h += [f"<li>{_E(d)}</li>" for d in s.drops]
    h.append("</ul>")
    for t in s.tables:
        h.append(f"<h3>{_E(t.title)}</h3>")
        if t.compare and not any(r.get("source") == "thesis" for r in t.rows):
            h.append("<p>The thesis publishes no table for this study.</p>")
        h.append(table_html(t, out, thesis=th, horizon=s.duration, ended=ended))
    if not any(t.compare for t in s.tables):
        h.append("<p class=\"meta\">The thesis gives figures, not a table, for this study: "
                 "the table above is ours only.</p>")
    if s.scene is not None:
        sid = f"scene-{k}"
        h.append("<h3>3D view of each flight</h3><div class=\"viewer\">"
                 f'<canvas class="view3d" data-scene="{sid}" aria-label="3D paths"></canvas>'
                 + _legend(s.scene) +
                 '<div class="hint">drag to rotate, mouse wheel to zoom, double-click to reset'
                 "</div></div>")
        h.append(f'<script type="application/json" id="{sid}">'
                 + json.dumps(s.scene, separators=(",", ":")).replace("</", "<\\/")
                 + "</script>")
    h.append("<h3>Figures</h3>")
    for cap, p in s.figures:
        h.append(f'<figure><img class="figure" alt="{_E(cap)}" src="{_png_uri(p)}">'
                 f"<figcaption>{_E(cap)} (<code>{_E(Path(p).name)}</code>)</figcaption></figure>")
    h.append("<h3>Assumption check of each run</h3>")
    h.append(_assumptions_html(s.assumptions) if s.assumptions else "<p>No check for this "
             "study.</p>")
    h.append("</section>")
    return "".join(h)


def _map_html(m, out: Path) -> str:
    """The reproducibility map's section (:class:`~blfquad.campaigns.grid.MapResult`)."""
    from ..campaigns.grid import CLAIMS, LABELS

    sp = m.spec
    try:
        table_rel = str((Path(m.out) / "map.parquet").relative_to(out))
    except ValueError:
        table_rel = str(Path(m.out) / "map.parquet")
    horizon = ", ".join(f"{k} {v:g} s" for k, v in sp.horizon.items()) or "the whole missions"
    h = ['<section id="map"><h2>Reproducibility map: where each claim holds</h2>',
         f'<p class="meta">{sp.runs} configurations per mission, each flown by '
         f'{", ".join(c.upper() for c in sp.controllers)} (paired: the same draw and seed) in '
         f'{", ".join(sp.missions)} over {_E(horizon)}; campaign seed {sp.seed}. Every '
         "configuration draws each parameter uniformly from its levels (a random sample of the "
         "level grid with replacement), so the share of runs where a claim holds estimates the "
         "share of the grid where it holds, with a 95 % Wilson interval. The rows are kept in "
         f"<code>{_E(table_rel)}</code> (one per flight, column <code>mission</code> first; "
         "<code>blfquad.campaigns.grid.load_map</code> reloads them without flying).</p>",
         '<div class="scroll"><table class="results"><thead><tr><th>parameter</th>'
         "<th>levels</th>"]
    missions = list(m.references)
    for mis in missions:
        h.append(f"<th>thesis ({_E(mis)})</th><th>best reading ({_E(mis)})</th>")
    h.append("</tr></thead><tbody>")
    for name, levels in sp.levels.items():
        h.append(f"<tr><td>{_E(LABELS.get(name, name))} <code>{_E(name)}</code></td>"
                 f"<td>{_E(', '.join(f'{v:g}' for v in levels))}</td>")
        for mis in missions:
            ref = m.references[mis]
            h.append(f'<td class="num">{ref["thesis"][name]:.4g}</td>'
                     f'<td class="num">{ref["best"][name]:.4g}</td>')
        h.append("</tr>")
    h.append("</tbody></table></div>")
    h.append('<div class="scroll"><table class="results" data-table="map-claims"><thead><tr>'
             "<th>mission</th><th>claim</th><th>holds in (share of the grid)</th>"
             "<th>rule (from the rows)</th></tr></thead><tbody>")
    rules = {c.key: c for c in CLAIMS}
    for mis, fr in m.fractions.items():
        for key, f in fr.items():
            c = rules[key]
            h.append(f'<tr data-claim="{_E(key)}" data-mission="{_E(mis)}" '
                     f'data-k="{f.k}" data-n="{f.n}"><td>{_E(mis)}</td><td>{_E(c.text)}</td>'
                     f"<td>{_E(f.text())}</td><td>{_E(c.rule)}</td></tr>")
        for ctrl, f in m.completion.get(mis, {}).items():
            h.append(f"<tr><td>{_E(mis)}</td><td>{_E(ctrl.upper())} completes the horizon</td>"
                     f"<td>{_E(f.text())}</td><td>outcome 'completed'</td></tr>")
    h.append("</tbody></table></div>")
    h.append('<p class="meta">Heatmaps: the runs projected onto two parameters (the others '
             "marginalised). Colour: the median largest |e|/bound of the cell's runs (green "
             "below 1, red above; capped at 2) or, for a claim, the share of the cell's runs "
             "where it holds; text: completed (or holding) runs / runs; hatched //: no run of "
             "the cell completed; dotted: no run drawn there. <b>T</b> (black): the thesis's "
             "printed values; <b>B</b> (blue, dashed): the best-chance reading's (nearest "
             "levels); ★: the cell with the most successes, then the smallest ratio.</p>")
    for cap, fig in m.figures:
        h.append(f'<figure><img class="figure" alt="{_E(cap)}" src="{_png_uri(fig)}">'
                 f"<figcaption>{_E(cap)} (<code>{_E(Path(fig).name)}</code>)</figcaption>"
                 "</figure>")
    h.append("</section>")
    return "".join(h)


def build_html(rep) -> str:
    """The report page of a :class:`~blfquad.report.reproduce.Reproduction` as a string."""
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
    tally = ", ".join(f"{n} {k}" for k, n in counts.items())
    mode = ("quick run (shortened horizons: a first look; no table is compared with the "
            "thesis's, and a claim about a part of the mission the run does not reach is not "
            "tested)" if rep.quick else "full horizons")
    def anchor(s):
        return s.name if getattr(s, "reading", "thesis") == "thesis" else f"{s.name}-{s.reading}"

    nav = "".join(f'<a href="#{_E(anchor(s))}">{_E(getattr(s, "key", s.name))}</a>'
                  for s in rep.studies)
    front = getattr(rep, "front", None) or []
    glance = ("<section id=\"glance\"><h2>At a glance</h2><p class=\"meta\">One line per study "
              "and reading: the claims' verdicts, the proposed controller's outcome and the "
              "number our measurements found decisive. The best-chance reading: "
              f"{_E(getattr(rep, 'best_rule', ''))}.</p><ul class=\"claims\">"
              + "".join(f"<li>{_E(line)}</li>" for line in front) + "</ul></section>"
              if front else "")
    body = "".join(_study_html(s, out, k) for k, s in enumerate(rep.studies))
    if getattr(rep, "map", None) is not None:
        nav += '<a href="#map">map</a>'
        body += _map_html(rep.map, out)
    return (
        "<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\">"
        "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
        "<title>blfquad reproduce: the thesis's studies</title>"
        f"<style>{_CSS}</style><script>{_HEAD_JS}</script></head><body><main>"
        "<h1>The thesis's studies, reproduced with blfquad</h1>"
        f"<p class=\"meta\">blfquad {_E(str(version))}; {mode}; "
        f"{len(rep.studies)} studies in {rep.elapsed:.1f} s; claims: {_E(tally) or 'none'}.</p>"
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
        f"<script>{_VIEWER_JS}</script></main></body></html>\n")


def write_report(rep, path) -> Path:
    """Write :func:`build_html` of ``rep`` to ``path`` atomically; returns the path."""
    from ..analysis.tables import atomic_write_file

    return atomic_write_file(Path(path), build_html(rep))
