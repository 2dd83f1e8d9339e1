"""Registration accuracy (RMSCD), variability and reliability.

As defined in "A Real-time Scheme of Video Stabilization for Mobile Surveillance
Robot": RMSCD between a reference frame and the test frame registered onto it,
its standard deviation over the registrations (variability), and correctly
registered / attempted (reliability).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from ..types import InputError
from ._border import border_mask
from ._common import as_frame, check_mask, check_pair, resolve_mask
from ._frames import sq_diff_sum

__all__ = ["CORNER_TOL_PX", "IDENTITY_PX", "rmscd", "corner_error", "register_pair",
           "registration_stats"]

#: A motion that moves no lattice point by more than this many pixels is the
#: identity for registration: the test frame is compared as it is (already
#: registered), not resampled.
IDENTITY_PX = 0.01

#: Mean corner error, in pixels, below which a registration with known ground
#: truth counts as correct.
CORNER_TOL_PX = 2.0


def rmscd(reference, registered, mask=None) -> float:
    """Root-mean-squared colour difference between a reference and a registered frame.

    ``RMSCD = sqrt( 1/P * sum_p sum_c (registered[p, c] - reference[p, c])**2 )``
    over the P selected pixels, the inner sum running over the colour channels
    (R, G, B) -- eq. 3 of the paper, which divides by the pixel count ``r*c``, not
    by ``3*r*c``. For gray frames it is the RMS intensity difference. Hence
    ``RMSCD**2 = C * MSE`` with C channels. Smaller is better.

    Parameters
    ----------
    reference, registered : (H, W) or (H, W, 3) array
        Same shape; ``registered`` is the test frame warped onto the reference.
    mask : None, "auto" or (H, W) bool array
        Pixels compared. ``"auto"`` keeps the pixels that are picture in both
        frames (drops the fill that warping leaves, see
        :func:`content_region`); None compares every pixel.

    Returns
    -------
    float
        RMSCD in intensity units (0-255 scale for 8-bit), >= 0; 0 for identical
        frames; a constant offset ``d`` on all three channels gives ``d*sqrt(3)``.
    """
    a, b = check_pair(reference, registered, ("reference", "registered"))
    total, count = sq_diff_sum(b, a, resolve_mask(mask, a, b))
    return float(math.sqrt(total / count))


def corner_error(estimated, truth, shape) -> float:
    """Mean distance between the frame corners mapped by two motions.

    ``1/4 * sum_k |estimated(c_k) - truth(c_k)|`` over the corners
    ``(0, 0), (W-1, 0), (W-1, H-1), (0, H-1)`` (x-y order, homogeneous
    division applied).

    Parameters
    ----------
    estimated, truth : (3, 3) array-like
        Motion matrices acting on ``[x, y, 1]``.
    shape : tuple
        Frame shape ``(height, width, ...)``.

    Returns
    -------
    float
        Mean corner error in pixels (``inf`` if a corner maps to infinity).
    """
    h, w = int(shape[0]), int(shape[1])
    c = np.array([[0, 0, 1], [w - 1, 0, 1], [w - 1, h - 1, 1], [0, h - 1, 1]], float).T
    pts = []
    for m in (estimated, truth):
        q = np.asarray(m, dtype=np.float64).reshape(3, 3) @ c
        with np.errstate(divide="ignore", invalid="ignore"):
            pts.append(q[:2] / q[2])
    err = np.hypot(*(pts[0] - pts[1])).mean()
    return float(err) if np.isfinite(err) else math.inf


def register_pair(reference, test, motion, *, reference_valid=None, test_valid=None,
                  erode_px: int = 2, min_overlap: float = 0.0) -> dict:
    """Register ``test`` onto ``reference`` with ``motion`` and measure both alignments.

    ``motion`` (3x3) maps reference pixels to test pixels, so the registered
    frame is ``R(p) = test(motion p)`` (bilinear, black outside).  Each RMSCD
    is taken over the pixels valid in *its own* pair of frames, in the
    reference's coordinates:

    * registered: ``reference_valid`` and the test frame's valid region carried
      by the same warp (``test_valid(motion p)``);
    * unregistered (identity alignment): ``reference_valid`` and ``test_valid``
      as they are (both already on one grid).

    Both masks are eroded by ``erode_px`` (pixels a warp blended with the fill).
    A motion within :data:`IDENTITY_PX` of the identity is not resampled: the
    frames are already registered and both RMSCDs are equal.

    Parameters
    ----------
    reference, test : (H, W) or (H, W, 3) arrays of one shape
    motion : (3, 3) array-like
    reference_valid, test_valid : (H, W) bool arrays, optional
        Picture pixels of each frame; default: not :func:`border_mask` of the frame.
    erode_px : int
        Erosion of both masks, pixels.
    min_overlap : float
        Fewest compared pixels, as a fraction of the frame; below it the
        RMSCD is NaN.

    Returns
    -------
    dict
        ``"registered"``, ``"unregistered"`` (RMSCD, NaN where the overlap is
        too small or the warp failed), ``"overlap"`` (fraction of the frame
        compared for the registered RMSCD) and ``"identity"`` (bool: not
        resampled).
    """
    ref, tst = check_pair(reference, test, ("reference", "test"))
    M = np.asarray(motion, np.float64).reshape(3, 3)
    h, w = ref.shape[:2]
    rv = ~border_mask(ref) if reference_valid is None else check_mask(reference_valid, ref.shape,
                                                                      "reference_valid")
    tv = ~border_mask(tst) if test_valid is None else check_mask(test_valid, tst.shape,
                                                                 "test_valid")
    k = np.ones((2 * int(erode_px) + 1,) * 2, np.uint8)

    def eroded(m):
        return cv2.erode(m.astype(np.uint8), k, borderType=cv2.BORDER_CONSTANT,
                         borderValue=1) > 0 if erode_px > 0 else m

    def measure(a, b, m):
        if m.sum() < max(1, min_overlap * h * w):
            return math.nan
        return rmscd(a, b, m)

    unreg_mask = eroded(rv & tv)
    unreg = measure(ref, tst, unreg_mask)
    out = {"unregistered": unreg}
    pts = np.array([[x, y, 1.0] for y in (0, (h - 1) / 2, h - 1) for x in (0, (w - 1) / 2, w - 1)]).T
    if not np.all(np.isfinite(M)):
        return {**out, "registered": math.nan, "overlap": 0.0, "identity": False}
    q = M @ pts
    with np.errstate(divide="ignore", invalid="ignore"):
        moved = np.hypot(*(q[:2] / q[2] - pts[:2]))
    if np.all(np.isfinite(moved)) and float(moved.max()) <= IDENTITY_PX:
        return {**out, "registered": unreg, "overlap": float(unreg_mask.mean()), "identity": True}
    flags = cv2.WARP_INVERSE_MAP
    try:
        reg = cv2.warpPerspective(np.ascontiguousarray(tst), M, (w, h),
                                  flags=cv2.INTER_LINEAR | flags,
                                  borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        cover = cv2.warpPerspective(tv.astype(np.uint8) * 255, M, (w, h),
                                    flags=cv2.INTER_NEAREST | flags,
                                    borderMode=cv2.BORDER_CONSTANT, borderValue=0) > 0
    except cv2.error:
        return {**out, "registered": math.nan, "overlap": 0.0, "identity": False}
    reg_mask = eroded(rv & cover)
    return {**out, "registered": measure(ref, reg, reg_mask), "overlap": float(reg_mask.mean()),
            "identity": False}


def _opt_array(x, n, name):
    if x is None:
        return None
    arr = np.asarray(x, dtype=np.float64).reshape(-1)
    if arr.size != n:
        raise InputError(f"{name} has {arr.size} entries for {n} registration attempts")
    return arr


def registration_stats(pairs_or_values, *, succeeded=None, unregistered=None,
                       corner_errors=None, corner_tol: float = CORNER_TOL_PX,
                       already_registered=None, mask=None) -> dict:
    """Mean RMSCD, its variability and the reliability of a set of registrations.

    Definitions (the paper's), over the N registration *attempts*:

    * an attempt **succeeded** when the fit returned a registered frame: its
      RMSCD is finite and ``succeeded[i]`` (if given) is True;
    * ``mean_rmscd`` = mean RMSCD over the succeeded attempts;
    * ``variability`` = population standard deviation (ddof = 0) of the same
      RMSCD values;
    * ``reliability`` = correct / attempted, where **correct** is decided by
      the first criterion whose data are given:

      1. ground truth -- ``corner_errors``: correct = succeeded and mean
         corner error (see :func:`corner_error`) ``< corner_tol`` (2 px);
      2. no ground truth -- ``unregistered`` (RMSCD of the identity alignment,
         i.e. reference vs. the *unwarped* test frame): correct = succeeded and
         ``RMSCD_registered <= RMSCD_unregistered`` (registering did not make
         the alignment worse than doing nothing);
      3. neither -- correct = succeeded, and a flag says that reliability then
         only counts successful fits;

    * an attempt on a pair that was **already registered**
      (``already_registered[i]``: the frames were aligned before any warp,
      e.g. a steady camera) is correctly registered whatever the fit said --
      leaving aligned frames as they are is the right registration.  It counts
      as succeeded; its RMSCD is the unregistered one when no registered value
      is given.

    Parameters
    ----------
    pairs_or_values : iterable
        Either RMSCD values (float per attempt; NaN marks a failed attempt) or
        tuples ``(reference, registered)`` / ``(reference, registered,
        unregistered_test)`` of frames, streamed; ``registered=None`` marks a
        failed attempt. With 3-tuples the unregistered RMSCD (criterion 2) is
        computed from ``unregistered_test``.
    succeeded : (N,) bool array-like, optional
        Fit success per attempt (ANDed with "RMSCD is finite").
    unregistered : (N,) array-like, optional
        RMSCD of the identity alignment per attempt (criterion 2; NaN =
        unknown, counted as incorrect).
    corner_errors : (N,) array-like, optional
        Mean corner error in pixels per attempt (criterion 1; NaN = unknown,
        counted as incorrect).
    corner_tol : float
        Criterion 1 threshold, pixels (default :data:`CORNER_TOL_PX` = 2).
    already_registered : (N,) bool array-like, optional
        Pairs aligned before registration (counted correct, see above).
    mask : None, "auto" or (H, W) bool array
        Pixels compared when frames are given (see :func:`rmscd`).

    Returns
    -------
    dict
        ``"mean_rmscd"`` (float or None if nothing succeeded, intensity units),
        ``"variability"`` (float or None), ``"reliability"`` (float in [0, 1]),
        ``"attempted"``, ``"succeeded"``, ``"correct"``, ``"already_registered"`` (ints),
        ``"criterion"`` (str: ``"corner_error < 2 px"``,
        ``"rmscd <= unregistered"`` or ``"fit succeeded"``),
        ``"rmscd"`` ((N,) float64, NaN where failed), ``"correct_mask"``
        ((N,) bool) and ``"flags"`` (list of str).

    Raises
    ------
    InputError
        No attempts, or arrays whose length differs from the number of attempts.
    """
    values, unreg = [], []
    it = iter(pairs_or_values)
    first = next(it, None)
    if first is None:
        raise InputError("registration_stats: no registration attempts")
    pairs_mode = isinstance(first, tuple | list) and len(first) in (2, 3) and \
        np.ndim(first[0]) >= 2
    if pairs_mode:
        for i, item in enumerate(_chain(first, it)):
            if not isinstance(item, tuple | list) or len(item) not in (2, 3):
                raise InputError(f"attempt {i}: expected (reference, registered[, "
                                 "unregistered]) frames")
            ref, reg = item[0], item[1]
            values.append(math.nan if reg is None else rmscd(ref, reg, mask))
            if len(item) == 3 and item[2] is not None:
                ref_a = as_frame(ref, "reference")
                unreg.append(rmscd(ref_a, item[2], mask))
            else:
                unreg.append(math.nan)
        vals = np.asarray(values, dtype=np.float64)
        if unregistered is None and np.isfinite(unreg).any():
            unregistered = unreg
    else:
        try:
            vals = np.asarray([first, *it], dtype=np.float64).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise InputError(f"registration_stats: expected RMSCD values or frame "
                             f"pairs ({exc})") from None
    n = vals.size
    ok = np.isfinite(vals)
    if succeeded is not None:
        s = np.asarray(succeeded).reshape(-1)
        if s.size != n:
            raise InputError(f"succeeded has {s.size} entries for {n} registration attempts")
        ok &= s.astype(bool)
    unreg_arr = _opt_array(unregistered, n, "unregistered")
    ce = _opt_array(corner_errors, n, "corner_errors")
    already = np.zeros(n, bool)
    if already_registered is not None:
        already = np.asarray(already_registered).reshape(-1).astype(bool)
        if already.size != n:
            raise InputError(f"already_registered has {already.size} entries for {n} "
                             "registration attempts")
        if unreg_arr is not None:
            vals = np.where(already & ~np.isfinite(vals), unreg_arr, vals)
        ok |= already & np.isfinite(vals)
    flags: list[str] = []
    if ce is not None:
        criterion = f"corner_error < {corner_tol:g} px"
        with np.errstate(invalid="ignore"):
            correct = ok & (ce < corner_tol)
    elif unreg_arr is not None:
        criterion = "rmscd <= unregistered"
        with np.errstate(invalid="ignore"):
            correct = ok & (vals <= unreg_arr)
    else:
        criterion = "fit succeeded"
        correct = ok.copy()
        flags.append("no ground truth and no unregistered RMSCD: reliability counts "
                     "successful fits only")
    correct |= already
    n_ok = int(ok.sum())
    if n_ok == 0:
        flags.append(f"no registration succeeded (0 of {n}): mean RMSCD and "
                     "variability undefined")
        mean = std = None
    else:
        mean = float(vals[ok].mean())
        std = float(vals[ok].std())
    vals = np.where(ok, vals, np.nan)
    return {
        "mean_rmscd": mean,
        "variability": std,
        "reliability": float(correct.sum()) / n,
        "attempted": n,
        "succeeded": n_ok,
        "correct": int(correct.sum()),
        "criterion": criterion,
        "rmscd": vals,
        "correct_mask": correct,
        "already_registered": int(already.sum()),
        "flags": flags,
    }


def _chain(first, it):
    yield first
    yield from it
