"""The Kinect v1 error model applied to an ideal (ray-cast) depth image; every effect a switch.

Sources: ROS kinect_calibration technical notes (disparity d = f·b / z, quantized to 1/8
px); Nguyen, Izadi & Lovell, "Modeling Kinect Sensor Noise for Improved 3D Reconstruction
and Tracking", 3DIMPVT 2012 (axial and lateral noise against range z and incidence angle
θ); Khoshelham & Oude Elberink, "Accuracy and Resolution of Kinect Depth Data", Sensors
2012 (range limits, depth resolution ∝ z²). Projector shadows are computed by the renderer
with a second ray from the projector (offset by the baseline); this module does the rest.
"""

from __future__ import annotations

import functools
from typing import Literal

import numpy as np
import pydantic
from pydantic import Field

from graphkit import Params


class KinectNoise(Params):
    """Switches and constants of the Kinect v1 error model (units: metres, pixels)."""

    quantization: bool = Field(True, description="Quantize disparity to 1/subpixel px.")
    axial: bool = Field(True, description="Axial (depth) Gaussian noise, Nguyen 2012.")
    lateral: bool = Field(True, description="Lateral noise at depth edges: a pixel "
                          "reports a neighbour's depth, sigma_L = 0.8 + 0.035·θ/(π/2−θ) px.")
    shadows: bool = Field(True, description="No return where the projector cannot see.")
    shadow_method: Literal["epipolar", "raycast"] = Field(
        "epipolar", description="'epipolar': from the depth image, per row (fast); "
        "'raycast': a second ray from the projector to every point (exact).")
    grazing: bool = Field(True, description="No return at grazing incidence.")
    range_limits: bool = Field(True, description="NaN outside [min_range, max_range].")
    edges: bool = Field(True, description="Dropout and mixed pixels at depth jumps.")
    baseline: float = Field(0.075, gt=0, description="Projector-camera baseline, m.")
    scale: float = Field(1.0, gt=0, le=10, description="Multiplies the axial and lateral "
                         "noise's sigmas (1: the error model as measured; a scene's "
                         "noise_scale multiplies it again).")
    registered: bool = Field(False, description="Depth registered to the colour camera "
                             "(a Kinect's registered mode): the frame is that camera's, "
                             "with the strips it sees and the depth camera did not empty.")
    colour_offset: float = Field(0.025, gt=0, description="Colour camera's offset from "
                                 "the depth camera along +x (the projector's side), m.")
    subpixel: int = Field(8, ge=1, description="Disparity steps per pixel.")
    min_range: float = Field(0.5, gt=0, description="Nearest valid depth, m.")
    max_range: float = Field(4.0, gt=0, description="Farthest valid depth, m.")
    grazing_angle: float = Field(80.0, gt=0, lt=90, description="Incidence angle (deg) "
                                 "beyond which nothing returns.")
    edge_jump: float = Field(0.03, gt=0, description="A depth step larger than this "
                             "share of the depth is a discontinuity.")
    edge_dropout: float = Field(0.35, ge=0, le=1, description="Probability that a pixel "
                                "beside a discontinuity returns nothing.")
    mixed_pixels: float = Field(0.25, ge=0, le=1, description="Probability that a "
                                "pixel beside a discontinuity reports a depth between the "
                                "two surfaces.")

    @pydantic.model_validator(mode="after")
    def _range(self) -> KinectNoise:
        if self.min_range >= self.max_range:
            raise ValueError("min_range must be below max_range")
        return self


_THETA_CAP = np.float32(np.deg2rad(85.0))
_HALF_PI = np.float32(np.pi / 2)
_POOL_SIZE = 1 << 16


@functools.cache
def _normal_pool() -> np.ndarray:
    """2^16 fixed standard normal samples (float32, 256 KiB: stays in cache)."""
    return np.random.default_rng(0x4B494E).standard_normal(_POOL_SIZE, dtype=np.float32)


def fast_normal(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """Standard normal variates of ``shape``, float32, several times faster than
    ``rng.standard_normal``: independent uniform 16-bit indices (``rng``'s raw bits) into
    a fixed pool of 2^16 normal samples, i.e. i.i.d. draws from that empirical normal.
    Deterministic for a seeded ``rng``."""
    n = int(np.prod(shape))
    raw = rng.bit_generator.random_raw((n + 3) // 4).view(np.uint16)[:n]
    return _normal_pool()[raw].reshape(shape)


def axial_sigma(z: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Nguyen 2012 axial noise (m) at depth ``z`` (m) and incidence ``theta`` (rad)."""
    theta = np.minimum(theta, _THETA_CAP)
    return (np.float32(0.0012) + np.float32(0.0019) * (z - np.float32(0.4)) ** 2
            + (np.float32(0.0001) / np.sqrt(z)) * theta ** 2 / (_HALF_PI - theta) ** 2)


def lateral_sigma(theta: np.ndarray) -> np.ndarray:
    """Nguyen 2012 lateral noise in pixels at incidence ``theta`` (rad; NaN counts as 0)."""
    theta = np.minimum(np.where(np.isnan(theta), np.float32(0), theta), _THETA_CAP)
    return np.float32(0.8) + np.float32(0.035) * theta / (_HALF_PI - theta)


def quantize(z: np.ndarray, focal: float, baseline: float, subpixel: int) -> np.ndarray:
    """Depth after rounding disparity f·b/z to 1/subpixel px (the Kinect's depth lattice)."""
    fb = np.float32(focal * baseline)
    d = np.rint(fb * np.float32(subpixel) / z)
    with np.errstate(divide="ignore"):
        return (fb * np.float32(subpixel) / d).astype(np.float32, copy=False)


def depth_step(z: float, focal: float = 580.0, baseline: float = 0.075,
               subpixel: int = 8) -> float:
    """Spacing of the depth lattice at ``z``: ≈ z² / (subpixel·f·b) (2.87e-3·z² by default)."""
    return z * z / (subpixel * focal * baseline)


def expected_std(z: float, theta: float = 0.0, focal: float = 580.0,
                 baseline: float = 0.075, subpixel: int = 8) -> float:
    """Model std of depth on a plane: axial noise and quantization (uniform, step²/12)."""
    step = depth_step(z, focal, baseline, subpixel)
    return float(np.sqrt(axial_sigma(np.float64(z), np.float64(theta)) ** 2 + step ** 2 / 12))


def resample_lateral(sigma: np.ndarray, rng: np.random.Generator,
                     where: np.ndarray | None = None) -> np.ndarray:
    """Source pixels for lateral noise: each pixel takes the reading of the pixel nearest
    to a Gaussian offset of std ``sigma`` (pixels, see :func:`lateral_sigma`).

    sigma : (H, W) float32. where : flat indices of the pixels to move (default: all).
    Returns int64 flat source indices, one per pixel of ``where`` (or (H, W) for all).
    """
    h, w = sigma.shape
    flat = np.arange(h * w) if where is None else np.asarray(where)
    s = sigma.reshape(-1)[flat]
    off = fast_normal(rng, (2, len(flat)))
    off *= s
    np.rint(off, out=off)
    rows = np.clip(flat // w + off[0].astype(np.int64), 0, h - 1)
    cols = np.clip(flat % w + off[1].astype(np.int64), 0, w - 1)
    src = rows * w + cols
    return src.reshape(h, w) if where is None else src


def epipolar_shadows(depth: np.ndarray, focal: float, baseline: float) -> np.ndarray:
    """bool (H, W): pixels the projector cannot see, from the depth image alone.

    The projector sits ``baseline`` metres along the camera's +x axis, so its epipolar
    lines are the image rows: a point at column u with disparity d = f·b/z lies on
    projector column u − d, and is shadowed when some pixel to its right (nearer, larger
    disparity) falls on a projector column at or left of it — a reverse running minimum
    per row. Occluders the camera does not see cast no shadow here; ``SceneRenderer`` can
    instead cast a second ray from the projector (``shadow_method='raycast'``).
    """
    w = depth.shape[1]
    valid = np.isfinite(depth)
    with np.errstate(divide="ignore", invalid="ignore"):
        proj_col = np.arange(w, dtype=np.float32)[None, :] - np.float32(focal * baseline) / depth
    proj_col = np.where(valid, proj_col, np.inf).astype(np.float32)
    right_min = np.minimum.accumulate(proj_col[:, ::-1], axis=1)[:, ::-1]
    nearest_right = np.full_like(proj_col, np.inf)
    nearest_right[:, :-1] = right_min[:, 1:]
    return valid & (nearest_right < proj_col - np.float32(0.5))


def register_to_colour(depth: np.ndarray, labels: np.ndarray, focal: float,
                       offset: float, crack: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """Depth (H, W, metres) and labels of the depth camera warped into a colour camera
    ``offset`` metres along +x with the same intrinsics, as a Kinect's registered mode.

    A point at column u and depth z lands on column u − f·offset/z of the same row (z is
    unchanged); where several land on one pixel the nearest wins, and pixels nothing lands
    on are NaN — the strips beside near edges (on their right) that only the colour camera
    sees. One-pixel cracks inside a surface (neighbours within ``crack``·z) are filled.
    """
    h, w = depth.shape
    valid = np.isfinite(depth)
    rows, cols = np.nonzero(valid)
    z = depth[rows, cols]
    target = np.rint(cols - np.float32(focal * offset) / z).astype(np.int64)
    keep = (target >= 0) & (target < w)
    rows, cols, z, target = rows[keep], cols[keep], z[keep], target[keep]
    flat = rows * w + target
    order = np.lexsort((z, flat))  # by pixel, nearest first
    first = order[np.r_[True, flat[order][1:] != flat[order][:-1]]]
    out = np.full(h * w, np.nan, np.float32)
    out_labels = np.zeros(h * w, labels.dtype)
    out[flat[first]] = z[first]
    out_labels[flat[first]] = labels[rows[first], cols[first]]
    out, out_labels = out.reshape(h, w), out_labels.reshape(h, w)
    left, right = out[:, :-2], out[:, 2:]
    with np.errstate(invalid="ignore"):
        fill = (~np.isfinite(out[:, 1:-1]) & (np.abs(left - right) < crack * left))
    out[:, 1:-1][fill] = ((left + right) / 2)[fill]
    out_labels[:, 1:-1][fill] = out_labels[:, :-2][fill]
    return out, out_labels


def discontinuities(depth: np.ndarray, jump: float) -> tuple[np.ndarray, np.ndarray]:
    """Pixels beside a depth jump larger than ``jump``·z, and the depth across the jump.

    Returns (mask, other): ``other`` is the 4-neighbour depth on the far side of the jump
    (or the near side, for a pixel on the far surface). NaN neighbours count as infinitely
    far, so the border of a surface against nothing is a discontinuity (that can only
    drop out, not mix).
    """
    finite = np.isfinite(depth)
    pad = np.pad(np.where(finite, depth, np.float32(np.inf)), 1, mode="edge")
    z = pad[1:-1, 1:-1]
    up, down, left, right = pad[:-2, 1:-1], pad[2:, 1:-1], pad[1:-1, :-2], pad[1:-1, 2:]
    far = np.maximum(np.maximum(up, down), np.maximum(left, right))
    near = np.minimum(np.minimum(up, down), np.minimum(left, right))
    with np.errstate(invalid="ignore"):
        behind = far - z > jump * z
        mask = finite & (behind | (z - near > jump * near))
    other = np.where(behind, far, near)
    return mask, np.where(np.isfinite(other), other, z)


IR_RETURN = (0.01, 0.05)  # return strength r·cos θ / z² (z in m) from none to always
HIGHLIGHT_CONE = np.float32(np.deg2rad(10.0))  # a glossy surface saturates within this
IR_PATCH = 4  # pixels: dropouts come in patches of this size, as speckle does


def infrared_dropout(depth: np.ndarray, theta: np.ndarray, reflectance: np.ndarray,
                     shiny: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Pixels (H, W) bool that return no depth because the projector's infrared pattern
    comes back too weak or too strong: the return strength s = r·cos θ / z² (Lambert's
    law and the inverse square; r the surface's diffuse reflectance, θ the incidence
    angle, z metres) below ``IR_RETURN[0]`` never returns, above ``IR_RETURN[1]`` always,
    in between with a probability linear in s, drawn per ``IR_PATCH`` × ``IR_PATCH``
    patch; a ``shiny`` (glossy) surface mirrors the projector straight back, saturating
    the sensor, within ``HIGHLIGHT_CONE`` of normal incidence. Dark and specular
    materials are the structured-light sensor's main dropouts (Sarbolandi, Lefloch &
    Kolb, "Kinect range sensing: structured-light versus time-of-flight Kinect", CVIU
    2015); reflectance 1 and not shiny never drops. A mirror-like metal is dark: its
    diffuse reflectance is low.
    """
    h, w = depth.shape
    with np.errstate(invalid="ignore", divide="ignore"):
        strength = reflectance * np.cos(theta) / (depth * depth)
        p_return = np.clip((strength - IR_RETURN[0]) / (IR_RETURN[1] - IR_RETURN[0]), 0, 1)
    p_return = np.where(reflectance < 1, p_return, np.float32(1))
    p_return = np.where(shiny & (theta < HIGHLIGHT_CONE), np.float32(0), p_return)
    patches = rng.random((h // IR_PATCH + 1, w // IR_PATCH + 1), dtype=np.float32)
    draw = np.repeat(np.repeat(patches, IR_PATCH, 0), IR_PATCH, 1)[:h, :w]
    return np.isfinite(depth) & (draw >= p_return)


def apply_depth_noise(ideal: np.ndarray, theta: np.ndarray, focal: float,
                      noise: KinectNoise, rng: np.random.Generator) -> np.ndarray:
    """Edge effects, axial noise, quantization, grazing dropout and range limits.

    ideal : (H, W) float32 depth in metres (NaN: no surface); theta : (H, W) float32
    incidence angle in radians. Lateral noise and shadows are applied by the caller (they
    need the pixel grid and the projector). Returns a new (H, W) float32 depth.
    """
    z = np.array(ideal, dtype=np.float32, copy=True)
    theta = np.where(np.isnan(theta), np.float32(0), theta).astype(np.float32, copy=False)
    if noise.edges:
        mask, other = discontinuities(ideal, noise.edge_jump)
        at = np.flatnonzero(mask)
        draw = rng.random(len(at), dtype=np.float32)
        drop = at[draw < noise.edge_dropout]
        mixed_sel = (draw >= noise.edge_dropout) & (draw < noise.edge_dropout +
                                                    noise.mixed_pixels)
        mixed = at[mixed_sel]
        flat, other_flat = z.reshape(-1), other.reshape(-1)
        t = rng.random(len(mixed), dtype=np.float32)
        flat[mixed] += t * (other_flat[mixed] - flat[mixed])
        flat[drop] = np.nan
    if noise.axial:
        with np.errstate(invalid="ignore"):
            sigma = axial_sigma(z, theta)
        if noise.scale != 1.0:
            sigma = sigma * np.float32(noise.scale)
        z += fast_normal(rng, z.shape) * sigma
    if noise.quantization:
        with np.errstate(invalid="ignore", divide="ignore"):
            z = np.where(z > 0, quantize(z, focal, noise.baseline, noise.subpixel),
                         np.float32(np.nan))
    if noise.grazing:
        z[theta > np.float32(np.deg2rad(noise.grazing_angle))] = np.nan
    if noise.range_limits:
        with np.errstate(invalid="ignore"):
            z[(z < noise.min_range) | (z > noise.max_range)] = np.nan
    return z.astype(np.float32, copy=False)


class OdometryNoise(Params):
    """Wheel-odometry drift of a ground robot for scenes with a trajectory: each step's
    motion is perturbed in x, y and yaw only (gravity stays known), so the frames' poses
    drift from the truth as real odometry does."""

    translation: float = Field(0.05, ge=0, description="1-sigma error per metre "
                               "travelled (fraction).")
    rotation: float = Field(0.05, ge=0, description="1-sigma yaw error per radian "
                            "turned (fraction).")
    yaw_per_metre: float = Field(0.05, ge=0, description="1-sigma yaw error per metre "
                                 "travelled, radians.")


def odometry_poses(true_poses: np.ndarray, noise: OdometryNoise,
                   rng: np.random.Generator) -> np.ndarray:
    """(N, 4, 4) drifting odometry of (N, 4, 4) true camera-to-world poses (z up);
    the first pose is exact."""
    out = np.empty_like(true_poses)
    out[0] = true_poses[0]
    for j in range(1, len(true_poses)):
        step = np.linalg.inv(true_poses[j - 1]) @ true_poses[j]  # in the camera frame
        world_step = true_poses[j][:3, 3] - true_poses[j - 1][:3, 3]
        dist = float(np.linalg.norm(world_step[:2]))
        a, b = true_poses[j - 1][:2, 2], true_poses[j][:2, 2]  # headings (optical axes)
        turned = abs(float(np.arctan2(a[0] * b[1] - a[1] * b[0], a @ b)))
        dyaw = rng.normal(0, noise.rotation * turned + noise.yaw_per_metre * dist + 1e-9)
        dxy = rng.normal(0, noise.translation * dist + 1e-9, 2)
        err = np.eye(4)  # world-frame perturbation about the new position
        c, s = np.cos(dyaw), np.sin(dyaw)
        err[:2, :2] = [[c, -s], [s, c]]
        pred = out[j - 1] @ step
        centre = pred[:3, 3].copy()
        pred[:3, :3] = err[:3, :3] @ pred[:3, :3]
        pred[:3, 3] = centre + np.array([dxy[0], dxy[1], 0.0])
        out[j] = pred
    return out
