"""Stage 2, points: a small number of points spread uniformly over a surface mesh.

A thin layer over the engine's `uniform_points` (Baum & Hege 2006, §2.1; see
engine/include/surfalign/points.hpp): N = round(A·ρ) METIS patches of the mesh, one point
per patch at its area-weighted barycentre projected onto the mesh, then Lloyd relaxation
with approximate geodesic Voronoi cells. The user gives the point spacing d (hexagonal
packing, ρ = 2 / (√3 d²)) or the density ρ. `SurfacePoints` holds the result with the
mesh it lies on, so the alignment can reuse both; `Surface.points()` caches it.

    surface = surfalign.ses_surface(molecule)
    pts = surface.points(spacing=2.0)          # the same call again is free
    print(pts.n_points, pts.nn_distance_cv, pts.positions.shape)
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass
from typing import Optional

import numpy as np

from . import _engine
from .files import write_text

CSV_COLUMNS = ("x", "y", "z", "nx", "ny", "nz", "cell_area", "atom_index", "atom_element")


def check_known(options, known, what: str) -> None:
    """A TypeError, `what` followed by the options not among `known` (each with the
    name it is likely a misspelling of, among these and the API's own keywords: topp,
    top) and then the known ones, if any option is unknown: the one message of every
    stage's option check."""
    import difflib
    unknown = sorted(set(options) - set(known))
    if not unknown:
        return
    names = sorted(set(known) | _api_keywords())

    def said(name):
        close = [n for n in difflib.get_close_matches(name, names, n=2, cutoff=0.75)
                 if n != name]
        return f"{name} (did you mean {close[0]}?)" if close else name
    raise TypeError(f"{what} {', '.join(said(n) for n in unknown)}; the engine knows "
                    f"{', '.join(sorted(known))}")


@functools.lru_cache(maxsize=1)
def _api_keywords() -> frozenset:
    """The keyword arguments of the package's public functions and classes (top,
    pose_top, conformers, ...), which a misspelt option may have meant."""
    import inspect
    import surfalign
    out = set()
    for name in surfalign.__all__:
        obj = getattr(surfalign, name, None)
        # functions and Screen: not the result classes, whose fields are no options
        if not (inspect.isfunction(obj) or obj is surfalign.Screen):
            continue
        try:
            params = inspect.signature(obj).parameters.values()
        except (TypeError, ValueError):     # the engine's classes: no Python signature
            continue
        out.update(p.name for p in params
                   if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY))
    return frozenset(out)


def hexagonal_density(spacing: float) -> float:
    """Points per Å² of a hexagonal packing with nearest-neighbour distance `spacing`."""
    return 2.0 / (math.sqrt(3.0) * spacing * spacing)


@dataclass(eq=False)    # equal to itself, hashable: == of its arrays would raise
class SurfacePoints:
    """Uniform points on a surface mesh, in the mesh's frame, with what each step cost."""

    positions: np.ndarray       # (n, 3) float64, Å, on the exact SES (else the mesh)
    normals: np.ndarray         # (n, 3) outward unit normals
    cell_area: np.ndarray       # (n,) Å², of each point's Voronoi cell (they sum to area)
    triangle: np.ndarray        # (n,) int32, mesh face each point lies on
    nearest_atom: np.ndarray    # (n,) int32, atom index; -1 when the mesh has no atoms
    patch: np.ndarray           # (nf,) int32 per mesh face: its initial (METIS) patch
    cell: np.ndarray            # (nf,) int32 per mesh face: its final Voronoi cell
    area: float                 # Å², of the mesh
    spacing: Optional[float]    # Å, as asked (None when the density was given)
    point_density: float        # points per Å², as used
    iterations: int             # relaxation steps done
    converged: bool             # stopped by the engine's test, not by max_iterations
    last_step_rms: float        # Å, RMS point-to-barycentre distance of the last step
    nn_distance_mean_initial: float   # Å, nearest-neighbour distance before relaxation
    nn_distance_cv_initial: float     # its coefficient of variation (std / mean)
    nn_distance_mean: float           # the same after relaxation
    nn_distance_cv: float
    step_seconds: dict          # engine wall time: setup, partition, projection, relaxation
    seconds: float              # wall time of the whole call
    options: dict               # the engine options used (max_iterations, seed, init, ...)

    @property
    def n_points(self) -> int:
        return len(self.positions)

    def __repr__(self) -> str:
        asked = f"spacing {self.spacing} Å" if self.spacing is not None else \
            f"{self.point_density:g} per Å²"
        return (f"SurfacePoints({self.n_points} points, {asked}, nearest-neighbour "
                f"distance {self.nn_distance_mean:.2f} Å, {self.iterations} iterations"
                f"{'' if self.converged else ', not converged'})")

    def atom_elements(self, elements) -> list:
        """The element of each point's nearest atom ('' where unknown)."""
        return [elements[i] if 0 <= i < len(elements) else "" for i in self.nearest_atom]

    def write_csv(self, path: str, elements=None) -> None:
        """One row per point (CSV_COLUMNS), written atomically; elements: per atom of the
        molecule, for the atom_element column (empty without)."""
        names = self.atom_elements(elements) if elements is not None \
            else [""] * self.n_points
        rows = [",".join(CSV_COLUMNS)]
        for x, n, a, i, e in zip(self.positions, self.normals, self.cell_area,
                                 self.nearest_atom, names):
            rows.append(f"{x[0]:.6f},{x[1]:.6f},{x[2]:.6f},{n[0]:.6f},{n[1]:.6f},"
                        f"{n[2]:.6f},{a:.6f},{int(i)},{e}")
        write_text(path, "\n".join(rows) + "\n")


def uniform_points(surface, spacing: Optional[float] = 2.0, *,
                   point_density: Optional[float] = None, **engine_options) -> SurfacePoints:
    """Uniform points on a `Surface` (any object with vertices, faces, nearest_atom).

    spacing: approximate distance between neighbouring points, Å (the paper's d);
    point_density: points per Å² instead (then spacing is ignored). Further keyword
    options go to the engine unchanged (max_iterations, seed, tolerance,
    over_relaxation, init='metis' or 'farthest_point'); their defaults are the points
    stage's own (PointOptions in surfalign/points.hpp, `_engine.points_defaults()`): the
    paper's METIS start and the stage's looser tolerance, the method as published.
    They differ on purpose from the preparation's (`prepare_defaults()`, which
    `prepare`, `align` and `surfalign points` use): a farthest-point start, a small
    fraction of METIS's time, with a tighter tolerance that makes its points as even
    (why: surfalign/prepare.hpp). prepare's points are these with its init, tolerance,
    over_relaxation, seed and relaxation_iterations (as max_iterations) on a mesh of its
    vertex_density and of its atoms (with surface_hydrogens=False the heavy atoms only:
    ses_surface(..., surface_hydrogens=False) meshes those). Raises ValueError for
    options out of range or a surface too small for one point, RuntimeError if METIS or
    Embree fail."""
    # the binding's keywords (points_defaults): nanobind's own TypeError names no option
    check_known(engine_options, _engine.points_defaults(), "uniform_points: unknown option(s)")
    if point_density is not None:
        spacing = None
        engine_options["point_density"] = float(point_density)
    else:
        engine_options["spacing"] = float(spacing)
    nearest = getattr(surface, "nearest_atom", None)
    nearest = np.zeros(0, dtype=np.int32) if nearest is None else nearest
    t0 = time.perf_counter()
    p = _engine.uniform_points(
        np.ascontiguousarray(surface.vertices, dtype=np.float64),
        np.ascontiguousarray(surface.faces, dtype=np.int32),
        np.ascontiguousarray(nearest, dtype=np.int32), **engine_options)
    positions, triangle = np.asarray(p["positions"]), np.asarray(p["triangle"])
    normals = _surface_normals(surface, positions, triangle)
    atoms = getattr(surface, "atom_xyz", None), getattr(surface, "atom_radii", None)
    if atoms[0] is not None and len(positions):
        # The paper's points lie on the mesh; inside a triangle that spans a crease that
        # is up to ~0.07 Å off the SES, so they go onto the exact surface, normals too.
        q = _engine.ses_project(atoms[0], atoms[1], surface.probe_radius,
                                np.ascontiguousarray(positions))
        ok = np.asarray(q["projected"])
        positions = np.where(ok[:, None], np.asarray(q["positions"]), positions)
        if normals is not None:
            normals = np.where(ok[:, None], np.asarray(q["normals"]), normals)
        # (the spacing statistics stay those of the relaxation on the mesh: the moves
        # are below 0.1 Å and change a CV in its fourth decimal)
    seconds = time.perf_counter() - t0
    # after the engine's range check (a spacing of 0 is its one-line ValueError)
    rho = float(point_density) if spacing is None else hexagonal_density(float(spacing))
    return SurfacePoints(
        positions=positions,
        normals=np.asarray(p["normals"]) if normals is None else normals,
        cell_area=np.asarray(p["cell_area"]), triangle=triangle,
        nearest_atom=np.asarray(p["nearest_atom"]), patch=np.asarray(p["patch"]),
        cell=np.asarray(p["cell"]), area=float(p["area"]), spacing=spacing,
        point_density=rho, iterations=int(p["iterations"]),
        converged=bool(p["converged"]), last_step_rms=float(p["last_step_rms"]),
        nn_distance_mean_initial=float(p["nn_distance_mean_initial"]),
        nn_distance_cv_initial=float(p["nn_distance_cv_initial"]),
        nn_distance_mean=float(p["nn_distance_mean"]),
        nn_distance_cv=float(p["nn_distance_cv"]),
        step_seconds={k: float(v) for k, v in dict(p["seconds"]).items()},
        seconds=seconds, options=dict(engine_options))


def _surface_normals(surface, positions, triangle):
    """The surface's own vertex normals (for an SES mesh, the exact surface normals)
    interpolated at each point on its triangle, as surfalign-engine does; None when the
    surface has none. The engine's binding takes no normals and falls back to normals
    estimated from the triangles, which differ by several degrees on coarse meshes."""
    vertex_normals = getattr(surface, "normals", None)
    if vertex_normals is None or len(positions) == 0:
        return None
    vertex_normals = np.asarray(vertex_normals, dtype=np.float64)
    corners = np.asarray(surface.faces, dtype=np.int64)[triangle]
    a, b, c = (np.asarray(surface.vertices, dtype=np.float64)[corners[:, k]]
               for k in range(3))
    e0, e1, e2 = b - a, c - a, positions - a
    d00, d01, d11 = (e0 * e0).sum(1), (e0 * e1).sum(1), (e1 * e1).sum(1)
    d20, d21 = (e2 * e0).sum(1), (e2 * e1).sum(1)
    den = d00 * d11 - d01 * d01
    w1 = np.divide(d11 * d20 - d01 * d21, den, out=np.full_like(den, 1 / 3), where=den > 0)
    w2 = np.divide(d00 * d21 - d01 * d20, den, out=np.full_like(den, 1 / 3), where=den > 0)
    w = np.column_stack([1.0 - w1 - w2, w1, w2])
    n = np.einsum("ik,ikj->ij", w, vertex_normals[corners])
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return n / np.maximum(length, 1e-12)


def farthest_point_sample(surface, n: int, geodesic: bool = True) -> dict:
    """The baseline: n mesh vertices by farthest-point sampling (geodesic along mesh
    edges, or Euclidean). Returns the engine's dict: vertex, positions,
    nn_distance_mean, nn_distance_cv."""
    return dict(_engine.farthest_point_sample(
        np.ascontiguousarray(surface.vertices, dtype=np.float64),
        np.ascontiguousarray(surface.faces, dtype=np.int32), int(n), geodesic=geodesic))


def nn_distance_stats(points) -> dict:
    """Euclidean nearest-neighbour distances of the points: mean (Å) and CV."""
    return dict(_engine.nn_distance_stats(
        np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)))
