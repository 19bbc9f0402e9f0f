"""Moving least squares: points projected onto a local polynomial surface, optionally
upsampled on it (PCL's MovingLeastSquares).

For each point, the neighbours within ``radius`` (Gaussian weights, h = radius / 2) give a
weighted centroid and plane (PCA); the heights above that plane are fitted by weighted
least squares with a polynomial of ``order`` 1 or 2 in the plane's coordinates, and the
point is moved onto it; its normal is the polynomial's. Upsampling adds points on the
same surfaces: ``sample_local_plane`` puts a grid of ``upsampling_step`` within
``upsampling_radius`` of each point on its polynomial; ``voxel_grid_dilation`` fills the
voxels around the cloud (dilated ``dilation_iterations`` times) and projects each voxel
centre onto the polynomial of its nearest point, keeping those that land within a voxel
of it. References: Levin, "The approximation power of moving least-squares", Math. Comp.
1998; Alexa et al., "Computing and rendering point set surfaces", IEEE TVCG 2003.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from pydantic import Field
from scipy.spatial import cKDTree

from cells.types import PointCloud
from graphkit import Cell, Input, Output, Params

MIN_QUADRIC = 12
"""Fewer neighbours than this: a plane (a quadric through a few noisy points overfits)."""


@dataclass(eq=False)
class LocalSurfaces:
    """Per input point (N): the local frame's origin (N, 3), axes u, v, n (N, 3 each) and
    the polynomial's coefficients (N, 6): h = c0 + c1·x + c2·y + c3·x² + c4·x·y + c5·y²."""

    origin: np.ndarray
    u: np.ndarray
    v: np.ndarray
    n: np.ndarray
    coef: np.ndarray

    def lift(self, idx: np.ndarray, x: np.ndarray, y: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
        """Points (M, 3) and unit normals (M, 3) of surfaces ``idx`` (M,) at local
        coordinates x, y (M,), metres."""
        c = self.coef[idx]
        h = c[:, 0] + c[:, 1] * x + c[:, 2] * y + c[:, 3] * x * x + c[:, 4] * x * y + \
            c[:, 5] * y * y
        hx = c[:, 1] + 2 * c[:, 3] * x + c[:, 4] * y
        hy = c[:, 2] + c[:, 4] * x + 2 * c[:, 5] * y
        u, v, n = self.u[idx], self.v[idx], self.n[idx]
        pts = self.origin[idx] + x[:, None] * u + y[:, None] * v + h[:, None] * n
        normal = n - hx[:, None] * u - hy[:, None] * v
        return pts, normal / np.linalg.norm(normal, axis=1, keepdims=True)


def local_surfaces(points: np.ndarray, radius: float, order: int = 2, k: int = 40,
                   tree: cKDTree | None = None) -> LocalSurfaces:
    """The MLS polynomial of every point of ``points`` (N, 3), metres. Points with too few
    neighbours for a quadratic get a plane (its quadratic terms damped to zero)."""
    pts = np.asarray(points, np.float64)
    tree = tree or cKDTree(pts)
    k = min(k, len(pts))
    dist, nb = tree.query(pts, k=k, distance_upper_bound=radius)
    dist, nb = np.atleast_2d(dist), np.atleast_2d(nb)
    ok = np.isfinite(dist)
    nb = np.where(ok, nb, 0)
    w = np.where(ok, np.exp(-(dist / (radius / 2)) ** 2), 0.0)  # (N, k)
    q = pts[nb]  # (N, k, 3)
    wsum = w.sum(axis=1, keepdims=True)
    centre = (w[..., None] * q).sum(axis=1) / wsum
    d = q - centre[:, None, :]
    cov = np.einsum("nk,nki,nkj->nij", w, d, d)
    _, vecs = np.linalg.eigh(cov)  # ascending: the normal is the first
    n, u = vecs[:, :, 0], vecs[:, :, 2]
    v = np.cross(n, u)
    x, y, h = (np.einsum("nki,ni->nk", d, a) for a in (u, v, n))
    basis = np.stack([np.ones_like(x), x, y, x * x, x * y, y * y], axis=-1)  # (N, k, 6)
    ata = np.einsum("nk,nki,nkj->nij", w, basis, basis)
    atb = np.einsum("nk,nki,nk->ni", w, basis, h)
    # Tikhonov damping relative to each term's own scale: a hair for conditioning, a
    # wall on the quadratic terms where they are not wanted or not determined
    counts = ok.sum(axis=1)
    damp = np.full((len(pts), 6), 1e-9)
    damp[:, 3:] = np.where((counts >= MIN_QUADRIC) & (order >= 2), 1e-9, 1e6)[:, None]
    diag = ata[:, np.arange(6), np.arange(6)]
    ata[:, np.arange(6), np.arange(6)] = diag + damp * diag + 1e-30
    coef = np.linalg.solve(ata, atb[..., None])[..., 0]
    return LocalSurfaces(centre, u, v, n, coef)


def mls(points: np.ndarray, radius: float, order: int = 2,
        upsampling: str = "none", upsampling_radius: float = 0.005,
        upsampling_step: float = 0.003, dilation_voxel: float = 0.003,
        dilation_iterations: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """(points (M, 3), normals (M, 3)): ``points`` (N, 3) moved onto their MLS surfaces,
    plus the upsampled ones (see the module doc). Metres."""
    pts = np.asarray(points, np.float64)
    if len(pts) < 3:
        return pts.copy(), np.full_like(pts, np.nan)
    tree = cKDTree(pts)
    surf = local_surfaces(pts, radius, order, tree=tree)
    idx = np.arange(len(pts))
    d = pts - surf.origin
    out, normals = surf.lift(idx, np.einsum("ni,ni->n", d, surf.u),
                             np.einsum("ni,ni->n", d, surf.v))
    if upsampling == "sample_local_plane":
        r = np.arange(-upsampling_radius, upsampling_radius + 1e-12, upsampling_step)
        gx, gy = np.meshgrid(r, r)
        disc = gx ** 2 + gy ** 2 <= upsampling_radius ** 2
        gx, gy = gx[disc], gy[disc]
        base_x = np.einsum("ni,ni->n", d, surf.u)
        base_y = np.einsum("ni,ni->n", d, surf.v)
        rep = np.repeat(idx, len(gx))
        extra, extra_n = surf.lift(rep, np.repeat(base_x, len(gx)) + np.tile(gx, len(pts)),
                                   np.repeat(base_y, len(gx)) + np.tile(gy, len(pts)))
        out, normals = np.concatenate([out, extra]), np.concatenate([normals, extra_n])
    elif upsampling == "voxel_grid_dilation":
        from scipy import ndimage
        lo = pts.min(axis=0) - (dilation_iterations + 1) * dilation_voxel
        cells = np.floor((pts - lo) / dilation_voxel).astype(np.int64)
        shape = cells.max(axis=0) + dilation_iterations + 2
        grid = np.zeros(shape, bool)
        grid[tuple(cells.T)] = True
        grid = ndimage.binary_dilation(grid, iterations=dilation_iterations)
        centres = (np.argwhere(grid) + 0.5) * dilation_voxel + lo
        _, near = tree.query(centres)
        dc = centres - surf.origin[near]
        moved, moved_n = surf.lift(near, np.einsum("ni,ni->n", dc, surf.u[near]),
                                   np.einsum("ni,ni->n", dc, surf.v[near]))
        keep = np.linalg.norm(moved - centres, axis=1) <= dilation_voxel
        out = np.concatenate([out, moved[keep]])
        normals = np.concatenate([normals, moved_n[keep]])
    return out, normals


class MovingLeastSquares(Cell):
    """Smooth a cloud onto local order-1 or order-2 polynomial surfaces and optionally
    upsample it on them (PCL's MovingLeastSquares; see the module doc). The output is
    unorganized, with the surfaces' normals."""

    inputs = (Input("cloud", PointCloud, "organized or unorganized, metres (NaN skipped)"),)
    outputs = (Output("cloud", PointCloud, "(M, 3) smoothed (and added) points with "
                      "normals, metres"),)

    class Params(Params):
        radius: float = Field(0.01, gt=0, description="Neighbourhood radius, metres.")
        order: Literal[1, 2] = Field(2, description="Polynomial order: 1 plane, 2 "
                                     "quadric.")
        upsampling: Literal["none", "sample_local_plane", "voxel_grid_dilation"] = Field(
            "none", description="How to add points on the surfaces.")
        upsampling_radius: float = Field(0.005, gt=0, description="sample_local_plane: "
                                         "disc radius around each point, metres.")
        upsampling_step: float = Field(0.003, gt=0, description="sample_local_plane: grid "
                                       "step, metres.")
        dilation_voxel: float = Field(0.003, gt=0, description="voxel_grid_dilation: "
                                      "voxel size, metres.")
        dilation_iterations: int = Field(1, ge=0, le=10, description="voxel_grid_dilation:"
                                         " dilations of the occupied voxels.")

    def process(self, cloud: PointCloud) -> dict[str, Any]:
        p = self.params
        pts = cloud.points.reshape(-1, 3)
        pts = pts[np.isfinite(pts).all(axis=1)]
        if len(pts) < 3:
            self.warn(f"{len(pts)} finite points: nothing to smooth")
            return {"cloud": PointCloud(pts.astype(np.float32),
                                        normals=np.full(pts.shape, np.nan, np.float32))}
        out, normals = mls(pts, p.radius, p.order, p.upsampling, p.upsampling_radius,
                           p.upsampling_step, p.dilation_voxel, p.dilation_iterations)
        return {"cloud": PointCloud(out.astype(np.float32),
                                    normals=normals.astype(np.float32))}
