"""What the lab's overhead camera sees: the chain rendered from its ground-truth state (pure: numpy + cv2).

The lab films the chain from above (2 Mpx, 50 fps) with a bright marker on top of each vertex. A
frame here is a ``uint8`` grey image (mono8) of ``width`` x ``height`` pixels:

* table background with an illumination gradient (gain from 1 - g/2 to 1 + g/2 along x and y);
* arms (dark bars between vertices), vertex bodies (grey disks), one white marker disk per vertex;
  marker edges are anti-aliased by their exact-to-first-order area coverage, clip(r - d + 1/2, 0, 1)
  with d the distance of a pixel centre from the marker centre, so a marker's intensity centroid
  is its true centre (noise-free: median 0.009 px, max 0.024 px for r = 5 px; tested < 0.03 px);
* optional Gaussian blur (``blur_px``, sigma) and additive Gaussian sensor noise (``noise``, in grey
  levels; drawn from a bank of pre-drawn frames, shifted at random, so that 50 fps is affordable);
  only the region around the chain is re-rendered each frame (see :meth:`Renderer.render`).

Pixel convention (OpenCV's): pixel (u, v) is the unit square centred on column u, row v.
:class:`Calibration` maps metres (table frame, y up) to pixels (y down) and back: it is what the
camera publishes once and what the tracker uses; it is the only place where pixels meet metres.
"""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from typing import Optional

import cv2
import numpy as np


@dataclass(frozen=True)
class Calibration:
    metres_per_pixel: float = 1.0e-3    # default: a 1.92 m x 1.08 m field of view at 1920 x 1080
    origin_x_m: float = 0.0             # table point seen at the image centre [m]
    origin_y_m: float = 0.0
    width: int = 1920
    height: int = 1080

    def to_pixels(self, xy_m: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy_m, float)
        u = (xy[..., 0] - self.origin_x_m) / self.metres_per_pixel + (self.width - 1) / 2
        v = (self.height - 1) / 2 - (xy[..., 1] - self.origin_y_m) / self.metres_per_pixel
        return np.stack([u, v], axis=-1)

    def to_metres(self, uv_px: np.ndarray) -> np.ndarray:
        uv = np.asarray(uv_px, float)
        x = (uv[..., 0] - (self.width - 1) / 2) * self.metres_per_pixel + self.origin_x_m
        y = ((self.height - 1) / 2 - uv[..., 1]) * self.metres_per_pixel + self.origin_y_m
        return np.stack([x, y], axis=-1)

    def to_json(self) -> str:
        return json.dumps(asdict(self))

    @classmethod
    def from_json(cls, text: str) -> 'Calibration':
        return cls(**json.loads(text))


@dataclass
class CameraModel:
    calibration: Calibration = field(default_factory=Calibration)
    fps: float = 50.0
    marker_radius_m: float = 5.0e-3
    body_radius_m: float = 13.0e-3
    arm_width_m: float = 6.0e-3
    background: float = 80.0           # table grey level
    arm_level: float = 45.0
    body_level: float = 130.0
    marker_level: float = 245.0
    gradient: float = 0.2              # total illumination change across the frame
    blur_px: float = 0.8               # Gaussian blur sigma [px]; 0 = none
    noise: float = 2.0                 # sensor noise sigma [grey levels]; 0 = none
    seed: int = 0

    def __post_init__(self) -> None:
        checks = (('fps', self.fps, self.fps > 0, '> 0'),
                  ('metres_per_pixel', self.calibration.metres_per_pixel, self.calibration.metres_per_pixel > 0, '> 0'),
                  ('width', self.calibration.width, 16 <= self.calibration.width <= 16384, '16 to 16384'),
                  ('height', self.calibration.height, 16 <= self.calibration.height <= 16384, '16 to 16384'),
                  ('marker_radius_m', self.marker_radius_m, self.marker_radius_m > 0, '> 0'),
                  ('blur_px', self.blur_px, self.blur_px >= 0, '>= 0'),
                  ('noise', self.noise, self.noise >= 0, '>= 0'),
                  ('gradient', self.gradient, 0 <= self.gradient < 2, '0 to 2'))
        for name, value, ok, allowed in checks:
            if not ok:
                raise ValueError(f'{name} = {value!r} is not allowed: {allowed}')

    @property
    def marker_radius_px(self) -> float:
        return self.marker_radius_m / self.calibration.metres_per_pixel


class Renderer:
    """Renders frames of a :class:`CameraModel`; the static parts are computed once."""

    NOISE_BANK = 4

    def __init__(self, model: CameraModel):
        self.m = model
        c = model.calibration
        self.shape = (c.height, c.width)
        gx = np.linspace(-0.5, 0.5, c.width)[None, :]
        gy = np.linspace(-0.5, 0.5, c.height)[:, None]
        self.gain = (1.0 + model.gradient * 0.5 * (gx + gy)).astype(np.float32)
        self.rng = np.random.default_rng(model.seed)
        self._noise: list[np.ndarray] = []
        if model.noise > 0:
            for _ in range(self.NOISE_BANK):
                n = np.zeros((c.height + 32, c.width + 32), np.float32)
                cv2.randn(n, 0, model.noise)
                self._noise.append(n)
        table = model.background * self.gain
        if self._noise:
            table = table + self._noise[0][:c.height, :c.width]
        self.base = np.clip(table + 0.5, 0, 255).astype(np.uint8)

    def render(self, positions_m: np.ndarray, markers: Optional[np.ndarray] = None,
               occluders_m: tuple = ()) -> np.ndarray:
        """One frame of the chain. ``markers``: bool per vertex (False = marker not drawn).

        ``occluders_m``: (x, y, radius) disks drawn over everything in the table's grey (a hand,
        a cable), used by the tests to hide a marker.

        Only the region around the chain (its bounding box plus the body radius and the blur) is
        drawn, lit, blurred and noised each frame; outside it the frame is the pre-rendered noisy
        table (its noise is then the same from frame to frame: nothing moves there).
        """
        m, c = self.m, self.m.calibration
        px = c.to_pixels(positions_m)
        pad = m.body_radius_m / c.metres_per_pixel + 4 * m.blur_px + 4
        occ = [(c.to_pixels(np.array([x, y])), rad / c.metres_per_pixel) for (x, y, rad) in occluders_m]
        lo = np.min([px.min(axis=0)] + [o - r for o, r in occ], axis=0) - pad
        hi = np.max([px.max(axis=0)] + [o + r for o, r in occ], axis=0) + pad
        x0, y0 = max(0, int(np.floor(lo[0]))), max(0, int(np.floor(lo[1])))
        x1, y1 = min(c.width, int(np.ceil(hi[0])) + 1), min(c.height, int(np.ceil(hi[1])) + 1)
        frame = self.base.copy()
        if x0 >= x1 or y0 >= y1:
            return frame                                # the chain is out of the field of view
        roi = np.full((y1 - y0, x1 - x0), m.background, np.float32)
        local = px - (x0, y0)
        shift = 4                                        # cv2 fixed-point: 1/16 px
        pts = np.round(local * (1 << shift)).astype(np.int32)
        arm_w = max(1, int(round(m.arm_width_m / c.metres_per_pixel)))
        for a, b in zip(pts[:-1], pts[1:]):
            cv2.line(roi, (int(a[0]), int(a[1])), (int(b[0]), int(b[1])), m.arm_level, arm_w, cv2.LINE_AA, shift)
        body_r = int(round(m.body_radius_m / c.metres_per_pixel * (1 << shift)))
        for p in pts:
            cv2.circle(roi, (int(p[0]), int(p[1])), body_r, m.body_level, -1, cv2.LINE_AA, shift)
        r = m.marker_radius_px
        show = np.ones(len(px), bool) if markers is None else np.asarray(markers, bool)
        for (u, v), on in zip(local, show):
            if on:
                self._disk(roi, u, v, r, m.marker_level)
        for o, rr in occ:
            self._disk(roi, o[0] - x0, o[1] - y0, rr, m.background)
        roi *= self.gain[y0:y1, x0:x1]
        if m.blur_px > 0:
            roi = cv2.GaussianBlur(roi, (0, 0), m.blur_px)
        if self._noise:
            bank = self._noise[int(self.rng.integers(len(self._noise)))]
            oy, ox = self.rng.integers(0, 32, size=2)
            roi += bank[oy + y0:oy + y1, ox + x0:ox + x1]
        frame[y0:y1, x0:x1] = np.clip(roi + 0.5, 0, 255).astype(np.uint8)
        return frame

    @staticmethod
    def _disk(img: np.ndarray, u: float, v: float, r: float, level: float) -> None:
        h, w = img.shape
        x0, x1 = max(0, int(np.floor(u - r - 2))), min(w, int(np.ceil(u + r + 3)))
        y0, y1 = max(0, int(np.floor(v - r - 2))), min(h, int(np.ceil(v + r + 3)))
        if x0 >= x1 or y0 >= y1:
            return
        xs = np.arange(x0, x1, dtype=np.float32)[None, :] - u
        ys = np.arange(y0, y1, dtype=np.float32)[:, None] - v
        cover = np.clip(r - np.sqrt(xs * xs + ys * ys) + 0.5, 0.0, 1.0)
        patch = img[y0:y1, x0:x1]
        patch += cover * (level - patch)
