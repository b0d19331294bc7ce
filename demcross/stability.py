"""Stable time step of a specimen, from its linearised bonded system.

For central linear springs the undamped system M x'' = -K x is integrated stably by velocity Verlet
(and by symplectic Euler) while dt < 2 / omega_max, omega_max^2 the largest eigenvalue of M^-1 K.
K is assembled with the stiffer of the bond and repulsion law on every bonded pair (a bond that fails
in compression keeps pushing with k_r) and with every sphere against a platen (k_w*pi*r^2), so the
limit holds through the crush as long as new contacts are no stiffer than the bonds they replace.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import eigsh

from .law import pair_stiffness, sphere_mass, sphere_wall_stiffness


@dataclass(frozen=True)
class StabilityLimit:
    dt_limit: float  # 2 / omega_max, from the sparse eigensolver
    omega_max: float
    dt_gershgorin: float  # a cheap bound that never exceeds the true limit
    dt_single_spring: float  # min over particles of 2*sqrt(m / sum k): the textbook estimate

    def as_dict(self) -> dict:
        return {k: float(v) for k, v in self.__dict__.items()}


def specimen_stability_limit(specimen, law) -> StabilityLimit:
    """stability_limit() of a specimen, kept on disk by specimen hash and law: a dt sweep or an
    ensemble rerun pays for the eigensolver once (at 1e5 spheres it is most of the wrapper's set-up)."""
    from .specimen import cache_dir

    key = json.dumps([specimen.hash, law.bond_stiffness, law.repulsion_stiffness, law.wall_stiffness,
                      law.density])
    path = cache_dir() / "stability" / f"{hashlib.sha256(key.encode()).hexdigest()[:24]}.json"
    try:
        return StabilityLimit(**json.loads(path.read_text()))
    except (OSError, ValueError, TypeError):
        pass
    limit = stability_limit(specimen.positions, specimen.radii, specimen.bonds, law)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(limit.as_dict()))
        os.replace(tmp, path)
    except OSError:
        pass  # a read-only cache only costs the recomputation
    return limit


def stiffness_matrix(positions, radii, bonds, k_pair: float, k_wall: float) -> sp.csr_matrix:
    n = len(radii)
    i, j = bonds[:, 0], bonds[:, 1]
    d = positions[j] - positions[i]
    nrm = d / np.linalg.norm(d, axis=1)[:, None]
    kb = pair_stiffness(k_pair, radii[i], radii[j])
    block = kb[:, None, None] * nrm[:, :, None] * nrm[:, None, :]  # (M,3,3)
    rows, cols, vals = [], [], []
    a, b = np.meshgrid(np.arange(3), np.arange(3), indexing="ij")
    for p, q, sign in ((i, i, 1.0), (j, j, 1.0), (i, j, -1.0), (j, i, -1.0)):
        rows.append((3 * p[:, None, None] + a).ravel())
        cols.append((3 * q[:, None, None] + b).ravel())
        vals.append((sign * block).ravel())
    diag = np.repeat(sphere_wall_stiffness(k_wall, radii), 3)
    rows.append(np.arange(3 * n))
    cols.append(np.arange(3 * n))
    vals.append(diag)
    return sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(3 * n, 3 * n)
    )


def stability_limit(positions, radii, bonds, law) -> StabilityLimit:
    k_pair = max(law.bond_stiffness, law.repulsion_stiffness)
    m = np.repeat(sphere_mass(radii, law.density), 3)
    K = stiffness_matrix(positions, radii, bonds, k_pair, law.wall_stiffness)
    inv_sqrt_m = sp.diags(1.0 / np.sqrt(m))
    A = (inv_sqrt_m @ K @ inv_sqrt_m).tocsr()
    # Gershgorin: every eigenvalue lies below the largest absolute row sum.
    gersh = float(np.max(np.abs(A).sum(axis=1)))
    if A.shape[0] <= 6:
        lam = float(np.linalg.eigvalsh(A.toarray()).max())
    else:
        lam = float(eigsh(A, k=1, which="LA", return_eigenvectors=False, tol=1e-6, v0=np.ones(A.shape[0]))[0])
    ksum = np.zeros(len(radii))
    kb = pair_stiffness(k_pair, radii[bonds[:, 0]], radii[bonds[:, 1]])
    np.add.at(ksum, bonds[:, 0], kb)
    np.add.at(ksum, bonds[:, 1], kb)
    ksum += sphere_wall_stiffness(law.wall_stiffness, radii)
    single = float(np.min(2.0 * np.sqrt(sphere_mass(radii, law.density) / ksum)))
    omega = math.sqrt(lam)
    return StabilityLimit(
        dt_limit=2.0 / omega, omega_max=omega, dt_gershgorin=2.0 / math.sqrt(gersh), dt_single_spring=single
    )
