"""Cropping, distortion and stability scores of Liu et al. 2013 ("Bundled camera paths")."""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable

import cv2
import numpy as np

from ..types import InputError
from ._common import check_pair, frame_stream, luma_u8, valid_mask

__all__ = [
    "SIFT_RATIO",
    "RANSAC_PX",
    "MIN_MATCHES",
    "LOW_BAND",
    "MIN_MOTIONS",
    "STILL_PX",
    "crop_distortion",
    "stability_score",
    "bundled_scores",
]

#: Lowe ratio-test threshold for SIFT matches.
SIFT_RATIO = 0.7
#: RANSAC reprojection threshold of the homography fits, pixels.
RANSAC_PX = 5.0
#: Fewest ratio-test matches for which a homography is fitted.
MIN_MATCHES = 10
#: FFT bins forming the "low frequencies" of the stability score: bins 1..5
#: (the 2nd to 6th components; bin 0 = DC is excluded everywhere).
LOW_BAND = (1, 6)
#: Fewest inter-frame motions (frames - 1) for which the band 1..5 is a proper
#: part of the spectrum (bins go up to floor(L/2) >= 6).
MIN_MOTIONS = 12
#: Motion signals whose RMS variation is at most this many pixels are treated
#: as perfectly still (score 1) instead of scoring the shape of numerical noise.
STILL_PX = 0.1

_ERODE = np.ones((9, 9), np.uint8)


# --------------------------------------------------------------------------- per frame

def crop_distortion(H, shape) -> tuple[float, float, float]:
    """Cropping and distortion of one original-to-stabilized homography.

    ``H`` maps points of the original frame to the stabilized frame; it is
    normalised so ``H[2, 2] = 1`` and ``A = H[:2, :2]`` is its affine part
    (the exact linear part for an affine H, the Jacobian at the origin
    otherwise).

    * crop (scale): ``1 / sqrt(|det A|)`` -- the reciprocal of the zoom the
      stabilizer applied (Liu et al. 2013's cropping ratio). A 1.2x zoom-in
      gives 1/1.2; values above 1 mean the output is zoomed out.
    * crop (area): ``s**2`` where ``s`` is the largest factor for which the
      frame-shaped, axis-aligned rectangle centred on the frame centre and
      scaled by ``s`` fits inside the valid region ``H(frame) ∩ frame`` (the
      part of the output covered by original content). It is the fraction of
      the output area left after cropping away the black border while keeping
      the aspect ratio; 1 when there is no border, 0 when the centre itself
      is not covered. Frame rectangle = pixel edges ``[-0.5, W-0.5] x
      [-0.5, H-0.5]``.
    * distortion: ``sigma_min(A) / sigma_max(A)`` (singular values): 1 for a
      similarity (no shear or anisotropic scale), e.g. 0.8 for scales (1, 0.8).

    Parameters
    ----------
    H : (3, 3) array-like
        Original-to-stabilized homography acting on ``[x, y, 1]``.
    shape : tuple
        Frame shape ``(height, width, ...)``.

    Returns
    -------
    (crop_scale, crop_area, distortion) : tuple of float
        ``crop_scale > 0``, ``crop_area`` in [0, 1], ``distortion`` in (0, 1].

    Raises
    ------
    InputError
        ``H`` is degenerate: non-finite, ``H[2, 2] = 0``, a reflection or
        collapse (``det A <= 0``), or it maps a frame corner to or beyond
        infinity.
    """
    Hn = np.asarray(H, dtype=np.float64).reshape(3, 3)
    if not np.all(np.isfinite(Hn)) or abs(Hn[2, 2]) < 1e-12:
        raise InputError("degenerate homography (non-finite or H[2, 2] = 0)")
    Hn = Hn / Hn[2, 2]
    A = Hn[:2, :2]
    det = float(np.linalg.det(A))
    if not det > 0:
        raise InputError(f"degenerate homography (det of affine part = {det:.3g})")
    sv = np.linalg.svd(A, compute_uv=False)
    distortion = float(sv[-1] / sv[0])
    crop_scale = 1.0 / math.sqrt(det)
    h, w = int(shape[0]), int(shape[1])
    corners = np.array([[-0.5, -0.5, 1], [w - 0.5, -0.5, 1],
                        [w - 0.5, h - 0.5, 1], [-0.5, h - 0.5, 1]]).T
    q = Hn @ corners
    if not np.all(q[2] > 1e-9):
        raise InputError("degenerate homography (a frame corner maps to infinity)")
    quad = (q[:2] / q[2]).T  # (4, 2) x-y
    return crop_scale, _centred_rect_area(quad, w, h), distortion


def _centred_rect_area(quad: np.ndarray, w: int, h: int) -> float:
    c = np.array([(w - 1) / 2.0, (h - 1) / 2.0])
    a, b = w / 2.0, h / 2.0
    e = np.roll(quad, -1, axis=0) - quad
    area2 = float(np.sum(quad[:, 0] * np.roll(quad[:, 1], -1) - np.roll(quad[:, 0], -1) * quad[:, 1]))
    if abs(area2) < 1e-9:
        return 0.0
    sign = 1.0 if area2 > 0 else -1.0
    rel = c - quad
    g = sign * (e[:, 0] * rel[:, 1] - e[:, 1] * rel[:, 0])  # >= 0: centre inside edge
    if np.any(g < 0):
        return 0.0
    reach = np.abs(e[:, 0]) * b + np.abs(e[:, 1]) * a
    with np.errstate(divide="ignore"):
        s = np.where(reach > 0, g / reach, np.inf)
    s = min(1.0, float(s.min()))
    return s * s


# --------------------------------------------------------------------------- stability

def stability_score(signal, still: float = 0.0) -> float:
    """Share of a motion signal's energy in its lowest frequencies.

    For a signal ``x`` of length L (one column, or several whose energies are
    added), with the mean removed and ``X = FFT(x)``::

        score = sum_{k=1..5} |X_k|^2 / sum_{k=1..L/2} |X_k|^2

    where each bin k < L/2 is counted twice (it stands for +k and -k) and
    the Nyquist bin of an even L once -- i.e. the fraction of the signal's
    variance carried by 1 to 5 cycles per sequence (the "2nd to 6th
    components", DC excluded, of Liu et al. 2013). A smooth camera path
    scores near 1; frame-to-frame jitter spreads energy over all bins (white
    jitter scores about 10/L).

    Parameters
    ----------
    signal : (L,) or (L, k) array-like
        E.g. inter-frame translations or rotations, L >= :data:`MIN_MOTIONS`
        (12): shorter signals have no frequency above the band and would
        score 1 trivially.
    still : float
        If the RMS variation of the signal (``sqrt(mean |x - mean(x)|^2)``,
        vector norm over columns) is ``<= still``, the signal is taken as
        motionless and scores 1.0 (the ratio would only describe noise).

    Returns
    -------
    float
        Score in [0, 1]; higher is more stable.

    Raises
    ------
    InputError
        Fewer than :data:`MIN_MOTIONS` samples, or non-finite samples.
    """
    x = np.asarray(signal, dtype=np.float64)
    if x.ndim == 1:
        x = x[:, None]
    n = x.shape[0]
    if n < MIN_MOTIONS:
        raise InputError(f"stability needs at least {MIN_MOTIONS} inter-frame motions "
                         f"({MIN_MOTIONS + 1} frames), got {n}")
    if not np.all(np.isfinite(x)):
        raise InputError("stability signal has non-finite samples")
    x = x - x.mean(axis=0)
    rms = math.sqrt(float((x * x).sum(axis=1).mean()))
    if rms <= still:
        return 1.0
    p = (np.abs(np.fft.rfft(x, axis=0)) ** 2).sum(axis=1)
    wts = np.full(p.size, 2.0)
    wts[0] = 0.0
    if n % 2 == 0:
        wts[-1] = 1.0
    e = p * wts
    total = float(e.sum())
    if total <= 0.0:
        return 1.0
    lo, hi = LOW_BAND
    return float(e[lo:hi].sum() / total)


# --------------------------------------------------------------------------- features

class _Sift:
    def __init__(self, ratio, ransac_px, min_matches, max_side, border_threshold):
        self.sift = cv2.SIFT_create()
        self.bf = cv2.BFMatcher(cv2.NORM_L2)
        self.ratio, self.ransac_px, self.min_matches = ratio, ransac_px, min_matches
        self.max_side, self.thr = max_side, border_threshold

    def features(self, frame):
        """(points (N, 2) float32 in full-frame px, descriptors or None)."""
        mask = valid_mask(frame, self.thr)
        gray = luma_u8(frame)
        scale = 1.0
        h, w = gray.shape
        if self.max_side and max(h, w) > self.max_side:
            scale = self.max_side / max(h, w)
            size = (max(1, round(w * scale)), max(1, round(h * scale)))
            gray = cv2.resize(gray, size, interpolation=cv2.INTER_AREA)
            mask = cv2.resize(mask.astype(np.uint8), size, interpolation=cv2.INTER_NEAREST) > 0
        m8 = None
        if not mask.all():
            m8 = cv2.erode(mask.astype(np.uint8) * 255, _ERODE)
        kps, des = self.sift.detectAndCompute(gray, m8)
        if des is None or len(kps) < 2:
            return np.zeros((0, 2), np.float32), None
        pts = np.float32([k.pt for k in kps])
        if scale != 1.0:  # pixel-centre convention: x_full = (x + 0.5) / s - 0.5
            pts = (pts + 0.5) / scale - 0.5
        return pts, des

    def homography(self, fa, fb):
        """H mapping frame a to frame b, or (None, reason)."""
        (pa, da), (pb, db) = fa, fb
        if da is None or db is None:
            return None, "no features"
        pairs = self.bf.knnMatch(da, db, k=2)
        good = [p[0] for p in pairs if len(p) == 2 and p[0].distance < self.ratio * p[1].distance]
        if len(good) < self.min_matches:
            return None, "too few matches"
        src = pa[[g.queryIdx for g in good]]
        dst = pb[[g.trainIdx for g in good]]
        H, _ = cv2.findHomography(src, dst, cv2.RANSAC, self.ransac_px)
        if H is None or not np.all(np.isfinite(H)) or abs(H[2, 2]) < 1e-12:
            return None, "homography fit failed"
        return H / H[2, 2], ""


def _describe(reasons: Counter) -> str:
    return ", ".join(f"{k}: {v}" for k, v in sorted(reasons.items()))


def _fill(values: np.ndarray, ok: np.ndarray) -> np.ndarray:
    idx = np.arange(values.size)
    return np.interp(idx, idx[ok], values[ok])


def bundled_scores(original_frames: Iterable, stabilized_frames: Iterable, *,
                   ratio: float = SIFT_RATIO, ransac_px: float = RANSAC_PX,
                   min_matches: int = MIN_MATCHES, max_side: int | None = None,
                   still_px: float = STILL_PX, border_threshold: float = 8) -> dict:
    """Cropping, distortion and stability of a stabilized video (Liu et al. 2013).

    The one evaluator of these scores in steadyframe; the package docstring
    (:mod:`steadyframe.metrics`) gives the full derivation. Frames are streamed
    in lock-step; only the previous stabilized frame's features are kept.

    Homographies: SIFT (OpenCV defaults) on the uint8 luma, keypoints only in
    the content region (black border, see :func:`valid_mask`, eroded by 4 px, is
    masked out), brute-force L2 2-NN matching, Lowe ratio ``ratio`` (0.7), at
    least ``min_matches`` (10) matches, ``cv2.findHomography`` with RANSAC at
    ``ransac_px`` (5 px); ``H`` normalised to ``H[2, 2] = 1``.

    * ``H_i``: original frame i -> stabilized frame i. Per frame
      :func:`crop_distortion` gives crop (scale) ``1/sqrt|det A_i|``, crop
      (area) and distortion ``sigma_min(A_i)/sigma_max(A_i)``.
      ``cropping`` / ``cropping_area`` = mean over frames; ``distortion`` =
      min over frames (the worst frame), ``distortion_mean`` = mean.
    * ``G_j``: stabilized frame j -> stabilized frame j+1 (j = 0..N-2).
      Signals ``t_j = (G_j[0, 2], G_j[1, 2])`` (px) and
      ``r_j = atan2(G_j[1, 0], G_j[0, 0])`` (rad). Each is scored by
      :func:`stability_score` (energy in FFT bins 1..5 over all non-DC
      energy; tx and ty energies added): ``stability_translation``,
      ``stability_rotation``; ``stability_mean`` = their mean,
      ``stability_min`` = their minimum. A signal varying by at most
      ``still_px`` RMS (rotation converted to px at the half-diagonal) scores
      1 and is flagged. Failed ``G_j`` are linearly interpolated (flagged).

    Parameters
    ----------
    original_frames, stabilized_frames : iterables of (H, W) or (H, W, 3) arrays
        The same number (>= 2) of frames, all of one shape, 0-255 scale, BGR.
    ratio, ransac_px, min_matches
        Matching and fitting settings (see above).
    max_side : int or None
        If set, features are detected on frames downscaled so the longer side
        is ``max_side`` px (faster); homographies are mapped back to full-frame
        pixels, so the scores are unchanged up to estimation noise.
    still_px : float
        Stillness threshold for the stability scores (default
        :data:`STILL_PX` = 0.1 px; 0 gives Liu's ratio unconditionally).
    border_threshold : float
        Black-border threshold of :func:`valid_mask`.

    Returns
    -------
    dict
        Scalars -- float, or **None** where undefined (never NaN; the reason is
        in ``flags``): ``"cropping"`` (> 0, 1 = no zoom), ``"cropping_area"``
        ([0, 1]), ``"distortion"``, ``"distortion_mean"`` ((0, 1]),
        ``"stability_translation"``, ``"stability_rotation"``,
        ``"stability_mean"``, ``"stability_min"`` ([0, 1], 1 = steadiest);
        ``"n_frames"`` (int);
        ``"per_frame"``: dict of (N,) arrays ``"cropping"``, ``"cropping_area"``,
        ``"distortion"`` (float64, NaN exactly where ``"ok"`` is False) and
        ``"ok"`` (bool);
        ``"per_pair"``: dict of (N-1,) arrays ``"tx"``, ``"ty"`` (px),
        ``"rotation"`` (rad; NaN where ``"ok"`` is False) and ``"ok"``;
        ``"flags"``: list of one-line str -- frames or pairs without a
        homography, undefined scores, and signals scored 1 as still; empty
        when every score comes from every frame by the plain formula.

    Raises
    ------
    InputError
        Fewer than 2 frames, different frame counts, or frames of different
        sizes. Textureless or unmatched frames never raise: they are flagged.
    """
    sift = _Sift(ratio, ransac_px, int(min_matches), max_side, border_threshold)
    o_it = iter(frame_stream(original_frames, "original"))
    s_it = iter(frame_stream(stabilized_frames, "stabilized"))
    crop, area, dist, ok_f, frame_why = [], [], [], [], Counter()
    tx, ty, rot, ok_p, pair_why = [], [], [], [], Counter()
    prev = None
    shape = None
    n = 0
    while True:
        o = next(o_it, None)
        s = next(s_it, None)
        if o is None or s is None:
            if o is not None or s is not None:
                longer = "original" if o is not None else "stabilized"
                raise InputError(f"original and stabilized differ in length: "
                                 f"{longer} has more than {n} frames")
            break
        o, s = check_pair(o, s, (f"original[{n}]", f"stabilized[{n}]"))
        shape = s.shape
        fs = sift.features(s)
        H, why = sift.homography(sift.features(o), fs)
        vals = (math.nan,) * 3
        if H is not None:
            try:
                vals = crop_distortion(H, shape)
            except InputError:
                H, why = None, "degenerate homography"
        if H is None:
            frame_why[why] += 1
        crop.append(vals[0]), area.append(vals[1]), dist.append(vals[2])
        ok_f.append(H is not None)
        if prev is not None:
            G, why = sift.homography(prev, fs)
            if G is None:
                pair_why[why] += 1
                tx.append(math.nan), ty.append(math.nan), rot.append(math.nan)
            else:
                tx.append(G[0, 2]), ty.append(G[1, 2])
                rot.append(math.atan2(G[1, 0], G[0, 0]))
            ok_p.append(G is not None)
        prev = fs
        n += 1
    if n < 2:
        raise InputError(f"bundled_scores: needs at least 2 frames, got {n}")

    flags: list[str] = []
    crop, area, dist = (np.asarray(v, np.float64) for v in (crop, area, dist))
    ok_f = np.asarray(ok_f, bool)
    n_ok = int(ok_f.sum())
    if n_ok < n:
        what = ("cropping and distortion undefined" if n_ok == 0
                else f"cropping and distortion use the other {n_ok}")
        flags.append(f"no original->stabilized homography in {n - n_ok} of {n} frames "
                     f"({_describe(frame_why)}); {what}")
    res = {
        "cropping": float(crop[ok_f].mean()) if n_ok else None,
        "cropping_area": float(area[ok_f].mean()) if n_ok else None,
        "distortion": float(dist[ok_f].min()) if n_ok else None,
        "distortion_mean": float(dist[ok_f].mean()) if n_ok else None,
    }

    tx, ty, rot = (np.asarray(v, np.float64) for v in (tx, ty, rot))
    ok_p = np.asarray(ok_p, bool)
    L, p_ok = ok_p.size, int(ok_p.sum())
    st = sr = None
    if p_ok < L:
        flags.append(f"no inter-frame homography of the stabilized video in {L - p_ok} of "
                     f"{L} frame pairs ({_describe(pair_why)})"
                     + ("; gaps interpolated" if p_ok >= 2 else ""))
    if L < MIN_MOTIONS:
        flags.append(f"stability undefined: {n} frames give {L} inter-frame motions, "
                     f"needs at least {MIN_MOTIONS} ({MIN_MOTIONS + 1} frames)")
    elif p_ok < 2:
        flags.append("stability undefined: fewer than 2 inter-frame homographies")
    else:
        t = np.column_stack([_fill(tx, ok_p), _fill(ty, ok_p)])
        radius = 0.5 * math.hypot(shape[0], shape[1])
        r = _fill(rot, ok_p) * radius
        st = stability_score(t, still=still_px)
        sr = stability_score(r, still=still_px)
        for name, sig in (("translation", t), ("rotation", r[:, None])):
            x = sig - sig.mean(axis=0)
            rms = math.sqrt(float((x * x).sum(axis=1).mean()))
            if rms <= still_px:
                flags.append(f"stability_{name}: inter-frame {name} varies by {rms:.3g} px "
                             f"RMS (<= {still_px:g} px): taken as still, score 1")
    res.update({
        "stability_translation": st,
        "stability_rotation": sr,
        "stability_mean": None if st is None else 0.5 * (st + sr),
        "stability_min": None if st is None else min(st, sr),
        "n_frames": n,
        "per_frame": {"cropping": crop, "cropping_area": area, "distortion": dist,
                      "ok": ok_f},
        "per_pair": {"tx": tx, "ty": ty, "rotation": rot, "ok": ok_p},
        "flags": flags,
    })
    return res
