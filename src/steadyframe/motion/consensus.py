"""Background motion by spatially spread consensus (moving-object rejection).

The aerial-surveillance paper drops matches whose motion departs from the
dominant one by a fixed threshold, assuming moving objects are fast.  Taking
the *dominant* motion to be the most common displacement fails exactly when a
textured object carries most of the features: the object becomes "dominant"
and the background is dropped.  :func:`background_consensus` instead looks for
the motion whose support is **spread over the most of the frame**, and keeps
to it from frame to frame:

1. **Hypotheses** come from random minimal samples (one pair for translation,
   two for the other models, solved in closed form as a translation, a
   rotation + translation, or a similarity), the best few refined by
   weighted least squares (local optimisation, see step 5).
2. **Spread score.** The frame is cut into about :data:`GRID_CELLS`
   near-square cells (by the pairs' previous-frame positions); a cell adds its
   inlier count, capped at :data:`CELL_CAP`, times the inliers' mean fit
   weight ``(1 - (r / threshold)**2)**2`` (Tukey's biweight).  A compact
   object with many features cannot outvote a background seen all over the
   frame, and a compromise passing loosely near two motions scores below a
   motion fit closely.
3. **Two motions.** The best-spread motion A, then the best one B among the
   pairs A leaves out.  When B is a rival (its own pairs, scoring at least
   :data:`RIVAL_SHARE` of A), the evidence that A (not B) is the
   background is ``log(score_A / score_B)`` plus, given the camera's recent
   motion, up to :data:`PRIOR_WEIGHT` for A being the closer of the two to it.
4. **Over frames** (with a :class:`MotionPrior`): the object's motion relative
   to the background is remembered, so the next frame's pair of motions is
   labelled consistently whatever the camera's jitter, and the evidence adds
   up (capped at :data:`MAX_EVIDENCE`): a few frames where the object looks as
   spread as the background do not flip the decision.
   Where the object's pairs ended up last frame (the grid cells, when they
   form a compact block) adds up to :data:`REGION_WEIGHT` for the motion whose
   pairs lie outside them: a background seen in only a few places this frame
   does not lose to the object for covering fewer cells.
5. **A slowing object.** While a compact object is tracked, the threshold
   follows its relative speed (at most :data:`SPEED_SHARE` of it, at least
   :data:`NOISE_FLOOR` times the match noise measured on the background's own
   pairs), so an object that slows down does not fall inside the threshold and
   pull the fit towards itself; it is not forgotten while the winner still
   leaves out many pairs, but its evidence fades (:data:`EVIDENCE_DECAY`) and
   its place counts only for :data:`_REGION_FRESH` frames.  A rival reaching
   across the frame (a road or a lawn nearer than the rest, with parallax) is
   not taken for a compact object.
6. The winner is refit with the caller's motion model by a few rounds of
   least squares weighted by the biweight of the residual (a redescending
   weight settles on the winner's motion, where refitting on a growing inlier
   set would drift to a compromise with a slow object), and the pairs within
   ``threshold`` of that fit, and within :data:`MASK_SIGMAS` of the match
   noise of its pairs, are kept (stray tracks at an object's edges otherwise
   bias the fit).

The threshold is a residual from one camera motion, so rotation and zoom need
no allowance in it.  It must stay above the match noise and below about two
thirds of the relative speed of the objects to be rejected: from half that
speed on, a compromise motion fits the background and the object alike (on
the rendered clips of the tests, 2 px rejects objects from 3 px/frame, 3 px
from 4 px/frame).
"""

from __future__ import annotations

import math
from collections import deque
from typing import NamedTuple

import numpy as np

from .models import MODELS, _points
from .ransac import _sample_indices

__all__ = ["background_consensus", "Consensus", "MotionPrior", "motion_prior", "grid_shape",
           "GRID_CELLS", "CELL_CAP", "RIVAL_SHARE", "PRIOR_WEIGHT", "MAX_EVIDENCE", "HYPOTHESES"]

#: About this many grid cells cover the frame (their shape follows its aspect).
GRID_CELLS = 48
#: A cell contributes at most this many inliers to a hypothesis' score.
CELL_CAP = 2
#: A second motion scoring below this fraction of the first is no rival (the
#: first is the background).
RIVAL_SHARE = 0.25
_RIVAL_MIN_PAIRS = 6
#: Largest evidence (log score ratio) the camera's recent motion adds for the
#: motion closer to it: it decides between motions of about equal spread only.
PRIOR_WEIGHT = 0.2
#: Evidence kept across frames is capped here (a wrong decision can recover).
MAX_EVIDENCE = 2.0
#: While an object is tracked the threshold is at most this fraction of its
#: speed relative to the background (median over its own pairs, px/frame) ...
SPEED_SHARE = 0.3
#: ... and at least this fraction of the caller's threshold before the match
#: noise is known, then :data:`NOISE_FLOOR` times the noise's sigma (px).
MIN_THRESHOLD_SHARE = 0.25
NOISE_FLOOR = 3.0
#: Per frame in which a tracked object is no rival, its evidence is scaled by this.
EVIDENCE_DECAY = 0.8
#: The object's place counts only this many frames after it was last a rival.
_REGION_FRESH = 2
#: Evidence (log-odds) for the background added by where the tracked object was:
#: the difference between the shares of the two motions' own pairs lying in
#: the grid cells the object's pairs ended in last frame.
REGION_WEIGHT = 2.0
#: A region whose bounding box is larger than this share of the grid, or
#: which fills less than MIN_FILL of that box, is not taken for an object's.
MAX_REGION = 0.6
MIN_FILL = 0.6
#: Pairs farther than this many sigmas of the match noise from the background
#: motion are not kept (when that is inside the threshold).
MASK_SIGMAS = 4.0
#: Frames without a second motion after which a tracked object is forgotten.
_FORGET_AFTER = 3
#: Minimal samples drawn per call.
HYPOTHESES = 256
#: The best-scoring minimal hypotheses refined by least squares (local optimisation).
_LOCAL_OPT = 5
#: Hypotheses are searched on at most this many pairs (a random subset).
_MAX_SEARCHED = 600
#: Weighted least-squares rounds of the final refit.
_REFIT_ROUNDS = 3
#: Two-point samples closer than this fraction of the frame diagonal are skipped
#: (their angle and scale are ill-conditioned).
_MIN_SEPARATION = 0.03


class Consensus(NamedTuple):
    """What :func:`background_consensus` found.

    mask : (N,) bool
        Pairs moving with the background motion (always False for non-finite
        pairs).
    matrix : (3, 3) float64 or None
        The background motion (the caller's model refit on ``mask``), None
        when nothing could be decided (then ``mask`` keeps every finite pair).
    score : float
        The winner's spread score (per cell: at most ``CELL_CAP`` inliers,
        each weighted by how well it fits).
    rival_score : float
        The other motion's score (0 when there is none).
    evidence : float
        Log-odds that the winner, not the other motion, is the background
        (this frame's and, with a :class:`MotionPrior`, earlier frames'); 0
        when there was no other motion.
    """

    mask: np.ndarray
    matrix: np.ndarray | None
    score: float
    rival_score: float
    evidence: float


def grid_shape(size, cells: int = GRID_CELLS) -> tuple[int, int]:
    """(columns, rows) of about ``cells`` near-square cells over a ``(w, h)`` area."""
    w, h = max(float(size[0]), 1.0), max(float(size[1]), 1.0)
    long_side = max(1, int(round(math.sqrt(cells * max(w, h) / min(w, h)))))
    short_side = max(1, int(round(cells / long_side)))
    return (long_side, short_side) if w >= h else (short_side, long_side)


def motion_prior(recent) -> np.ndarray | None:
    """The camera's recent frame-to-frame motion: element-wise median of ``recent``.

    ``recent`` is a sequence of 3x3 motions (oldest first, e.g. the last five
    accepted ones); None or empty gives None, as do non-finite medians.
    """
    if recent is None:
        return None
    mats = [np.asarray(m, np.float64) for m in recent if m is not None]
    mats = [m for m in mats if m.shape == (3, 3) and np.isfinite(m).all()]
    if not mats:
        return None
    m = np.median(np.stack(mats), axis=0)
    if not np.isfinite(m).all() or abs(m[2, 2]) < 1e-12:
        return None
    return m / m[2, 2]


class MotionPrior:
    """What moving-object rejection remembers between the frames of one stream.

    ``recent`` is the sequence the caller appends the camera's accepted
    frame-to-frame motions to (e.g. a ``deque(maxlen=5)``; it is read, never
    modified; default an own empty one, see :meth:`push`).  :attr:`motion`
    is their element-wise median.  :func:`background_consensus` keeps here the
    tracked object's motion relative to the background (``relative``), its
    speed and the grid cells it was last seen in (``speed``, ``cells``), the
    match noise of the background's pairs (``noise``, sigma in px) and the
    evidence gathered so far; :meth:`reset` forgets everything (at a cut, or a new
    stream).
    """

    def __init__(self, recent=None, length: int = 5):
        self._own = recent is None
        self.recent = deque(maxlen=length) if recent is None else recent
        self.noise = math.inf
        self.forget()

    def reset(self) -> None:
        """Forget the tracked object (and the motions, when this prior owns them)."""
        if self._own:
            self.recent.clear()
        self.noise = math.inf
        self.forget()

    def forget(self) -> None:
        """Forget the tracked object (its motion, speed, place and evidence); keep the rest."""
        self.relative: np.ndarray | None = None
        self.cells: np.ndarray | None = None
        self.stale = 0
        self.speed = math.inf
        self.evidence = 0.0
        self.misses = 0

    def push(self, motion) -> None:
        """Record an accepted camera motion (only for a prior that owns its motions)."""
        if not self._own:
            raise ValueError("this MotionPrior reads the caller's motions; append to those")
        self.recent.append(np.asarray(motion, np.float64))

    @property
    def motion(self) -> np.ndarray | None:
        """The camera's recent frame-to-frame motion (:func:`motion_prior`), or None."""
        return motion_prior(self.recent)


def _as_prior(prior):
    """(camera motion or None, MotionPrior or None) from the ``prior`` argument."""
    if prior is None:
        return None, None
    if isinstance(prior, MotionPrior):
        return prior.motion, prior
    if isinstance(prior, np.ndarray) and prior.shape == (3, 3):
        m = prior.astype(np.float64)
        return (m if np.isfinite(m).all() else None), None
    return motion_prior(prior), None


def _noise_sigma(residuals: np.ndarray) -> float:
    """Per-axis sigma of Gaussian match noise from 2-D residual lengths (their median is 1.18 sigma)."""
    return float(np.median(residuals)) / 1.18


def _region(cells: np.ndarray, n_cells: int, cols: int) -> np.ndarray | None:
    """Grid cells holding two or more of ``cells`` (bool, ``n_cells``), or None
    when they are not a compact object's: they reach across the frame from one edge to the
    opposite one (a nearer part of the scene, a road or a lawn, moving with
    parallax), their bounding box covers more than :data:`MAX_REGION` of the
    grid, or they fill less than :data:`MIN_FILL` of it (pairs scattered over
    the frame, as a background seen in a few places is)."""
    if cells.size == 0:
        return None
    counts = np.bincount(cells, minlength=n_cells)
    m = counts >= 2  # a stray pair does not make a cell the object's
    if not m.any():
        return None
    r, c = np.divmod(np.flatnonzero(m), cols)
    rows = n_cells // cols
    if (c.min() == 0 and c.max() == cols - 1) or (r.min() == 0 and r.max() == rows - 1):
        return None  # across the whole frame: part of the scene (nearer, with parallax)
    box = (r.max() - r.min() + 1) * (c.max() - c.min() + 1)
    if box > MAX_REGION * n_cells or m.sum() < MIN_FILL * box:
        return None
    return m


def _hypotheses(kind: str, s: np.ndarray, d: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """(K, 3, 3) closed-form motions of minimal samples ``idx`` (K, 1 or 2)."""
    k = idx.shape[0]
    H = np.tile(np.eye(3), (k, 1, 1))
    if kind == "translation":
        H[:, :2, 2] = d[idx[:, 0]] - s[idx[:, 0]]
        return H
    p1, p2 = s[idx[:, 0]], s[idx[:, 1]]
    q1, q2 = d[idx[:, 0]], d[idx[:, 1]]
    dp = (p2[:, 0] - p1[:, 0]) + 1j * (p2[:, 1] - p1[:, 1])
    dq = (q2[:, 0] - q1[:, 0]) + 1j * (q2[:, 1] - q1[:, 1])
    z = dq / dp
    if kind == "rigid":
        z = z / np.abs(z)
    a, b = z.real, z.imag
    H[:, 0, 0], H[:, 0, 1], H[:, 1, 0], H[:, 1, 1] = a, -b, b, a
    pc, qc = 0.5 * (p1 + p2), 0.5 * (q1 + q2)
    H[:, 0, 2] = qc[:, 0] - (a * pc[:, 0] - b * pc[:, 1])
    H[:, 1, 2] = qc[:, 1] - (b * pc[:, 0] + a * pc[:, 1])
    return H


def _residuals(M, vs, vd) -> np.ndarray:
    """Transfer error of each pair under the 3x3 motion ``M`` (inf where undefined)."""
    p = vs @ M[:2, :2].T + M[:2, 2]
    z = vs @ M[2, :2] + M[2, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.hypot(p[:, 0] / z - vd[:, 0], p[:, 1] / z - vd[:, 1])
    return np.where(np.isfinite(r), r, np.inf)


def _relative(M, base) -> np.ndarray:
    """``M`` relative to ``base``: the map from ``base``'s predictions to ``M``'s."""
    return M @ np.linalg.inv(base)


def _corner_deviation(A: np.ndarray, B: np.ndarray, box) -> float:
    """Largest distance between the corners of ``box`` (x0, y0, x1, y1) mapped by A and by B."""
    x0, y0, x1, y1 = box
    c = np.array([[x0, y0, 1.0], [x1, y0, 1.0], [x0, y1, 1.0], [x1, y1, 1.0]]).T
    pa, pb = A @ c, B @ c
    if not (np.all(np.abs(pa[2]) > 1e-12) and np.all(np.abs(pb[2]) > 1e-12)):
        return math.inf
    diff = pa[:2] / pa[2] - pb[:2] / pb[2]
    return float(np.hypot(diff[0], diff[1]).max())


def _score(H, vs, vd, threshold, onehot):
    """Spread scores, inlier counts and masks of hypotheses ``H`` (K, 3, 3).

    A pair within ``threshold`` weighs ``1 - (r / threshold)**2`` (a pair fit
    exactly counts 1, one at the threshold 0); a cell contributes its mean
    weight times its inlier count capped at :data:`CELL_CAP`.  The weighting
    keeps a hypothesis that fits one motion well ahead of a "chimera" passing
    near two motions (which holds pairs of both, but loosely).
    """
    h = H.astype(np.float32)
    x, y = vs[:, 0].astype(np.float32), vs[:, 1].astype(np.float32)
    ex = h[:, 0, 0, None] * x + (h[:, 0, 1, None] * y + (h[:, 0, 2, None] - vd[:, 0].astype(np.float32)))
    ey = h[:, 1, 0, None] * x + (h[:, 1, 1, None] * y + (h[:, 1, 2, None] - vd[:, 1].astype(np.float32)))
    q = (ex * ex + ey * ey) * np.float32(1.0 / (threshold * threshold))  # (r / threshold)**2
    inl = q <= 1.0
    w = np.maximum(1.0 - q, 0.0)
    w *= w
    n_c = inl.astype(np.float32) @ onehot
    w_c = w @ onehot
    score = (np.minimum(n_c, CELL_CAP) * (w_c / np.maximum(n_c, 1.0))).sum(axis=1)
    return score, inl.sum(axis=1), inl


def _settle(model_cls, M, vs, vd, threshold, rounds: int = _REFIT_ROUNDS) -> np.ndarray:
    """``M`` refined by weighted least squares (Tukey's biweight of the residual).

    A redescending weight lets the fit settle on the nearest motion the pairs
    follow closely, where refitting on a growing inlier set would drift to a
    compromise between the background and a slow object.  Returns ``M`` as
    it is when a round cannot be fit.
    """
    m = np.asarray(M, np.float64)
    for _ in range(rounds):
        r = _residuals(m, vs, vd)
        w = np.where(r <= threshold, (1.0 - (r / threshold) ** 2) ** 2, 0.0)
        if np.count_nonzero(w) < max(model_cls.min_samples, 2):
            break
        fit = model_cls.from_estimate(vs, vd, weights=w)
        if not fit:
            break
        m = np.asarray(fit.matrix, np.float64)
    return m


def _best_motion(kind_cls, kind, vs, vd, pool, threshold, onehot, want, min_sep, rng):
    """Best hypothesis sampled from the pairs ``pool`` and scored on them, locally optimised.

    Returns ``(matrix, score)`` with the score over ``pool`` only, or
    ``(None, 0.0)`` when no usable sample exists.
    """
    ps, pd = vs[pool], vd[pool]
    np_ = ps.shape[0]
    n_min = 1 if kind == "translation" else 2
    if np_ < n_min + 1:
        return None, 0.0
    if n_min == 1:
        idx = rng.integers(0, np_, size=(min(want, np_), 1))
    else:
        idx = _sample_indices(rng, np_, 2, 2 * want)
        sep = np.hypot(*(ps[idx[:, 0]] - ps[idx[:, 1]]).T)
        idx = idx[sep >= min_sep][:want]
        if idx.shape[0] == 0:
            return None, 0.0
    H = _hypotheses(kind, ps, pd, idx)
    H = H[np.isfinite(H).all(axis=(1, 2))]
    if H.shape[0] == 0:
        return None, 0.0
    oh = onehot[pool]
    score, count, inl = _score(H, ps, pd, threshold, oh)
    order = np.lexsort((-count, -score))[:_LOCAL_OPT]
    best_m, best_s = None, -1.0
    for k in order:
        m = _settle(kind_cls, H[k], ps, pd, threshold)
        s_k = float(_score(m[None], ps, pd, threshold, oh)[0][0])
        if s_k < score[k]:
            m, s_k = H[k], float(score[k])
        if s_k > best_s:
            best_m, best_s = m, s_k
    return best_m, best_s


def background_consensus(src, dst, threshold: float, *, model: str = "similarity",
                         prior=None, frame_size=None, hypotheses: int = HYPOTHESES,
                         rng=None) -> Consensus:
    """The background's motion and the pairs that follow it (see the module docstring).

    Parameters
    ----------
    src, dst : (N, 2) array-like
        Pairs (previous frame, current frame), x-y; non-finite rows are ignored.
    threshold : float
        Residual (pixels) under which a pair moves with a motion; ``<= 0``
        keeps every finite pair (and decides nothing).
    model : str
        The motion model refit on the winner's support (a name in
        :data:`~steadyframe.motion.models.MODELS`).  Hypotheses are
        translations for ``translation``, rotations + translations for
        ``rigid``, similarities otherwise.
    prior : MotionPrior, (3, 3) array-like, sequence of (3, 3), or None
        The camera's recent frame-to-frame motion: a (3, 3) motion, recent
        motions (their median is taken), or a :class:`MotionPrior` (the median
        of its motions, and the object tracked over the last frames, updated
        by this call).  None: the spread alone decides.
    frame_size : (width, height), optional
        Area the grid covers; default the bounding box of the finite ``src``.
    hypotheses : int
        Minimal samples drawn per motion searched (two motions are searched).
    rng : numpy Generator, int seed or None

    Returns
    -------
    Consensus
        Never raises on bad data: too few finite pairs, or no usable sample,
        give ``matrix=None`` and the finite mask.
    """
    s = _points(src)
    d = _points(dst)
    if s.shape != d.shape:
        raise ValueError(f"src {s.shape} and dst {d.shape} differ")
    model_cls = MODELS.get(model)
    ok = np.isfinite(s).all(axis=1) & np.isfinite(d).all(axis=1)
    undecided = Consensus(ok, None, 0.0, 0.0, 0.0)
    kind = model if model in ("translation", "rigid") else "similarity"
    kind_cls = MODELS.get(kind)
    vidx = np.flatnonzero(ok)
    nv = vidx.size
    if threshold <= 0 or nv < 3:
        return undecided
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    vs, vd = s[vidx], d[vidx]
    P, state = _as_prior(prior)

    # grid cells of the previous-frame positions
    if frame_size is not None:
        x0, y0, x1, y1 = 0.0, 0.0, float(frame_size[0]), float(frame_size[1])
    else:
        x0, y0 = vs.min(axis=0)
        x1, y1 = vs.max(axis=0)
    span_x, span_y = max(x1 - x0, 1.0), max(y1 - y0, 1.0)
    box = (x0, y0, x1, y1)
    if (state is not None and state.relative is not None and state.cells is not None
            and math.isfinite(state.speed)):
        # a tracked compact object that slows down would fall within the
        # threshold and pull the fit towards itself: the threshold follows its
        # relative speed
        floor = MIN_THRESHOLD_SHARE * threshold
        if math.isfinite(state.noise):
            floor = max(NOISE_FLOOR * state.noise, 0.05 * threshold)
        threshold = min(threshold, max(floor, SPEED_SHARE * state.speed))
    cols, rows = grid_shape((span_x, span_y), GRID_CELLS)
    cx = np.clip(((vs[:, 0] - x0) * (cols / span_x)).astype(np.intp), 0, cols - 1)
    cy = np.clip(((vs[:, 1] - y0) * (rows / span_y)).astype(np.intp), 0, rows - 1)
    onehot = np.zeros((nv, cols * rows), np.float32)
    cell = cy * cols + cx
    onehot[np.arange(nv), cell] = 1.0
    dcx = np.clip(((vd[:, 0] - x0) * (cols / span_x)).astype(np.intp), 0, cols - 1)
    dcy = np.clip(((vd[:, 1] - y0) * (rows / span_y)).astype(np.intp), 0, rows - 1)
    dst_cell = dcy * cols + dcx
    n_cells = cols * rows
    want = max(int(hypotheses), 1)
    min_sep = _MIN_SEPARATION * math.hypot(span_x, span_y)
    # hypotheses are searched on a random subset of a large set of pairs;
    # motions are compared on all of them
    search = (np.sort(rng.choice(nv, _MAX_SEARCHED, replace=False)) if nv > _MAX_SEARCHED
              else np.arange(nv))

    # the best-spread motion, then the best one among the pairs it leaves out
    A, _ = _best_motion(kind_cls, kind, vs, vd, search, threshold, onehot, want, min_sep, rng)
    if A is None:
        return undecided
    sa, _, inl_a = _score(A[None], vs, vd, threshold, onehot)
    rest = search[~inl_a[0][search]]
    B, sb, inl_b = None, np.zeros(1), None
    if rest.size >= 3:
        B, _ = _best_motion(kind_cls, kind, vs, vd, rest, threshold, onehot, want, min_sep, rng)
        if B is not None:
            sb, _, inl_b = _score(B[None], vs, vd, threshold, onehot)
            # a second motion must be mostly its own pairs, not a variant of the
            # first, and hold a real share of the frame (not a few stray matches)
            n_b = np.count_nonzero(inl_b[0])
            if (np.count_nonzero(inl_b[0] & inl_a[0]) >= 0.5 * max(n_b, 1) or n_b < _RIVAL_MIN_PAIRS
                    or sb[0] < RIVAL_SHARE * sa[0]):
                B = None
    winner, win_s, other_s, evidence = A, float(sa[0]), 0.0, 0.0
    if B is None:
        if state is not None:
            left = ~inl_a[0]
            if state.relative is not None and np.count_nonzero(left) >= max(_RIVAL_MIN_PAIRS, 0.1 * nv):
                # the tracked object is still there, too slow or too small to
                # be a rival this frame: it is not forgotten, and its speed is
                # what the pairs the winner leaves out still move by
                state.speed = float(np.median(_residuals(A, vs[left], vd[left])))
                # what was learnt about it grows old
                state.evidence *= EVIDENCE_DECAY
                state.stale += 1
            else:
                state.misses += 1
                if state.misses >= _FORGET_AFTER:
                    state.forget()
    else:
        score_a, score_b = float(sa[0]), float(sb[0])
        e = math.log(max(score_a, 1e-9) / max(score_b, 1e-9))
        if P is not None:
            dev_a, dev_b = _corner_deviation(A, P, box), _corner_deviation(B, P, box)
            if math.isfinite(dev_a) and math.isfinite(dev_b):
                e += PRIOR_WEIGHT * math.tanh((dev_b - dev_a) / threshold)
        # the labelling "A is the background" continues the tracked object when
        # B moves relative to A as the object moved relative to the background
        same = None
        if state is not None and state.relative is not None:
            dev_ab = _corner_deviation(_relative(B, A), state.relative, box)
            dev_ba = _corner_deviation(_relative(A, B), state.relative, box)
            if min(dev_ab, dev_ba) < 0.5 * max(dev_ab, dev_ba):
                same = dev_ab < dev_ba
        if same is not None:
            e += state.evidence if same else -state.evidence
        own_a, own_b = inl_a[0] & ~inl_b[0], inl_b[0] & ~inl_a[0]  # each motion's own pairs
        if (state is not None and state.cells is not None and state.cells.shape == (n_cells,)
                and state.stale <= _REGION_FRESH):
            # pairs where the tracked object was are the object's
            if own_a.any() and own_b.any():
                e += REGION_WEIGHT * (float(state.cells[cell[own_b]].mean())
                                      - float(state.cells[cell[own_a]].mean()))
        if e >= 0:
            winner, win_s, other_s, loser = A, score_a, score_b, B
        else:
            winner, win_s, other_s, loser = B, score_b, score_a, A
        evidence = abs(e)
        if state is not None:
            state.relative = _relative(loser, winner)
            state.evidence = min(evidence, MAX_EVIDENCE)
            state.misses = 0
            own, mine = (own_b, own_a) if loser is B else (own_a, own_b)
            state.speed = (float(np.median(_residuals(winner, vs[own], vd[own]))) if own.any()
                           else math.inf)
            state.cells = _region(dst_cell[own], n_cells, cols)
            state.stale = 0
            # the match noise, from the winner's own pairs: how low the
            # threshold may follow the object
            if np.count_nonzero(mine) >= _RIVAL_MIN_PAIRS:
                state.noise = _noise_sigma(_residuals(winner, vs[mine], vd[mine]))

    # refit with the caller's model (weighted least squares settling on the
    # winner's motion, not drifting towards a compromise with a slow object)
    matrix = _settle(model_cls, winner, vs, vd, threshold)
    r = _residuals(matrix, vs, vd)
    mask_v = r <= threshold
    if np.count_nonzero(mask_v) >= max(_RIVAL_MIN_PAIRS, 2 * model_cls.min_samples):
        # the pairs kept are those within a few sigmas of the match noise, where
        # that is inside the threshold: stray tracks (at an object's edges)
        # then do not bias the fit
        band = max(MASK_SIGMAS * _noise_sigma(r[mask_v]), 0.1 * threshold)
        if band < threshold:
            matrix = _settle(model_cls, matrix, vs, vd, band)
            mask_v = _residuals(matrix, vs, vd) <= band
    mask = np.zeros(len(s), bool)
    mask[vidx] = mask_v
    return Consensus(mask, matrix, win_s, other_s, evidence)
