"""One self-contained HTML page of alignments: plotly, with its JavaScript embedded, so
the page opens offline and can be mailed.

Three views that turn together: the reference's solvent-excluded surface and the
selected pose's probe surface in the reference frame, with the matched regions coloured
alike on both (`surfalign.views.match_colors`), and the two molecules as sticks on their
own (inside an opaque surface they could not be seen; see-through surfaces, a switch on
the page, sort their triangles badly in WebGL and speckle, so they are not the default).
A menu selects the pose (probe, rank, score) and a table lists all of them.

The reference mesh is stored once: a pose brings only its matched regions, as a colour
per reference point that the page's script spreads over the mesh's vertices (each
vertex takes its nearest point's colour). Surfaces are drawn from a coarser mesh than
the one the points were made on (DISPLAY_VERTICES vertices per molecule at most, fewer
when the page holds many poses) to keep the page small; the colours come from the same
points.
"""

from __future__ import annotations

import html
from typing import Optional, Sequence

import numpy as np

from .align import Alignment
from .chem import counted
from .files import write_text
from .style import OUTLIER_CARBON, PROBE_CARBON, REFERENCE_CARBON, view_rotation
from .views import (as_alignments, match_colors, moved_surface, nearest_index, sticks,
                    vertex_colors)

DISPLAY_VERTICES = 3000      # per molecule, at most
PAGE_VERTICES = 60000        # over all meshes of a page, about
SEE_THROUGH_OPACITY = 0.45   # the page's switch; opaque by default
PLOT_ID = "surfalign-view"


def _css(rgb) -> str:
    r, g, b = (int(round(255 * float(c))) for c in rgb)
    return f"#{r:02x}{g:02x}{b:02x}"


class _DisplayMeshes:
    """Coarse meshes for the page, one per prepared molecule, of about `vertices`."""

    def __init__(self, vertices: int = DISPLAY_VERTICES):
        self.vertices = vertices
        self._cache = {}

    def get(self, prepared):
        key = id(prepared)
        if key not in self._cache:
            surface = prepared.surface
            if surface is None or surface.n_vertices > 1.3 * self.vertices:
                area = surface.area if surface is not None else prepared.area
                density = max(1.0, self.vertices / max(area, 1.0))
                # of the atoms the points lie on (not every atom: surface_hydrogens)
                surface = prepared.surface_at(density)
            self._cache[key] = (prepared, surface)      # prepared kept: id stays unique
        return self._cache[key][1]


def _mesh_trace(surface, rgb, name, group, scene, visible):
    import plotly.graph_objects as go
    v = np.asarray(surface.vertices, dtype=np.float32)
    f = np.asarray(surface.faces, dtype=np.int32)
    return go.Mesh3d(
        x=v[:, 0], y=v[:, 1], z=v[:, 2], i=f[:, 0], j=f[:, 1], k=f[:, 2],
        vertexcolor=[_css(c) for c in rgb], opacity=1.0, name=name,
        legendgroup=group, showlegend=True, visible=visible, hoverinfo="skip",
        scene=scene, flatshading=False,
        lighting={"ambient": 0.35, "diffuse": 0.8, "specular": 0.3, "roughness": 0.5,
                  "fresnel": 0.1},
        lightposition={"x": -1000, "y": 1200, "z": 2000})


def _stick_traces(st, name, group, scene, visible, width, legend):
    """One line trace per colour (plotly colours a 3D line per trace) and one marker
    trace for the atoms at the ends; in the legend (once per group) when legend."""
    import plotly.graph_objects as go
    traces = []
    keys = [tuple(np.round(c, 3)) for c in st.colors]
    for colour in sorted(set(keys), key=lambda c: (c != tuple(np.round(st.carbon, 3)), c)):
        seg = st.segments[np.array([k == colour for k in keys], dtype=bool)]
        xyz = np.full((len(seg) * 3, 3), np.nan, dtype=np.float32)
        xyz[0::3], xyz[1::3] = seg[:, 0], seg[:, 1]
        traces.append(go.Scatter3d(
            x=xyz[:, 0], y=xyz[:, 1], z=xyz[:, 2], mode="lines", connectgaps=False,
            line={"color": _css(colour), "width": width}, name=name, legendgroup=group,
            showlegend=legend and not traces, visible=visible, hoverinfo="skip",
            scene=scene))
    ends = np.concatenate([st.segments[:, 0], st.atoms]) if len(st.segments) else st.atoms
    end_colors = np.concatenate([st.colors, st.atom_colors]) if len(st.segments) \
        else st.atom_colors
    if len(ends):
        traces.append(go.Scatter3d(
            x=ends[:, 0], y=ends[:, 1], z=ends[:, 2], mode="markers",
            marker={"size": width * 0.55, "color": [_css(c) for c in end_colors]},
            name=name, legendgroup=group, showlegend=legend and not traces,
            visible=visible, hoverinfo="skip", scene=scene))
    return traces


def _breakable(name: str) -> str:
    """name as HTML that may break after an underscore: a long name has no space to
    wrap at, and in a table it widened its column past a narrow window."""
    return html.escape(name).replace("_", "_<wbr>")


def _label(a: Alignment) -> str:
    return f"{a.probe.name} · pose {a.rank} · similarity {a.similarity:.3f}"


def _title(a: Alignment) -> str:
    return (f"{a.probe.name} on {a.reference.name}: pose {a.rank}, "
            f"similarity {a.similarity:.3f}, tversky {a.tversky:.3f} (paper's score "
            f"{a.score:.3f}), rmsd {a.rmsd:.2f} Å, {a.n_matched} matched points")


SCENES = ("scene", "scene2", "scene3")        # reference surface, probe surface, sticks
CAPTIONS = ("reference surface: matched regions", "probe surface, placed on the reference",
            "reference (grey carbons) and probe (cyan carbons)")


def alignment_figure(alignments: Sequence[Alignment]):
    """The plotly Figure: three views turned together (the page's script), the
    reference's surface, the placed probe's and both molecules as sticks (in every view:
    they show through the see-through surfaces); per alignment its probe traces, shown
    one alignment at a time by the pose menu (the first is shown). The reference's
    surface is one trace in the first alignment's colours; `figure.layout.meta` holds
    what the page's script needs to colour it for the others (`pose_colors`)."""
    alignments = as_alignments(alignments)
    fig = _views_figure(alignments)
    owner = fig.layout.meta["trace_pose"]
    buttons = [{"label": _label(a), "method": "update",
                "args": [{"visible": [o < 0 or o == n for o in owner]},
                         {"title.text": html.escape(_title(a), quote=False)}]}
               for n, a in enumerate(alignments)]
    meshes_shown = [k for k, t in enumerate(fig.data) if t.type == "mesh3d"]
    opacity = [{"label": "opaque surfaces", "method": "restyle",
                "args": [{"opacity": 1.0}, meshes_shown]},
               {"label": "see-through surfaces", "method": "restyle",
                "args": [{"opacity": SEE_THROUGH_OPACITY}, meshes_shown]}]
    third = 1.0 / len(SCENES)
    fig.update_layout(
        title={"text": html.escape(_title(alignments[0]), quote=False), "x": 0.5,
               "font": {"size": 17}},
        margin={"l": 0, "r": 0, "t": 90, "b": 40}, height=640,
        **{scene: {"domain": {"x": [k * third, (k + 1) * third], "y": [0.08, 1.0]}}
           for k, scene in enumerate(SCENES)},
        annotations=[{"text": caption, "x": (k + 0.5) * third, "y": 0.04, "xref": "paper",
                      "yref": "paper", "showarrow": False, "font": {"size": 14}}
                     for k, caption in enumerate(CAPTIONS)],
        updatemenus=[
            {"buttons": buttons, "direction": "down", "x": 0.01, "y": 1.13,
             "xanchor": "left", "yanchor": "top", "showactive": True, "bgcolor": "white",
             "active": 0, "name": "pose"},
            {"buttons": opacity, "type": "buttons", "direction": "right", "x": 0.99,
             "y": 1.13, "xanchor": "right", "yanchor": "top", "showactive": True,
             "bgcolor": "white", "active": 0, "name": "surfaces"}])
    return fig


def _views_figure(alignments: list):
    """The three views, their legend and `layout.meta`, without a title, menus or
    captions: `alignment_figure` draws those in the figure, the page in HTML (where
    they wrap; plotly's text is SVG and does not)."""
    import plotly.graph_objects as go
    if not alignments:
        raise ValueError("no alignment to show")
    reference = alignments[0].reference
    # one reference mesh and one probe mesh per pose; many poses get coarser meshes so
    # the page stays ~10 MB
    meshes = _DisplayMeshes(int(np.clip(PAGE_VERTICES / (1 + len(alignments)), 800,
                                        DISPLAY_VERTICES)))
    ref_mesh = meshes.get(reference)
    ref_sticks = sticks(reference.molecule, carbon=REFERENCE_CARBON)
    colors = [match_colors(a) for a in alignments]
    fig = go.Figure()
    fig.add_trace(_mesh_trace(ref_mesh, vertex_colors(ref_mesh.vertices, reference.points,
                                                      colors[0].reference),
                              "reference surface", "reference surface", "scene", True))
    for scene in SCENES:
        for t in _stick_traces(ref_sticks, f"reference: {reference.name}", "reference",
                               scene, True, 6, legend=scene == "scene"):
            fig.add_trace(t)
    owner = [-1] * len(fig.data)                # per trace: its alignment, -1 for all
    placed = []                                 # the probe meshes in the reference frame
    for n, (a, c) in enumerate(zip(alignments, colors)):
        show = n == 0
        probe_mesh = moved_surface(meshes.get(a.probe), a.transform)
        placed.append(probe_mesh)
        probe_rgb = vertex_colors(probe_mesh.vertices, a.aligned_points(), c.probe)
        traces = [_mesh_trace(probe_mesh, probe_rgb, "probe surface", "probe surface",
                              "scene2", show)]
        probe_sticks = sticks(a.probe.molecule, a.aligned_xyz(), carbon=PROBE_CARBON)
        for scene in SCENES:
            traces += _stick_traces(probe_sticks, f"probe: {a.probe.name}", "probe", scene,
                                    show, 9, legend=scene == "scene")
        for t in traces:
            fig.add_trace(t)
        owner += [n] * len(traces)
    axes = _shared_axes([ref_mesh.vertices] + [m.vertices for m in placed])
    camera = _camera(ref_mesh)
    third = 1.0 / len(SCENES)
    fig.update_layout(
        paper_bgcolor="white", margin={"l": 0, "r": 0, "t": 0, "b": 0},
        **{scene: {"domain": {"x": [k * third, (k + 1) * third], "y": [0.0, 1.0]},
                   "bgcolor": "white", "camera": camera, **axes}
           for k, scene in enumerate(SCENES)},
        # the title on its own line: beside the items it made the legend wider than a
        # narrow page, and plotly cut it off on the left
        legend={"orientation": "h", "x": 0.5, "xanchor": "center", "y": 0.0,
                "yanchor": "top", "title": {"text": "click to show or hide:",
                                            "side": "top center"}},
        meta={"reference_vertex_point": nearest_index(ref_mesh.vertices,
                                                      reference.points).tolist(),
              "pose_colors": [[_css(rgb) for rgb in c.reference] for c in colors],
              "trace_pose": owner})
    return fig


def _shared_axes(vertex_sets) -> dict:
    """The same hidden axes for every view, spanning all surfaces with a margin, at one
    scale: the sticks' view (no surface in it) shows the molecules as large as the
    surfaces' views do, and the views turn as one."""
    v = np.concatenate([np.asarray(x, dtype=np.float64) for x in vertex_sets])
    lo, hi = v.min(axis=0) - 1.0, v.max(axis=0) + 1.0
    span = hi - lo
    layout = {"aspectmode": "manual",
              "aspectratio": dict(zip("xyz", (span / span.max()).tolist()))}
    for k, axis in enumerate(("xaxis", "yaxis", "zaxis")):
        layout[axis] = {"visible": False, "range": [float(lo[k]), float(hi[k])]}
    return layout


def _camera(surface) -> dict:
    """Looking at the molecule's widest side, as the PNG picture does (its principal
    axes: the longest across, the flattest towards the viewer)."""
    r = view_rotation(np.asarray(surface.vertices, dtype=np.float64), tilt_deg=(0.0, 0.0))
    xyz = ("x", "y", "z")
    return {"eye": dict(zip(xyz, (1.3 * r[2]).tolist())), "up": dict(zip(xyz, r[1].tolist())),
            "center": {"x": 0.0, "y": 0.0, "z": 0.0}}


# Turning or zooming one view turns the others the same way; choosing a pose in the
# page's menu shows its traces, names it above the views and colours the one reference
# mesh with its matched regions (per reference point, spread over the vertices by the
# nearest-point map stored once); the switch makes the surfaces see-through.
_PAGE_SCRIPT = """
var gd = document.getElementById('{plot_id}');
var scenes = ['scene', 'scene2', 'scene3'];
var syncing = false;
gd.on('plotly_relayout', function (e) {
  if (syncing) return;
  for (var i = 0; i < scenes.length; i++) {
    var camera = e[scenes[i] + '.camera'];
    if (!camera) continue;
    var update = {};
    scenes.forEach(function (s) { if (s !== scenes[i]) update[s + '.camera'] = camera; });
    syncing = true;
    Plotly.relayout(gd, update).then(function () { syncing = false; });
    return;
  }
});
var menu = document.getElementById('surfalign-pose');
menu.addEventListener('change', function () {
  var n = Number(menu.value), meta = gd.layout.meta, colors = meta.pose_colors[n];
  var visible = meta.trace_pose.map(function (p) { return p < 0 || p === n; });
  var per_vertex = meta.reference_vertex_point.map(function (p) { return colors[p]; });
  document.getElementById('surfalign-pose-title').textContent =
    menu.options[menu.selectedIndex].getAttribute('data-title');
  Plotly.restyle(gd, {visible: visible}).then(function () {
    return Plotly.restyle(gd, {vertexcolor: [per_vertex]}, [0]);
  });
});
var see = document.getElementById('surfalign-see-through');
see.addEventListener('change', function () {
  var meshes = [];
  gd.data.forEach(function (t, k) { if (t.type === 'mesh3d') meshes.push(k); });
  Plotly.restyle(gd, {opacity: see.checked ? {see_through} : 1.0}, meshes);
});
"""


# The head and title of every page (a str.format template: braces doubled).
_HEAD = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 1.2em 2em;
       color: #222; }}
h1 {{ font-size: 1.35em; margin-bottom: 0.2em; overflow-wrap: anywhere; }}
p.note {{ color: #555; margin-top: 0.2em; max-width: 60em; }}
table {{ border-collapse: collapse; margin-top: 1em; font-size: 0.92em; }}
th, td {{ padding: 0.25em 0.8em; border-bottom: 1px solid #ddd; text-align: right; }}
th:first-child, td:first-child {{ text-align: left; }}
div.table {{ overflow-x: auto; }}          /* a name that cannot break, on a phone */
@media (max-width: 800px) {{
  body {{ margin: 1em; }}
  th, td {{ padding: 0.25em 0.4em; }}
}}
/* the views keep their shape as the window narrows (a tall narrow view cut the
   surfaces off at its sides); the legend below takes its rows from this height */
.views > div {{ aspect-ratio: 2.3 / 1; max-height: 640px; min-height: 340px; }}
.views.two > div {{ aspect-ratio: 1.7 / 1; max-height: 760px; min-height: 420px; }}
/* above the views, in HTML: plotly's SVG text cannot wrap, and its title, menus and
   captions ran into one another */
.controls {{ display: flex; flex-wrap: wrap; gap: 0.5em 2em; align-items: center;
            justify-content: space-between; margin-top: 1em; font-size: 0.92em; }}
.controls select {{ max-width: 100%; font: inherit; }}
.controls label:first-child {{ min-width: 0; max-width: 100%; }}
h2.pose {{ font-size: 1.06em; font-weight: normal; text-align: center; color: #2a3f5f;
          margin: 0.7em 0 0.3em; overflow-wrap: anywhere; }}
.captions {{ display: grid; grid-template-columns: repeat(3, 1fr); gap: 1em;
            text-align: center; color: #2a3f5f; font-size: 0.92em; }}
</style>
</head>
<body>
<h1>{title}</h1>
"""

_PAGE = _HEAD + """\
<p class="note">Coloured: the matched surface regions, in the same colour on the
reference and on the probe (the colours run along the reference's longest axis); grey:
not matched. The probe is shown in the reference's frame. Drag to turn, scroll to zoom;
the menu above the views selects a pose, the switch beside it makes the surfaces
see-through (the sticks inside then show), the legend shows or hides each part.
{extra}</p>
<div class="controls">
<label>pose <select id="surfalign-pose">
{options}
</select></label>
<label><input type="checkbox" id="surfalign-see-through"> see-through surfaces</label>
</div>
<h2 class="pose" id="surfalign-pose-title">{pose_title}</h2>
<div class="captions">{captions}</div>
<div class="views">{figure}</div>
<div class="table"><table>
<tr><th>probe</th><th>pose</th><th>similarity</th><th>tversky</th><th>paper's score</th>
<th>rmsd / Å</th><th>matched points</th><th>probe points</th></tr>
{rows}
</table></div>
<p class="note">surfalign {version}; similarity and tversky: the final score, which ranks
the poses (`surfalign align --help` gives its terms); paper's score = k / min(|P|, |Q|) ·
exp(−α · rmsd) over the k matched point pairs (Baum &amp; Hege 2006); reference
{reference} with {n_ref} points.</p>
</body>
</html>
"""


def alignment_page(alignments: Sequence[Alignment], *, note: Optional[str] = None) -> str:
    """The whole page as text."""
    from . import __version__
    alignments = as_alignments(alignments)
    figure = _views_figure(alignments).to_html(
        full_html=False, include_plotlyjs=True, div_id=PLOT_ID,
        post_script=_PAGE_SCRIPT.replace("{see_through}", str(SEE_THROUGH_OPACITY)),
        config={"displaylogo": False, "responsive": True},
        default_height="auto")                  # the page's style sets it
    options = "\n".join(
        f'<option value="{n}" data-title="{html.escape(_title(a))}"'
        f'{" selected" if n == 0 else ""}>{html.escape(_label(a))}</option>'
        for n, a in enumerate(alignments))
    reference = alignments[0].reference
    rows = "\n".join(
        f"<tr><td>{_breakable(a.probe.name)}</td><td>{a.rank}</td>"
        f"<td>{a.similarity:.3f}</td><td>{a.tversky:.3f}</td><td>{a.score:.3f}</td>"
        f"<td>{a.rmsd:.2f}</td><td>{a.n_matched}</td><td>{a.probe.n_points}</td></tr>"
        for a in alignments)
    return _PAGE.format(
        title=f"surfalign: alignments onto {html.escape(reference.name)}",
        extra=html.escape(note) if note else "", options=options,
        pose_title=html.escape(_title(alignments[0])),
        captions="".join(f"<div>{html.escape(c)}</div>" for c in CAPTIONS),
        figure=figure, rows=rows,
        version=html.escape(__version__), reference=html.escape(reference.name),
        n_ref=reference.n_points)


def write_alignment_html(path: str, alignments: Sequence[Alignment], *,
                         note: Optional[str] = None) -> None:
    """Writes `alignment_page` to path, atomically."""
    write_text(path, alignment_page(alignments, note=note))




# ---- multiple alignments ---------------------------------------------------------

MULTI_PAGE_MOLECULES = 60    # molecules drawn on a page, at most

_MULTI_PAGE = _HEAD + """\
<p class="note">Left: the consensus surface, the pivot's, coloured by support (the
fraction of the molecules whose surface matches it there; grey: below {min_support:g},
in no common region). Right: every molecule in the common frame as sticks, the atoms
under the common regions as balls in the colour of their support; magenta carbons: the
molecules of the lowest scores to the consensus (at most three). The views turn
together; the legend shows or hides each molecule. {extra}</p>
<div class="views two">{figure}</div>
<div class="table"><table>
<tr><th>molecule</th><th>score to pivot</th><th>score to consensus</th>
<th>atoms under regions (H included)</th></tr>
{rows}
</table></div>
<p class="note">surfalign {version}; score to pivot: the final score (similarity, in
[0, 1]) onto the pivot; score to consensus: the mean of its shared-surface term
(surface_similarity, in [0, 1]) against the other molecules; {regions} on {n_points} of
the pivot's {n_pivot} points.</p>
</body>
</html>
"""


def _atom_support(result, index: int) -> np.ndarray:
    """Per atom of molecule `index`, the largest support of the pivot points its
    points match (0: none)."""
    m = result.molecules[index]
    out = np.zeros(m.prepared.molecule.n_atoms)
    pairs = m.matched
    if len(pairs):
        atoms = np.asarray(m.prepared.nearest_atom)[pairs[:, 1]]
        np.maximum.at(out, atoms, result.point_support[pairs[:, 0]])
    return out


def _shown_support(molecule, support: np.ndarray) -> np.ndarray:
    """The atoms' support as the sticks show them: a hydrogen the sticks leave out
    passes its support to the atom it is bonded to."""
    from .views import bonds, shown_atoms
    pairs = bonds(molecule)
    shown = shown_atoms(molecule, pairs)
    out = np.where(shown, support, 0.0)
    for i, j in pairs:
        for h, heavy in ((i, j), (j, i)):
            if not shown[h] and shown[heavy]:
                out[heavy] = max(out[heavy], support[h])
    return out


def multi_figure(result):
    """The plotly Figure of a multiple alignment: the pivot's surface coloured by
    support (scene) and the molecules as sticks with the atoms under the common regions
    (scene2)."""
    import plotly.graph_objects as go
    from .style import support_colors
    min_support = result.parameters["min_support"]
    pivot = result.pivot_molecule.prepared
    surface = _DisplayMeshes().get(pivot)
    rgb = vertex_colors(surface.vertices, np.asarray(pivot.points),
                        support_colors(result.point_support, min_support))
    traces = [_mesh_trace(surface, rgb, f"{pivot.name} (pivot) surface", "surface",
                          "scene", True)]
    shown = [k for k in range(len(result.molecules))][:MULTI_PAGE_MOLECULES]
    if result.pivot not in shown:
        shown[-1] = result.pivot
    least = result.least_consistent(among=MULTI_PAGE_MOLECULES)
    for k in shown:
        m = result.molecules[k]
        carbon = REFERENCE_CARBON if k == result.pivot else \
            OUTLIER_CARBON if k in least else PROBE_CARBON
        name = f"{m.name} (pivot)" if k == result.pivot else m.name
        xyz = m.aligned_xyz()
        traces += _stick_traces(sticks(m.prepared.molecule, xyz, carbon=carbon), name,
                                f"m{k}", "scene2", True, 6 if k == result.pivot else 3, True)
        support = _shown_support(m.prepared.molecule, _atom_support(result, k))
        under = np.flatnonzero(support >= min_support - 1e-12)
        if len(under):
            traces.append(go.Scatter3d(
                x=xyz[under, 0], y=xyz[under, 1], z=xyz[under, 2], mode="markers",
                marker={"size": 5, "color": [_css(c) for c in
                                             support_colors(support[under], min_support)]},
                name=name, legendgroup=f"m{k}", showlegend=False, hoverinfo="text",
                text=[f"{m.name} atom {a + 1}: support {support[a]:.2f}" for a in under],
                scene="scene2"))
    fig = go.Figure(traces)
    axes = _shared_axes([surface.vertices] + [result.molecules[k].aligned_xyz()
                                             for k in shown])
    camera = _camera(surface)
    fig.update_layout(
        scene={**axes, "domain": {"x": [0.0, 0.5]}, "camera": camera},
        scene2={**axes, "domain": {"x": [0.5, 1.0]}, "camera": camera},
        height=720, margin={"l": 0, "r": 0, "t": 30, "b": 0}, paper_bgcolor="white",
        # below the views, as on the alignment page: on the right the names took the
        # views' width, and a narrow window cut the surface off at the view's side
        legend={"itemsizing": "constant", "orientation": "h", "x": 0.5,
                "xanchor": "center", "y": 0.0, "yanchor": "top"})
    return fig


_MULTI_SCRIPT = """
var gd = document.getElementById('{plot_id}');
var syncing = false;
gd.on('plotly_relayout', function (e) {
  if (syncing) return;
  var pairs = [['scene', 'scene2'], ['scene2', 'scene']];
  for (var i = 0; i < pairs.length; i++) {
    var camera = e[pairs[i][0] + '.camera'];
    if (!camera) continue;
    var update = {};
    update[pairs[i][1] + '.camera'] = camera;
    syncing = true;
    Plotly.relayout(gd, update).then(function () { syncing = false; });
    return;
  }
});
"""


def multi_page(result, *, note: Optional[str] = None) -> str:
    """The page of a multiple alignment (surfalign.multi) as text."""
    from . import __version__
    fig = multi_figure(result)
    fig.layout.height = None                    # the page's style sets it, by the width
    figure = fig.to_html(full_html=False, include_plotlyjs=True, div_id=PLOT_ID,
                         post_script=_MULTI_SCRIPT,
                         config={"displaylogo": False, "responsive": True},
                         default_height="auto")
    min_support = result.parameters["min_support"]
    rows = []
    least = result.least_consistent(among=MULTI_PAGE_MOLECULES)
    for k, m in enumerate(result.molecules):
        n_under = int((_atom_support(result, k) >= min_support - 1e-12).sum())
        label = f"{m.name} (pivot)" if k == result.pivot else \
            f"{m.name} (magenta: among the lowest)" if k in least else m.name
        rows.append(f"<tr><td>{_breakable(label)}</td><td>{m.score_to_pivot:.3f}</td>"
                    f"<td>{m.score_to_consensus:.3f}</td><td>{n_under}</td></tr>")
    n = len(result.molecules)
    extra = f"The first {MULTI_PAGE_MOLECULES} of the {n} molecules are drawn." \
        if n > MULTI_PAGE_MOLECULES else ""
    if note:
        extra += " " + note
    pivot = result.pivot_molecule
    return _MULTI_PAGE.format(
        title=html.escape(f"surfalign multi: {n} molecules in the frame of {pivot.name}"),
        min_support=min_support, extra=html.escape(extra), figure=figure,
        rows="\n".join(rows), version=html.escape(__version__),
        regions=counted(len(result.regions), "common region"),
        n_points=int((result.point_support >= min_support - 1e-12).sum()),
        n_pivot=len(result.point_support))


def write_multi_html(path: str, result, *, note: Optional[str] = None) -> None:
    """Writes `multi_page` to path, atomically."""
    write_text(path, multi_page(result, note=note))


__all__ = ["alignment_figure", "alignment_page", "multi_figure", "multi_page",
           "write_alignment_html", "write_multi_html"]
