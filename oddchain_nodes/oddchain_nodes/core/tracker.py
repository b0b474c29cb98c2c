"""Marker tracker: subpixel marker centres and stable identities from grey images alone (pure: numpy + cv2).

It knows nothing of the ground truth: only frames, the number of markers and their approximate
radius in pixels.

Method (chosen for accuracy and speed; the numbers are in ``oddchain bench tracker``):

1. **Detection** (first frame, and whenever a marker is lost): threshold halfway between the frame's
   median grey level (table) and its brightest level, connected components, blobs whose area is
   within [0.3, 3] of a marker's pi r^2, then the centroid refinement below. The N brightest blobs
   are the markers; in the first frame they are numbered along the chain (by their order along the
   principal axis of the marker cloud, from the end nearest the image's left/top).
2. **Tracking** (every frame): each marker's position is predicted from its last two positions
   (constant velocity) and measured in a window of +-(r + gate) pixels around the prediction, so a
   marker can only be matched to light inside its own gate (gating); there is no global search. A
   marker found further than half the gate from its prediction (a snap turning between two frames)
   was cut by the window's edge, which pulls the centroid toward the prediction (11 px at 25 fps
   in a snapping truss): it is measured again in a window centred on that first estimate.
3. **Centroid**: background-subtracted intensity weights w = max(I - T, 0), T at 0.3 of the way from
   the window's mean (mostly the vertex body under the marker; a median costs 2x the whole frame)
   to its maximum (see ``THRESHOLD_FRACTION``); pixels closer to another
   marker's prediction than to this one's are masked (a Voronoi split), so two touching markers do
   not pull each other. The centre is the w-weighted mean of pixel coordinates: an unbiased subpixel
   estimate for a symmetric blob under symmetric blur.
4. **Validity**: a window whose contrast (max - median) is below ``min_contrast``, whose weight sum
   is below a quarter of the marker's expected weight, or that lies outside the frame gives an
   invalid marker for that frame: its position is then the prediction, reported with valid = False
   (never an invented measurement). A marker invalid for ``reacquire_after`` frames is searched for
   by detection again, and matched to detections by minimum-cost assignment (Hungarian) from where
   it was last seen, with a gate that grows with the camera frames since then (skipped frames
   count: after a 17-frame stall during a snap, a constant-velocity guess was 200 px off).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import cv2
import numpy as np
# Imported up front, not at the first lost marker: the import takes ~0.4 s, a stall that would
# drop ~20 camera frames in a live run.
from scipy.optimize import linear_sum_assignment

from .analysis import turning_angles


#: Centroid weights start at this fraction of the way from the window's mean to its peak. Measured
#: (12 markers, r = 5 px; median / max error): 0.5 -> 0.049 / 0.083 px noise-free, 0.033 / 0.093 px
#: with noise 2 and blur 0.8; 0.3 -> 0.009 / 0.024 px and 0.015 / 0.052 px; 0.2 and 0.1 no better
#: with noise. A lower threshold keeps more of the anti-aliased edge (less sampling bias) but lets
#: in more of the body's noise.
THRESHOLD_FRACTION = 0.3

#: A marker measured further than this fraction of the gate from its prediction is measured again in
#: a window centred on the first estimate (the first window cut it off).
RECENTRE_FRACTION = 0.5


class TrackerError(ValueError):
    """The markers cannot be found (e.g. in the first frame)."""


@dataclass
class FrameResult:
    ids: np.ndarray                    # (N,) marker identities
    px: np.ndarray                     # (N, 2) centroids [px] (column, row)
    valid: np.ndarray                  # (N,) bool


class MarkerTracker:
    """State per marker in arrays (positions, velocities, validity, frames lost); see the module doc."""

    def __init__(self, n_markers: int, marker_radius_px: float, gate_px: float = 6.0, min_contrast: float = 25.0,
                 reacquire_after: int = 1, recentre_fraction: Optional[float] = None):
        if n_markers < 1:
            raise ValueError(f'n_markers = {n_markers} is not allowed: >= 1')
        if not marker_radius_px > 0:
            raise ValueError(f'marker_radius_px = {marker_radius_px} is not allowed: > 0')
        self.n = int(n_markers)
        self.r = float(marker_radius_px)
        self.gate = float(gate_px)
        self.min_contrast = float(min_contrast)
        self.reacquire_after = int(reacquire_after)
        self.frac = THRESHOLD_FRACTION
        self.recentre = RECENTRE_FRACTION if recentre_fraction is None else float(recentre_fraction)   # inf: never
        self.half = hs = int(np.ceil(self.r + self.gate + 1))
        self._off = np.arange(-hs, hs + 1)
        g = self._off.astype(np.float32)
        gx, gy = np.meshgrid(g, g)
        self._gx, self._gy = gx.ravel(), gy.ravel()
        self._expected_weight: Optional[float] = None
        self.pos = np.zeros((0, 2))
        self.vel = np.zeros((0, 2))
        self.valid = np.zeros(0, bool)
        self.lost = np.zeros(0, int)            # updates since the marker was last measured
        self.seen = np.zeros((0, 2))            # where it was last measured [px]
        self.unseen = np.zeros(0, int)          # camera frames since then (skipped frames included)
        self.frames = 0

    # ------------------------------------------------------------ measurement (vectorised over markers)
    def measure(self, img: np.ndarray, preds: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Centroids near each prediction: (centres (K, 2), measured (K,) bool, weight sums (K,))."""
        k = len(preds)
        out = np.array(preds, float, copy=True).reshape(-1, 2)
        ok = np.zeros(k, bool)
        sums = np.zeros(k)
        if k == 0:
            return out, ok, sums
        h, w = img.shape
        hs = self.half
        cx = np.rint(out[:, 0]).astype(np.int64)
        cy = np.rint(out[:, 1]).astype(np.int64)
        inside = (cx - hs >= 0) & (cy - hs >= 0) & (cx + hs < w) & (cy + hs < h)
        ii = np.nonzero(inside)[0]             # a window at or beyond the frame's edge is not measured
        if not len(ii):
            return out, ok, sums
        # Windows gathered through a strided view: one copy of K windows, no per-pixel index arrays.
        views = np.lib.stride_tricks.as_strided(img, shape=(h - 2 * hs, w - 2 * hs, 2 * hs + 1, 2 * hs + 1),
                                                strides=img.strides * 2, writeable=False)
        win = views[cy[ii] - hs, cx[ii] - hs].reshape(len(ii), -1).astype(np.float32)
        lo = win.mean(axis=1)          # body grey + a little marker light: a cheap, robust floor
        hi = win.max(axis=1)
        wts = win - (lo + self.frac * (hi - lo))[:, None]
        np.maximum(wts, 0, out=wts)
        # Voronoi split against the nearest other prediction (the one marker that can touch this one).
        if k > 1:
            d2 = np.sum((out[ii][:, None, :] - out[None, :, :]) ** 2, axis=2)
            d2[np.arange(len(ii)), ii] = np.inf
            j = np.argmin(d2, axis=1)
            close = d2[np.arange(len(ii)), j] < (2 * hs) ** 2
            if close.any():
                a = np.nonzero(close)[0]
                rx, ry = (cx[ii[a]] - out[ii[a], 0])[:, None], (cy[ii[a]] - out[ii[a], 1])[:, None]
                ox, oy = (cx[ii[a]] - out[j[a], 0])[:, None], (cy[ii[a]] - out[j[a], 1])[:, None]
                own = (self._gx + rx) ** 2 + (self._gy + ry) ** 2
                other = (self._gx + ox) ** 2 + (self._gy + oy) ** 2
                sub = wts[a]
                sub[other < own] = 0.0
                wts[a] = sub
        s = wts.sum(axis=1)
        good = (hi - lo >= self.min_contrast) & (s > 0)
        if self._expected_weight is not None:
            good &= s >= 0.25 * self._expected_weight
        safe = np.where(s > 0, s, 1.0)
        u = cx[ii] + (wts @ self._gx) / safe
        v = cy[ii] + (wts @ self._gy) / safe
        out[ii[good], 0] = u[good]
        out[ii[good], 1] = v[good]
        ok[ii] = good
        sums[ii] = s
        return out, ok, sums

    # ------------------------------------------------------------ detection
    def detect(self, img: np.ndarray) -> np.ndarray:
        """All marker-like blobs in a frame: (K, 2) refined centroids [px].

        Blobs are found on the frame reduced 2x (4x fewer pixels to label), then refined at full
        resolution by :meth:`measure`.
        """
        f = 2 if self.r >= 4 else 1
        small = cv2.resize(img, (img.shape[1] // f, img.shape[0] // f), interpolation=cv2.INTER_AREA) if f > 1 else img
        base = float(np.median(small[::2, ::2]))
        peak = float(small.max())
        if peak - base < self.min_contrast:
            return np.zeros((0, 2))
        _, binary = cv2.threshold(small, base + 0.5 * (peak - base), 255, cv2.THRESH_BINARY)
        k, _labels, stats, cents = cv2.connectedComponentsWithStats(binary, connectivity=8)
        area = np.pi * (self.r / f) ** 2
        # Thresholded at half the contrast, a blurred disk keeps roughly its area.
        keep = [i for i in range(1, k) if 0.3 * area <= stats[i, cv2.CC_STAT_AREA] <= 3.0 * area]
        c, ok, _s = self.measure(img, cents[keep] * f + (f - 1) / 2)
        return c[ok]

    def initialise(self, img: np.ndarray) -> FrameResult:
        found = self.detect(img)
        if len(found) < self.n:
            raise TrackerError(f'found {len(found)} markers in the first frame, expected {self.n} '
                               f'(marker radius {self.r:.1f} px; are the markers visible and bright?)')
        if len(found) > self.n:
            found = self._brightest(img, found)
        found = found[_along_chain(found)]
        _c, _ok, sums = self.measure(img, found)
        self._expected_weight = float(np.median(sums))
        self.pos, self.vel = found.copy(), np.zeros_like(found)
        self.valid, self.lost = np.ones(self.n, bool), np.zeros(self.n, int)
        self.seen, self.unseen = found.copy(), np.zeros(self.n, int)
        self.frames = 1
        return self._result()

    def _brightest(self, img: np.ndarray, found: np.ndarray) -> np.ndarray:
        _c, _ok, sums = self.measure(img, found)
        keep = np.sort(np.argsort(sums)[::-1][:self.n])
        return found[keep]

    # ------------------------------------------------------------ tracking
    def update(self, img: np.ndarray, steps: int = 1) -> FrameResult:
        """Track into the next frame; ``steps`` > 1 when frames were skipped (the motion is then
        extrapolated over that many frame intervals)."""
        if self.frames == 0:
            return self.initialise(img)
        steps = max(1, int(steps))
        # Constant velocity over a few frames; over a longer gap the motion is unknown (a snap can
        # reverse within it), so the search starts where the marker was.
        pred = self.pos + self.vel * steps if steps <= 3 else self.pos.copy()
        c, ok, _s = self.measure(img, pred)
        # A marker found far from its prediction (a snap's acceleration) lies partly outside its window,
        # which pulls its centroid toward the prediction: measure it again in a window centred there.
        far = np.nonzero(ok & (np.linalg.norm(c - pred, axis=1) > self.recentre * self.gate))[0]
        if len(far):
            centres = pred.copy()
            centres[far] = c[far]
            c2, ok2, _s2 = self.measure(img, centres)
            again = far[ok2[far]]
            c[again] = c2[again]
        was = self.valid
        self.vel = np.where(ok[:, None], np.where(was[:, None] & (steps <= 3), (c - self.pos) / steps, 0.0), 0.0)
        self.pos = np.where(ok[:, None], c, pred)
        self.lost = np.where(ok, 0, self.lost + 1)
        self.seen = np.where(ok[:, None], c, self.seen)
        self.unseen = np.where(ok, 0, self.unseen + steps)
        self.valid = ok
        lost = np.nonzero(~ok & (self.lost >= self.reacquire_after))[0]
        if len(lost):
            self._reacquire(img, lost)
        self.frames += 1
        return self._result()

    def _reacquire(self, img: np.ndarray, lost: np.ndarray) -> None:
        found = self.detect(img)
        if not len(found):
            return
        tracked = self.pos[self.valid]
        if len(tracked):      # a detection at a tracked marker is that marker, not a lost one
            d = np.min(np.linalg.norm(found[:, None] - tracked[None], axis=2), axis=1)
            found = found[d > 2 * self.r]
        if not len(found):
            return
        # Matched from where each marker was last seen; the gate grows with the frames since then.
        cost = np.linalg.norm(self.seen[lost][:, None] - found[None], axis=2)
        rows, cols = linear_sum_assignment(cost)
        for r, c in zip(rows, cols):
            t = lost[r]
            if cost[r, c] <= self.gate + 3.0 * self.r * (1 + self.unseen[t]):
                self.pos[t], self.vel[t], self.valid[t], self.lost[t] = found[c], 0.0, True, 0
                self.seen[t], self.unseen[t] = found[c], 0

    def _result(self) -> FrameResult:
        return FrameResult(np.arange(self.n), self.pos.copy(), self.valid.copy())


def _along_chain(pts: np.ndarray) -> np.ndarray:
    """Order of points along their principal axis, starting from the end nearest the left/top."""
    if len(pts) < 2:
        return np.arange(len(pts))
    c = pts - pts.mean(axis=0)
    _u, _s, vt = np.linalg.svd(c, full_matrices=False)
    axis = vt[0]
    if axis[0] < 0 or (abs(axis[0]) < 1e-9 and axis[1] < 0):
        axis = -axis
    return np.argsort(c @ axis, kind='stable')


class HoughTracker:
    """Baseline: ``cv2.HoughCircles`` in a region of interest around each marker's last position
    (the method of the paper group's own tracking code). Same interface as :class:`MarkerTracker`."""

    def __init__(self, n_markers: int, marker_radius_px: float, roi_px: int = 0):
        self.n = n_markers
        self.r = marker_radius_px
        self.roi = roi_px or int(np.ceil(4 * marker_radius_px))
        self.pos: Optional[np.ndarray] = None
        self.valid = np.ones(n_markers, bool)
        self.param1, self.param2 = 60, 8          # Canny high threshold, accumulator threshold

    def initialise(self, img: np.ndarray, start: np.ndarray) -> FrameResult:
        self.pos = np.asarray(start, float).copy()
        return self.update(img)

    def update(self, img: np.ndarray) -> FrameResult:
        h, w = img.shape
        r = self.roi
        for k, (u, v) in enumerate(self.pos):
            x0, y0 = max(0, int(u) - r), max(0, int(v) - r)
            roi = img[y0:min(h, int(v) + r + 1), x0:min(w, int(u) + r + 1)]
            c = cv2.HoughCircles(roi, cv2.HOUGH_GRADIENT, dp=1, minDist=2 * r, param1=self.param1, param2=self.param2,
                                 minRadius=max(1, int(self.r * 0.6)), maxRadius=int(np.ceil(self.r * 1.6)))
            if c is None:
                self.valid[k] = False
                continue
            best = c[0][np.argmin(np.hypot(c[0][:, 0] + x0 - u, c[0][:, 1] + y0 - v))]
            self.pos[k] = (best[0] + x0, best[1] + y0)
            self.valid[k] = True
        return FrameResult(np.arange(self.n), self.pos.copy(), self.valid.copy())


def hinge_angles(xy: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Hinge angles theta [rad] (flat = pi) from positions (N, 2): pi at the two ends, NaN where the
    vertex or a neighbour is not valid."""
    out = math.pi + turning_angles(xy)
    ok = np.asarray(valid, bool)
    if len(ok) >= 3:
        out[1:-1][~(ok[:-2] & ok[1:-1] & ok[2:])] = np.nan
    return out
