"""PNG pictures of surfaces (matplotlib, Agg), good enough for a slide.

The mesh is drawn in its principal-axes frame (largest extent across, flattest
direction towards the viewer, slightly tilted), orthographic, with painter's ordering
of the front-facing triangles and Blinn-Phong shading of each triangle's colour: the
element of the atom nearest to it. Drawn as a 2D collection rather than with mplot3d,
whose per-polygon depth sort is slower and less predictable on 10^4 triangles; the same
input gives the same picture.
"""

from __future__ import annotations

import numpy as np
from PIL import Image
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from .chem import counted
from .files import atomic_path
from .style import (ELEMENT_COLORS, OTHER_COLOR, OUTLIER_CARBON, PLAIN_COLOR, PROBE_CARBON,
                    REFERENCE_CARBON, view_rotation)

LIGHT = np.array([-0.45, 0.55, 0.70])
LIGHT /= np.linalg.norm(LIGHT)
HALFWAY = LIGHT + np.array([0.0, 0.0, 1.0])
HALFWAY /= np.linalg.norm(HALFWAY)


def vertex_colors(surface, molecule=None) -> np.ndarray:
    """(nv, 3) RGB in [0, 1]: the element colour of each vertex's nearest atom."""
    n = surface.n_vertices
    if molecule is None or all(e == "X" for e in molecule.elements):
        return np.tile(PLAIN_COLOR, (n, 1))
    palette = np.array([ELEMENT_COLORS.get(e, OTHER_COLOR) for e in molecule.elements])
    return palette[np.asarray(surface.nearest_atom, dtype=np.int64)]


def _view(surface, rotation=None):
    """The mesh in view coordinates: its centre, the rotation (the principal-axes view
    unless given), vertices and normals turned, and the faces."""
    v = np.asarray(surface.vertices, dtype=np.float64)
    centre = v.mean(axis=0)
    r = view_rotation(v) if rotation is None else rotation
    p = (v - centre) @ r.T
    vn = np.asarray(surface.normals, dtype=np.float64) @ r.T
    return centre, r, p, vn, np.asarray(surface.faces, dtype=np.int64)


def _set_limits(ax, xy: np.ndarray, pad_fraction: float = 0.05) -> None:
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    pad = pad_fraction * float(np.max(hi - lo)) + 0.5
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")
    ax.set_axis_off()


def draw_surface(ax, surface, molecule=None, rotation=None, *, colors=None,
                 centre=None) -> None:
    """Draws the shaded surface into a 2D matplotlib Axes. colors: (nv, 3) RGB per
    vertex (default: the element of the nearest atom); rotation, centre: the view (by
    default the surface's own principal axes and centroid)."""
    own_centre, r, p, vn, f = _view(surface, rotation)
    if centre is not None:
        p = p + (own_centre - np.asarray(centre)) @ r.T
    tri = p[f]
    face_n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    front = face_n[:, 2] > 0                  # counter-clockwise seen from outside
    tri, f = tri[front], f[front]
    order = np.argsort(tri[:, :, 2].mean(axis=1), kind="stable")   # far ones first
    tri, f = tri[order], f[order]
    n = vn[f].mean(axis=1)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    diffuse = np.clip(n @ LIGHT, 0.0, 1.0)
    specular = np.clip(n @ HALFWAY, 0.0, 1.0) ** 40
    base = (vertex_colors(surface, molecule) if colors is None
            else np.asarray(colors, dtype=np.float64))[f].mean(axis=1)
    rgb = np.clip(base * (0.28 + 0.72 * diffuse)[:, None] + 0.22 * specular[:, None], 0, 1)
    # Without antialiasing, neighbouring triangles tile without hairline seams; the
    # picture is drawn supersampled and reduced, which smooths the silhouette instead.
    ax.add_collection(PolyCollection(tri[:, :, :2], facecolors=rgb, edgecolors="none",
                                     linewidths=0.0, antialiaseds=False))
    _set_limits(ax, p[:, :2], 0.06)


def surface_figure(surface, molecule=None, *, title=None, size=(1200, 900),
                   dpi=100) -> Figure:
    """The picture as a matplotlib Figure of `size` pixels at `dpi`."""
    fig = Figure(figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi, facecolor="white")
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0.02, 0.04, 0.84, 0.84))
    draw_surface(ax, surface, molecule)
    name = molecule.name if molecule is not None else "surface"
    fig.suptitle(title or name, fontsize=22, y=0.97)
    fig.text(0.5, 0.895, f"solvent-excluded surface: {surface.area:.1f} Å², "
                         f"{surface.volume:.1f} Å³, {surface.n_vertices} vertices "
                         f"(probe {surface.probe_radius:g} Å)",
             ha="center", fontsize=14, color="0.25")
    if molecule is not None and not all(e == "X" for e in molecule.elements):
        present = sorted(set(molecule.elements), key=lambda e: (e != "C", e != "H", e))
        handles = [Patch(facecolor=ELEMENT_COLORS.get(e, OTHER_COLOR), edgecolor="0.4",
                         label=e) for e in present]
        fig.legend(handles=handles, loc="center right", frameon=False, fontsize=13,
                   title="nearest atom", title_fontsize=12)
    return fig


def write_surface_png(path: str, surface, molecule=None, *, size=(1200, 900),
                      supersample: int = 2, **options) -> None:
    """Writes the picture of `surface_figure` as a PNG of `size` pixels, atomically:
    drawn at `supersample` times the resolution and reduced (Lanczos)."""
    big = (size[0] * supersample, size[1] * supersample)
    fig = surface_figure(surface, molecule, size=big, dpi=100 * supersample, **options)
    fig.canvas.draw()
    image = Image.fromarray(np.asarray(fig.canvas.buffer_rgba())).convert("RGB")
    if supersample > 1:
        image = image.resize(size, Image.LANCZOS)
    with atomic_path(path) as tmp:
        image.save(tmp, format="PNG", optimize=True)     # no timestamp: reproducible


# ---- points on the surface, in the manner of Baum & Hege 2006, Fig. 2 --------------

# Soft, well separated colours for patches; neighbouring patches never share one.
PATCH_PALETTE = np.array([
    (0.55, 0.75, 0.95), (0.98, 0.70, 0.45), (0.60, 0.86, 0.58), (0.95, 0.60, 0.62),
    (0.78, 0.68, 0.92), (0.94, 0.86, 0.48), (0.55, 0.85, 0.85), (0.93, 0.68, 0.86),
    (0.74, 0.80, 0.55), (0.80, 0.72, 0.60), (0.64, 0.66, 0.88), (0.98, 0.80, 0.70),
])
UNREACHED_COLOR = (0.75, 0.75, 0.75)
POINT_COLOR = (0.08, 0.08, 0.10)


def face_adjacency(faces: np.ndarray) -> np.ndarray:
    """(m, 2) pairs of faces that share an edge (each pair once)."""
    f = np.asarray(faces, dtype=np.int64)
    a = f.ravel()
    b = np.roll(f, -1, axis=1).ravel()
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    key = lo * (int(f.max()) + 1) + hi
    owner = np.repeat(np.arange(len(f)), 3)
    order = np.argsort(key, kind="stable")
    key, owner = key[order], owner[order]
    same = np.flatnonzero(key[1:] == key[:-1])
    return np.column_stack([owner[same], owner[same + 1]])


def label_colors(labels: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(n_labels, 3) RGB, one colour per label (patch or cell) such that labels whose
    faces share an edge get different colours: greedy colouring in label order, the
    same for the same input."""
    labels = np.asarray(labels, dtype=np.int64)
    n = int(labels.max()) + 1 if labels.size else 0
    pairs = face_adjacency(faces)
    la, lb = labels[pairs[:, 0]], labels[pairs[:, 1]]
    keep = (la != lb) & (la >= 0) & (lb >= 0)
    edges = np.unique(np.sort(np.column_stack([la[keep], lb[keep]]), axis=1), axis=0)
    neighbours = [[] for _ in range(n)]
    for x, y in edges:
        neighbours[x].append(y)
        neighbours[y].append(x)
    k = len(PATCH_PALETTE)
    colour = np.full(n, -1, dtype=np.int64)
    count = [0] * k
    for label in range(n):
        used = {colour[m] for m in neighbours[label] if colour[m] >= 0}
        free = [c for c in range(k) if c not in used]
        # the least used free colour, so that all of the palette shows; more neighbours
        # than colours does not happen on Voronoi-like patches (cycle if it does)
        c = min(free, key=lambda c: (count[c], c)) if free else label % k
        colour[label] = c
        count[c] += 1
    return PATCH_PALETTE[colour] if n else np.zeros((0, 3))


def _tangent_discs(centres, normals, radius, segments=18) -> np.ndarray:
    """(n, segments, 3) polygons of discs of `radius` in the tangent planes."""
    n = normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    helper = np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    u = np.cross(n, helper)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    w = np.cross(n, u)
    t = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    ring = np.cos(t)[None, :, None] * u[:, None, :] + np.sin(t)[None, :, None] * w[:, None, :]
    return centres[:, None, :] + radius * ring


def draw_points_on_patches(ax, surface, face_labels, points=None, normals=None, *,
                           rotation=None, point_radius=0.25) -> None:
    """The shaded mesh with each face in the colour of its label (patch or Voronoi
    cell) and the points as dark discs lying on the surface, drawn into a 2D Axes
    together, far to near, so that the surface hides the points behind it."""
    centre, r, p, vn, f = _view(surface, rotation)
    labels = np.asarray(face_labels, dtype=np.int64)
    palette = label_colors(labels, f)
    base = np.where(labels[:, None] >= 0, palette[np.maximum(labels, 0)] if len(palette)
                    else UNREACHED_COLOR, UNREACHED_COLOR)
    tri = p[f]
    face_n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    front = face_n[:, 2] > 0
    tri, fv, base = tri[front], f[front], base[front]
    n = vn[fv].mean(axis=1)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    diffuse = np.clip(n @ LIGHT, 0.0, 1.0)
    specular = np.clip(n @ HALFWAY, 0.0, 1.0) ** 40
    rgb = np.clip(base * (0.35 + 0.65 * diffuse)[:, None] + 0.18 * specular[:, None], 0, 1)
    polygons = list(tri[:, :, :2])
    depth = list(tri[:, :, 2].mean(axis=1))
    colours = [tuple(c) + (1.0,) for c in rgb]
    edges = [(0.0, 0.0, 0.0, 0.0)] * len(polygons)
    widths = [0.0] * len(polygons)
    if points is not None and len(points):
        x = (np.asarray(points, dtype=np.float64) - centre) @ r.T
        xn = np.asarray(normals, dtype=np.float64) @ r.T
        facing = xn[:, 2] > 0.05
        discs = _tangent_discs(x[facing] + 0.03 * xn[facing], xn[facing], point_radius)
        shade = 0.75 + 0.25 * np.clip(xn[facing] @ LIGHT, 0.0, 1.0)
        for disc, s in zip(discs, shade):
            polygons.append(disc[:, :2])
            # ordered by its nearest rim point: the faces around it do not cover it
            depth.append(float(disc[:, 2].max()) + 0.05)
            colours.append(tuple(np.array(POINT_COLOR) * s) + (1.0,))
            edges.append((1.0, 1.0, 1.0, 0.9))
            widths.append(0.8)
    order = np.argsort(np.asarray(depth), kind="stable")
    ax.add_collection(PolyCollection(
        [polygons[i] for i in order], facecolors=[colours[i] for i in order],
        edgecolors=[edges[i] for i in order], linewidths=[widths[i] for i in order],
        antialiaseds=False))
    _set_limits(ax, p[:, :2], 0.04)


def points_picture_size(surface, panels: int = 2, width: int = 1600) -> tuple:
    """(width, height) in pixels that fits `panels` views of the surface side by side
    with little white space: the height follows the molecule's shape in the view."""
    v = np.asarray(surface.vertices, dtype=np.float64)
    p = (v - v.mean(axis=0)) @ view_rotation(v).T
    w, h = np.ptp(p[:, 0]) + 1.0, np.ptp(p[:, 1]) + 1.0
    height = (0.96 / panels) * width * h / w / 0.72
    return width, int(np.clip(round(height / 20.0) * 20, 0.4 * width, 0.75 * width))


def _spacing_text(points) -> str:
    if not points.spacing:
        return f"{points.point_density:g} points/Å²"
    d = f"{points.spacing:g}"
    return f"{d if '.' in d else d + '.0'} Å spacing"


def points_figure(surface, points, initial=None, molecule=None, *, title=None,
                  size=None, dpi=100) -> Figure:
    """Fig. 2 of the paper for one molecule: (a) the initial patches with their
    projected barycentres, (b) the Voronoi cells and points after relaxation, in the
    same view. points, initial: `SurfacePoints` after relaxation and before it (the
    same call with max_iterations=0); without `initial` only (b) is drawn. size in
    pixels; by default `points_picture_size`."""
    if size is None:
        size = points_picture_size(surface, 1 if initial is None else 2)
    fig = Figure(figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi, facecolor="white")
    FigureCanvasAgg(fig)
    rotation = view_rotation(np.asarray(surface.vertices, dtype=np.float64))
    d = points.spacing or float(np.sqrt(2.0 / (np.sqrt(3.0) * points.point_density)))
    radius = 0.12 * d
    panels = []
    if initial is not None:
        panels.append((initial.patch, initial.positions, initial.normals,
                       f"(a) initial {'patches (METIS)' if initial.options.get('init') == 'metis' else 'cells (farthest-point start)'}, NN distance CV "
                       f"{initial.nn_distance_cv:.3f}"))
    panels.append((points.cell, points.positions, points.normals,
                   f"({'b' if initial is not None else 'a'}) Voronoi cells after "
                   f"{counted(points.iterations, 'step')}, NN distance CV {points.nn_distance_cv:.3f}"))
    width = 0.96 / len(panels)
    for k, (labels, x, n, caption) in enumerate(panels):
        ax = fig.add_axes((0.02 + k * width, 0.1, width - 0.01, 0.72))
        draw_points_on_patches(ax, surface, labels, x, n, rotation=rotation,
                               point_radius=radius)
        fig.text(0.02 + (k + 0.5) * width, 0.04, caption, ha="center", va="center",
                 fontsize=14, color="0.2")
    name = title or (molecule.name if molecule is not None else "surface")
    top = 1.0 - 34.0 / size[1] * dpi / 100.0
    fig.text(0.5, top, name, ha="center", va="center", fontsize=22)
    fig.text(0.5, top - 36.0 / size[1] * dpi / 100.0,
             f"{points.n_points} points ({_spacing_text(points)}) on the solvent-excluded "
             f"surface, {points.area:.1f} Å², {surface.n_triangles} triangles",
             ha="center", va="center", fontsize=14, color="0.25")
    return fig


def write_points_png(path: str, surface, points, initial=None, molecule=None, *,
                     size=None, supersample: int = 2, **options) -> None:
    """Writes `points_figure` as a PNG of `size` pixels (by default
    `points_picture_size`), atomically, drawn at `supersample` times the resolution and
    reduced (Lanczos); the same input gives the same file."""
    if size is None:
        size = points_picture_size(surface, 1 if initial is None else 2)
    big = (size[0] * supersample, size[1] * supersample)
    fig = points_figure(surface, points, initial, molecule, size=big,
                        dpi=100 * supersample, **options)
    fig.canvas.draw()
    image = Image.fromarray(np.asarray(fig.canvas.buffer_rgba())).convert("RGB")
    if supersample > 1:
        image = image.resize(size, Image.LANCZOS)
    with atomic_path(path) as tmp:
        image.save(tmp, format="PNG", optimize=True)


# ---- alignments: matched regions on both surfaces and the molecules overlaid -------

def draw_sticks(ax, items, centre, rotation, *, zorder: float = 2,
                alpha: float = 1.0, rim: bool = True) -> None:
    """Sticks (`surfalign.views.Sticks`) projected into the view, each item (sticks,
    width in points) drawn as coloured half-bonds with a dark rim (or without: thin
    lines over other sticks), far to near. A later call with a higher `zorder` draws
    over every earlier one whatever the depth: the way to keep one molecule in view
    among many."""
    from matplotlib.collections import LineCollection
    segments, colours, widths, depth = [], [], [], []
    for st, width in items:
        if len(st.segments):
            p = (st.segments.reshape(-1, 3) - centre) @ rotation.T
            p = p.reshape(-1, 2, 3)
            for seg, c in zip(p, st.colors):
                d = float(seg[:, 2].mean())
                # the rim first, then the colour, both at the segment's depth
                if rim:
                    segments.append(seg[:, :2])
                    colours.append((0.15, 0.15, 0.15, alpha))
                    widths.append(width + 1.6)
                    depth.append(d)
                segments.append(seg[:, :2])
                colours.append(tuple(c) + (alpha,))
                widths.append(width)
                depth.append(d + 1e-6)
        if len(st.atoms):
            a = (st.atoms - centre) @ rotation.T
            ax.scatter(a[:, 0], a[:, 1], s=(1.6 * width) ** 2, c=st.atom_colors,
                       edgecolors="0.15", linewidths=0.8, alpha=alpha, zorder=zorder + 1)
    if segments:
        order = np.argsort(np.asarray(depth), kind="stable")
        ax.add_collection(LineCollection(
            [segments[i] for i in order], colors=[colours[i] for i in order],
            linewidths=[widths[i] for i in order], capstyle="round", zorder=zorder))


MAX_PICTURE_ROWS = 6


def alignment_figure(alignments, *, width: int = 1800, dpi: int = 100) -> Figure:
    """Per alignment (up to MAX_PICTURE_ROWS, one row each) three panels seen from the
    same side: (a) the reference's surface with the matched regions coloured, (b) the
    probe's surface in the reference frame, coloured alike, (c) the reference (grey
    carbons) and the placed probe (cyan carbons) as sticks."""
    from .views import as_alignments, moved_surface, region_colors, sticks
    alignments = as_alignments(alignments)[:MAX_PICTURE_ROWS]
    if not alignments:
        raise ValueError("no alignment to draw")
    reference = alignments[0].reference
    ref_surface = reference.surface
    if ref_surface is None or any(a.probe.surface is None for a in alignments):
        raise ValueError("the molecules were prepared without their surfaces "
                         "(keep_surface=False): nothing to draw")
    rows = len(alignments)
    px = width / 1800.0                 # pixels of a 1800-wide picture
    v = np.asarray(ref_surface.vertices, dtype=np.float64)
    rotation, centre = view_rotation(v), v.mean(axis=0)
    placed = [moved_surface(a.probe.surface, a.transform) for a in alignments]
    # rows as tall as the widest view needs: its height over width in a 0.31-wide panel
    aspect = max(float(np.ptp(xy[:, 1]) + 1.0) / float(np.ptp(xy[:, 0]) + 1.0) for xy in (
        ((np.concatenate([v, p.vertices]) - centre) @ rotation.T)[:, :2] for p in placed))
    head = int(100 * px)
    key_h = int(KEY_HEIGHT * px)
    row_h = int(np.clip(0.31 * width * aspect + 64 * px, 0.15 * width, 0.45 * width))
    height = head + rows * row_h + key_h
    fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi, facecolor="white")
    FigureCanvasAgg(fig)
    captions = ("(a) reference surface, matched regions", "(b) probe surface, placed",
                "(c) probe (cyan sticks), reference (grey lines)")
    for row, (a, probe_surface) in enumerate(zip(alignments, placed)):
        ref_rgb, probe_rgb = region_colors(a, ref_surface, probe_surface)
        both = np.concatenate([v, probe_surface.vertices])
        xy = ((both - centre) @ rotation.T)[:, :2]
        top = 1.0 - (head + row * row_h) / height
        h = (row_h - 50 * px) / height
        axes = [fig.add_axes((0.01 + k * 0.33, top - h - 44 * px / height, 0.31, h))
                for k in range(3)]
        draw_surface(axes[0], ref_surface, rotation=rotation, colors=ref_rgb, centre=centre)
        draw_surface(axes[1], probe_surface, rotation=rotation, colors=probe_rgb,
                     centre=centre)
        # Depth-sorted together, a probe placed exactly on the reference vanished under
        # it: the probe is drawn as sticks, the reference as thin lines over it, so a
        # match reads as a line inside a stick and what is the reference's alone as a
        # line by itself.
        draw_sticks(axes[2], [(sticks(a.probe.molecule, a.aligned_xyz(),
                                      carbon=PROBE_CARBON), 5.0)], centre, rotation)
        draw_sticks(axes[2], [(sticks(reference.molecule, carbon=REFERENCE_CARBON), 1.8)],
                    centre, rotation, zorder=4, rim=False)
        for ax in axes:
            _set_limits(ax, xy, 0.02)
        fig.text(0.5, top - 12 * px / height,
                 f"{a.probe.name}, {'as given' if a.start_kind == 'given' else f'pose {a.rank}'}: "
                 f"similarity {a.similarity:.3f}, tversky {a.tversky:.3f} (paper's score "
                 f"{a.score:.3f}), {a.n_matched} point pairs matched (of "
                 f"{a.probe.n_points} probe and {reference.n_points} reference points)",
                 ha="center", va="center", fontsize=15, color="0.15")
        if row == 0:
            for k, caption in enumerate(captions):
                fig.text(0.01 + k * 0.33 + 0.155, top - 38 * px / height, caption,
                         ha="center", va="center", fontsize=12, color="0.35")
    # poses scored where they lie (--score-only, surfalign.score) were not searched for
    scored = all(a.start_kind == "given" for a in alignments)
    title = (f"{alignments[0].probe.name} on {reference.name}" if rows == 1
             else f"{'the poses as given' if scored else 'best poses'} on {reference.name}")
    fig.text(0.5, 1.0 - 36 * px / height, f"surfalign: {title}", ha="center", va="center",
             fontsize=22)
    fig.text(0.5, 1.0 - 72 * px / height,
             "matched regions share a colour on both surfaces; grey: not matched",
             ha="center", va="center", fontsize=12, color="0.35")
    _draw_key(fig, key_h / height, [reference.molecule] + [a.probe.molecule
                                                             for a in alignments])
    return fig


KEY_HEIGHT = 80          # pixels of an 1800-wide picture


def _draw_key(fig, height: float, molecules) -> None:
    """The key along the bottom, `height` (figure fraction) tall: the colours of the
    matched regions (a bar from one end of the reference to the other, and grey) and
    the atoms of the sticks."""
    from .style import UNMATCHED, element_color, rainbow
    y = 0.5 * height
    bar = fig.add_axes((0.05, y - 0.14 * height, 0.28, 0.28 * height))
    bar.imshow(rainbow(np.linspace(0.0, 1.0, 256))[None, :, :], aspect="auto")
    bar.set_axis_off()
    fig.text(0.19, y + 0.32 * height, "matched regions: where on the reference",
             ha="center", va="center", fontsize=12, color="0.25")
    fig.text(0.045, y, "one end", ha="right", va="center", fontsize=11, color="0.35")
    fig.text(0.335, y, "the other", ha="left", va="center", fontsize=11, color="0.35")
    elements = sorted({e for m in molecules for e in m.elements} - {"C", "X"},
                      key=lambda e: (e == "H", e))
    handles = [Patch(facecolor=UNMATCHED, edgecolor="0.4", label="not matched"),
               Patch(facecolor=REFERENCE_CARBON, edgecolor="0.4", label="C reference"),
               Patch(facecolor=PROBE_CARBON, edgecolor="0.4", label="C probe")]
    handles += [Patch(facecolor=element_color(e), edgecolor="0.4",
                      label="H on N, O, S" if e == "H" else e) for e in elements]
    fig.legend(handles=handles, loc="center left", bbox_to_anchor=(0.40, y),
               ncol=len(handles), frameon=False, fontsize=12, handlelength=1.2,
               columnspacing=1.2)


def write_alignment_png(path: str, alignments, *, width: int = 1800,
                        supersample: int = 2) -> None:
    """Writes `alignment_figure` as a PNG `width` pixels wide, atomically (drawn at
    `supersample` times the resolution and reduced with Lanczos)."""
    _save_png(path, alignment_figure(alignments, width=width * supersample,
                                     dpi=100 * supersample), supersample)


def _save_png(path: str, fig, supersample: int) -> None:
    """A figure drawn at `supersample` times the resolution, reduced with Lanczos and
    written as a PNG atomically."""
    fig.canvas.draw()
    image = Image.fromarray(np.asarray(fig.canvas.buffer_rgba())).convert("RGB")
    if supersample > 1:
        image = image.resize((image.width // supersample, image.height // supersample),
                             Image.LANCZOS)
    with atomic_path(path) as tmp:
        image.save(tmp, format="PNG", optimize=True)


# ---- multiple alignments: the consensus surface by support beside the overlay -------

def multi_figure(result, *, width: int = 1800, dpi: int = 100) -> Figure:
    """Two panels seen from the same side: (a) the consensus surface, the pivot's SES
    coloured by the support of its nearest point (the fraction of the molecules
    matching it; grey below the regions' min_support), (b) every molecule in the
    common frame as sticks (the pivot's carbons grey and drawn over the others, whose
    carbons are cyan, thinner and translucent)."""
    from matplotlib import colormaps
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize
    from .style import support_colors
    from .views import sticks, vertex_colors as point_vertex_colors
    pivot = result.pivot_molecule.prepared
    surface = pivot.surface
    if surface is None:
        raise ValueError("the pivot was prepared without its surface (keep_surface=False): "
                         "nothing to draw")
    min_support = result.parameters["min_support"]
    px = width / 1800.0
    v = np.asarray(surface.vertices, dtype=np.float64)
    rotation, centre = view_rotation(v), v.mean(axis=0)
    xyz = np.concatenate([v] + [m.aligned_xyz() for m in result.molecules])
    xy = ((xyz - centre) @ rotation.T)[:, :2]
    aspect = float(np.ptp(xy[:, 1]) + 1.0) / float(np.ptp(xy[:, 0]) + 1.0)
    head, foot = int(120 * px), int(90 * px)
    panel_h = int(np.clip(0.47 * width * aspect, 0.25 * width, 0.6 * width))
    height = head + panel_h + foot
    fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi, facecolor="white")
    FigureCanvasAgg(fig)
    bottom, h = foot / height, panel_h / height
    a0 = fig.add_axes((0.02, bottom, 0.47, h))
    a1 = fig.add_axes((0.51, bottom, 0.47, h))
    rgb = point_vertex_colors(v, np.asarray(pivot.points),
                              support_colors(result.point_support, min_support))
    draw_surface(a0, surface, rotation=rotation, colors=rgb, centre=centre)
    shown = result.molecules[:MAX_OVERLAY]
    least = result.least_consistent(among=MAX_OVERLAY)
    others = [(sticks(m.prepared.molecule, m.aligned_xyz(),
                      carbon=OUTLIER_CARBON if k in least else PROBE_CARBON), 1.8)
              for k, m in enumerate(shown) if k != result.pivot]
    # Depth-sorted with the others, the pivot disappears under a dozen overlaid
    # molecules: they go translucent below it, the pivot on top of them all.
    draw_sticks(a1, others, centre, rotation, alpha=0.55)
    draw_sticks(a1, [(sticks(pivot.molecule, carbon=REFERENCE_CARBON), 3.5)], centre,
                rotation, zorder=4)
    for ax in (a0, a1):
        _set_limits(ax, xy, 0.02)
    n = len(result.molecules)
    fig.text(0.5, 1.0 - 38 * px / height,
             f"surfalign multi: {n} molecules in the frame of {pivot.name}",
             ha="center", va="center", fontsize=22)
    more = f" (the first {MAX_OVERLAY} shown)" if n > MAX_OVERLAY else ""
    fig.text(0.255, 1.0 - 90 * px / height,
             "(a) consensus surface (the pivot's) by support", ha="center",
             va="center", fontsize=13, color="0.3")
    fig.text(0.745, 1.0 - 90 * px / height,
             f"(b) every molecule in the common frame{more}; pivot grey, on top", ha="center",
             va="center", fontsize=13, color="0.3")
    bar = fig.add_axes((0.08, 0.35 * foot / height, 0.34, 0.22 * foot / height))
    fig.colorbar(ScalarMappable(Normalize(min_support, 1.0), colormaps["plasma"]), cax=bar,
                 orientation="horizontal")
    bar.set_title(f"fraction of the molecules matching a point (grey: below "
                  f"{min_support:g})", fontsize=11, color="0.25")
    if least:
        names = ", ".join(f"{result.molecules[k].name} "
                          f"({result.molecules[k].score_to_consensus:.2f})" for k in least)
        fig.text(0.745, 0.62 * foot / height, "magenta carbons: the lowest scores to the "
                 f"consensus,\n{names}", ha="center", va="center", fontsize=12,
                 color="0.25", wrap=True)
    return fig


MAX_OVERLAY = 60         # molecules drawn as sticks in the overlay panel


def write_multi_png(path: str, result, *, width: int = 1800, supersample: int = 2) -> None:
    """Writes `multi_figure` as a PNG `width` pixels wide, atomically."""
    _save_png(path, multi_figure(result, width=width * supersample, dpi=100 * supersample),
              supersample)
