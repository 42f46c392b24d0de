"""Multiple alignment: N molecules placed in one frame on the surface regions they share
(the use Baum & Hege 2006 give the matched points: common regions of a series, the step
before a pharmacophore or a 3D-QSAR model; the scheme is in docs/method.md).

    import surfalign
    result = surfalign.multi(mols)                  # RDKit Mols, Molecules or prepared
    for m in result.molecules:
        print(m.name, m.score_to_pivot, m.score_to_consensus, m.mean_pair_score)
        pose = m.aligned_mol()                      # in the common (the pivot's) frame
    for region in result.regions:                   # pivot points most molecules match
        print(region.support, len(region.pivot_points), region.members[0].atoms)

The scheme: pairwise alignments (every pair for a small series, each molecule against a
few neighbours and seeded others for a large one), the pivot with the highest mean
pairwise score (each molecule's mean is kept: MultiMolecule.mean_pair_score), every
molecule placed onto the pivot; then rounds in which each
molecule takes, of its poses onto the pivot, the poses composed through the others'
(its pose onto k, k's place in the common frame) and its current one, the pose that
agrees best with the others where they are (the mean final score against each of them),
and is refined against the others' points, until no molecule moves.
"""

from __future__ import annotations

import os
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Callable, List, Optional, Sequence

import numpy as np

from . import _engine
from .align import (Alignment, PreparedMolecule, _alignments, _engine_options, _split_options,
                    align_defaults, prepare_many, thread_count, whole_numbers)


def multi_defaults() -> dict:
    """The multiple alignment's own options and their defaults (the one place they are
    set; the CLI and the Python API take them from here). Why each value:

    pose_top        poses kept per pairwise alignment: the pose of most shared surface
                    with one other molecule is often not the one the series agrees on
                    (the pairwise benchmark's best-of-5 places more than rank 1), so the
                    consensus chooses among these
    all_pairs_max   up to this many molecules every pair is aligned (N(N-1)/2 pairs);
                    above it the sparse scheme, about neighbours·N pairs
    neighbours      pairs per molecule in the sparse scheme: half its nearest by 2D
                    fingerprint (Morgan radius 2; where one has no RDKit Mol, none) and
                    the rest seeded random others, so the graph stays connected
    max_rounds      consensus rounds at most
    converged_rmsd  Å: the frame has stopped changing when no molecule's heavy atoms move
                    more than this (RMS) in a round
    distinct_rmsd   Å: candidate poses of one molecule closer than this are one
    min_support     a region is pivot points matched by at least this fraction of the
                    molecules (the pivot counted); 0.5: what most of the series shares
    seed            of the sparse scheme's random pairs
    """
    return {"pose_top": 5, "all_pairs_max": 30, "neighbours": 8, "max_rounds": 8,
            "converged_rmsd": 0.1, "distinct_rmsd": 0.5, "min_support": 0.5, "seed": 0}


@dataclass(eq=False)    # equal to itself, hashable: == of its arrays would raise
class RegionMember:
    """One molecule's part in a region: its points matched to the region's pivot points
    and the atoms under them (the points' nearest atoms; indices into its Molecule)."""
    molecule: int               # index into MultipleAlignment.molecules
    points: np.ndarray          # (k,) int32, its point indices
    atoms: np.ndarray           # (a,) int32, sorted unique

    def to_dict(self) -> dict:
        return {"molecule": self.molecule, "points": self.points.tolist(),
                "atoms": self.atoms.tolist()}


@dataclass(eq=False)    # equal to itself, hashable: == of its arrays would raise
class Region:
    """A connected patch of the pivot's surface points, each matched by at least
    min_support of the molecules. support: the mean of its points' supports;
    point_support: per point, the fraction of the molecules (the pivot counted) whose
    points match it."""
    pivot_points: np.ndarray    # (k,) int32
    point_support: np.ndarray   # (k,) in (0, 1]
    support: float
    members: list               # RegionMember, the pivot first
    area: float = 0.0           # Å², the pivot points' cells

    def __repr__(self) -> str:
        return (f"Region({len(self.pivot_points)} pivot points, area {self.area:.1f} Å², "
                f"support {self.support:.2f}, {len(self.members)} members)")

    def to_dict(self) -> dict:
        return {"pivot_points": self.pivot_points.tolist(), "support": round(self.support, 6),
                "point_support": [round(float(s), 6) for s in self.point_support],
                "area": round(self.area, 3),
                "members": [m.to_dict() for m in self.members]}


@dataclass(eq=False)    # equal to itself, hashable: == of its arrays would raise
class MultiMolecule:
    """One molecule in the common frame. transform moves its coordinates into it;
    alignment is its pose as an Alignment onto the pivot (the pivot's own: identity)."""
    prepared: PreparedMolecule = field(repr=False)
    transform: np.ndarray
    score_to_pivot: float       # final score (similarity) onto the pivot at transform
    # the mean against the other molecules of its consensus of the final score's surface
    # term (surface_similarity: Aligner.overlap scores many poses on one reference)
    score_to_consensus: float
    alignment: Alignment = field(repr=False)
    matched: np.ndarray = field(repr=False)  # (k, 2) int32 (pivot point, its point)
    # the mean of its pairwise alignments' final scores (each pair's best pose) over the
    # n_pair_scores pairs aligned before the pivot was chosen: what pivot="auto" chooses
    # by, kept whether or not the pivot was given (None: no pair, n_pair_scores 0)
    mean_pair_score: Optional[float] = None
    n_pair_scores: int = 0

    @property
    def name(self) -> str:
        return self.prepared.name

    def __repr__(self) -> str:
        return (f"MultiMolecule({self.name!r}, score_to_pivot={self.score_to_pivot:.3f}, "
                f"score_to_consensus={self.score_to_consensus:.3f})")

    def aligned_xyz(self) -> np.ndarray:
        return self.alignment.aligned_xyz()

    def aligned_points(self) -> np.ndarray:
        return self.alignment.aligned_points()

    def to_dict(self) -> dict:
        """The molecule's record of `surfalign multi --json`: name, source, index,
        transform and its scores, plain JSON values (mean_pair_score None without a
        pair)."""
        from .files import json_safe
        molecule = self.prepared.molecule
        return json_safe({"name": molecule.name, "source": molecule.source,
                          "index": molecule.index,
                          "transform": [[float(x) for x in row] for row in self.transform],
                          "score_to_pivot": self.score_to_pivot,
                          "score_to_consensus": self.score_to_consensus,
                          "mean_pair_score": self.mean_pair_score,
                          "n_pair_scores": self.n_pair_scores})

    def aligned_mol(self):
        """An RDKit Mol of the molecule in the common frame (a copy), with its scores
        as the SD properties `surfalign multi -o` writes: surfalign_pivot,
        _score_to_pivot, _score_to_consensus, _mean_pair_score (none without a pair)
        and _n_pair_scores (MultipleAlignment.aligned_mol adds the regions' atoms)."""
        # not its pose's own scores onto the pivot (Alignment.aligned_mol): the series'
        mol = self.alignment.placed_mol()
        mol.SetProp("surfalign_pivot", self.alignment.reference.name)
        mol.SetProp("surfalign_score_to_pivot", f"{self.score_to_pivot:.6f}")
        mol.SetProp("surfalign_score_to_consensus", f"{self.score_to_consensus:.6f}")
        if self.mean_pair_score is not None:
            mol.SetProp("surfalign_mean_pair_score", f"{self.mean_pair_score:.6f}")
        mol.SetProp("surfalign_n_pair_scores", str(self.n_pair_scores))
        return mol


@dataclass(eq=False)    # equal to itself, hashable: == of its arrays would raise
class MultipleAlignment:
    """A series in the pivot's frame (multi()): its molecules in the order given, the
    common surface regions on the pivot's points, and how the consensus went. pivot is
    an int, the pivot's index in molecules, whether multi() was given a name, an index
    or "auto" (its name: pivot_molecule.name, which the CLI's JSON gives as "pivot").
    Why this pivot: each molecule's mean_pair_score, the highest of which "auto" takes."""
    molecules: list             # MultiMolecule, in the order given
    pivot: int                  # index into molecules, not a name
    regions: list               # Region, largest first
    point_support: np.ndarray   # per pivot point, fraction of molecules matching it
    parameters: dict
    rounds: int                 # consensus rounds run
    converged: bool
    n_pairs: int                # pairwise alignments made
    seconds: dict = field(default_factory=dict)

    @property
    def pivot_molecule(self) -> MultiMolecule:
        return self.molecules[self.pivot]

    def aligned_mol(self, k: int):
        """The k-th molecule in the common frame as `surfalign multi -o` writes it: its
        MultiMolecule.aligned_mol() with surfalign_region_atoms (1-based, its atoms
        under the regions) and surfalign_min_support."""
        mol = self.molecules[k].aligned_mol()
        under = {int(a) for region in self.regions for member in region.members
                 if member.molecule == k for a in member.atoms}
        mol.SetProp("surfalign_region_atoms", " ".join(str(a + 1) for a in sorted(under)))
        mol.SetProp("surfalign_min_support", f"{self.parameters['min_support']:g}")
        return mol

    def runner_up(self) -> Optional[MultiMolecule]:
        """Of the molecules but the pivot, the one of the highest mean_pair_score (the
        first of equals; None when none has one): the choice "auto" passed over."""
        others = [m for k, m in enumerate(self.molecules)
                  if k != self.pivot and m.mean_pair_score is not None]
        return max(others, key=lambda m: m.mean_pair_score, default=None)

    def least_consistent(self, among: Optional[int] = None) -> List[int]:
        """Indices of the molecules but the pivot of the lowest score_to_consensus,
        lowest first: three, or fewer in a small series so that most are not picked
        out (the pictures draw them apart); among: of the first `among` molecules only
        (those a picture draws). By rank, not by a cut-off: what score is low depends on
        the series, and what shows them gives the scores."""
        n_shown = len(self.molecules) if among is None else min(among, len(self.molecules))
        others = [k for k in range(n_shown) if k != self.pivot]
        n = max(0, min(3, len(others) - 2))
        return sorted(others, key=lambda k: self.molecules[k].score_to_consensus)[:n]

    def to_pandas(self):
        """A DataFrame of the molecules, their scores and which is the pivot
        (surfalign.tables.to_pandas)."""
        from .tables import to_pandas
        return to_pandas(self)

    def __repr__(self) -> str:
        from .chem import counted
        return (f"MultipleAlignment({counted(len(self.molecules), 'molecule')}, pivot "
                f"{self.pivot_molecule.name!r}, {counted(len(self.regions), 'region')}, "
                f"{counted(self.rounds, 'round')}{'' if self.converged else ', not converged'})")


def _inverse(t: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = t[:3, :3].T
    out[:3, 3] = -t[:3, :3].T @ t[:3, 3]
    return out


def _heavy_xyz(p: PreparedMolecule) -> np.ndarray:
    xyz = np.asarray(p.molecule.xyz, dtype=np.float64).reshape(-1, 3)
    heavy = np.asarray(p.heavy_atoms)
    return xyz[heavy] if len(heavy) else xyz


def _moved(t: np.ndarray, xyz: np.ndarray) -> np.ndarray:
    return xyz @ t[:3, :3].T + t[:3, 3]


def _pose_rms(xyz: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(((_moved(a, xyz) - _moved(b, xyz)) ** 2).sum(1).mean()))


def _fingerprint_neighbours(prepared: list, k: int) -> list:
    """Per molecule the indices of its k most similar others by Morgan fingerprint
    (Tanimoto), or [] for all when a molecule has no RDKit Mol."""
    mols = [p.molecule.mol for p in prepared]
    if k <= 0 or any(m is None for m in mols):
        return [[] for _ in prepared]
    from rdkit import DataStructs
    from rdkit.Chem import rdFingerprintGenerator
    gen = rdFingerprintGenerator.GetMorganGenerator(radius=2, fpSize=2048)
    fps = [gen.GetFingerprint(m) for m in mols]
    out = []
    for i, fp in enumerate(fps):
        sims = np.asarray(DataStructs.BulkTanimotoSimilarity(fp, fps))
        sims[i] = -1.0
        out.append([int(j) for j in np.argsort(-sims, kind="stable")[:k]])
    return out


def _pair_list(prepared: list, settings: dict) -> list:
    """Unordered pairs (i < j) to align: all of them up to all_pairs_max molecules, else
    per molecule its nearest by fingerprint and seeded random others."""
    n = len(prepared)
    if n <= settings["all_pairs_max"]:
        return [(i, j) for i in range(n) for j in range(i + 1, n)]
    k = min(settings["neighbours"], n - 1)
    near = _fingerprint_neighbours(prepared, (k + 1) // 2)
    rng = np.random.default_rng(settings["seed"])
    pairs = set()
    for i in range(n):
        chosen = list(near[i])
        others = [j for j in rng.permutation(n) if j != i and j not in chosen]
        chosen += others[:k - len(chosen)]
        pairs.update((min(i, j), max(i, j)) for j in chosen)
    return sorted(pairs)


# The descriptor fields of a molecule's points that do not move with its pose, with
# the dtype the engine reads them in.
_STILL_FIELDS = (("point_class", np.int32), ("potential", np.float64),
                 ("lipophilicity", np.float64), ("shape_index", np.float64),
                 ("point_area", np.float64))


class _Consensus:
    """The points of some molecules in the common frame as one descriptor (no atoms, no
    surface: the matcher's refinement against them, not its starts or final score).
    Only points and normals move with the poses; the other fields are read once per
    molecule and joined once per set of members (a molecule's are the same each turn)."""

    def __init__(self, prepared: list):
        self.points, self.normals, self.fields = [], [], []
        for p in prepared:
            d = p.descriptor()
            points = np.asarray(d.points)
            self.points.append(points)
            # a field only when it has one value per point (else the term is not used)
            self.normals.append(np.asarray(d.normals) if len(d.normals) == len(points)
                                else None)
            self.fields.append({key: np.asarray(getattr(d, key)) for key, _ in _STILL_FIELDS
                                if len(getattr(d, key)) == len(points)})
        self._joined = {}

    def descriptor(self, transforms: list, members: Sequence[int]) -> dict:
        members = tuple(members)
        out = {"points": np.ascontiguousarray(np.concatenate(
            [_moved(transforms[k], self.points[k]) for k in members]))}
        if all(self.normals[k] is not None for k in members):
            out["normals"] = np.ascontiguousarray(np.concatenate(
                [self.normals[k] @ transforms[k][:3, :3].T for k in members]),
                dtype=np.float64)
        if members not in self._joined:
            self._joined[members] = {
                key: np.ascontiguousarray(np.concatenate([self.fields[k][key]
                                                          for k in members]), dtype=dtype)
                for key, dtype in _STILL_FIELDS
                if all(key in self.fields[k] for k in members)}
        out.update(self._joined[members])
        return out


def _class_table() -> np.ndarray:
    global _CLASSES
    if _CLASSES is None:
        size = 1 + sum(_engine.point_class_bits().values())
        _CLASSES = np.array([[_engine.classes_compatible(a, b) for b in range(size)]
                             for a in range(size)], dtype=bool)
    return _CLASSES


_CLASSES = None


def _on_surface(pivot: PreparedMolecule, other: PreparedMolecule, transform: np.ndarray,
                options: dict) -> np.ndarray:
    """(pivot point, other's point) pairs, one per pivot point that lies on the other
    molecule's surface in the common frame, as the final score counts a point on a
    surface (surfalign/alignment.hpp, surface_overlap): within contact_tolerance of its
    exact SES, facing the same way (normals within max_normal_angle) and of a class
    compatible with the other's point nearest to it, which is its partner. options:
    every matching option (align_defaults() with those given). The pivot against
    itself: every point with itself."""
    pts = np.asarray(pivot.points)
    if other is pivot:
        idx = np.arange(len(pts), dtype=np.int32)
        return np.stack([idx, idx], axis=1)
    d = other.descriptor()
    atoms = _moved(transform, np.asarray(d.ses_atoms))
    distance = _engine.ses_signed_distance(np.ascontiguousarray(atoms),
                                           np.ascontiguousarray(d.ses_radii),
                                           float(d.probe_radius), np.ascontiguousarray(pts))
    theirs = _moved(transform, np.asarray(d.points))
    nearest = np.argmin(((pts[:, None, :] - theirs[None, :, :]) ** 2).sum(-1), axis=1)
    ok = np.abs(distance) < options["contact_tolerance"]
    if options["max_normal_angle"] < 180 and len(d.normals):
        normals = np.asarray(d.normals) @ transform[:3, :3].T
        cos = np.einsum("ij,ij->i", np.asarray(pivot.normals), normals[nearest])
        ok &= cos > np.cos(np.radians(options["max_normal_angle"]))
    if options["match_classes"]:
        mine = np.asarray(pivot.descriptor().point_class)
        yours = np.asarray(d.point_class)[nearest]
        if len(mine) and len(yours):
            ok &= _class_table()[mine, yours]
    keep = np.flatnonzero(ok).astype(np.int32)
    return np.stack([keep, nearest[keep].astype(np.int32)], axis=1)


def _regions(pivot: PreparedMolecule, pivot_index: int, support: np.ndarray,
             matched: list, prepared: list, min_support: float) -> list:
    """Connected patches of the pivot points with support >= min_support; points are
    neighbours within 1.6 times the points' mean nearest-neighbour distance (the
    sampling's spacing, so a patch is not cut between two neighbouring points)."""
    pts = np.asarray(pivot.points)
    keep = np.flatnonzero(support >= min_support - 1e-12)
    if not len(keep):
        return []
    d_all = np.sqrt(((pts[:, None, :] - pts[None, :, :]) ** 2).sum(-1))
    np.fill_diagonal(d_all, np.inf)
    link = 1.6 * float(np.mean(d_all.min(axis=1)))
    d = d_all[np.ix_(keep, keep)]
    label = -np.ones(len(keep), dtype=int)
    n_labels = 0
    for s in range(len(keep)):
        if label[s] >= 0:
            continue
        label[s] = n_labels
        stack = [s]
        while stack:
            u = stack.pop()
            for v in np.flatnonzero((d[u] < link) & (label < 0)):
                label[v] = n_labels
                stack.append(v)
        n_labels += 1
    area = np.asarray(pivot.cell_area)
    regions = []
    for r in range(n_labels):
        pp = np.sort(keep[label == r]).astype(np.int32)
        in_region = np.zeros(len(pts), dtype=bool)
        in_region[pp] = True
        members = []
        for m in [pivot_index] + [i for i in range(len(prepared)) if i != pivot_index]:
            if m == pivot_index:
                points = pp
            else:
                pairs = matched[m]
                points = np.unique(pairs[in_region[pairs[:, 0]], 1]).astype(np.int32) \
                    if len(pairs) else np.zeros(0, dtype=np.int32)
            if not len(points):
                continue
            atoms = np.unique(np.asarray(prepared[m].nearest_atom)[points]).astype(np.int32)
            members.append(RegionMember(molecule=m, points=points, atoms=atoms))
        regions.append(Region(pivot_points=pp, point_support=support[pp],
                              support=float(support[pp].mean()), members=members,
                              area=float(area[pp].sum())))
    regions.sort(key=lambda g: (-len(g.pivot_points), -g.support))
    return regions


def multi(molecules: Sequence, *, pivot="auto", threads: int = 0,
          progress: Optional[Callable[[str, int, int], None]] = None,
          pose_top: Optional[int] = None, all_pairs_max: Optional[int] = None,
          neighbours: Optional[int] = None, max_rounds: Optional[int] = None,
          converged_rmsd: Optional[float] = None, distinct_rmsd: Optional[float] = None,
          min_support: Optional[float] = None, seed: Optional[int] = None,
          **options) -> MultipleAlignment:
    """N molecules (PreparedMolecule, Molecule or RDKit Mol; at least 2, all prepared
    alike) in one frame, the pivot's. pivot: "auto" (the highest mean pairwise final
    score, MultiMolecule.mean_pair_score), a molecule's name or its index (an int into
    molecules; the result's pivot is that index either way). threads: engine threads (0: every core);
    the result does not depend on it. progress(stage, done, total) is called as the
    work goes on (done = 0 as a stage starts). The scheme's options default to multi_defaults(); options: the
    preparation (prepare_defaults()) and matching (align_defaults()) options. Raises
    ValueError for a molecule that cannot be prepared (naming it), an unknown pivot,
    fewer than 2 molecules or options out of range."""
    settings = multi_defaults()
    given = {"pose_top": pose_top, "all_pairs_max": all_pairs_max, "neighbours": neighbours,
             "max_rounds": max_rounds, "converged_rmsd": converged_rmsd,
             "distinct_rmsd": distinct_rmsd, "min_support": min_support, "seed": seed}
    settings.update({k: v for k, v in given.items() if v is not None})
    _check_settings(settings)
    prep_options, matching = _split_options(options)
    engine_options = _engine_options(matching, settings["pose_top"], "pose_top")
    resolved = {**align_defaults(), **engine_options}      # every matching option
    t_start = time.perf_counter()
    report = progress or (lambda stage, done, total: None)

    if isinstance(molecules, (str, os.PathLike)):    # else read as its characters
        raise TypeError(f"multi takes molecules, not a file name ({os.fspath(molecules)!r}):"
                        " give it [m for m in surfalign.read_molecules(path)]")
    molecules = list(molecules)
    if len(molecules) < 2:
        raise ValueError(f"a multiple alignment needs at least 2 molecules, got "
                         f"{len(molecules)}")
    prepared = prepare_many(molecules, threads=threads, **prep_options)
    for i, p in enumerate(prepared):
        if isinstance(p, Exception):
            raise ValueError(f"molecule {i + 1} cannot be prepared: {p}") from p
    n = len(prepared)
    names = [p.name for p in prepared]
    n_threads = thread_count(threads)
    t_prepared = time.perf_counter()

    aligners = [_engine.Aligner(p.descriptor(), **engine_options) for p in prepared]
    descs = [p.descriptor() for p in prepared]
    heavy = [_heavy_xyz(p) for p in prepared]
    consensus = _Consensus(prepared)

    with ThreadPoolExecutor(max_workers=n_threads) as pool:
        # 1. pairwise alignments; poses[(i, j)]: transforms of j into i's frame, best first
        pairs = _pair_list(prepared, settings)
        poses, best = {}, {}

        def run_pairs(todo, stage):
            report(stage, 0, len(todo))
            for done, ((i, j), result) in enumerate(zip(todo, pool.map(
                    lambda ij: aligners[ij[0]].align(descs[ij[1]]), todo)), 1):
                poses[(i, j)] = [(np.asarray(r["transform"]).reshape(4, 4),
                                  float(r["similarity"])) for r in result]
                best[(i, j)] = poses[(i, j)][0][1] if result else 0.0
                report(stage, done, len(todo))
        run_pairs(pairs, "pairwise alignments")

        # 2. the pivot, by the means of the pairs aligned so far (the pivot's missing
        # pairs, aligned next, would favour the pivot's own mean)
        mean_score, n_scores = _mean_pair_scores(best, n)
        p = _pivot_index(pivot, names, mean_score, n)
        missing = [(min(p, m), max(p, m)) for m in range(n)
                   if m != p and (min(p, m), max(p, m)) not in poses]
        run_pairs(missing, "alignments to the pivot")
        # the others a molecule was aligned with, the pivot among them: all of them for a
        # small series (every pair), its aligned neighbours for a large one; a molecule
        # is scored against these
        neighbour_of = [set() for _ in range(n)]
        for i, j in poses:
            neighbour_of[i].add(j)
            neighbour_of[j].add(i)
        neighbours = [sorted(others) for others in neighbour_of]

        def poses_into(k, m):
            """m's poses into k's frame, best first."""
            if (k, m) in poses:
                return [t for t, _ in poses[(k, m)]]
            return [_inverse(t) for t, _ in poses[(m, k)]]

        # 3. every molecule onto the pivot
        transforms = [np.eye(4) for _ in range(n)]
        for m in range(n):
            if m != p:
                into = poses_into(p, m)
                transforms[m] = into[0] if into else np.eye(4)

        def agreement(m, candidates) -> np.ndarray:
            """Per candidate pose of m, its mean final score against m's neighbours
            where they are (one engine call per neighbour)."""
            stack = np.ascontiguousarray(np.stack(candidates))

            def against(k):
                into_k = np.ascontiguousarray(_inverse(transforms[k]) @ stack)
                return aligners[k].overlap(descs[m], into_k)["similarity"]
            scores = list(pool.map(against, neighbours[m]))
            return np.mean(scores, axis=0) if scores else np.zeros(len(candidates))

        # 4. consensus rounds (Gauss-Seidel: a molecule sees the others' latest poses),
        # the most confident molecules first
        order = sorted((m for m in range(n) if m != p),
                       key=lambda m: -best.get((min(p, m), max(p, m)), 0.0))
        rounds, converged = 0, False
        # a molecule whose pose and whose neighbours' poses are as at its last turn
        # would decide as then: it sits the round out
        changed_at = [0] * n            # the last turn (a counter) at which a pose changed
        turn_of = [-1] * n              # the counter at each molecule's last turn
        counter = 0
        for rounds in range(1, settings["max_rounds"] + 1):
            largest_move = 0.0
            report(f"consensus round {rounds}", 0, len(order))
            for done, m in enumerate(order, 1):
                counter += 1
                if turn_of[m] >= 0 and all(changed_at[k] < turn_of[m]
                                           for k in (m, *neighbours[m])):
                    report(f"consensus round {rounds}", done, len(order))
                    continue
                turn_of[m] = counter
                current = transforms[m]
                candidates = [current] + [transforms[p] @ t for t in poses_into(p, m)]
                for k in neighbours[m]:
                    if k != p:
                        candidates += [transforms[k] @ t for t in poses_into(k, m)]
                distinct = []
                for c in candidates:
                    if all(_pose_rms(heavy[m], c, d) > settings["distinct_rmsd"] for d in distinct):
                        distinct.append(c)
                scores = agreement(m, distinct)
                pick = int(np.argmax(scores))       # the first of equals: the current pose
                chosen, score = distinct[pick], float(scores[pick])
                # refined against the others' points in the common frame
                ref = _engine.Aligner(consensus.descriptor(transforms, neighbours[m]),
                                      **{**engine_options, "top_k": 1})
                refined = np.asarray(ref.refine(descs[m], np.ascontiguousarray(chosen))
                                     ["transform"]).reshape(4, 4)
                refined_score = float(agreement(m, [refined])[0])
                if refined_score > score:
                    chosen, score = refined, refined_score
                largest_move = max(largest_move, _pose_rms(heavy[m], current, chosen))
                if not np.array_equal(chosen, current):
                    changed_at[m] = counter
                transforms[m] = chosen
                report(f"consensus round {rounds}", done, len(order))
            if largest_move < settings["converged_rmsd"]:
                converged = True
                break

        # 5. scores and regions in the final frame
        final = list(pool.map(
            lambda m: aligners[p].match(descs[m], np.ascontiguousarray(transforms[m]))
            if m != p else None, range(n)))
        to_consensus = [float(agreement(m, [transforms[m]])[0]) for m in range(n)]

    matched = [_on_surface(prepared[p], prepared[m], transforms[m], resolved)
               for m in range(n)]
    support = np.zeros(len(prepared[p].points))
    for pairs_m in matched:
        support[pairs_m[:, 0]] += 1.0
    support /= n
    regions = _regions(prepared[p], p, support, matched, prepared, settings["min_support"])

    out = []
    for m in range(n):
        if m == p:
            identity = {"transform": np.eye(4), "score": 1.0, "rmsd": 0.0,
                        "n_matched": len(matched[p]), "matched": matched[p],
                        "similarity": 1.0, "tversky": 1.0, "probe_coverage": 1.0,
                        "reference_coverage": 1.0, "surface_rmsd": 0.0, "start_kind": "pivot"}
            alignment = _alignments([identity], prepared[p], prepared[p])[0]
            score = 1.0
        else:
            alignment = _alignments([final[m]], prepared[p], prepared[m])[0]
            alignment.transform = transforms[m]
            score = alignment.similarity
        out.append(MultiMolecule(prepared=prepared[m], transform=transforms[m],
                                 score_to_pivot=float(score),
                                 score_to_consensus=float(to_consensus[m]),
                                 alignment=alignment, matched=matched[m],
                                 mean_pair_score=(float(mean_score[m]) if n_scores[m]
                                                  else None),
                                 n_pair_scores=int(n_scores[m])))
    t_end = time.perf_counter()
    parameters = {**settings, "pivot": pivot if isinstance(pivot, str) else int(pivot),
                  "scheme": "all_pairs" if n <= settings["all_pairs_max"] else "sparse",
                  "preparation": dict(prepared[p].parameters),
                  "options": resolved}
    return MultipleAlignment(
        molecules=out, pivot=p, regions=regions, point_support=support,
        parameters=parameters, rounds=rounds, converged=converged, n_pairs=len(poses),
        seconds={"prepare": t_prepared - t_start, "align": t_end - t_prepared,
                 "total": t_end - t_start})


def _check_settings(s: dict) -> None:
    """The scheme's settings checked, each error naming the argument given; the whole
    numbers become ints (a numpy integer is one)."""
    def need(ok, text):
        if not ok:
            raise ValueError(text)
    s.update(whole_numbers(pose_top=(s["pose_top"], 1), all_pairs_max=(s["all_pairs_max"], 2),
                           neighbours=(s["neighbours"], 1), max_rounds=(s["max_rounds"], 0),
                           seed=(s["seed"], 0)))
    need(s["converged_rmsd"] > 0, "converged_rmsd must be > 0 Å")
    need(s["distinct_rmsd"] >= 0, "distinct_rmsd must be >= 0 Å")
    need(0 < s["min_support"] <= 1, "min_support must be in (0, 1]")


def _mean_pair_scores(best: dict, n: int) -> tuple:
    """(mean, count): per molecule the mean of the best final scores of the pairs it is
    in, and how many (a molecule in none: mean 0)."""
    total = np.zeros(n)
    count = np.zeros(n, dtype=int)
    for (i, j), s in best.items():
        total[i] += s
        total[j] += s
        count[i] += 1
        count[j] += 1
    return total / np.maximum(count, 1), count


def _pivot_index(pivot, names: list, mean_score: np.ndarray, n: int) -> int:
    if isinstance(pivot, (int, np.integer)) and not isinstance(pivot, bool):
        if not 0 <= pivot < n:
            raise ValueError(f"pivot index {pivot} is out of range (0 to {n - 1})")
        return int(pivot)
    if pivot == "auto":
        return int(np.argmax(mean_score))   # the first of equals
    hits = [i for i, name in enumerate(names) if name == pivot]
    if not hits:
        raise ValueError(f"no molecule is named '{pivot}' (the pivot); the names are "
                         f"{', '.join(names[:10])}{' ...' if n > 10 else ''}")
    if len(hits) > 1:
        raise ValueError(f"{len(hits)} molecules are named '{pivot}': give the pivot as an "
                         "index")
    return hits[0]


__all__ = ["MultiMolecule", "MultipleAlignment", "Region", "RegionMember", "multi",
           "multi_defaults"]
