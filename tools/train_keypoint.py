#!/usr/bin/env python3
"""Trains hawkeye's armor-plate keypoint network (JAX + optax) and exports it to ONNX
(models/keypoint.onnx, report models/keypoint_report.md).

    scripts/setup-train.sh                                     # the training venv, once
    .venv-train/bin/python tools/train_keypoint.py             # dump frames, train, export, report
    .venv-train/bin/python tools/train_keypoint.py --data DIR  # train on an existing dump
    .venv-train/bin/python tools/train_keypoint.py --synthetic DIR --frames 400  # write a toy dump
                                                          # (pipeline test without hawkeye)

1. Frames: `hawkeye dataset keypoints` renders letterboxed 384x288 arena frames (1-8 m,
   yaw +-70 deg, both colours, all labels, exposure, blur, noise, distractors) and adds the real
   camera frames of ../shared/data/armor_real, with every plate's four light-bar corners
   (left top, left bottom, right bottom, right top) in input pixels; split train/test by
   images.csv.
2. A tiny YOLO-pose-style fully convolutional net, trained with JAX (lax convolutions, autodiff)
   and optax's Adam on random 192x144 crops around plates plus
   background crops, with exposure, noise, blur, scale/translation and red<->blue channel-swap
   augmentation. One row per stride-16 cell: 4 corners (cell centre + offset x 16), objectness,
   colour, plate size, number class.
   Assignment: the cell holding a plate's centre, plus neighbour cells whose centre is within
   0.75 cell of it; objectness BCE on every cell except those near `ignore` plates (and only the
   positives on images that are not fully annotated); L1 on corner offsets (stride units) and
   cross-entropy on colour / size / class on positive cells.
3. Export as a plain ONNX graph (opset 18: Sub, Mul, Conv, Relu, Reshape, Transpose, Slice,
   Sigmoid, Softmax, Add, Concat):
   input `images` float32[N, 3, 288, 384] RGB 0..1 (u8/255), letterboxed;
   output `output0` float32[N, 432, 21], rows = stride-16 cells in row-major order
   (row r = gy * 24 + gx), columns x0 y0 x1 y1 x2 y2 x3 y3 (input pixels, pixel-centre
   convention: pixel i covers [i-0.5, i+0.5]), obj (sigmoid), red blue (softmax), small large
   (softmax), c1 c2 c3 c4 c5 outpost sentry base (softmax). No NMS in the graph.
   Checked against the JAX forward with onnxruntime.
4. Held-out evaluation (sim and real) with a simple decoder (obj > 0.5, NMS by mean corner
   distance), matched to the truth by mean corner error < max(0.25 x bar length, 3 px).
5. models/keypoint_report.md: data, architecture, FLOPs, timings, metrics by distance.

The default run (dump + train + export + report) takes under 20 minutes on 2 cores: training
ends after --steps or --max-train-s seconds, whichever comes first (the cosine learning-rate
schedule follows whichever is further along, so a slow machine gets a complete, shorter run). Requirements: tools/requirements-train.txt
(JAX, optax, numpy, scipy, onnx, onnxruntime), installed into .venv-train by scripts/setup-train.sh.
"""

import argparse
import csv
import json
import math
import os
import subprocess
import sys
import tempfile
import time

# One BLAS thread: the second core cuts and augments the training crops (a second BLAS thread
# gains less on these small matrices). Set before numpy loads.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from scipy import ndimage  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
IN_W, IN_H = 384, 288
STRIDE = 16
GW, GH = IN_W // STRIDE, IN_H // STRIDE  # 24 x 18 cells
CLASS_LABELS = [1, 2, 3, 4, 5, 6, 7, 8]
CLASS_NAMES = ["1", "2", "3", "4", "5", "outpost", "sentry", "base"]
COLORS = ["red", "blue"]
SIZES = ["small", "large"]
NOUT = 21
# (cin, cout, kernel, stride, dilation); ReLU after every layer but the last (the head).
# Measured worse: c6 dilation 4 (receptive field 223 px) fell to sim held-out recall 0.66 /
# precision 0.47 (from 0.95 / 0.93) with the same data and time: in the 12x9-cell training crops
# most of its +-4-cell taps read zero padding, in whole frames they read image.
WIDTHS = (16, 32, 64, 64, 64, 64)  # channels of c1..c6 (`--widths`)


def make_layers(widths):
    """(cin, cout, kernel, stride, dilation) of c1..c7 for the channels `widths` of c1..c6."""
    w1, w2, w3, w4, w5, w6 = widths
    return [(3, w1, 3, 2, 1), (w1, w2, 3, 2, 1), (w2, w3, 3, 2, 1), (w3, w4, 3, 2, 1),
            (w4, w5, 3, 1, 2), (w5, w6, 3, 1, 2), (w6, NOUT, 1, 1, 1)]


LAYERS = make_layers(WIDTHS)
POS_RADIUS = 0.75  # neighbour cells whose centre is this close (cells) to a plate centre
OBJ_THRESHOLD = 0.5
IN_MEAN, IN_SCALE = 0.2, 4.0  # network input = (images - IN_MEAN) * IN_SCALE


def version(package):
    from importlib.metadata import PackageNotFoundError, version as v
    try:
        return v(package)
    except PackageNotFoundError:
        return "?"


def log(msg):
    print(f"train_keypoint: {msg}", file=sys.stderr, flush=True)


# ----------------------------------------------------------------------------------------------
# data


def dump_frames(out, frames, seed):
    exe = os.path.join(ROOT, "target", "release", "hawkeye")
    if not os.path.exists(exe):
        log("building hawkeye (cargo build --release -p hawkeye)")
        subprocess.run(["cargo", "build", "--release", "-p", "hawkeye"], cwd=ROOT, check=True)
    cmd = [exe, "dataset", "keypoints", "--out", out, "--count", str(frames), "--seed", str(seed)]
    log(" ".join(cmd))
    subprocess.run(cmd, check=True)


class Data:
    """A `hawkeye dataset keypoints` dump: images (memory-mapped u8 HWC) and per-image plates."""

    def __init__(self, path):
        with open(os.path.join(path, "meta.json")) as f:
            self.meta = json.load(f)
        m = self.meta
        assert (m["input_w"], m["input_h"]) == (IN_W, IN_H), m
        assert m["class_labels"] == CLASS_LABELS, m
        self.pad_value = int(m.get("pad_value", 114))
        with open(os.path.join(path, "images.csv")) as f:
            self.rows = list(csv.DictReader(f))
        n = len(self.rows)
        self.images = np.memmap(os.path.join(path, "images.u8"), dtype=np.uint8, mode="r",
                                shape=(n, IN_H, IN_W, 3))
        assert [int(r["index"]) for r in self.rows] == list(range(n))
        self.source = np.array([r["source"] for r in self.rows])
        self.split = np.array([r["split"] for r in self.rows])
        self.full = np.array([int(r["fully_annotated"]) for r in self.rows], dtype=bool)
        # plates[i]: float64[k, 8] corners, int[k] colour, label index, size, ignore; distance.
        per = [[] for _ in range(n)]
        with open(os.path.join(path, "plates.csv")) as f:
            for r in csv.DictReader(f):
                per[int(r["image"])].append(r)
        self.plates = []
        for lst in per:
            c = np.array([[float(r[f"{a}{k}"]) for k in range(4) for a in "xy"] for r in lst],
                         dtype=np.float64).reshape(-1, 8)
            col = np.array([COLORS.index(r["color"]) if r["color"] in COLORS else -1 for r in lst],
                           dtype=np.int64)
            lab = np.array([CLASS_LABELS.index(int(r["label"])) if r["label"].strip().lstrip("-").isdigit()
                            and int(r["label"]) in CLASS_LABELS else -1 for r in lst], dtype=np.int64)
            siz = np.array([SIZES.index(r["size"]) if r["size"] in SIZES else -1 for r in lst],
                           dtype=np.int64)
            ign = np.array([int(r["ignore"]) for r in lst], dtype=bool)
            ign = ign | (col < 0) | (lab < 0) | (siz < 0)
            dist = np.array([float(r["distance_m"]) for r in lst], dtype=np.float64)
            self.plates.append(dict(c=c, col=np.maximum(col, 0), lab=np.maximum(lab, 0),
                                    siz=np.maximum(siz, 0), ign=ign, dist=dist))

    def __len__(self):
        return len(self.rows)


def write_synthetic(out, count, seed):
    """A toy dump in the `hawkeye dataset keypoints` format (for testing this script only):
    dark noisy frames with grey letterbox bands, plates drawn as two coloured bars and a white
    sticker whose stripes encode the class, plus distractor lights."""
    rng = np.random.default_rng(seed)
    os.makedirs(out, exist_ok=True)
    yy, xx = np.mgrid[0:IN_H, 0:IN_W].astype(np.float32)
    imgs = np.zeros((count, IN_H, IN_W, 3), dtype=np.uint8)
    irows, prows = [], []
    for i in range(count):
        real = i >= count - max(4, count // 30)
        img = rng.uniform(5, 40) + rng.normal(0, 4, size=(IN_H, IN_W, 3)).astype(np.float32)
        pad_y = 24 if i % 2 == 0 else 0
        for _ in range(int(rng.integers(0, 4))):  # distractor lights
            cx, cy, s = rng.uniform(0, IN_W), rng.uniform(0, IN_H), rng.uniform(1, 6)
            img += np.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / (2 * s * s))[..., None] * rng.uniform(50, 250, size=3)
        n_pl = int(rng.integers(0, 4))
        for _ in range(n_pl):
            d = rng.uniform(1, 8)
            size = int(rng.integers(0, 2))
            width = (0.135 if size == 0 else 0.230) * 500 / d  # px
            bar = 0.056 * 500 / d
            yaw = rng.uniform(-70, 70)
            w = width * math.cos(math.radians(yaw))
            cx, cy = rng.uniform(20, IN_W - 20), rng.uniform(pad_y + 15, IN_H - pad_y - 15)
            roll = rng.uniform(-0.15, 0.15)
            ux, uy = math.cos(roll), math.sin(roll)   # along the plate
            vx, vy = -uy, ux                          # down
            corners = []
            for sx, sy in [(-1, -1), (-1, 1), (1, 1), (1, -1)]:
                corners += [cx + sx * w / 2 * ux + sy * bar / 2 * vx, cy + sx * w / 2 * uy + sy * bar / 2 * vy]
            color = int(rng.integers(0, 2))
            rgb = np.array([255, 60, 40] if color == 0 else [40, 120, 255], dtype=np.float32)
            t = max(0.6, bar * 0.12)
            for (ax, ay, bx, by) in [corners[0:4], corners[6:8] + corners[4:6]]:
                dx, dy = bx - ax, by - ay
                ll = max(dx * dx + dy * dy, 1e-6)
                tt = np.clip(((xx - ax) * dx + (yy - ay) * dy) / ll, 0, 1)
                dd = np.hypot(xx - ax - tt * dx, yy - ay - tt * dy)
                a = np.clip(1.0 - (dd - t) / 0.8, 0, 1)[..., None]
                img = img * (1 - a) + a * rgb
            lab = int(rng.integers(0, 8))
            # sticker: white rectangle with lab+1 dark stripes
            sw, sh = w * 0.45, bar * 1.1
            lx = (xx - cx) * ux + (yy - cy) * uy
            ly = (xx - cx) * vx + (yy - cy) * vy
            inside = (np.abs(lx) < sw / 2) & (np.abs(ly) < sh / 2)
            stripe = np.floor((ly / sh + 0.5) * (2 * (lab % 4) + 3)).astype(int) % 2 == 1
            stripe &= (lx < 0) if lab >= 4 else True
            val = np.where(stripe, 60.0, 210.0)
            img = np.where(inside[..., None], val[..., None], img)
            cut = min(corners[0::2]) < 0 or max(corners[0::2]) > IN_W - 1 or \
                min(corners[1::2]) < pad_y or max(corners[1::2]) > IN_H - 1 - pad_y
            prows.append([i, COLORS[color], CLASS_LABELS[lab], SIZES[size]] +
                         [f"{v:.3f}" for v in corners] +
                         [f"{d:.3f}" if not real else "-1", f"{yaw:.1f}" if not real else "-1",
                          int(cut or abs(yaw) > 65)])
        img = ndimage.gaussian_filter(img, (rng.uniform(0.3, 0.9),) * 2 + (0,))
        img[:pad_y] = 114
        img[IN_H - pad_y:] = 114
        imgs[i] = np.clip(img, 0, 255).astype(np.uint8)
        split = "test" if i % 8 == 0 else "train"
        irows.append([i, "real" if real else "sim", split, int(not real or i % 2 == 0), "1.0", 0,
                      pad_y, IN_W, IN_H - 2 * pad_y, ""])
    imgs.tofile(os.path.join(out, "images.u8"))
    with open(os.path.join(out, "images.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow("index,source,split,fully_annotated,scale,pad_x,pad_y,orig_w,orig_h,file".split(","))
        w.writerows(irows)
    with open(os.path.join(out, "plates.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow("image,color,label,size,x0,y0,x1,y1,x2,y2,x3,y3,distance_m,view_angle_deg,ignore".split(","))
        w.writerows(prows)
    nreal = sum(1 for r in irows if r[1] == "real")
    with open(os.path.join(out, "meta.json"), "w") as f:
        json.dump(dict(input_w=IN_W, input_h=IN_H, pad_value=114, count=count, sim=count - nreal,
                       real=nreal, seed=seed, class_labels=CLASS_LABELS), f)
    log(f"wrote synthetic dump {out}: {count} frames, {len(prows)} plates")


# ----------------------------------------------------------------------------------------------
# the network (NHWC float32, JAX)


def init_params(rng):
    params = []
    for i, (cin, cout, k, s, d) in enumerate(LAYERS):
        std = math.sqrt(2.0 / (k * k * cin))
        if i == len(LAYERS) - 1:
            std = 0.01
        w = (rng.standard_normal((k, k, cin, cout)) * std).astype(np.float32)
        b = np.zeros(cout, dtype=np.float32)
        if i == len(LAYERS) - 1:
            b[8] = -4.0  # objectness prior ~ 0.018
        params += [w, b]
    return params


def jax_forward(params, x, norm):
    """x float32[N, H, W, 3] in 0..1 -> raw head float32[N, H/16, W/16, 21], in JAX.

    `params` is the flat list [w0, b0, w1, b1, ...] of `init_params` (w HWIO, NHWC data); each
    convolution pads 'same' as d*(k-1)/2 zeros, strides s, dilates d; ReLU after every layer but
    the head. Gradients come from JAX's autodiff."""
    import jax
    import jax.numpy as jnp

    h = (x - jnp.asarray(norm[0])) * jnp.asarray(norm[1])
    for i, (cin, cout, k, s, d) in enumerate(LAYERS):
        w, b = params[2 * i], params[2 * i + 1]
        p = d * (k - 1) // 2
        h = jax.lax.conv_general_dilated(h, w, window_strides=(s, s), padding=[(p, p), (p, p)],
                                         rhs_dilation=(d, d),
                                         dimension_numbers=("NHWC", "HWIO", "NHWC")) + b
        if i < len(LAYERS) - 1:
            h = jax.nn.relu(h)
    return h


def forward(params, x, norm):
    """The network's forward in numpy terms: x float32[N, H, W, 3] 0..1 -> raw head (numpy)."""
    return np.asarray(jax_forward([np.asarray(p) for p in params], np.asarray(x, np.float32), norm))


def flops(h=IN_H, w=IN_W):
    """Multiply-adds x 2 of the full-size forward."""
    total = 0
    for cin, cout, k, s, d in LAYERS:
        h, w = (h + s - 1) // s, (w + s - 1) // s
        total += 2 * h * w * cout * k * k * cin
    return total


def receptive_field():
    rf, j = 1, 1
    for cin, cout, k, s, d in LAYERS:
        rf += d * (k - 1) * j
        j *= s
    return rf


def grid_centres(gh=GH, gw=GW):
    gy, gx = np.mgrid[0:gh, 0:gw]
    return (gx + 0.5) * STRIDE - 0.5, (gy + 0.5) * STRIDE - 0.5


def decode(raw):
    """Raw head [N, gh, gw, 21] -> rows [N, gh*gw, 21] exactly as the ONNX graph outputs them."""
    n, gh, gw, _ = raw.shape
    cx, cy = grid_centres(gh, gw)
    out = np.empty_like(raw)
    out[..., 0:8:2] = raw[..., 0:8:2] * STRIDE + cx[None, :, :, None]
    out[..., 1:8:2] = raw[..., 1:8:2] * STRIDE + cy[None, :, :, None]
    out[..., 8] = 1.0 / (1.0 + np.exp(-raw[..., 8]))
    for a, b in [(9, 11), (11, 13), (13, 21)]:
        z = raw[..., a:b] - raw[..., a:b].max(axis=-1, keepdims=True)
        e = np.exp(z)
        out[..., a:b] = e / e.sum(axis=-1, keepdims=True)
    return out.reshape(n, gh * gw, NOUT)


# ----------------------------------------------------------------------------------------------
# targets and loss


def plate_centre(c):
    return c[..., 0::2].mean(axis=-1), c[..., 1::2].mean(axis=-1)


def bar_length(c):
    l = np.hypot(c[..., 0] - c[..., 2], c[..., 1] - c[..., 3])
    r = np.hypot(c[..., 4] - c[..., 6], c[..., 5] - c[..., 7])
    return 0.5 * (l + r)


def build_targets(pl, gh, gw, full):
    """Per-cell targets of one (cropped) image. pl: dict of plates in crop pixel coordinates.
    Returns pos[gh,gw] bool, valid[gh,gw] bool (objectness loss applies), off[gh,gw,8], cls[gh,gw,3]."""
    cxg, cyg = grid_centres(gh, gw)
    pos = np.zeros((gh, gw), dtype=bool)
    valid = np.ones((gh, gw), dtype=bool) if full else np.zeros((gh, gw), dtype=bool)
    off = np.zeros((gh, gw, 8), dtype=np.float32)
    cls = np.zeros((gh, gw, 3), dtype=np.int64)
    best = np.full((gh, gw), np.inf)
    c = pl["c"]
    if len(c) == 0:
        return pos, valid, off, cls
    px, py = plate_centre(c)
    for j in range(len(c)):
        if pl["ign"][j]:
            xs, ys = c[j, 0::2], c[j, 1::2]
            m = ((cxg > xs.min() - STRIDE) & (cxg < xs.max() + STRIDE) &
                 (cyg > ys.min() - STRIDE) & (cyg < ys.max() + STRIDE))
            valid &= ~m
            continue
        dist = np.hypot(cxg - px[j], cyg - py[j]) / STRIDE
        own = (np.abs(cxg - px[j]) <= STRIDE / 2) & (np.abs(cyg - py[j]) <= STRIDE / 2)
        m = (own | (dist < POS_RADIUS)) & (dist < best)
        if not m.any():
            continue
        best[m] = dist[m]
        pos[m] = True
        valid[m] = True
        o = np.empty((m.sum(), 8), dtype=np.float32)
        o[:, 0::2] = (c[j, 0::2][None] - cxg[m][:, None]) / STRIDE
        o[:, 1::2] = (c[j, 1::2][None] - cyg[m][:, None]) / STRIDE
        off[m] = o
        cls[m] = [pl["col"][j], pl["siz"][j], pl["lab"][j]]
    return pos, valid, off, cls


W_BOX, W_OBJ, W_COL, W_SIZE, W_CLS = 3.0, 1.0, 1.0, 0.5, 0.5
POS_WEIGHT = 2.0


def jax_loss(raw, pos, valid, off, cls):
    """raw [B, gh, gw, 21] (JAX). Returns (total loss, parts): objectness BCE on the valid cells
    (positives weighted POS_WEIGHT), L1 on the corner offsets (stride units) and cross-entropy on
    colour / size / number of the positive cells, each normalised by the positive count."""
    import jax
    import jax.numpy as jnp

    posf = pos.astype(jnp.float32)
    npos = jnp.maximum(1.0, posf.sum())
    z = raw[..., 8]
    wgt = valid.astype(jnp.float32) * jnp.where(pos, POS_WEIGHT, 1.0)
    bce = jnp.maximum(z, 0) - z * posf + jnp.log1p(jnp.exp(-jnp.abs(z)))
    parts = {"obj": (bce * wgt).sum() / npos,
             "box": (jnp.abs(raw[..., :8] - off) * posf[..., None]).sum() / npos / 8}
    for name, (a, b), col in [("col", (9, 11), 0), ("size", (11, 13), 1), ("cls", (13, 21), 2)]:
        logp = jax.nn.log_softmax(raw[..., a:b], axis=-1)
        t = jnp.take_along_axis(logp, cls[..., col:col + 1], axis=-1)[..., 0]
        parts[name] = -(t * posf).sum() / npos
    total = (W_OBJ * parts["obj"] + W_BOX * parts["box"] + W_COL * parts["col"] +
             W_SIZE * parts["size"] + W_CLS * parts["cls"])
    return total, parts


# ----------------------------------------------------------------------------------------------
# crops and augmentation


def sample_crop(data, i, cw, ch, rng, plate_bias=0.8, aug=True):
    """A cw x ch crop of image i (float32 HWC 0..1) and its plates in crop coordinates."""
    img = data.images[i]
    pl = data.plates[i]
    scale = 1.0
    if aug and rng.random() < 0.5:
        scale = float(np.exp(rng.uniform(np.log(0.8), np.log(1.25))))
    sw, sh = cw / scale, ch / scale  # source window size
    good = np.flatnonzero(~pl["ign"])
    if len(good) and rng.random() < plate_bias:
        j = rng.choice(good)
        px, py = plate_centre(pl["c"][j])
        xs, ys = pl["c"][j, 0::2], pl["c"][j, 1::2]
        # keep the whole plate inside the crop where it fits (near plates would be cut otherwise)
        lo, hi = max(xs.max() + 3 - sw, px - 0.88 * sw), min(xs.min() - 3, px - 0.12 * sw)
        ox = rng.uniform(lo, hi) if lo < hi else px - rng.uniform(0.3, 0.7) * sw
        lo, hi = max(ys.max() + 3 - sh, py - 0.88 * sh), min(ys.min() - 3, py - 0.12 * sh)
        oy = rng.uniform(lo, hi) if lo < hi else py - rng.uniform(0.3, 0.7) * sh
    else:
        ox = rng.uniform(-0.1 * sw, IN_W - 0.9 * sw)
        oy = rng.uniform(-0.1 * sh, IN_H - 0.9 * sh)
    # source coordinate of crop pixel u: ox + (u + 0.5) / scale - 0.5
    if scale == 1.0:
        ox, oy = int(round(ox)), int(round(oy))
        out = np.full((ch, cw, 3), data.pad_value, dtype=np.uint8)
        x0, y0 = max(ox, 0), max(oy, 0)
        x1, y1 = min(ox + cw, IN_W), min(oy + ch, IN_H)
        if x1 > x0 and y1 > y0:
            out[y0 - oy:y1 - oy, x0 - ox:x1 - ox] = img[y0:y1, x0:x1]
        crop = out.astype(np.float32) / 255.0
    else:
        xs = ox + (np.arange(cw) + 0.5) / scale - 0.5
        ys = oy + (np.arange(ch) + 0.5) / scale - 0.5
        xf, yf = np.floor(xs).astype(int), np.floor(ys).astype(int)
        ax, ay = (xs - xf).astype(np.float32), (ys - yf).astype(np.float32)
        src = np.pad(img, ((1, 1), (1, 1), (0, 0)), constant_values=data.pad_value).astype(np.float32) / 255.0
        xi0, xi1 = np.clip(xf + 1, 0, IN_W + 1), np.clip(xf + 2, 0, IN_W + 1)
        yi0, yi1 = np.clip(yf + 1, 0, IN_H + 1), np.clip(yf + 2, 0, IN_H + 1)
        rows = src[yi0] * (1 - ay)[:, None, None] + src[yi1] * ay[:, None, None]
        crop = rows[:, xi0] * (1 - ax)[None, :, None] + rows[:, xi1] * ax[None, :, None]
        outside = ((xs < -1) | (xs > IN_W))[None, :] | ((ys < -1) | (ys > IN_H))[:, None]
        crop[outside] = data.pad_value / 255.0
    c = pl["c"].copy()
    c[:, 0::2] = (c[:, 0::2] - ox + 0.5) * scale - 0.5
    c[:, 1::2] = (c[:, 1::2] - oy + 0.5) * scale - 0.5
    ign = pl["ign"].copy()
    # a plate cut by the crop edge must not be learned either way
    cut = (c[:, 0::2].min(axis=1) < 0) | (c[:, 0::2].max(axis=1) > cw - 1) | \
          (c[:, 1::2].min(axis=1) < 0) | (c[:, 1::2].max(axis=1) > ch - 1)
    ign |= cut
    pl2 = dict(c=c, col=pl["col"].copy(), lab=pl["lab"], siz=pl["siz"], ign=ign)
    if aug:
        crop = augment(crop, pl2, rng)
    return crop, pl2


def augment(x, pl, rng):
    if rng.random() < 0.5:  # red <-> blue: swap the R and B channels (white and grey stay)
        x = x[..., ::-1]
        pl["col"] = 1 - pl["col"]
    if rng.random() < 0.5:  # exposure gain
        x = x * float(np.exp(rng.uniform(np.log(0.6), np.log(1.6))))
    r = rng.random()
    if r < 0.15:
        s = rng.uniform(0.4, 1.1)
        x = ndimage.gaussian_filter(x, (s, s, 0))
    elif r < 0.25:  # motion blur, horizontal (odd lengths: an even box filter shifts by 0.5 px)
        x = ndimage.uniform_filter1d(x, int(rng.choice([3, 5])), axis=1)
    if rng.random() < 0.4:
        x = x + rng.normal(0, rng.uniform(0.005, 0.03), size=x.shape).astype(np.float32)
    return np.clip(x, 0, 1).astype(np.float32)


# ----------------------------------------------------------------------------------------------
# evaluation


def nms(rows):
    """rows [R, 21] of one image -> kept detections (obj > threshold), best first."""
    det = rows[rows[:, 8] > OBJ_THRESHOLD]
    det = det[np.argsort(-det[:, 8])]
    keep = []
    for d in det:
        ok = True
        for k in keep:
            dist = np.hypot(d[0:8:2] - k[0:8:2], d[1:8:2] - k[1:8:2]).mean()
            if dist < max(0.5 * bar_length(k[:8]), 4.0):
                ok = False
                break
        if ok:
            keep.append(d)
    return np.array(keep).reshape(-1, NOUT)


def corner_err(a, b):
    return np.hypot(a[..., 0::2] - b[..., 0::2], a[..., 1::2] - b[..., 1::2]).mean(axis=-1)


def match_image(dets, pl, full):
    """Greedy matching by mean corner error. Returns the list of (truth j, det k, err) matches and
    the false positives [all, phantom] (phantom: not even within max(bar length, 6 px) of a truth
    plate); none are counted on images that are not fully annotated."""
    truth = np.flatnonzero(~pl["ign"])
    res = []
    used_d, used_t = set(), set()
    if len(truth) and len(dets):
        err = corner_err(pl["c"][truth][:, None, :], dets[None, :, :8])
        tol = np.maximum(0.25 * bar_length(pl["c"][truth]), 3.0)
        for flat in np.argsort(err, axis=None):
            a, k = np.unravel_index(flat, err.shape)
            if a in used_t or k in used_d or err[a, k] >= tol[a]:
                continue
            used_t.add(a)
            used_d.add(k)
            res.append((int(truth[a]), int(k), float(err[a, k])))
    fp = np.zeros(2, dtype=np.int64)
    if full:
        ig = np.flatnonzero(pl["ign"])
        for k in range(len(dets)):
            if k in used_d:
                continue
            cx, cy = plate_centre(dets[k, :8])
            near = False
            for j in ig:  # a detection on an ignored plate is neither right nor wrong
                xs, ys = pl["c"][j, 0::2], pl["c"][j, 1::2]
                m = max(STRIDE / 2, 0.5 * (xs.max() - xs.min()))
                if xs.min() - m < cx < xs.max() + m and ys.min() - m < cy < ys.max() + m:
                    near = True
            if near:
                continue
            fp[0] += 1
            if len(truth) == 0 or float(corner_err(pl["c"][truth], dets[k, :8][None]).min()) >= \
                    max(float(bar_length(pl["c"][truth]).max()), 6.0):
                fp[1] += 1
    return res, fp


def evaluate(data, idx, rows_fn, batch=16):
    """Runs rows_fn (images float32[N,3,H,W] -> rows [N,R,21]) on images idx; returns records."""
    recs = []  # per truth plate: dist, matched, err, colour ok, size ok, class ok
    fps, nimg_full = np.zeros(2, dtype=np.int64), 0
    for s in range(0, len(idx), batch):
        b = idx[s:s + batch]
        x = np.stack([data.images[i] for i in b]).astype(np.float32).transpose(0, 3, 1, 2) / 255.0
        out = rows_fn(x)
        for i, rows in zip(b, out):
            pl = data.plates[i]
            dets = nms(rows)
            res, fp = match_image(dets, pl, data.full[i])
            fps += fp
            nimg_full += int(data.full[i])
            got = {j: (k, e) for j, k, e in res}
            for j in np.flatnonzero(~pl["ign"]):
                if j in got:
                    k, e = got[j]
                    d = dets[k]
                    recs.append(dict(dist=pl["dist"][j], ok=True, err=e, loose=True, full=bool(data.full[i]),
                                     col=int(np.argmax(d[9:11]) == pl["col"][j]),
                                     siz=int(np.argmax(d[11:13]) == pl["siz"][j]),
                                     cls=int(np.argmax(d[13:21]) == pl["lab"][j])))
                else:
                    # found at all: a detection within max(bar length, 6 px) mean corner error
                    loose = bool(len(dets)) and float(corner_err(pl["c"][j][None], dets[:, :8]).min()) < \
                        max(float(bar_length(pl["c"][j])), 6.0)
                    recs.append(dict(dist=pl["dist"][j], ok=False, loose=loose, full=bool(data.full[i])))
    return recs, fps


def summarise(recs, fps):
    n = len(recs)
    m = [r for r in recs if r["ok"]]
    tp = len(m)
    tp_full = sum(1 for r in m if r["full"])  # false positives are only known on full images
    errs = np.array([r["err"] for r in m]) if m else np.array([np.nan])
    fps = np.zeros(2, dtype=np.int64) if np.isscalar(fps) else fps
    return dict(plates=n, tp=tp, fp=int(fps[0]), phantom=int(fps[1]),
                recall=tp / n if n else float("nan"),
                loose=sum(r["loose"] for r in recs) / n if n else float("nan"),
                precision=tp_full / (tp_full + fps[0]) if tp_full + fps[0] else float("nan"),
                err_mean=float(np.mean(errs)), err_p95=float(np.percentile(errs, 95)),
                col=float(np.mean([r["col"] for r in m])) if m else float("nan"),
                siz=float(np.mean([r["siz"] for r in m])) if m else float("nan"),
                cls=float(np.mean([r["cls"] for r in m])) if m else float("nan"))


def table(rows_named):
    lines = ["| set | plates | recall | found | precision (FP / phantom) | corner err mean / p95 px | colour | size | class |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, s, show_p in rows_named:
        prec = f"{s['precision']:.3f} ({s['fp']} / {s['phantom']})" if show_p else "-"
        lines.append(f"| {name} | {s['plates']} | {s['recall']:.3f} | {s['loose']:.3f} | {prec} | "
                     f"{s['err_mean']:.2f} / {s['err_p95']:.2f} | {s['col']:.3f} | {s['siz']:.3f} | {s['cls']:.3f} |")
    return "\n".join(lines)


# ----------------------------------------------------------------------------------------------
# ONNX


def export_onnx(params, norm, path):
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    inits = [numpy_helper.from_array(np.array(norm[0], dtype=np.float32).reshape(1, 3, 1, 1), "in_mean"),
             numpy_helper.from_array(np.array(norm[1], dtype=np.float32).reshape(1, 3, 1, 1), "in_scale")]
    nodes = [helper.make_node("Sub", ["images", "in_mean"], ["x0c"]),
             helper.make_node("Mul", ["x0c", "in_scale"], ["x0"])]
    cur = "x0"
    for i, (cin, cout, k, s, d) in enumerate(LAYERS):
        w, b = params[2 * i], params[2 * i + 1]
        inits.append(numpy_helper.from_array(np.ascontiguousarray(w.transpose(3, 2, 0, 1)), f"w{i}"))
        inits.append(numpy_helper.from_array(b.astype(np.float32), f"b{i}"))
        p = d * (k - 1) // 2
        nodes.append(helper.make_node("Conv", [cur, f"w{i}", f"b{i}"], [f"c{i}"], kernel_shape=[k, k],
                                      strides=[s, s], dilations=[d, d], pads=[p, p, p, p]))
        cur = f"c{i}"
        if i < len(LAYERS) - 1:
            nodes.append(helper.make_node("Relu", [cur], [f"r{i}"]))
            cur = f"r{i}"
    def i64(name, v):
        inits.append(numpy_helper.from_array(np.array(v, dtype=np.int64), name))

    def f32(name, v):
        inits.append(numpy_helper.from_array(np.array(v, dtype=np.float32), name))

    # The cell grid from the head's own shape, so that the input may be any multiple of 16 in
    # each direction (a window of the frame at the full frame's scale, as the training crops
    # are): centre of cell (gy, gx) at ((g + 0.5) * stride - 0.5) input pixels, row gy * gw + gx.
    i64("axis2", [2])
    for name, a in [("s0", 0), ("s2", 2), ("s3", 3), ("s4", 4), ("s8", 8), ("s9", 9), ("s11", 11),
                    ("s13", 13), ("s21", 21)]:
        i64(name, [a])
    i64("zero", 0)
    i64("one", 1)
    i64("ax0", [0])
    i64("ax1", [1])
    i64("nout_dims", [0, NOUT])
    i64("column_shape", [-1, 1])
    f32("half", 0.5)
    f32("stride_px", float(STRIDE))
    nodes += [
        helper.make_node("Shape", [cur], ["head_shape"]),                    # [N, 21, gh, gw]
        helper.make_node("Slice", ["head_shape", "s2", "s3"], ["gh1"]),
        helper.make_node("Slice", ["head_shape", "s3", "s4"], ["gw1"]),
        helper.make_node("Mul", ["gh1", "gw1"], ["cells"]),
        helper.make_node("Concat", ["nout_dims", "cells"], ["rows_shape"], axis=0),
        helper.make_node("Squeeze", ["gh1"], ["gh"]),
        helper.make_node("Squeeze", ["gw1"], ["gw"]),
    ]
    for axis, n, other in [("y", "gh", "ax1"), ("x", "gw", "ax0")]:
        nodes += [
            helper.make_node("Range", ["zero", n, "one"], [f"i{axis}"]),
            helper.make_node("Cast", [f"i{axis}"], [f"f{axis}"], to=TensorProto.FLOAT),
            helper.make_node("Add", [f"f{axis}", "half"], [f"h{axis}"]),
            helper.make_node("Mul", [f"h{axis}", "stride_px"], [f"p{axis}"]),
            helper.make_node("Sub", [f"p{axis}", "half"], [f"c{axis}"]),
            helper.make_node("Unsqueeze", [f"c{axis}", other], [f"u{axis}"]),
        ]
    nodes += [
        helper.make_node("Concat", ["gh1", "gw1"], ["grid_hw"], axis=0),
        helper.make_node("Expand", ["uy", "grid_hw"], ["ey"]),               # [gh, gw]
        helper.make_node("Expand", ["ux", "grid_hw"], ["ex"]),
        helper.make_node("Reshape", ["ey", "column_shape"], ["gy_col"]),     # [R, 1]
        helper.make_node("Reshape", ["ex", "column_shape"], ["gx_col"]),
        helper.make_node("Concat", ["gx_col", "gy_col"] * 4, ["grid8"], axis=1),  # [R, 8]
        helper.make_node("Unsqueeze", ["grid8", "ax0"], ["grid"]),           # [1, R, 8]
    ]
    inits.append(numpy_helper.from_array(np.array([float(STRIDE)], dtype=np.float32), "stride"))
    nodes += [
        helper.make_node("Reshape", [cur, "rows_shape"], ["flat"]),        # [N, 21, R]
        helper.make_node("Transpose", ["flat"], ["rows"], perm=[0, 2, 1]),  # [N, R, 21]
        helper.make_node("Slice", ["rows", "s0", "s8", "axis2"], ["off"]),
        helper.make_node("Mul", ["off", "stride"], ["off_px"]),
        helper.make_node("Add", ["off_px", "grid"], ["corners"]),
        helper.make_node("Slice", ["rows", "s8", "s9", "axis2"], ["obj_logit"]),
        helper.make_node("Sigmoid", ["obj_logit"], ["obj"]),
        helper.make_node("Slice", ["rows", "s9", "s11", "axis2"], ["col_logit"]),
        helper.make_node("Softmax", ["col_logit"], ["col"], axis=-1),
        helper.make_node("Slice", ["rows", "s11", "s13", "axis2"], ["size_logit"]),
        helper.make_node("Softmax", ["size_logit"], ["size"], axis=-1),
        helper.make_node("Slice", ["rows", "s13", "s21", "axis2"], ["cls_logit"]),
        helper.make_node("Softmax", ["cls_logit"], ["cls"], axis=-1),
        helper.make_node("Concat", ["corners", "obj", "col", "size", "cls"], ["output0"], axis=2),
    ]
    graph = helper.make_graph(
        nodes, "hawkeye_keypoint",
        [helper.make_tensor_value_info("images", TensorProto.FLOAT, ["N", 3, "H", "W"])],
        [helper.make_tensor_value_info("output0", TensorProto.FLOAT, ["N", "R", NOUT])],
        inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 18)],
                              producer_name="hawkeye tools/train_keypoint.py")
    model.ir_version = 8
    model.doc_string = (f"hawkeye armor keypoint net: images float32[N,3,H,W] RGB 0..1, H and W multiples of "
                        f"{STRIDE} ({IN_W}x{IN_H}: the whole frame letterboxed; smaller: a window of the frame at that "
                        f"scale) -> output0 float32[N,R,21], R = (H/{STRIDE})*(W/{STRIDE}), per stride-{STRIDE} cell "
                        "(row gy*(W/16)+gx): "
                        "x0 y0 x1 y1 x2 y2 x3 y3 (input px; left-top, left-bottom, right-bottom, right-top), "
                        "obj, red, blue, small, large, c1 c2 c3 c4 c5 outpost sentry base; no NMS")
    onnx.checker.check_model(model)
    onnx.save(model, path)


def reexport(src, out):
    """Writes the weights and input normalisation of `src` (a model this script exported) into
    the current graph at `out`, and checks that both give the same rows on the full input."""
    import onnx
    import onnxruntime as ort
    from onnx import numpy_helper

    global LAYERS
    model = onnx.load(src)
    init = {t.name: numpy_helper.to_array(t) for t in model.graph.initializer}
    n = sum(1 for k in init if k.startswith("w") and k[1:].isdigit())
    params = []
    for i in range(n):
        params += [init[f"w{i}"].transpose(2, 3, 1, 0).copy(), init[f"b{i}"]]
    widths = [int(init[f"w{i}"].shape[0]) for i in range(n - 1)]
    LAYERS = make_layers(widths)
    norm = (init["in_mean"].reshape(1, 1, 1, 3), init["in_scale"].reshape(1, 1, 1, 3))
    export_onnx(params, norm, out)
    rng = np.random.default_rng(0)
    x = rng.random((2, 3, IN_H, IN_W), dtype=np.float32)
    old = ort.InferenceSession(src, providers=["CPUExecutionProvider"]).run(None, {"images": x})[0]
    sess = ort.InferenceSession(out, providers=["CPUExecutionProvider"])
    new = sess.run(None, {"images": x})[0]
    assert old.shape == new.shape, (old.shape, new.shape)
    diff = float(np.abs(old - new).max())
    assert diff < 1e-4, diff
    window = sess.run(None, {"images": x[:, :, :144, :192]})[0]
    assert window.shape == (2, 9 * 12, NOUT), window.shape
    log(f"re-exported {src} (widths {widths}) to {out} ({os.path.getsize(out)} bytes): rows match "
        f"to {diff:.1e}; a 192x144 window gives {window.shape[1]} rows")


# ----------------------------------------------------------------------------------------------


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", help="existing `hawkeye dataset keypoints` output (default: dump anew)")
    ap.add_argument("--synthetic", metavar="DIR",
                    help="only write a toy dump of --frames frames to DIR (pipeline test) and exit")
    ap.add_argument("--frames", type=int, default=4000, help="frames to dump")
    ap.add_argument("--seed", type=int, default=7,
                    help="dump seed (not 1: `hawkeye bench detect` renders seed 1) and training seed")
    ap.add_argument("--steps", type=int, default=9000, help="training steps (batches)")
    ap.add_argument("--epochs", type=float, default=None,
                    help="instead of --steps: passes over the training images (one crop each)")
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--widths", type=int, nargs=6, default=list(WIDTHS),
                    help="channels of the six 3x3 convolutions c1..c6")
    ap.add_argument("--crop", default="192x144", help="training crop WxH (multiples of 16)")
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--real-fraction", type=float, default=0.1,
                    help="share of training crops drawn from real frames")
    ap.add_argument("--max-train-s", type=float, default=840.0,
                    help="stop training after this many seconds whatever --steps says")
    ap.add_argument("--out", default=os.path.join(ROOT, "models", "keypoint.onnx"))
    ap.add_argument("--report", default=os.path.join(ROOT, "models", "keypoint_report.md"))
    ap.add_argument("--reexport", metavar="MODEL",
                    help="only write MODEL's weights into this script's current graph at --out (no "
                         "training; the rows are checked to match MODEL's) and exit")
    args = ap.parse_args()
    global LAYERS
    if args.reexport:
        reexport(args.reexport, args.out)
        return
    LAYERS = make_layers(args.widths)
    t_start = time.time()
    rng = np.random.default_rng(args.seed)
    if args.synthetic:
        write_synthetic(args.synthetic, args.frames, args.seed)
        return

    tmp = None
    data_dir = args.data
    if data_dir is None:
        tmp = tempfile.TemporaryDirectory(prefix="hawkeye-keypoints-")
        data_dir = tmp.name
        dump_frames(data_dir, args.frames, args.seed)
    t_dump = time.time() - t_start
    data = Data(data_dir)
    train = data.split == "train"
    sim, real = data.source == "sim", data.source == "real"
    n_pl = sum(len(p["c"]) for p in data.plates)
    n_ign = sum(int(p["ign"].sum()) for p in data.plates)
    log(f"{len(data)} frames ({sim.sum()} sim, {real.sum()} real), {n_pl} plates ({n_ign} ignore); "
        f"dump {t_dump:.0f} s")

    cw, ch = (int(v) for v in args.crop.split("x"))
    assert cw % STRIDE == 0 and ch % STRIDE == 0
    tr_sim = np.flatnonzero(train & sim)
    tr_real = np.flatnonzero(train & real)
    # fixed input normalisation (same for every channel, so colours keep their balance; sim
    # frames are darker than real ones, a per-data-set scale would blow the real ones up)
    norm = (np.full((1, 1, 1, 3), IN_MEAN, dtype=np.float32), np.full((1, 1, 1, 3), IN_SCALE, dtype=np.float32))

    import jax
    import jax.numpy as jnp
    import optax

    params = [jnp.asarray(p) for p in init_params(rng)]
    # Adam (optax) with the learning rate set every step from the schedule below, which follows
    # the clock as well as the step count.
    opt = optax.inject_hyperparams(optax.adam)(learning_rate=args.lr, b1=0.9, b2=0.999, eps=1e-8)
    opt_state = opt.init(params)

    @jax.jit
    def train_step(params, opt_state, lr, x, pos, valid, off, cls):
        def loss_fn(p):
            return jax_loss(jax_forward(p, x, norm), pos, valid, off, cls)

        (loss, parts), grads = jax.value_and_grad(loss_fn, has_aux=True)(params)
        opt_state.hyperparams["learning_rate"] = lr
        updates, opt_state = opt.update(grads, opt_state, params)
        return optax.apply_updates(params, updates), opt_state, loss, parts

    steps = args.steps
    if args.epochs is not None:
        steps = int(math.ceil(args.epochs * train.sum() / args.batch))
    warm = min(200, steps // 10)
    t_train0 = time.time()
    hist = []
    done = 0
    log(f"training: {steps} steps x {args.batch} crops {cw}x{ch}, {len(tr_sim)} sim + {len(tr_real)} real "
        f"training frames; forward {flops() / 1e6:.0f} MFLOP per full frame, receptive field {receptive_field()} px")
    # crops are cut and augmented on a second thread (one producer, its own seeded generator,
    # so the batch sequence does not depend on timing) while the main thread trains
    import queue
    import threading

    batches = queue.Queue(maxsize=6)
    stop = threading.Event()

    def producer():
        prng = np.random.default_rng(args.seed + 1000)
        while not stop.is_set():
            xs, ts = [], []
            for _ in range(args.batch):
                if len(tr_real) and prng.random() < args.real_fraction:
                    i = int(prng.choice(tr_real))
                else:
                    i = int(prng.choice(tr_sim))
                x, pl = sample_crop(data, i, cw, ch, prng)
                xs.append(x)
                ts.append(build_targets(pl, ch // STRIDE, cw // STRIDE, data.full[i]))
            item = (np.stack(xs),) + tuple(np.stack(v) for v in zip(*ts))
            while not stop.is_set():
                try:
                    batches.put(item, timeout=0.5)
                    break
                except queue.Full:
                    pass

    worker = threading.Thread(target=producer, daemon=True)
    worker.start()
    for step in range(steps):
        x, pos, valid, off, cls = batches.get()
        # cosine decay over whichever runs out first, the steps or the time budget
        frac = min(1.0, max(step / steps, (time.time() - t_train0) / args.max_train_s))
        lr = args.lr * min(1.0, (step + 1) / max(1, warm)) * (0.5 * (1 + math.cos(math.pi * frac)) * 0.95 + 0.05)
        params, opt_state, loss, parts = train_step(
            params, opt_state, jnp.float32(lr), jnp.asarray(x), jnp.asarray(pos), jnp.asarray(valid),
            jnp.asarray(off), jnp.asarray(cls, jnp.int32))
        hist.append([float(loss)] + [float(parts[k]) for k in ("obj", "box", "col", "size", "cls")])
        done = step + 1
        el = time.time() - t_train0
        if step % 100 == 0 or step == steps - 1:
            h = np.mean(hist[-100:], axis=0)
            log(f"step {step}/{steps} loss {h[0]:.3f} (obj {h[1]:.3f} box {h[2]:.3f} col {h[3]:.3f} "
                f"size {h[4]:.3f} cls {h[5]:.3f}) lr {lr:.1e}; {el:.0f} s, {el / (step + 1) * 1000:.0f} ms/step")
        if el > args.max_train_s:
            log(f"time budget: stopping after {done} of {steps} steps (the lr schedule followed the clock)")
            break
    stop.set()
    worker.join()
    t_train = time.time() - t_train0
    params = [np.asarray(p, np.float32) for p in params]

    # export and check
    export_onnx(params, norm, args.out)
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.intra_op_num_threads = 2
    sess = ort.InferenceSession(args.out, so, providers=["CPUExecutionProvider"])
    test = np.flatnonzero(~train)
    chk = test[:4]
    xin = np.stack([data.images[i] for i in chk]).astype(np.float32) / 255.0
    got = sess.run(None, {"images": np.ascontiguousarray(xin.transpose(0, 3, 1, 2))})[0]
    want = decode(forward(params, xin, norm))
    d_px = float(np.abs(got[..., :8] - want[..., :8]).max())
    d_prob = float(np.abs(got[..., 8:] - want[..., 8:]).max())
    assert got.shape == (len(chk), GH * GW, NOUT), got.shape
    assert d_px < 1e-3 and d_prob < 1e-4, (d_px, d_prob)
    log(f"exported {args.out} ({os.path.getsize(args.out)} bytes); onnxruntime vs JAX max diff "
        f"{d_px:.1e} px, {d_prob:.1e} prob")
    t0 = time.time()
    for _ in range(5):
        sess.run(None, {"images": np.ascontiguousarray(xin[:1].transpose(0, 3, 1, 2))})
    ms_frame = (time.time() - t0) / 5 * 1000

    # evaluation
    def rows_fn(x):
        return sess.run(None, {"images": np.ascontiguousarray(x)})[0]

    te_sim = np.flatnonzero(~train & sim)
    te_real = np.flatnonzero(~train & real)
    r_sim, fp_sim = evaluate(data, te_sim, rows_fn)
    r_real, fp_real = evaluate(data, te_real, rows_fn)
    tr_eval = tr_sim[:: max(1, len(tr_sim) // 300)]
    r_tr, fp_tr = evaluate(data, tr_eval, rows_fn)
    r_trr, fp_trr = evaluate(data, tr_real, rows_fn)
    s_sim, s_real = summarise(r_sim, fp_sim), summarise(r_real, fp_real)
    s_tr, s_trr = summarise(r_tr, fp_tr), summarise(r_trr, fp_trr)
    bins = []
    for lo in range(1, 8):
        # first bin takes anything nearer than 2 m, last anything from 7 m on
        rb = [r for r in r_sim if (lo == 1 or r["dist"] >= lo) and (lo == 7 or r["dist"] < lo + 1)]
        bins.append((f"sim {lo}-{lo + 1} m", summarise(rb, 0), False))
    elapsed = time.time() - t_start
    log(f"sim held-out recall {s_sim['recall']:.3f} precision {s_sim['precision']:.3f} "
        f"err {s_sim['err_mean']:.2f}/{s_sim['err_p95']:.2f} px; real recall {s_real['recall']:.3f}; "
        f"{elapsed:.0f} s")

    h_last = np.mean(hist[-100:], axis=0)
    arch = "\n".join(
        f"| c{i + 1} | {cin}→{cout} | {k}×{k} | {s} | {d} | {'ReLU' if i < len(LAYERS) - 1 else '-'} |"
        for i, (cin, cout, k, s, d) in enumerate(LAYERS))
    n_params = sum(p.size for p in params)
    report = f"""# Keypoint network report

Produced by `tools/train_keypoint.py` (seed {args.seed}); model `models/keypoint.onnx`
({os.path.getsize(args.out)} bytes, opset 18, {n_params} parameters).

- Input `images` float32[N, 3, {IN_H}, {IN_W}]: RGB, u8/255, letterboxed (pad value {data.pad_value}).
- Output `output0` float32[N, {GH * GW}, 21]: one row per stride-{STRIDE} cell, row = gy·{GW} + gx;
  `x0 y0 x1 y1 x2 y2 x3 y3` (left bar top, left bar bottom, right bar bottom, right bar top, input
  pixels, pixel centres at integers: cell centre ((gx+0.5)·16−0.5, (gy+0.5)·16−0.5) + offset·16),
  `obj` (sigmoid), `red blue`, `small large`, `1 2 3 4 5 outpost sentry base` (softmaxes). NMS is
  left to the consumer.

## Data

- {len(data)} frames: {int(sim.sum())} sim, {int(real.sum())} real (`hawkeye dataset keypoints`, seed
  {data.meta.get('seed')}); {n_pl} plates, {n_ign} of them `ignore` (or unknown colour / label / size).
- Training: {len(tr_sim)} sim + {len(tr_real)} real frames; held out: {len(te_sim)} sim + {len(te_real)} real.

## Architecture

| layer | channels | kernel | stride | dilation | act |
|---|---|---|---|---|---|
{arch}

Input normalisation (in the graph): (x − {IN_MEAN}) × {IN_SCALE}.
Forward {flops() / 1e6:.0f} MFLOP per {IN_W}×{IN_H} frame; receptive field {receptive_field()} px;
onnxruntime {ms_frame:.1f} ms per frame on this machine ({so.intra_op_num_threads} threads).

## Training

JAX {version("jax")} (lax convolutions, autodiff) and optax {version("optax")} Adam (lr {args.lr:g}, warm-up {warm} steps, cosine to 5 %),
{done} steps × {args.batch} crops of {cw}×{ch} ({done * args.batch} crops; {args.real_fraction:.0%} from real
frames), {t_train:.0f} s ({t_train / max(done, 1) * 1000:.0f} ms/step). Crops: 80 % around a random plate,
else anywhere; scale 0.8–1.25 on half of them; red↔blue channel swap, exposure gain 0.6–1.6, Gaussian or
horizontal motion blur, noise. Positives: the cell holding a plate's centre plus neighbours whose centre is
within {POS_RADIUS} cell of it. Loss weights: box L1 {W_BOX}, obj BCE {W_OBJ} (positives ×{POS_WEIGHT}), colour {W_COL},
size {W_SIZE}, class {W_CLS}. Final loss (mean of the last 100 steps) {h_last[0]:.3f}: obj {h_last[1]:.3f}, box
{h_last[2]:.3f} (stride units), colour {h_last[3]:.3f}, size {h_last[4]:.3f}, class {h_last[5]:.3f}.

Whole run {elapsed:.0f} s (dump {t_dump:.0f} s, training {t_train:.0f} s).

onnxruntime against the numpy forward on {len(chk)} held-out frames: max |diff| {d_px:.1e} px on corners,
{d_prob:.1e} on probabilities.

## Held-out metrics

Decoder: obj > {OBJ_THRESHOLD}, NMS by mean corner distance (< max(0.5 × bar length, 4 px)); a detection matches a
truth plate when the mean corner error is < max(0.25 × bar length, 3 px) (greedy, best first). `ignore` plates
are neither counted nor penalised; precision is over fully annotated frames only. A false positive is an
unmatched detection (not on an `ignore` plate); a phantom is one not even within max(bar length, 6 px) mean corner
error of a truth plate (the others are plates found, but not to the corner tolerance). Colour / size /
class accuracies are over matched plates. `found`: share of truth plates with a detection within
max(bar length, 6 px) mean corner error (found, if not to the corner tolerance).

{table([("sim held-out", s_sim, True), ("real held-out", s_real, True), ("sim train (subset)", s_tr, True),
        ("real train", s_trr, True)] + bins)}
"""
    with open(args.report, "w") as f:
        f.write(report)
    log(f"report {args.report}; {elapsed:.0f} s")


if __name__ == "__main__":
    main()
