"""Van der Waals radii (Å) for the solvent-excluded surface.

Bondi's table is the standard for molecular surfaces (MSMS, NanoShaper and the paper all
use it): A. Bondi, "van der Waals Volumes and Radii", J. Phys. Chem. 68, 441 (1964).
Main-group elements Bondi left out come from the same kind of analysis extended by
M. Mantina et al., "Consistent van der Waals Radii for the Whole Main Group",
J. Phys. Chem. A 113, 5806 (2009), table 12. Transition metals other than those Bondi
gave (Ni, Cu, Zn, Pd, Ag, Cd, Pt, Au, Hg) have no agreed van der Waals radius; for them
(Fe, Co, Mn, Ru, ...) the caller must supply radii, for example in a PQR or XYZR file.
"""

from __future__ import annotations

# Bondi 1964.
BONDI = {
    "H": 1.20, "He": 1.40,
    "C": 1.70, "N": 1.55, "O": 1.52, "F": 1.47, "Ne": 1.54,
    "Si": 2.10, "P": 1.80, "S": 1.80, "Cl": 1.75, "Ar": 1.88,
    "As": 1.85, "Se": 1.90, "Br": 1.85, "Kr": 2.02,
    "Te": 2.06, "I": 1.98, "Xe": 2.16,
    "Li": 1.82, "Na": 2.27, "K": 2.75, "Mg": 1.73,
    "Ni": 1.63, "Cu": 1.40, "Zn": 1.39, "Ga": 1.87,
    "Pd": 1.63, "Ag": 1.72, "Cd": 1.58, "In": 1.93, "Sn": 2.17,
    "Pt": 1.72, "Au": 1.66, "Hg": 1.55, "Tl": 1.96, "Pb": 2.02,
    "U": 1.86,
}

# Mantina et al. 2009, only for elements Bondi has no value for.
MANTINA = {
    "Be": 1.53, "B": 1.92, "Al": 1.84, "Ca": 2.31, "Ge": 2.11, "Rb": 3.03,
    "Sr": 2.49, "Sb": 2.06, "Cs": 3.43, "Ba": 2.68, "Bi": 2.07, "Po": 1.97,
    "At": 2.02, "Rn": 2.20, "Fr": 3.48, "Ra": 2.83,
}

VDW_RADII: dict[str, float] = {**MANTINA, **BONDI}


def vdw_radius(element: str) -> float | None:
    """The van der Waals radius of an element symbol ('C', 'Cl'), or None if unknown."""
    return VDW_RADII.get(element)
