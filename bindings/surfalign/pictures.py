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
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from .files import atomic_path

# Element colours: the usual chemistry conventions, softened so shading stays readable.
ELEMENT_COLORS = {
    "C": (0.62, 0.64, 0.62), "H": (0.93, 0.93, 0.93), "N": (0.27, 0.42, 0.93),
    "O": (0.90, 0.20, 0.18), "S": (0.93, 0.78, 0.23), "P": (0.98, 0.55, 0.15),
    "F": (0.55, 0.85, 0.40), "Cl": (0.30, 0.80, 0.30), "Br": (0.62, 0.25, 0.20),
    "I": (0.50, 0.20, 0.60), "B": (0.95, 0.70, 0.65), "Si": (0.85, 0.75, 0.55),
    "Se": (0.95, 0.60, 0.10),
}
OTHER_COLOR = (0.80, 0.55, 0.80)
PLAIN_COLOR = (0.70, 0.74, 0.80)      # when atoms are not known (XYZR)

LIGHT = np.array([-0.45, 0.55, 0.70])
LIGHT /= np.linalg.norm(LIGHT)
HALFWAY = LIGHT + np.array([0.0, 0.0, 1.0])
HALFWAY /= np.linalg.norm(HALFWAY)


def view_rotation(points: np.ndarray, tilt_deg=(-20.0, 25.0)) -> np.ndarray:
    """A rotation (3x3, rows = screen x, y, depth) from the principal axes of the
    points, with signs fixed by the third moments so that it does not depend on the
    eigensolver; then tilted about x and y for a sense of depth."""
    centred = points - points.mean(axis=0)
    _, vectors = np.linalg.eigh(np.cov(centred.T))
    axes = vectors[:, ::-1].T.copy()          # largest variance first
    for k in range(2):
        if np.sum((centred @ axes[k]) ** 3) < 0:
            axes[k] = -axes[k]
    axes[2] = np.cross(axes[0], axes[1])
    ax, ay = np.radians(tilt_deg)
    rx = np.array([[1, 0, 0], [0, np.cos(ax), -np.sin(ax)], [0, np.sin(ax), np.cos(ax)]])
    ry = np.array([[np.cos(ay), 0, np.sin(ay)], [0, 1, 0], [-np.sin(ay), 0, np.cos(ay)]])
    return ry @ rx @ axes


def vertex_colors(surface, molecule=None) -> np.ndarray:
    """(nv, 3) RGB in [0, 1]: the element colour of each vertex's nearest atom."""
    n = surface.n_vertices
    if molecule is None or all(e == "X" for e in molecule.elements):
        return np.tile(PLAIN_COLOR, (n, 1))
    palette = np.array([ELEMENT_COLORS.get(e, OTHER_COLOR) for e in molecule.elements])
    return palette[np.asarray(surface.nearest_atom, dtype=np.int64)]


def draw_surface(ax, surface, molecule=None, rotation=None) -> None:
    """Draws the shaded surface into a 2D matplotlib Axes."""
    v = np.asarray(surface.vertices, dtype=np.float64)
    centre = v.mean(axis=0)
    r = view_rotation(v) if rotation is None else rotation
    p = (v - centre) @ r.T
    vn = np.asarray(surface.normals, dtype=np.float64) @ r.T
    f = np.asarray(surface.faces, dtype=np.int64)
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
    base = vertex_colors(surface, molecule)[f].mean(axis=1)
    rgb = np.clip(base * (0.28 + 0.72 * diffuse)[:, None] + 0.22 * specular[:, None], 0, 1)
    # edges in the face colour hide the hairline seams antialiasing leaves between faces
    ax.add_collection(PolyCollection(tri[:, :, :2], facecolors=rgb, edgecolors=rgb,
                                     linewidths=0.25, antialiaseds=True))
    lo, hi = p[:, :2].min(axis=0), p[:, :2].max(axis=0)
    pad = 0.06 * float(np.max(hi - lo)) + 0.5
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")
    ax.set_axis_off()


def surface_figure(surface, molecule=None, *, title=None, size=(1200, 900),
                   dpi=100) -> Figure:
    fig = Figure(figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi, facecolor="white")
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0.02, 0.04, 0.96, 0.84))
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
        ax.legend(handles=handles, loc="lower right", frameon=False, fontsize=13,
                  title="nearest atom", title_fontsize=12)
    return fig


def write_surface_png(path: str, surface, molecule=None, **options) -> None:
    """Writes the picture of `surface_figure` as PNG, atomically."""
    fig = surface_figure(surface, molecule, **options)
    with atomic_path(path) as tmp:
        # no timestamp in the metadata: the same input gives the same file
        fig.savefig(tmp, format="png", metadata={"Software": None})
