"""What every picture and page shares: the colours and the camera.

The PNG pictures (`surfalign.pictures`), the HTML page (`surfalign.html`) and the
coloured meshes (`surfalign.views`) take their colours and their view from here, so a
molecule looks the same in all of them and none of them imports another for it.
"""

from __future__ import annotations

import numpy as np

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

# Carbons of the two molecules of an alignment. The probe's are cyan: no element colour
# above is near it (green would read as fluorine or chlorine).
REFERENCE_CARBON = (0.55, 0.57, 0.60)
PROBE_CARBON = (0.05, 0.72, 0.82)
UNMATCHED = np.array([0.80, 0.80, 0.80])     # surface not matched in an alignment
# Carbons of the molecules of a multiple alignment that agree least with the others
# (the lowest scores to the consensus), picked out of the cyan ones: magenta is no
# element's colour above.
OUTLIER_CARBON = (0.86, 0.20, 0.72)


def element_color(element: str, carbon=None) -> tuple:
    """The colour of an atom of `element`; carbons in `carbon` when given."""
    if carbon is not None and element == "C":
        return tuple(carbon)
    return ELEMENT_COLORS.get(element, OTHER_COLOR)


def view_rotation(points: np.ndarray, tilt_deg=(-20.0, 25.0)) -> np.ndarray:
    """A rotation (3x3, rows = screen x, y, depth) from the principal axes of the
    points, with signs fixed by the third moments so that it does not depend on the
    eigensolver; then tilted about x and y for a sense of depth. The camera of every
    picture and of the page: the longest extent across, the flattest towards the
    viewer."""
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


def rainbow(values: np.ndarray) -> np.ndarray:
    """(n, 3) RGB of values in [0, 1]: matplotlib's turbo, its darkest ends cut off (the
    colours of matched regions, along the reference's longest axis)."""
    from matplotlib import colormaps
    return colormaps["turbo"](0.08 + 0.84 * np.clip(values, 0.0, 1.0))[:, :3]


__all__ = ["ELEMENT_COLORS", "OTHER_COLOR", "OUTLIER_CARBON", "PLAIN_COLOR", "PROBE_CARBON",
           "REFERENCE_CARBON", "UNMATCHED", "element_color", "rainbow", "view_rotation"]


def support_colors(support: np.ndarray, min_support: float) -> np.ndarray:
    """(n, 3) RGB of the support of surface points (the fraction of a series' molecules
    matching each, `surfalign.multi`): matplotlib's plasma from min_support (dark blue) to
    full support (yellow); points below min_support, in no common region, grey."""
    from matplotlib import colormaps
    support = np.asarray(support, dtype=np.float64)
    span = max(1.0 - min_support, 1e-9)
    rgb = colormaps["plasma"](np.clip((support - min_support) / span, 0, 1))[:, :3]
    rgb[support < min_support - 1e-12] = UNMATCHED
    return rgb
