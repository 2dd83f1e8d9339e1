r"""Quality metrics of stabilized video: pure functions, NumPy arrays in, floats/arrays out.

Conventions
===========
* A *frame* is an ``(H, W)`` gray or ``(H, W, 3)`` **BGR** array (the order
  :mod:`steadyframe.io` yields; ``(H, W, 1)`` is squeezed; a
  ``steadyframe.io.Frame`` is unwrapped to its ``image``), any numeric dtype,
  values on the 0-255 scale unless a ``data_range`` says otherwise. Colour is
  reduced to luma where a measure needs one channel:
  ``Y = 0.299 R + 0.587 G + 0.114 B`` (BT.601; RGB input only swaps the R and
  B weights; MSE, PSNR and RMSCD do not depend on the order).
* Frame sequences are any iterables (lists, generators, ``(N, H, W[, 3])``
  stacks) and are **streamed**: at most the previous frame (or its features)
  is held. Measures over large frames work in strips of rows.
* ``mask`` arguments: ``None`` (every pixel), an ``(H, W)`` bool array
  (True = use), or ``"auto"`` = :func:`content_region` of the frames: the
  pixels that are picture in every frame (border fill found by
  :func:`border_mask`: dark, flat, edge-connected, outside the picture's
  convex hull where the hull meets picture -- robust to compression, not
  fooled by dark scenery), eroded by 3 px (:data:`ERODE_PX`).
  :func:`valid_mask` is the older, simpler rule (every channel ``<= 8`` and
  connected to the edge), kept for the bundled-paths keypoint mask.
* Bad input raises :class:`steadyframe.types.InputError` with a one-line
  message: frames of different sizes, a sequence with fewer than 2 frames
  ("needs at least 2 frames"), different frame counts, empty masks.
  Undefined scores are never returned as NaN scalars: see ``bundled_scores``.

Frame-pair measures
===================
* ``mse(a, b)`` = ``1/(P C) sum_p sum_c (a - b)^2`` over P pixels, C channels
  (intensity^2).
* ``psnr(a, b, data_range=255)`` = ``10 log10(data_range^2 / MSE)`` dB;
  ``inf`` for identical frames. ``psnr_capped`` = ``min(PSNR, 100 dB)``
  (:data:`PSNR_CAP`), used wherever PSNRs are averaged.
* ``ssim(a, b)``: skimage ``structural_similarity`` on float64 luma,
  Gaussian window sigma 1.5 (11x11), population covariances, K1 = 0.01,
  K2 = 0.03; mean over the map (border of 5 px excluded; with a mask, over
  the pixels whose whole window lies in the mask). In [-1, 1], 1 = identical.
* ``edge_density(frame, 100, 200)`` = fraction of pixels set by
  ``cv2.Canny`` on the uint8 luma, in [0, 1] (the "edginess" of "Feature
  Matching-Based Algorithm: A Comprehensive Comparative Analysis for Video
  Stabilization"); with a mask, gradients reaching outside it are zeroed.
* ``sharpness(frame)`` = variance of ``cv2.Laplacian`` (4-neighbour kernel)
  of the luma, intensity^2 (same paper).

Sequence measures
=================
* ``interframe_series(frames)``: ``{"mse", "psnr", "ssim"}``, (N-1,) arrays,
  entry i for frames (i, i+1).
* ``itf(frames)`` = interframe transformation fidelity ("Video
  Stabilization for Aerial Video Surveillance") =
  ``1/(N-1) sum_k min(PSNR(f_k, f_{k+1}), 100)`` dB.
* ``compare_series(stabilized, original)``: ``{"mse", "psnr", "ssim"}``,
  (N,) arrays, entry i for (stabilized_i, original_i), border fill
  excluded by default.
* ``OutputMotion`` / ``roughness_from_frames``: the motion left in a video,
  measured on its frames (phase correlation of consecutive luma planes at
  about 320 px wide, border fill left out): ``roughness`` = RMS second
  difference of the frame-centre track, px/frame^2; ``hf_jitter`` = RMS of
  the track minus its Gaussian-smoothed self (sigma = 7.5 frames), px.

Motion intensity
================
Classes of the dual-channel ORB/SuperPoint stabilizer for mine-rescue robots.
``m`` = mean inter-frame displacement in px: ``"low"`` if m < 1,
``"medium"`` if 1 <= m < 3, ``"high"`` if m >= 3 (:data:`INTENSITY_BOUNDS`
= (1.0, 3.0)). ``intensity_segments`` classifies blocks of 30 displacements;
``motion_displacements`` turns 3x3 inter-frame motions into mean
displacements of a 3x3 lattice of frame points.

Registration ("A Real-time Scheme of Video Stabilization for Mobile Surveillance Robot")
=======================================================================================
* ``rmscd(ref, reg)`` = ``sqrt(1/P sum_p sum_c (reg - ref)^2)`` (sum over
  colour channels, mean over pixels), intensity units.
* ``registration_stats(...)``: ``mean_rmscd`` and ``variability`` (population
  std) over the succeeded attempts; ``reliability`` = correct / attempted,
  an already-registered pair (``already_registered``) counting as correct,
  otherwise *correct* being, by the first available criterion: (1) succeeded and mean
  corner error < 2 px against ground truth (:func:`corner_error`); (2)
  succeeded and RMSCD(registered) <= RMSCD(unregistered, i.e. identity
  alignment); (3) succeeded (flagged: only fit success is known).
* ``register_pair(ref, test, motion)``: RMSCD of the registered and of the
  unregistered alignment, each over the pixels valid in its own coordinates.

Bundled-paths scores (Liu, Yuan, Tan, Sun, "Bundled camera paths for video stabilization", SIGGRAPH 2013)
========================================================================================================
``bundled_scores(original, stabilized)`` is the single evaluator. All
homographies: SIFT on uint8 luma (keypoints outside the black border), 2-NN
L2 matching with Lowe ratio 0.7, >= 10 matches, ``cv2.findHomography``
RANSAC 5 px, normalised to ``H[2,2] = 1``; ``A = H[:2, :2]``.

* Per frame i, ``H_i`` maps original_i to stabilized_i:

  - cropping (scale) ``= 1 / sqrt(|det A_i|)`` -- 1/zoom; a 1.2x zoom gives
    0.833. ``cropping`` = mean over frames.
  - cropping (area) ``= s_i^2``, ``s_i`` the largest scale of the centred,
    axis-aligned, frame-shaped rectangle inside ``H_i(frame) ∩ frame``
    (fraction of the output left after cropping the black border away at
    constant aspect ratio). ``cropping_area`` = mean over frames.
  - distortion ``= sigma_min(A_i) / sigma_max(A_i)``: 1 for similarities,
    0.8 for an anisotropic scale (1, 0.8). ``distortion`` = **min** over
    frames (worst frame), ``distortion_mean`` = mean.

* Stability: ``G_j`` maps stabilized_j to stabilized_{j+1}; signals
  ``t_j = (G_j[0,2], G_j[1,2])`` and ``r_j = atan2(G_j[1,0], G_j[0,0])``.
  For a signal x of length L = N - 1 >= 12 (mean removed, X = FFT(x)):
  ``score = sum_{k=1..5} |X_k|^2 / sum_{k=1..L/2} |X_k|^2`` (bins 1..5 = the
  2nd-6th components, DC excluded, +/- frequencies both counted), i.e. the
  share of the motion's variance at 1-5 cycles per clip; the tx and ty
  energies are added for the translation score. ``stability_translation``,
  ``stability_rotation``, ``stability_mean`` = their mean, ``stability_min``
  = their minimum; in [0, 1], smooth paths near 1, white jitter ~10/L. A
  signal varying by <= 0.1 px RMS (rotation taken at the half-diagonal) is
  still and scores 1 (flagged), since the ratio would otherwise score noise.

* Undefined values (no texture, too few matches, too short) are ``None``
  with a line in ``result["flags"]``, e.g. ``"no original->stabilized
  homography in 3 of 5 frames (no features: 3); ..."``; per-frame arrays
  hold NaN exactly where their ``"ok"`` array is False.
"""

from ._bundled import (LOW_BAND, MIN_MATCHES, MIN_MOTIONS, RANSAC_PX, SIFT_RATIO, STILL_PX,
                       bundled_scores, crop_distortion, stability_score)
from ._border import BORDER_DARK, BORDER_FLAT, BorderTracker, border_mask
from ._common import ERODE_PX, black_border_fraction, content_region, valid_mask
from ._frames import (PSNR_CAP, SSIM_SIGMA, SSIM_WIN, compare_series, edge_density,
                      interframe_series, itf, mse, psnr, psnr_capped, sharpness, ssim)
from ..intensity import (INTENSITY_BOUNDS, intensity_segments, motion_displacements,
                         motion_intensity)
from ._output_motion import (JITTER_CUTOFF, MOTION_WIDTH, OutputMotion, flat_border_mask,
                             hf_jitter_of_track, roughness_from_frames, roughness_of_track)
from ._registration import (CORNER_TOL_PX, IDENTITY_PX, corner_error, register_pair,
                            registration_stats, rmscd)

__all__ = [
    # frame pairs
    "mse", "psnr", "psnr_capped", "ssim", "edge_density", "sharpness",
    "PSNR_CAP", "SSIM_SIGMA", "SSIM_WIN",
    # sequences
    "interframe_series", "itf", "compare_series",
    # borders
    "valid_mask", "black_border_fraction", "content_region", "ERODE_PX", "border_mask", "BorderTracker", "BORDER_DARK",
    "BORDER_FLAT",
    # motion intensity
    "INTENSITY_BOUNDS", "motion_intensity", "intensity_segments", "motion_displacements",
    # registration
    "rmscd", "corner_error", "register_pair", "registration_stats", "CORNER_TOL_PX",
    "IDENTITY_PX",
    # motion left in a video, measured on its frames
    "OutputMotion", "roughness_from_frames", "roughness_of_track", "hf_jitter_of_track",
    "flat_border_mask", "MOTION_WIDTH", "JITTER_CUTOFF",
    # bundled paths
    "bundled_scores", "crop_distortion", "stability_score",
    "SIFT_RATIO", "RANSAC_PX", "MIN_MATCHES", "LOW_BAND", "MIN_MOTIONS", "STILL_PX",
]
