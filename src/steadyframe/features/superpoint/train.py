"""Self-supervised SuperPoint training, compact (DeTone et al. 2018, the mine-rescue paper).

Three stages, all on small grey crops (default 120 x 160), nothing downloaded:

1. **MagicPoint** (``--magic-steps``): the detector alone on synthetic shapes
   drawn with OpenCV (lines, polygons, checkerboards, stars, with distractor
   ellipses and noise) whose corners are known exactly; each image is also
   warped by a random homography.  Loss: 65-way cross-entropy per 8x8 cell.
2. **Homographic adaptation** (``--adapt-images``, ``--adapt-warps``): the
   MagicPoint detector is run on many random homographies of real
   photographs (:mod:`steadyframe.bench.photos`, only the ``TRAIN_PHOTOS``),
   the heatmaps are un-warped and averaged, and the NMS'd maxima become
   pseudo ground-truth keypoints.
3. **Joint training** (``--joint-steps``): detector + descriptor on pairs
   (image, homography-warped image), half synthetic (exact corners), half
   real crops (pseudo-labels).  Descriptor loss: the paper's dense hinge loss
   over cell pairs (positive when the warped cell centre lies within 8 px,
   margins 1 and 0.2, positives weighted 250).

With ``--teacher aliked-n16`` (needs the ``aliked`` channel's packages),
stages 1 and 2 give way to a pretrained teacher (:mod:`._teacher`): its
keypoints on real crops are the detector labels, its descriptors are
distillation targets, and the descriptor loss is an InfoNCE over cells
instead of the hinge loss.  A quarter of each batch stays synthetic shapes.

Run as ``python -m steadyframe.features.superpoint.train --out FILE``; it
writes an fp16 state dict in MagicLeap's key layout (loadable with
``weights=FILE``) and a JSON log beside it.  ``TEST_PHOTOS`` are held out for
evaluation and never used here.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import cv2
import numpy as np

__all__ = ["TRAIN_PHOTOS", "TEST_PHOTOS", "synthetic_shapes", "random_homography", "load_user_grey", "main"]

#: Photographs used for homographic adaptation and joint training.
TRAIN_PHOTOS = ("brick", "grass", "gravel", "moon", "retina", "coins", "text", "page",
                "immunohistochemistry", "cell", "hubble_deep_field")
#: Held out: evaluation only (docs/superpoint.md, benchmarks/superpoint.py).
TEST_PHOTOS = ("astronaut", "coffee", "chelsea", "rocket", "camera", "motorcycle_left", "motorcycle_right")


# --------------------------------------------------------------------------- synthetic shapes


def _background(rng, h, w):
    img = np.full((h, w), rng.integers(0, 256), np.float32)
    noise = rng.normal(0, 1, (h // 8 + 1, w // 8 + 1)).astype(np.float32)
    noise = cv2.resize(noise, (w, h), interpolation=cv2.INTER_CUBIC) * rng.uniform(0, 40)
    return np.clip(img + noise, 0, 255)


def _colour(rng, bg):
    # a colour that contrasts with the local background
    c = int(rng.integers(0, 256))
    while abs(c - bg) < 40:
        c = int(rng.integers(0, 256))
    return c


def _pts_inside(p, h, w):
    p = np.asarray(p, np.float64).reshape(-1, 2)
    ok = (p[:, 0] >= 0) & (p[:, 0] <= w - 1) & (p[:, 1] >= 0) & (p[:, 1] <= h - 1)
    return p[ok]


def _draw_lines(img, rng):
    h, w = img.shape
    pts = []
    for _ in range(rng.integers(1, 6)):
        a = rng.uniform([0, 0], [w, h])
        b = rng.uniform([0, 0], [w, h])
        if np.linalg.norm(a - b) < 15:
            continue
        cv2.line(img, tuple(int(v) for v in a), tuple(int(v) for v in b),
                 _colour(rng, img.mean()), int(rng.integers(1, 4)), cv2.LINE_AA)
        pts += [np.round(a), np.round(b)]
    return pts


def _draw_polygon(img, rng):
    h, w = img.shape
    n = int(rng.integers(3, 6))
    c = rng.uniform([0.2 * w, 0.2 * h], [0.8 * w, 0.8 * h])
    r = rng.uniform(12, min(h, w) / 2.5)
    ang = np.sort(rng.uniform(0, 2 * np.pi, n))
    if np.min(np.diff(np.r_[ang, ang[0] + 2 * np.pi])) < 0.5:
        return []
    p = np.round(c + np.c_[np.cos(ang), np.sin(ang)] * r * rng.uniform(0.6, 1.0, (n, 1)))
    cv2.fillPoly(img, [p.astype(np.int32)], _colour(rng, img.mean()), cv2.LINE_AA)
    return list(p)


def _draw_checkerboard(img, rng):
    h, w = img.shape
    rows, cols = int(rng.integers(3, 7)), int(rng.integers(3, 7))
    size = 32
    board = np.zeros((rows * size, cols * size), np.float32)
    c1 = int(rng.integers(0, 100)); c2 = int(rng.integers(156, 256))
    for i in range(rows):
        for j in range(cols):
            board[i * size:(i + 1) * size, j * size:(j + 1) * size] = c1 if (i + j) % 2 else c2
    gx, gy = np.meshgrid(np.arange(cols + 1) * size, np.arange(rows + 1) * size)
    grid = np.c_[gx.ravel(), gy.ravel()].astype(np.float64) - 0.5
    src = np.float32([[-0.5, -0.5], [cols * size - 0.5, -0.5], [cols * size - 0.5, rows * size - 0.5],
                      [-0.5, rows * size - 0.5]])
    bw, bh = rng.uniform(0.4, 1.0) * w, rng.uniform(0.4, 1.0) * h
    x0, y0 = rng.uniform(0, w - bw), rng.uniform(0, h - bh)
    dst = np.float32([[x0, y0], [x0 + bw, y0], [x0 + bw, y0 + bh], [x0, y0 + bh]])
    dst += rng.uniform(-0.15, 0.15, (4, 2)).astype(np.float32) * np.float32([bw, bh])
    H = cv2.getPerspectiveTransform(src, dst)
    mask = cv2.warpPerspective(np.ones_like(board), H, (w, h), flags=cv2.INTER_LINEAR)
    warped = cv2.warpPerspective(board, H, (w, h), flags=cv2.INTER_LINEAR)
    img[:] = img * (1 - mask) + warped
    p = cv2.perspectiveTransform(grid.reshape(-1, 1, 2), H).reshape(-1, 2)
    return list(p)


def _draw_star(img, rng):
    h, w = img.shape
    c = rng.uniform([0.2 * w, 0.2 * h], [0.8 * w, 0.8 * h])
    n = int(rng.integers(3, 7))
    ang = np.sort(rng.uniform(0, 2 * np.pi, n))
    if np.min(np.diff(np.r_[ang, ang[0] + 2 * np.pi])) < 0.4:
        return []
    r = rng.uniform(15, min(h, w) / 2, n)
    ends = np.round(c + np.c_[np.cos(ang), np.sin(ang)] * r[:, None])
    col = _colour(rng, img.mean())
    c = np.round(c)
    for e in ends:
        cv2.line(img, (int(c[0]), int(c[1])), (int(e[0]), int(e[1])), col, int(rng.integers(1, 4)), cv2.LINE_AA)
    return [c] + list(ends)


def _draw_ellipses(img, rng):
    h, w = img.shape
    for _ in range(rng.integers(1, 4)):
        c = (int(rng.uniform(0, w)), int(rng.uniform(0, h)))
        ax = (int(rng.uniform(5, w / 4)), int(rng.uniform(5, h / 4)))
        cv2.ellipse(img, c, ax, float(rng.uniform(0, 180)), 0, 360, _colour(rng, img.mean()), -1, cv2.LINE_AA)
    return []


_SHAPES = (_draw_lines, _draw_polygon, _draw_checkerboard, _draw_star)


def synthetic_shapes(rng, h=120, w=160):
    """One synthetic image (uint8, h x w) and its exact corners (N, 2), x-y."""
    img = _background(rng, h, w)
    if rng.random() < 0.3:
        _draw_ellipses(img, rng)
    pts = []
    for _ in range(int(rng.integers(1, 3))):
        pts += _SHAPES[int(rng.integers(len(_SHAPES)))](img, rng)
    if rng.random() < 0.5:
        img = cv2.GaussianBlur(img, (0, 0), rng.uniform(0.3, 1.2))
    img = img + rng.normal(0, rng.uniform(0, 8), img.shape)
    img = np.clip(img, 0, 255).astype(np.uint8)
    return img, _pts_inside(pts, h, w) if pts else np.zeros((0, 2))


# --------------------------------------------------------------------------- homographies


def random_homography(rng, h, w, *, max_angle=25.0, scale=(0.8, 1.25), persp=0.08, shift=0.15):
    """A random homography of a w x h image about its centre (x-y, 3x3)."""
    c = np.array([(w - 1) / 2, (h - 1) / 2])
    a = math.radians(rng.uniform(-max_angle, max_angle))
    s = math.exp(rng.uniform(math.log(scale[0]), math.log(scale[1])))
    R = np.array([[s * math.cos(a), -s * math.sin(a), 0], [s * math.sin(a), s * math.cos(a), 0], [0, 0, 1]])
    P = np.eye(3)
    P[2, :2] = rng.uniform(-persp, persp, 2) / np.array([w, h])
    T = np.eye(3)
    T[:2, 2] = rng.uniform(-shift, shift, 2) * np.array([w, h])
    C = np.eye(3); C[:2, 2] = c
    Ci = np.eye(3); Ci[:2, 2] = -c
    return T @ C @ P @ R @ Ci


def _warp_points(H, p):
    if len(p) == 0:
        return np.zeros((0, 2))
    q = np.c_[p, np.ones(len(p))] @ H.T
    return q[:, :2] / q[:, 2:3]


def _warp(img, H, h, w):
    out = cv2.warpPerspective(img, H, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    valid = cv2.warpPerspective(np.ones((h, w), np.uint8), H, (w, h), flags=cv2.INTER_NEAREST)
    return out, valid


# --------------------------------------------------------------------------- labels and losses


def _labels(pts, h, w, rng):
    """(Hc, Wc) int64 cell labels 0..63 (pixel in the cell) or 64 (no keypoint)."""
    hc, wc = h // 8, w // 8
    lab = np.full((hc, wc), 64, np.int64)
    if len(pts):
        ij = np.rint(pts).astype(np.int64)
        ok = (ij[:, 0] >= 0) & (ij[:, 0] < w) & (ij[:, 1] >= 0) & (ij[:, 1] < h)
        ij = ij[ok][rng.permutation(int(ok.sum()))]
        for x, y in ij:   # random keypoint wins a shared cell
            lab[y // 8, x // 8] = (y % 8) * 8 + (x % 8)
    return lab


def _one_hot(labels: np.ndarray) -> np.ndarray:
    """(Hc, Wc) cell labels 0..64 -> (65, Hc, Wc) one-hot float32 targets."""
    return np.eye(65, dtype=np.float32)[labels].transpose(2, 0, 1).copy()


def _descriptor_loss(torch, da, db, H, valid_b, h, w, pos_margin=1.0, neg_margin=0.2, lambda_d=250.0):
    """Dense hinge loss over all cell pairs of one pair (DeTone et al. eq. 5)."""
    import torch.nn.functional as F

    hc, wc = h // 8, w // 8
    ys, xs = np.mgrid[0:hc, 0:wc]
    centres = np.c_[xs.ravel() * 8 + 3.5, ys.ravel() * 8 + 3.5]
    warped = _warp_points(H, centres)
    dist = np.linalg.norm(warped[:, None, :] - centres[None, :, :], axis=2)
    s = torch.from_numpy((dist <= 8.0).astype(np.float32))
    a = F.normalize(da.reshape(da.shape[0], -1), dim=0).t()      # (N, D)
    b = F.normalize(db.reshape(db.shape[0], -1), dim=0).t()
    dot = a @ b.t()
    vb = torch.from_numpy(valid_b.astype(np.float32)).reshape(1, -1)
    loss = lambda_d * s * F.relu(pos_margin - dot) + (1 - s) * F.relu(dot - neg_margin)
    return (loss * vb).sum() / (vb.sum() * a.shape[0]).clamp(min=1)


# --------------------------------------------------------------------------- real crops


def _load_train_grey(extra: bool = False):
    """Grey training photographs; ``extra`` adds matplotlib's sample photograph
    (Grace Hopper, U.S. Navy, public domain) for one more natural scene."""
    from ...bench.photos import load_photo

    out = []
    for name in TRAIN_PHOTOS:
        g = cv2.cvtColor(load_photo(name), cv2.COLOR_BGR2GRAY)
        out.append(g)
    if extra:
        import matplotlib

        path = Path(matplotlib.get_data_path()) / "sample_data" / "grace_hopper.jpg"
        g = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if g is not None:
            out.append(g)
    return out


def load_user_grey(images=None, video=None, *, max_frames: int = 300, min_size=(160, 120)) -> list:
    """Grey training pictures from a folder of images or from a video (``max_frames``
    frames spread over it), for fine-tuning on a user's own footage.

    Raises InputError (one line) when the source is missing or gives no picture
    of at least ``min_size`` (w, h).
    """
    from ...io import open_source
    from ...types import InputError

    out = []
    src = images if images else video
    if not src:
        return out
    with open_source(src) as s:
        n = s.frame_count or max_frames
        step = max(1, n // max_frames)
        for i, fr in enumerate(s):
            if i % step == 0:
                out.append(fr.luma.copy())
                if len(out) >= max_frames:
                    break
    out = [g for g in out if g.shape[1] >= min_size[0] and g.shape[0] >= min_size[1]]
    if not out:
        raise InputError(f"{src}: no picture of at least {min_size[0]}x{min_size[1]} px to train on")
    return out


def _real_crop(rng, photos, h, w):
    g = photos[int(rng.integers(len(photos)))]
    s = rng.uniform(max(h / g.shape[0], w / g.shape[1]) * 1.05, 1.0) if min(g.shape) > max(h, w) else 1.0
    g = cv2.resize(g, None, fx=s, fy=s, interpolation=cv2.INTER_AREA) if s < 1 else g
    y = int(rng.integers(0, g.shape[0] - h + 1)); x = int(rng.integers(0, g.shape[1] - w + 1))
    return np.ascontiguousarray(g[y:y + h, x:x + w])


def _tensor(torch, imgs):
    return torch.from_numpy(np.stack(imgs).astype(np.float32) / 255.0)[:, None]


def _adapt(torch, net, img, rng, n_warps, nms_radius=4, threshold=0.015, min_points=30, max_points=150):
    """Homographic adaptation: pseudo keypoints of ``img`` (N, 2), x-y.

    The NMS'd maxima of the averaged heatmap above ``threshold``; when fewer
    than ``min_points`` reach it (a young detector is timid on real images),
    the ``min_points`` strongest maxima; at most ``max_points``.
    """
    from ._net import heatmap_from_logits

    h, w = img.shape
    acc = np.zeros((h, w), np.float32)
    cnt = np.zeros((h, w), np.float32)
    Hs = [np.eye(3)] + [random_homography(rng, h, w) for _ in range(n_warps - 1)]
    with torch.inference_mode():
        for H in Hs:
            wi, _ = _warp(img, H, h, w)
            heat = heatmap_from_logits(net(_tensor(torch, [wi]))[0])[0].numpy()
            Hi = np.linalg.inv(H)
            acc += cv2.warpPerspective(heat, Hi, (w, h), flags=cv2.INTER_LINEAR)
            cnt += cv2.warpPerspective(np.ones((h, w), np.float32), Hi, (w, h), flags=cv2.INTER_NEAREST)
    heat = acc / np.maximum(cnt, 1)
    k = 2 * nms_radius + 1
    peak = (heat == cv2.dilate(heat, np.ones((k, k), np.uint8))) & (heat > 1e-4)
    peak[:4] = peak[-4:] = False
    peak[:, :4] = peak[:, -4:] = False
    ys, xs = np.nonzero(peak)
    v = heat[ys, xs]
    order = np.argsort(-v, kind="stable")
    n = int(np.clip((v >= threshold).sum(), min(min_points, len(v)), max_points))
    order = order[:n]
    return np.c_[xs[order], ys[order]].astype(np.float64)


# --------------------------------------------------------------------------- main


def _synthetic_sample(rng, h, w):
    img, pts = synthetic_shapes(rng, h, w)
    if rng.random() < 0.5:
        H = random_homography(rng, h, w, max_angle=20, persp=0.05, shift=0.05)
        img, valid = _warp(img, H, h, w)
        bg = _background(rng, h, w).astype(np.uint8)
        img = np.where(valid > 0, img, bg)
        pts = _pts_inside(_warp_points(H, pts), h, w)
    return img, pts


def calibrate_threshold(torch, net, crops, per_crop: float) -> float:
    """Heatmap threshold at which the detector's 3x3 maxima (4 px from the border)
    number ``per_crop`` per crop on average over ``crops``, in [1e-4, 0.5]."""
    from ._net import heatmap_from_logits

    vals = []
    with torch.inference_mode():
        for crop in crops:
            heat = heatmap_from_logits(net(_tensor(torch, [crop]))[0])[0].numpy()
            peak = heat >= cv2.dilate(heat, np.ones((3, 3), np.uint8))
            peak[:4] = peak[-4:] = False
            peak[:, :4] = peak[:, -4:] = False
            vals.append(heat[peak])
    v = np.sort(np.concatenate(vals))[::-1] if vals else np.zeros(0)
    k = int(round(per_crop * len(crops)))
    if v.size == 0 or k <= 0:
        return 0.015
    return float(np.clip(v[min(k, v.size) - 1], 1e-4, 0.5))


def _pair(rng, img, pts, h, w):
    """The warped twin of ``img``: (image, its keypoints, H, valid mask, indices of the kept ``pts``)."""
    H = random_homography(rng, h, w)
    wi, valid = _warp(img, H, h, w)
    wp = _warp_points(H, np.asarray(pts, np.float64).reshape(-1, 2))
    keep = np.zeros(len(wp), bool)
    if len(wp):
        keep = (wp[:, 0] >= 0) & (wp[:, 0] <= w - 1) & (wp[:, 1] >= 0) & (wp[:, 1] <= h - 1)
        ij = np.rint(wp[keep]).astype(int)
        keep[np.nonzero(keep)[0]] = valid[ij[:, 1], ij[:, 0]] > 0
    # photometric change between the two views
    wi = np.clip(wi.astype(np.float32) * rng.uniform(0.7, 1.3) + rng.uniform(-20, 20)
                 + rng.normal(0, 3, wi.shape), 0, 255).astype(np.uint8)
    return wi, wp[keep], H, valid, np.nonzero(keep)[0]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m steadyframe.features.superpoint.train", description=__doc__.split("\n")[0])
    p.add_argument("--out", required=True, help="output state dict (.pt, fp16)")
    p.add_argument("--init", default="", help="start from these weights (e.g. a previous run)")
    p.add_argument("--magic-steps", type=int, default=300)
    p.add_argument("--adapt-images", type=int, default=24)
    p.add_argument("--adapt-warps", type=int, default=12)
    p.add_argument("--joint-steps", type=int, default=200)
    p.add_argument("--batch", type=int, default=4)
    p.add_argument("--height", type=int, default=120)
    p.add_argument("--width", type=int, default=160)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--teacher", default="", help="pretrained teacher for real crops, e.g. aliked-n16 "
                   "(replaces --magic-steps and homographic adaptation)")
    p.add_argument("--pool", type=int, default=800, help="real crops the teacher labels (with --teacher)")
    p.add_argument("--minutes", type=float, default=0.0, help="stop joint training after this many minutes")
    p.add_argument("--checkpoint-every", type=int, default=100, help="joint steps between checkpoints")
    p.add_argument("--images", default="", help="train on this folder of images instead of the bundled photographs")
    p.add_argument("--video", default="", help="train on frames of this video instead of the bundled photographs")
    p.add_argument("--max-frames", type=int, default=300, help="pictures taken from --images/--video")
    a = p.parse_args(argv)
    if a.teacher or a.images or a.video:
        a.magic_steps = 0

    import torch

    from ._net import META_KEY, SuperPointNet, load_weights
    from ._teacher import cell_infonce, distill_loss, soft_cell_targets, soft_detector_loss

    torch.set_num_threads(a.threads)
    torch.manual_seed(a.seed)
    rng = np.random.default_rng(a.seed)
    h, w = a.height // 8 * 8, a.width // 8 * 8
    net = SuperPointNet()
    if a.init:
        load_weights(net, a.init)
    opt = torch.optim.Adam(net.parameters(), lr=a.lr)
    log = {"args": vars(a), "magic": [], "joint": []}
    t0 = time.perf_counter()

    def report(stage, step, **vals):
        rec = {"step": step, "t": round(time.perf_counter() - t0, 1), **{k: round(float(v), 4) for k, v in vals.items()}}
        log[stage].append(rec)
        print(stage, json.dumps(rec), flush=True)

    # 1. MagicPoint on synthetic shapes
    net.train()
    for step in range(a.magic_steps):
        imgs, labs = [], []
        for _ in range(a.batch):
            img, pts = _synthetic_sample(rng, h, w)
            imgs.append(img); labs.append(_labels(pts, h, w, rng))
        semi, _ = net(_tensor(torch, imgs))
        loss = soft_detector_loss(torch, semi, torch.from_numpy(np.stack([_one_hot(lab) for lab in labs])))
        opt.zero_grad(); loss.backward(); opt.step()
        if step % 10 == 0 or step == a.magic_steps - 1:
            report("magic", step, loss=loss.item())

    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)

    calib = {"crops": [], "per_crop": 0.0}

    def save(path):
        """fp16 state dict in MagicLeap's layout, with the calibrated detection threshold."""
        state = {k: v.detach().to(torch.float16).contiguous() for k, v in net.state_dict().items()}
        meta = {}
        if calib["crops"]:
            meta["deep_threshold"] = calibrate_threshold(torch, net, calib["crops"], calib["per_crop"])
            log["deep_threshold"] = meta["deep_threshold"]
        torch.save({"state_dict": state, META_KEY: meta} if meta else state, path)

    if a.magic_steps:
        save(out.with_suffix(".magicpoint.pt"))   # stage-1 checkpoint

    # 2. pseudo-labels on real crops: homographic adaptation, or the teacher
    net.eval()
    if a.images or a.video:
        photos = load_user_grey(a.images or None, a.video or None, max_frames=a.max_frames, min_size=(w, h))
    else:
        photos = _load_train_grey(extra=bool(a.teacher))
    pseudo = []
    head = None
    if a.teacher:
        from ..aliked import load_aliked
        from ._teacher import label_with_teacher

        teacher = load_aliked(a.teacher, max_keypoints=400)
        for i in range(a.pool):
            crop = _real_crop(rng, photos, h, w)
            lab = label_with_teacher(torch, teacher, crop)
            pseudo.append((crop, lab.xy, lab.desc, lab.score))
        del teacher
        head = torch.nn.Linear(256, pseudo[0][2].shape[1] if pseudo else 128)
        opt = torch.optim.Adam(list(net.parameters()) + list(head.parameters()), lr=a.lr)
        log["teacher"] = {"model": a.teacher, "crops": len(pseudo),
                          "mean_keypoints": float(np.mean([len(q[1]) for q in pseudo])) if pseudo else 0.0,
                          "t": round(time.perf_counter() - t0, 1)}
        print("teacher", json.dumps(log["teacher"]), flush=True)
    else:
        for i in range(a.adapt_images):
            crop = _real_crop(rng, photos, h, w)
            pseudo.append((crop, _adapt(torch, net, crop, rng, a.adapt_warps), None, None))
        log["adapt"] = {"images": len(pseudo), "warps": a.adapt_warps,
                        "mean_keypoints": float(np.mean([len(q[1]) for q in pseudo])) if pseudo else 0.0,
                        "t": round(time.perf_counter() - t0, 1)}
        print("adapt", json.dumps(log["adapt"]), flush=True)

    # The detection threshold is calibrated on labelled crops: the detector
    # should give twice as many candidates as the channel keeps by default
    # (max_keypoints on a default-size 4:3 analysis frame; NMS and the grid
    # spread thin them), and at least as many as its labels.
    from ...config import AnalysisConfig, ChannelConfig

    tw = AnalysisConfig().target_width
    budget = 2.0 * ChannelConfig().max_keypoints * h * w / (tw * tw * 0.75)
    calib["crops"] = [q[0] for q in pseudo[:64]]
    labelled = float(np.mean([len(q[1]) for q in pseudo[:64]])) if pseudo else 0.0
    calib["per_crop"] = max(budget, labelled)

    # 3. joint detector + descriptor training on warped pairs
    net.train()
    t_joint = time.perf_counter()
    synthetic_every = 4 if a.teacher else 2   # teacher runs: one synthetic sample in four
    for step in range(a.joint_steps):
        ia, ib, la, lb, vb, vfull, Hs, targets = [], [], [], [], [], [], [], []
        for k in range(a.batch):
            target = score = None
            if k % synthetic_every == 0 or not pseudo:
                img, pts = _synthetic_sample(rng, h, w)
                tdesc = None
            else:
                img, pts, tdesc, score = pseudo[int(rng.integers(len(pseudo)))]
            wi, wp, H, valid, kept = _pair(rng, img, pts, h, w)
            if tdesc is not None:   # teacher-labelled: distillation targets in both views
                target = (pts, tdesc, wp, tdesc[kept])
            ia.append(img); ib.append(wi)
            if score is not None:   # teacher's soft targets, and their warp
                la.append(soft_cell_targets(score))
                lb.append(soft_cell_targets(_warp(score, H, h, w)[0]))
            else:
                la.append(_one_hot(_labels(pts, h, w, rng))); lb.append(_one_hot(_labels(wp, h, w, rng)))
            vb.append(cv2.resize(valid, (w // 8, h // 8), interpolation=cv2.INTER_NEAREST)); Hs.append(H)
            vfull.append(valid); targets.append(target)
        semi, desc = net(_tensor(torch, ia + ib))
        n = len(ia)
        vcell = torch.from_numpy(np.stack(vb).astype(np.float32))
        det = (soft_detector_loss(torch, semi[:n], torch.from_numpy(np.stack(la)))
               + soft_detector_loss(torch, semi[n:], torch.from_numpy(np.stack(lb)), vcell))
        if head is None:
            dl = sum(_descriptor_loss(torch, desc[k], desc[n + k], Hs[k], vb[k], h, w) for k in range(n)) / n
            dist = torch.zeros(())
        else:
            dl = sum(cell_infonce(torch, desc[k], desc[n + k], Hs[k], vfull[k], h, w) for k in range(n)) / n
            tk = [k for k in range(n) if targets[k] is not None]
            dist = sum(distill_loss(torch, head, desc[k], targets[k][0], targets[k][1], h, w)
                       + distill_loss(torch, head, desc[n + k], targets[k][2], targets[k][3], h, w)
                       for k in tk) / max(2 * len(tk), 1)
        loss = det + dl + dist
        opt.zero_grad(); loss.backward(); opt.step()
        last = step == a.joint_steps - 1
        over = a.minutes > 0 and time.perf_counter() - t_joint > 60.0 * a.minutes
        if step % 10 == 0 or last or over:
            report("joint", step, loss=loss.item(), det=det.item(), desc=dl.item(), distill=float(dist.detach()))
        if a.checkpoint_every and step and step % a.checkpoint_every == 0:
            save(out.with_suffix(f".step{step}.pt"))
        if over:
            break

    save(out)
    log["seconds"] = round(time.perf_counter() - t0, 1)
    out.with_suffix(".json").write_text(json.dumps(log, indent=1) + "\n")
    print(f"wrote {out} ({out.stat().st_size / 1e6:.2f} MB) in {log['seconds']} s", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
