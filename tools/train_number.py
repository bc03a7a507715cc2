#!/usr/bin/env python3
"""Trains hawkeye's number classifier (a small CNN in JAX/flax) and exports it to ONNX (models/number.onnx).

    scripts/setup-train.sh                                   # .venv-train (tools/requirements-train.txt)
    .venv-train/bin/python tools/train_number.py             # dump patches, train, export, report
    .venv-train/bin/python tools/train_number.py --hawkeye /path/to/hawkeye --frames 4000
    .venv-train/bin/python tools/train_number.py --data DIR --val-data DIR   # reuse earlier dumps

1. Patches: `hawkeye dataset patches` renders arena frames over a spread of conditions, runs the
   detector's candidate stage and warps every candidate's number region exactly as the detector's
   ONNX classifier does (32x40 grey, enemy-colour channel), labelled from the ground truth
   (unmatched candidates are negatives); real patches come from ../shared/data/armor_real (and
   armor_boxes, where the binary has them). Sim patches are split by the dump's own frame split
   (every 10th frame held out); a second dump with another seed and no real data is the
   calibration set. Real patches are split by recording, never by frame: the csv's `recording`
   column where there is one, else the image name without its frame number.
2. Augmentation on the fly, in JAX (one jitted step with the update): perspective, corner,
   shift and scale jitter, low resolution, Gaussian or motion blur, stroke weight, exposure and
   gamma, contrast and black level (white balance of the enemy channel), occlusion, glare and
   light bars at the sides, haze (a broad glow over which the numeral keeps part of its
   contrast), read and shot noise, JPEG-like 8x8 DCT quantisation.
   Synthetic hard negatives, made once per run (seeded): the view between two plates side by
   side (dark, with faint to saturated light bars hugging the side edges, plate-edge and sticker
   fragments, stickers cut off at one side; nothing in the middle, where a "1" is), `--gap-share`
   of every epoch; a held-out set of another seed gives the rejection rate, and the failing patch
   of the detector's number_model.rs test (`GAP_EXAMPLE`) is scored in the report.
3. Network (flax linen, NCHW): per-patch standardisation inside the graph, three 3x3 stride-2
   convolutions (8, 16, 32 channels), a 5x4 convolution over the whole map (64, the dense
   layer), a dense layer to 9 logits; AdamW with a cosine schedule, softmax cross-entropy.
4. Real figures by grouped k-fold over the real recordings: every real patch is scored by a model
   trained without any frame of its recording. The shipped model is then trained on all real
   recordings (and the sim training frames); its sim figure is on the held-out sim frames.
5. Calibration: one temperature, fitted (NLL) on the calibration dump (each patch once clean, once
   augmented), never on real data; ECE (15 bins) before and after on sim held-out and real
   out-of-fold.
6. Export with jax2onnx (opset 18): input `patch` float32[N, 1, 40, 32] (grey values 0-255),
   output `probs` float32[N, 9] in the order 1, 2, 3, 4, 5, outpost, sentry, base, negative; the
   temperature is inside the graph. Checked against JAX with onnxruntime (and with the runtime
   .venv's onnxruntime where there is one).
7. models/number_report.md: data, commit, seed, versions, times, figures.

Seeded (the dumps, numpy and the JAX PRNG): the same seed and machine give the same ONNX bytes
(the report prints its sha256). With the defaults the whole run takes about 13 minutes on 2 cores
(dumps about 3.5, six trainings of 1-1.5 each).
"""

import argparse
import csv
import hashlib
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from collections import Counter
from importlib.metadata import version

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CLASS_LABELS = [1, 2, 3, 4, 5, 6, 7, 8, 0]
CLASS_NAMES = ["1", "2", "3", "4", "5", "outpost", "sentry", "base", "negative"]
NEG = CLASS_NAMES.index("negative")
PATCH_H, PATCH_W = 40, 32
# Per-patch standardisation: (x - mean) / max(std, STD_FLOOR), grey levels.
STD_FLOOR = 8.0
ECE_BINS = 15
OPSET = 18
# Ops the Rust side is known to run; the export is checked against this list.
ALLOWED_OPS = {"Conv", "Relu", "MaxPool", "AveragePool", "Gemm", "MatMul", "Add", "Mul", "Softmax",
               "Reshape", "Flatten", "Sub", "Div", "ReduceMean", "Sqrt", "Max", "Squeeze",
               "Unsqueeze"}


def log(msg):
    print(f"train_number: {msg}", file=sys.stderr, flush=True)


# ---------------------------------------------------------------------------------------------
# Data

def dump_patches(exe, out, frames, seed, real=True, sets=()):
    cmd = [exe, "dataset", "patches", "--out", out, "--count", str(frames), "--seed", str(seed)]
    if not real:
        cmd.append("--no-real")
    for s in sets:
        cmd += ["--set", s]
    log(" ".join(cmd))
    subprocess.run(cmd, check=True)


def recording_of(image):
    """The recording of an armor_real frame: its file name without directory, extension and
    trailing frame number (`images/pylrm_video_f080.jpg` -> `pylrm_video`), as hawkeye's
    `real::recording_of` has it."""
    stem = os.path.splitext(os.path.basename(image))[0]
    head, sep, tail = stem.rpartition("_")
    digits = tail[1:] if tail.startswith("f") else tail
    return head if sep and digits.isdigit() else stem


def load(data):
    with open(os.path.join(data, "meta.json")) as f:
        meta = json.load(f)
    assert (meta["patch_h"], meta["patch_w"]) == (PATCH_H, PATCH_W), meta
    assert meta["class_labels"] == CLASS_LABELS, meta
    with open(os.path.join(data, "patches.csv")) as f:
        rows = list(csv.DictReader(f))
    x = np.fromfile(os.path.join(data, "patches.u8"), dtype=np.uint8).reshape(-1, PATCH_H, PATCH_W)
    assert len(rows) == len(x), (len(rows), len(x))
    y = np.array([CLASS_LABELS.index(int(r["label"])) for r in rows], dtype=np.int32)
    src = np.array([r["source"] for r in rows])
    rec = []
    for r in rows:
        if r["source"] != "real":
            rec.append("sim")
        elif r.get("recording"):
            rec.append(r["recording"])
        else:
            rec.append("armor_real/" + recording_of(r["image"]))
    return dict(x=x, y=y, src=src, split=np.array([r["split"] for r in rows]),
                rec=np.array(rec), meta=meta, has_recording_column="recording" in rows[0])


# ---------------------------------------------------------------------------------------------
# Synthetic hard negatives: the view between two plates side by side (the right light bar of
# one plate paired with the left light bar of the next, a classic false pair). Warped like a
# number region, such a quad is a dark patch with a faint or bright vertical bar hugging each
# side edge; per-patch standardisation makes even faint bars strong, and a thin bright vertical
# stroke is what a "1" is. Everything here stays within SIDE_ZONE px of x = 0 and x = W - 1, so
# the network is never told that a centred stroke (a real "1") is a negative.

SIDE_ZONE = 5.0
GAP_KINDS = ["dark, no bar", "one side bar", "two side bars", "bars + plate edge / sticker fragment",
             "sticker cut off at one side"]
# The failing patch of services/detector/tests/number_model.rs::patches_that_are_no_plate_are_rejected
# (the quad between two small plates at 2 m, 32x40 grey), zlib + base64; scored, never trained on.
GAP_EXAMPLE = ("eNrV1LEJACAMAME1gmBl5QSKUwiCG2iwyf6lG7yVoN9e/yJ/FwNpiFbJqz3vjby9752820jkaUz2ed0zeT66sut1L+RFF/vyjtz5z/chG4Q9khs=")


def gap_example():
    import base64
    import zlib
    return np.frombuffer(zlib.decompress(base64.b64decode(GAP_EXAMPLE)), np.uint8).reshape(PATCH_H, PATCH_W)


def _blur(p, sigma):
    if sigma < 0.2:
        return p
    t = np.arange(-4, 5)
    k = np.exp(-t ** 2 / (2 * sigma ** 2))
    k /= k.sum()
    q = np.pad(p, 4, mode="edge")
    q = sum(w * q[:, 4 + d:4 + d + PATCH_W] for d, w in zip(t, k))
    return sum(w * q[4 + d:4 + d + PATCH_H] for d, w in zip(t, k))


def gap_negatives(n, seed, donors):
    """n synthetic hard negatives (uint8 [n, 40, 32]) and their kind (index into GAP_KINDS).

    A dark background (grey 5-60, a slight gradient, noise) with zero, one or two vertical light
    bars near the side edges (centre at most SIDE_ZONE px in from x = 0 or x = 31, width 1-4 px,
    half to full patch height, tilt up to +-5 degrees, brightness from faint to saturated with
    bloom, a brightness ramp along the bar); sometimes a partial plate edge or sticker fragment
    beside a bar (within 7 px of the edge); or a bright sticker fragment cut off at one side (a
    strip of a sim plate's digit region, or a bright blob past the edge), with or without bars.
    Then Gaussian blur, read and shot noise. `donors`: uint8 plate patches for the fragments."""
    rng = np.random.default_rng(seed)
    H, W = PATCH_H, PATCH_W
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float64)
    out = np.empty((n, H, W), np.uint8)
    kinds = np.empty(n, np.int32)
    for i in range(n):
        bg = rng.uniform(5, 60)
        p = bg + rng.uniform(-6, 6) * (yy / (H - 1) - 0.5) + rng.uniform(-6, 6) * (xx / (W - 1) - 0.5)
        cut = rng.random() < 0.3
        nbars = int(rng.choice(3, p=[0.25, 0.3, 0.45] if cut else [0.1, 0.3, 0.6]))
        sides = [int(rng.random() < 0.5)] if nbars == 1 else (
            [0, 1] if rng.random() < 0.85 else [int(rng.random() < 0.5)] * 2)[:nbars]
        inner = []  # inner edge (x) and vertical extent of each bar, for fragments beside it
        for side in sides:
            w = rng.uniform(1, 4)
            d = rng.uniform(-1.5, SIDE_ZONE)  # centre, px in from the edge
            xc0 = d if side == 0 else W - 1 - d
            length = rng.uniform(0.5, 1.0) * H
            yc = H / 2 + rng.uniform(-1, 1) * ((H - length) / 2 + 3)
            tilt = math.tan(math.radians(rng.uniform(-5, 5)))
            xc = xc0 + tilt * (yy - yc)
            across = np.clip(w / 2 + 0.5 - np.abs(xx - xc), 0, 1)
            along = np.clip(length / 2 + 0.5 - np.abs(yy - yc), 0, 1)
            amp = math.exp(rng.uniform(math.log(6), math.log(320)))  # faint .. saturated
            ramp = 1 + rng.uniform(-0.5, 0.5) * (yy - yc) / length
            bar = amp * ramp * across * along
            if rng.random() < 0.4:  # bloom around a bright bar
                halo = np.exp(-((xx - xc) ** 2) / (2 * rng.uniform(1.5, 4) ** 2)) * along
                bar = bar + rng.uniform(0.1, 0.4) * amp * halo
            p = p + bar
            inner.append((side, xc0 + (w / 2 if side == 0 else -w / 2), yc, length))
        kind = 4 if cut else (0 if nbars == 0 else nbars)
        if not cut and inner and rng.random() < 0.3:  # a plate edge or sticker fragment by a bar
            kind = 3
            side, x_in, yc, length = inner[int(rng.integers(len(inner)))]
            if rng.random() < 0.5:  # the plate's dark metal edge then a bit of the sticker
                gap = rng.uniform(0.5, 2.5)
                wid = rng.uniform(1, 4)
                x0 = x_in + gap if side == 0 else x_in - gap - wid
                x0 = min(max(x0, 0), 7 - wid) if side == 0 else max(x0, W - 8)
                x1 = x0 + wid
                h = rng.uniform(0.3, 0.9) * H
                y0 = rng.uniform(0, H - h)
                m = (np.clip(np.minimum(xx - x0 + 0.5, x1 - xx + 0.5), 0, 1)
                     * np.clip(np.minimum(yy - y0 + 0.5, y0 + h - yy + 0.5), 0, 1))
                p = p + rng.uniform(8, 120) * m
            else:  # the plate's top or bottom edge: a short horizontal line from the side
                y0 = yc + rng.choice([-1, 1]) * length / 2 + rng.uniform(-1.5, 1.5)
                reach = rng.uniform(2, 7)
                m = (np.clip(1.5 - np.abs(yy - y0), 0, 1)
                     * np.clip((reach - xx if side == 0 else xx - (W - 1 - reach)) + 0.5, 0, 1))
                p = p + rng.uniform(10, 90) * m
        if cut:  # a bright sticker fragment cut off at one side
            side = int(rng.random() < 0.5)
            ws = int(rng.integers(2, 8))  # visible width
            cols = np.arange(ws) if side == 0 else np.arange(W - ws, W)
            if len(donors) and rng.random() < 0.6:  # a strip of a plate's digit region
                dn = donors[int(rng.integers(len(donors)))].astype(np.float64)
                c0 = int(rng.integers(8, 25 - ws))
                strip = dn[:, c0:c0 + ws]
                lo = np.percentile(dn, 20)
                dy = int(rng.integers(-4, 5))
                strip = np.roll(strip, dy, axis=0)
                p[:, cols] = np.maximum(p[:, cols], bg + (strip - lo) * rng.uniform(0.5, 1.6))
            else:  # a bright blob (stroke end, sticker corner) past the edge
                cx = (-rng.uniform(0, 4)) if side == 0 else W - 1 + rng.uniform(0, 4)
                rx, ry = rng.uniform(2.5, 7), rng.uniform(3, 16)
                cy = rng.uniform(ry * 0.5, H - ry * 0.5)
                blob = np.clip(1.5 - 1.5 * np.hypot((xx - cx) / rx, (yy - cy) / ry), 0, 1) ** 0.5
                blob[:, ws:W - ws] = 0
                p = p + rng.uniform(40, 230) * blob
        if rng.random() < 0.6:
            p = _blur(p, rng.uniform(0.3, 1.3))
        sd = np.sqrt(rng.uniform(0.5, 6) ** 2 + rng.uniform(0, 0.5) * np.clip(p, 0, 255))
        p = p + sd * rng.standard_normal((H, W))
        out[i] = np.round(np.clip(p, 0, 255))
        kinds[i] = kind
    return out, kinds


# ---------------------------------------------------------------------------------------------
# Network, augmentation, training (JAX); imported lazily so --help stays fast.

def build(args):
    import jax
    import jax.numpy as jnp
    import flax.linen as nn
    import optax
    from jax import lax

    dn = ("NCHW", "OIHW", "NCHW")

    def standardise(x):
        # Mean and variance over the patch as 40x32 convolutions (each one ONNX Conv).
        box = np.full((1, 1, PATCH_H, PATCH_W), 1.0 / (PATCH_H * PATCH_W), np.float32)
        mean = lax.conv_general_dilated(x, box, (1, 1), "VALID", dimension_numbers=dn)
        c = x - mean
        var = lax.conv_general_dilated(c * c, box, (1, 1), "VALID", dimension_numbers=dn)
        return c / jnp.maximum(jnp.sqrt(var), STD_FLOOR)

    class Conv(nn.Module):
        """A convolution on NCHW tensors (flax's own is NHWC), so the export needs no transposes."""
        features: int
        kernel: tuple = (3, 3)
        stride: int = 1
        pad: int = 1

        @nn.compact
        def __call__(self, x):
            k = self.param("kernel", nn.initializers.he_normal(in_axis=(1, 2, 3), out_axis=0),
                           (self.features, x.shape[1], *self.kernel))
            b = self.param("bias", nn.initializers.zeros, (self.features,))
            y = lax.conv_general_dilated(x, k, (self.stride,) * 2, ((self.pad,) * 2,) * 2,
                                         dimension_numbers=dn)
            return y + b[None, :, None, None]

    widths = tuple(args.widths)
    hidden = args.hidden

    class NumberNet(nn.Module):
        @nn.compact
        def __call__(self, patch):  # float32[N, 1, 40, 32], grey 0-255
            x = standardise(patch)
            for w in widths:
                x = nn.relu(Conv(w, stride=2)(x))
            # The dense layer over the whole feature map, as a convolution of the map's size.
            x = nn.relu(Conv(hidden, kernel=tuple(x.shape[2:]), pad=0)(x))
            x = lax.squeeze(x, (2, 3))
            return nn.Dense(len(CLASS_NAMES))(x)

    net = NumberNet()

    # --- augmentation -------------------------------------------------------------------------
    # Per patch, one vector of uniforms drives every choice. The separable linear steps (low
    # resolution, then blur) are one pair of matrices, p -> My @ p @ Mx.T, from a bank of
    # precomputed combinations (12 resolutions and none, 11 Gaussian sigmas, 8 motion lengths in
    # two directions and none); sensor noise comes from a fixed bank of noise fields (drawing 1280
    # normals per patch costs more than the training step on a CPU); the JPEG-like step runs on
    # the whole batch as one matrix product. Everything is computed for every patch and kept or
    # dropped with jnp.where.
    H, W = PATCH_H, PATCH_W
    yy, xx = jnp.meshgrid(jnp.arange(H, dtype=jnp.float32), jnp.arange(W, dtype=jnp.float32),
                          indexing="ij")
    q50 = jnp.array([
        [16, 11, 10, 16, 24, 40, 51, 61], [12, 12, 14, 19, 26, 58, 60, 55],
        [14, 13, 16, 24, 40, 57, 69, 56], [14, 17, 22, 29, 51, 87, 80, 62],
        [18, 22, 37, 56, 68, 109, 103, 77], [24, 35, 55, 64, 81, 104, 113, 92],
        [49, 64, 78, 87, 103, 121, 120, 101], [72, 92, 95, 98, 112, 100, 103, 99]], jnp.float32)
    kk = np.arange(8)
    dct = np.sqrt(2 / 8) * np.cos((2 * kk[None, :] + 1) * kk[:, None] * np.pi / 16)
    dct[0] /= np.sqrt(2)
    dct = jnp.asarray(dct, jnp.float32)
    noise_bank = jnp.asarray(np.random.default_rng(args.seed + 17).standard_normal(
        (2048, H, W), dtype=np.float32))
    n_uniforms = 64

    def homography(src, dst):
        rows = []
        for i in range(4):
            (x0, y0), (u_, v_) = src[i], dst[i]
            rows.append(jnp.stack([x0, y0, 1.0, 0.0, 0.0, 0.0, -u_ * x0, -u_ * y0]))
            rows.append(jnp.stack([0.0, 0.0, 0.0, x0, y0, 1.0, -v_ * x0, -v_ * y0]))
        h = jnp.linalg.solve(jnp.stack(rows), dst.reshape(-1))
        return jnp.append(h, 1.0).reshape(3, 3)

    def band(k, n):
        """n x n matrix of the 7-tap filter k, edges clamped."""
        m = np.zeros((n, n))
        for i in range(n):
            for t, w in zip(range(-3, 4), k):
                m[i, min(max(i + t, 0), n - 1)] += w
        return m

    def resample(c, n):
        """len(c) x n matrix that samples linearly at coordinates c, edges clamped."""
        c = np.clip(c, 0, n - 1)
        i0 = np.floor(c).astype(int)
        w = c - i0
        m = np.zeros((len(c), n))
        m[np.arange(len(c)), i0] += 1 - w
        m[np.arange(len(c)), np.minimum(i0 + 1, n - 1)] += w
        return m

    def gauss(sigma):
        g = np.exp(-np.arange(-3, 4) ** 2 / (2 * sigma ** 2))
        return g / g.sum()

    def lowres(f, n):
        """Area-filtered down to f of the size and back up."""
        i = np.arange(n, dtype=np.float64)
        return resample((i + 0.5) * f - 0.5, n) @ resample((i + 0.5) / f - 0.5, n) @ band(gauss(0.5 / f), n)

    delta = (np.arange(-3, 4) == 0).astype(np.float64)
    low_levels = np.linspace(0.35, 0.9, 12)
    sigmas = np.linspace(0.4, 1.4, 11)
    lengths = np.linspace(1.5, 5.0, 8)
    boxes = [np.clip(length / 2 - np.abs(np.arange(-3, 4)) + 0.5, 0, 1) for length in lengths]
    boxes = [b / b.sum() for b in boxes]
    lows = [(np.eye(H), np.eye(W))] + [(lowres(f, H), lowres(f, W)) for f in low_levels]
    blurs = ([(delta, delta)] + [(gauss(s_), gauss(s_)) for s_ in sigmas]
             + [(delta, b) for b in boxes] + [(b, delta) for b in boxes])  # (ky, kx)
    my_bank = jnp.asarray(np.stack([band(ky, H) @ ly for ly, _ in lows for ky, _ in blurs]), jnp.float32)
    mx_bank = jnp.asarray(np.stack([band(kx, W) @ lx for _, lx in lows for _, kx in blurs]), jnp.float32)
    n_blurs = len(blurs)
    dct2 = jnp.asarray(np.kron(dct, dct), jnp.float32)  # vec(D b D^T) = kron(D, D) vec(b)

    def augment_one(p, r, noise, geo):
        """One random variant of a patch (float grey 0-255, [40, 32]); r: n_uniforms in [0, 1);
        geo: whether the geometric jitter applies (not to the synthetic gap negatives, whose side
        bars it would move toward the centre, where a "1" is)."""
        it = iter(range(n_uniforms))

        def u(lo, hi):
            return lo + (hi - lo) * r[next(it)]

        def coin(prob):
            return r[next(it)] < prob

        # Geometry: corner error of the detector (each corner up to 1.5 px), shift (2 px) and
        # scale (0.85-1.15, each axis on its own: plates from boxes rather than corners).
        src = jnp.array([[0, 0], [W - 1, 0], [W - 1, H - 1], [0, H - 1]], jnp.float32)
        centre = jnp.array([(W - 1) / 2, (H - 1) / 2])
        jitter = jnp.stack([jnp.stack([u(-1.5, 1.5), u(-1.5, 1.5)]) for _ in range(4)])
        zoom = u(0.85, 1.15) * jnp.stack([u(0.94, 1.06), 1.0])
        dst = centre + (src - centre) * zoom + jnp.stack([u(-2, 2), u(-2, 2)]) + jitter
        hm = homography(dst, src)  # output pixel -> input pixel
        m = hm @ jnp.stack([xx.ravel(), yy.ravel(), jnp.ones(H * W)])
        warped = jax.scipy.ndimage.map_coordinates(p, [m[1] / m[2], m[0] / m[2]], order=1,
                                                   mode="nearest").reshape(H, W)
        p = jnp.where(coin(0.7) & geo, warped, p)
        # Low resolution (a far plate): area-filtered down to 35-90 % and back up; then blur:
        # Gaussian (sigma 0.4-1.4) or motion (a horizontal or vertical box of 1.5-5 px).
        low = jnp.where(coin(0.2), 1 + jnp.floor(u(0, len(low_levels) - 1e-3)), 0)
        kind = u(0, 1)
        gauss_i = 1 + jnp.floor(u(0, len(sigmas) - 1e-3))
        box_i = 1 + len(sigmas) + jnp.floor(u(0, 2 * len(lengths) - 1e-3))
        blur = jnp.where(kind < 0.25, gauss_i, jnp.where(kind < 0.4, box_i, 0))
        c = (low * n_blurs + blur).astype(jnp.int32)
        p = my_bank[c] @ p @ mx_bank[c].T
        # Stroke weight (font, blooming): a 2-px grey dilation or erosion along one axis.
        axis = coin(0.5)
        nb = jnp.where(axis, jnp.pad(p, ((0, 0), (1, 0)), mode="edge")[:, :W],
                       jnp.pad(p, ((1, 0), (0, 0)), mode="edge")[:H])
        weight = u(0, 1)
        p = jnp.where(weight < 0.15, jnp.maximum(p, nb), jnp.where(weight < 0.25, jnp.minimum(p, nb), p))
        # Exposure (gain, gamma), contrast about the mean and black level.
        gain = jnp.exp(u(math.log(0.45), math.log(2.0)))
        gamma = u(0.7, 1.4)
        p = jnp.where(coin(0.8), 255.0 * (jnp.clip(p, 0, 255) / 255.0) ** gamma * gain, p)
        contrast, black = u(0.5, 1.3), u(-20.0, 40.0)
        p = jnp.where(coin(0.5), p.mean() + (p - p.mean()) * contrast + black, p)
        # Occlusion: a dark or bright rectangle.
        oh, ow = u(H / 6, H / 3), u(W / 5, W / 2)
        oy, ox = u(0, H - oh), u(0, W - ow)
        inside = (yy >= oy) & (yy < oy + oh) & (xx >= ox) & (xx < ox + ow)
        shade = jnp.where(coin(0.6), u(0, 60), u(150, 255))
        p = jnp.where(coin(0.2) & inside, shade, p)
        # Glare: a bright blob (a lamp), or bright bands at one or both sides (the light bars
        # when the region is too wide, the other colour's glow).
        cy, cx, s = u(0, H), u(0, W), u(2, 9)
        blob = u(40, 180) * jnp.exp(-((yy - cy) ** 2 + (xx - cx) ** 2) / (2 * s * s))
        left = u(30, 200) * jnp.exp(-((xx - u(-3, 3)) ** 2) / (2 * u(1, 3) ** 2))
        right = u(30, 200) * jnp.exp(-((xx - u(W - 4, W + 2)) ** 2) / (2 * u(1, 3) ** 2))
        side = u(0, 1)
        bands = jnp.where(side < 0.4, left, 0.0) + jnp.where(side > 0.3, right, 0.0)
        kind = u(0, 1)
        p = p + jnp.where(kind < 0.12, blob, jnp.where(kind < 0.4, bands, 0.0))
        # Haze: the glow of a hall lit in the enemy colour, of the light bars beside the sticker
        # and of a backlit sticker, a broad smooth field (sigma 8-30 px, centred anywhere up to
        # a patch width outside) over which the numeral keeps only part of its contrast.
        hy, hx, hs = u(-H / 2, 1.5 * H), u(-W, 2 * W), u(8, 30)
        haze = u(40, 170) * jnp.exp(-((yy - hy) ** 2 + (xx - hx) ** 2) / (2 * hs * hs))
        keep = u(0.35, 0.9)
        hazed = p.mean() + (p - p.mean()) * keep + haze + u(0, 60)
        p = jnp.where(coin(args.haze), hazed, p)
        # Sensor noise: read noise and shot noise.
        sd = jnp.sqrt(u(1, 8) ** 2 + u(0, 0.5) * jnp.clip(p, 0, 255))
        p = p + jnp.where(coin(0.7), sd * noise * jnp.where(coin(0.5), 1.0, -1.0), 0.0)
        # JPEG-like (in augment, on the whole batch): quality 25-85, in 30 % of the patches.
        return jnp.clip(p, 0, 255), u(25, 85), coin(0.3)

    def augment(key, xb, prob, geo=None):
        """Augments a share `prob` of the batch xb (float [B, 40, 32]); the rest stays clean.
        geo: bool [B], whether each patch gets the geometric jitter (default: all)."""
        k1, k2, k3 = jax.random.split(key, 3)
        r = jax.random.uniform(k1, (xb.shape[0], n_uniforms))
        noise = noise_bank[jax.random.randint(k2, (xb.shape[0],), 0, noise_bank.shape[0])]
        geo = jnp.ones(xb.shape[0], bool) if geo is None else geo
        aug, q, jpeg = jax.vmap(augment_one)(xb, r, noise, geo)
        # JPEG-like: 8x8 DCT blocks quantised with the luminance table at quality q.
        scale = jnp.where(q < 50, 5000 / q, 200 - 2 * q)[:, None, None]
        table = jnp.maximum(jnp.floor((q50.reshape(1, 1, 64) * scale + 50) / 100), 1)
        b = xb.shape[0]
        blocks = (aug - 128).reshape(b, H // 8, 8, W // 8, 8).transpose(0, 1, 3, 2, 4)
        coef = blocks.reshape(b, -1, 64) @ dct2.T
        coef = jnp.round(coef / table) * table
        back = (coef @ dct2).reshape(b, H // 8, W // 8, 8, 8).transpose(0, 1, 3, 2, 4)
        aug = jnp.where(jpeg[:, None, None], back.reshape(b, H, W) + 128, aug)
        aug = jnp.round(jnp.clip(aug, 0, 255))
        use = jax.random.uniform(k3, (xb.shape[0], 1, 1)) < prob
        return jnp.where(use, aug, xb)

    augment_jit = jax.jit(augment)

    def make_trainer(total_steps):
        sched = optax.warmup_cosine_decay_schedule(0.0, args.lr, min(200, total_steps // 10),
                                                   total_steps, args.lr * 0.02)
        tx = optax.adamw(sched, weight_decay=args.weight_decay)

        @jax.jit
        def step(params, opt, key, x_all, y_all, geo_all, idx):
            xb = augment(key, x_all[idx].astype(jnp.float32), args.augment_prob, geo_all[idx])
            yb = y_all[idx]

            def loss_fn(p):
                logits = net.apply(p, xb[:, None])
                return optax.softmax_cross_entropy_with_integer_labels(logits, yb).mean()

            loss, grads = jax.value_and_grad(loss_fn)(params)
            updates, opt = tx.update(grads, opt, params)
            return optax.apply_updates(params, updates), opt, loss

        return tx, step

    trainers = {}

    @jax.jit
    def logits_fn(params, xb):
        return net.apply(params, xb[:, None])

    def predict_logits(params, x, chunk=1024):
        out = []
        for i in range(0, len(x), chunk):
            xb = x[i:i + chunk].astype(np.float32)
            n = len(xb)
            if n < chunk:  # one compiled shape
                xb = np.concatenate([xb, np.zeros((chunk - n, PATCH_H, PATCH_W), np.float32)])
            out.append(np.asarray(logits_fn(params, jnp.asarray(xb)))[:n])
        return np.concatenate(out) if out else np.zeros((0, len(CLASS_NAMES)), np.float32)

    def train(x_dev, y_dev, geo_dev, sim_idx, real_idx, gap_idx, seed, label):
        """Trains one model on the patches x_dev[sim_idx], x_dev[real_idx] and x_dev[gap_idx]
        (uint8 [M, 40, 32] on the device, labels y_dev, geo_dev: geometric jitter or not); every
        epoch has each sim patch once, and real patches and synthetic gap negatives make up
        `--real-share` and `--gap-share` of it (drawn with repetition)."""
        t0 = time.time()
        rng = np.random.default_rng(seed)
        key = jax.random.key(seed)
        params = net.init(jax.random.fold_in(key, 0), jnp.zeros((1, 1, PATCH_H, PATCH_W)))
        share = args.real_share if len(real_idx) else 0.0
        gshare = args.gap_share if len(gap_idx) else 0.0
        epoch_size = len(sim_idx) / (1 - share - gshare)
        n_real = int(round(share * epoch_size))
        n_gap = int(round(gshare * epoch_size))
        per_epoch = (len(sim_idx) + n_real + n_gap) // args.batch
        total = per_epoch * args.epochs
        if total not in trainers:
            trainers[total] = make_trainer(total)
        tx, step = trainers[total]
        opt = tx.init(params)
        losses, k = [], 0
        for epoch in range(args.epochs):
            order = np.concatenate([sim_idx, rng.choice(real_idx, n_real) if n_real else [],
                                    rng.choice(gap_idx, n_gap) if n_gap else []]).astype(np.int64)
            order = rng.permutation(order)[:per_epoch * args.batch].reshape(per_epoch, args.batch)
            ep_loss = []
            for idx in order:
                params, opt, loss = step(params, opt, jax.random.fold_in(key, 1 + k), x_dev, y_dev,
                                         geo_dev, jnp.asarray(idx, jnp.int32))
                ep_loss.append(loss)
                k += 1
            losses.append(float(np.mean([float(v) for v in ep_loss])))
            if epoch == 0 or (epoch + 1) % 5 == 0 or epoch + 1 == args.epochs:
                log(f"{label}: epoch {epoch + 1}/{args.epochs} loss {losses[-1]:.4f} "
                    f"({time.time() - t0:.0f} s)")
        return params, dict(steps=total, seconds=time.time() - t0, final_loss=losses[-1],
                            real_per_epoch=n_real, gap_per_epoch=n_gap, sim=len(sim_idx),
                            real=len(real_idx), gap=len(gap_idx))

    return dict(jax=jax, jnp=jnp, net=net, train=train, predict_logits=predict_logits,
                augment=augment_jit)


# ---------------------------------------------------------------------------------------------
# Calibration and figures

def softmax(z):
    z = z - z.max(axis=1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=1, keepdims=True)


def nll(logits, y, t):
    p = softmax(logits.astype(np.float64) / t)
    return float(-np.log(np.maximum(p[np.arange(len(y)), y], 1e-300)).mean())


def fit_temperature(logits, y):
    """The temperature that minimises NLL: a log grid, then golden-section search."""
    grid = np.exp(np.linspace(np.log(0.05), np.log(20.0), 121))
    best = int(np.argmin([nll(logits, y, t) for t in grid]))
    lo, hi = np.log(grid[max(best - 1, 0)]), np.log(grid[min(best + 1, len(grid) - 1)])
    g = (math.sqrt(5) - 1) / 2
    a, b = hi - g * (hi - lo), lo + g * (hi - lo)
    for _ in range(40):
        if nll(logits, y, math.exp(a)) < nll(logits, y, math.exp(b)):
            hi, b = b, a
            a = hi - g * (hi - lo)
        else:
            lo, a = a, b
            b = lo + g * (hi - lo)
    return float(math.exp((lo + hi) / 2))


def ece(probs, y, bins=ECE_BINS):
    if len(y) == 0:
        return float("nan")
    conf, pred = probs.max(axis=1), probs.argmax(axis=1)
    right = (pred == y).astype(np.float64)
    edges = np.linspace(0, 1, bins + 1)
    total = 0.0
    for i in range(bins):
        m = (conf > edges[i]) & (conf <= edges[i + 1]) if i else (conf >= 0) & (conf <= edges[1])
        if m.any():
            total += m.sum() / len(y) * abs(right[m].mean() - conf[m].mean())
    return float(total)


def confusion(y_true, y_pred):
    m = np.zeros((9, 9), dtype=int)
    for t, p in zip(y_true, y_pred):
        m[t, p] += 1
    return m


def confusion_md(m):
    lines = ["| true \\ predicted | " + " | ".join(CLASS_NAMES) + " |", "|---" * 10 + "|"]
    for i, row in enumerate(m):
        if row.sum():
            lines.append(f"| {CLASS_NAMES[i]} | " + " | ".join(str(v) for v in row) + " |")
    return "\n".join(lines)


def plate_figures(y, pred):
    """(plates read right, plates, negatives rejected, negatives)."""
    plate = y != NEG
    return (int((pred[plate] == y[plate]).sum()), int(plate.sum()),
            int((pred[~plate] == NEG).sum()), int((~plate).sum()))


def frac(a, b):
    return f"{a}/{b} ({a / b:.1%})" if b else "–"


def grouped_folds(recordings, sizes, k):
    """Recordings to k folds, largest first into the fold with fewest patches (deterministic)."""
    folds = [[] for _ in range(k)]
    load_ = [0] * k
    for r in sorted(recordings, key=lambda r: (-sizes[r], r)):
        i = min(range(k), key=lambda j: (load_[j], j))
        folds[i].append(r)
        load_[i] += sizes[r]
    return [sorted(f) for f in folds if f]


# ---------------------------------------------------------------------------------------------
# Export

def export_onnx(lib, params, temperature, path, seed):
    import onnx
    from jax2onnx import to_onnx

    jax, net = lib["jax"], lib["net"]
    inv_t = np.float32(1.0 / temperature)

    def probs_fn(patch):
        return jax.nn.softmax(net.apply(params, patch) * inv_t, axis=-1)

    model = to_onnx(probs_fn, [("N", 1, PATCH_H, PATCH_W)], model_name="hawkeye_number",
                    opset=OPSET, input_names=["patch"], output_names=["probs"])
    model.producer_name = "hawkeye tools/train_number.py (jax2onnx)"
    model.producer_version = version("jax2onnx")
    model.doc_string = ("hawkeye number classifier: patch float32[N,1,40,32] grey 0-255 -> "
                        "probs float32[N,9] (1,2,3,4,5,outpost,sentry,base,negative); "
                        f"temperature {temperature:.4f}; seed {seed}")
    onnx.checker.check_model(model, full_check=True)
    ops = [n.op_type for n in model.graph.node]
    assert all(n.domain in ("", "ai.onnx") for n in model.graph.node), "non-standard op domain"
    assert not any(t.data_location == onnx.TensorProto.EXTERNAL for t in model.graph.initializer)
    (inp,), (out,) = model.graph.input, model.graph.output
    dims = lambda v: [d.dim_param or d.dim_value for d in v.type.tensor_type.shape.dim]
    assert (inp.name, dims(inp)) == ("patch", ["N", 1, PATCH_H, PATCH_W]), (inp.name, dims(inp))
    assert (out.name, dims(out)) == ("probs", ["N", len(CLASS_NAMES)]), (out.name, dims(out))
    onnx.save(model, path + ".tmp")
    os.replace(path + ".tmp", path)  # readers (the detector's tests) never see half a file
    return probs_fn, ops


def runtime_venv_check(path, probe, want):
    """Runs the model with the project's runtime .venv (the onnxruntime the detector loads)."""
    py = os.path.join(ROOT, ".venv", "bin", "python")
    if not os.path.exists(py):
        return None
    with tempfile.TemporaryDirectory(prefix="hawkeye-ort-") as d:
        np.save(os.path.join(d, "probe.npy"), probe)
        code = ("import sys, numpy as np, onnxruntime as ort\n"
                "s = ort.InferenceSession(sys.argv[1], providers=['CPUExecutionProvider'])\n"
                "p = s.run(['probs'], {'patch': np.load(sys.argv[2])})[0]\n"
                "np.save(sys.argv[3], p)\nprint(ort.__version__)\n")
        r = subprocess.run([py, "-c", code, path, os.path.join(d, "probe.npy"),
                            os.path.join(d, "probs.npy")], capture_output=True, text=True)
        if r.returncode:
            raise RuntimeError(f".venv onnxruntime failed on {path}: {r.stderr.strip()}")
        got = np.load(os.path.join(d, "probs.npy"))
        return r.stdout.strip(), float(np.abs(got - want).max())


# ---------------------------------------------------------------------------------------------

def git_commit():
    try:
        head = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], cwd=ROOT, check=True,
                              capture_output=True, text=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "tools/train_number.py"],
                               cwd=ROOT, capture_output=True, text=True).stdout.strip()
        return head + (" (tools/train_number.py modified)" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def sha256(path, n=None):
    h = hashlib.sha256()
    with open(path, "rb") as f:
        h.update(f.read())
    return h.hexdigest()[:n] if n else h.hexdigest()


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--hawkeye", default=os.path.join(ROOT, "target", "release", "hawkeye"),
                    help="hawkeye binary for `dataset patches` (default: target/release/hawkeye)")
    ap.add_argument("--data", help="existing `hawkeye dataset patches` output (default: dump anew)")
    ap.add_argument("--set", action="append", default=[], metavar="DIR",
                    help="a team's reviewed set (hawkeye dataset from-recording + review) to train on too; "
                         "repeat for several")
    ap.add_argument("--val-data", help="existing calibration dump (sim only; default: dump anew)")
    ap.add_argument("--frames", type=int, default=4000, help="arena frames to render")
    ap.add_argument("--val-frames", type=int, default=800, help="arena frames of the calibration set")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--epochs", type=int, default=24)
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--lr", type=float, default=3e-3)
    ap.add_argument("--weight-decay", type=float, default=1e-4)
    ap.add_argument("--widths", type=int, nargs=3, default=[8, 16, 32], help="conv channels")
    ap.add_argument("--hidden", type=int, default=64)
    ap.add_argument("--augment-prob", type=float, default=0.85,
                    help="share of training patches augmented (the rest are seen clean)")
    ap.add_argument("--haze", type=float, default=0.3,
                    help="share of the augmented patches that get the haze (a broad glow that "
                         "takes part of the numeral's contrast); 0: none")
    ap.add_argument("--real-share", type=float, default=0.15,
                    help="share of each epoch drawn from the real training patches")
    ap.add_argument("--gap-negatives", type=int, default=4000,
                    help="synthetic gap negatives (the view between two plates) made once per run")
    ap.add_argument("--gap-held-out", type=int, default=1000,
                    help="synthetic gap negatives of another seed, held out for the rejection rate")
    ap.add_argument("--gap-share", type=float, default=0.1,
                    help="share of each epoch drawn from the synthetic gap negatives")
    ap.add_argument("--accept", type=float, default=0.55,
                    help="the detector's min_label_confidence, for the acceptance figures")
    ap.add_argument("--folds", type=int, default=5,
                    help="k of the grouped k-fold over real recordings (at most one per recording)")
    ap.add_argument("--fold-models", default=os.path.join(ROOT, "target", "number-folds"),
                    help="where each fold's model goes, with folds.json naming the recordings it "
                         "never saw (`hawkeye bench detect --number-folds DIR` reads the real "
                         "frames with them); empty: not written")
    ap.add_argument("--out", default=os.path.join(ROOT, "models", "number.onnx"))
    ap.add_argument("--report", default=os.path.join(ROOT, "models", "number_report.md"))
    args = ap.parse_args()
    t_start = time.time()
    try:
        import flax, jax, jax2onnx, onnx, onnxruntime, optax  # noqa: F401
    except ImportError as e:
        sys.exit(f"train_number: {e.name} is not installed for {sys.executable}: run "
                 "scripts/setup-train.sh, then .venv-train/bin/python tools/train_number.py")

    tmp = tempfile.TemporaryDirectory(prefix="hawkeye-patches-")
    exe = args.hawkeye
    if (args.data is None or args.val_data is None) and not os.path.exists(exe):
        if os.path.abspath(exe) == os.path.join(ROOT, "target", "release", "hawkeye"):
            log("building hawkeye (cargo build --release -p hawkeye)")
            subprocess.run(["cargo", "build", "--release", "-p", "hawkeye"], cwd=ROOT, check=True)
        else:
            sys.exit(f"train_number: {exe} not found")
    data, val_data = args.data, args.val_data
    if data is None:
        data = os.path.join(tmp.name, "train")
        dump_patches(exe, data, args.frames, args.seed, sets=args.set)
    if val_data is None:
        val_data = os.path.join(tmp.name, "calibration")
        dump_patches(exe, val_data, args.val_frames, args.seed + 1000, real=False)
    t_dump = time.time() - t_start
    d = load(data)
    v = load(val_data)
    x, y, src, split, rec = d["x"], d["y"], d["src"], d["split"], d["rec"]
    is_real = src == "real"
    sim_train = (src == "sim") & (split == "train")
    sim_test = (src == "sim") & (split == "test")
    vx, vy = v["x"][v["src"] == "sim"], v["y"][v["src"] == "sim"]
    log(f"{len(x)} patches ({sim_train.sum()} sim train, {sim_test.sum()} sim held-out, "
        f"{is_real.sum()} real in {len(set(rec[is_real]))} recordings); {len(vx)} calibration; "
        f"dumps {t_dump:.0f} s")

    # Synthetic gap negatives: fragments of sim training plates for the training set, of sim
    # held-out plates for the held-out set (another seed).
    plate = y != NEG
    t0 = time.time()
    gap_x, gap_kind = gap_negatives(args.gap_negatives, args.seed + 2000, x[sim_train & plate])
    gap_tx, gap_tkind = gap_negatives(args.gap_held_out, args.seed + 3000, x[sim_test & plate])
    log(f"{len(gap_x)} synthetic gap negatives for training, {len(gap_tx)} held out "
        f"({time.time() - t0:.1f} s)")

    lib = build(args)
    jax, jnp = lib["jax"], lib["jnp"]
    # Calibration set: every patch clean, and once augmented (fixed key).
    cal_x = np.concatenate([vx, np.asarray(lib["augment"](
        jax.random.key(args.seed + 7), jnp.asarray(vx, jnp.float32), 1.0)).astype(np.uint8)])
    cal_y = np.concatenate([vy, vy])
    # On the device: the dump's patches, then the synthetic gap negatives (no geometric jitter).
    x_dev = jnp.asarray(np.concatenate([x, gap_x]))
    y_dev = jnp.asarray(np.concatenate([y, np.full(len(gap_x), NEG, np.int32)]))
    geo_dev = jnp.asarray(np.arange(len(x) + len(gap_x)) < len(x))
    sim_idx = np.flatnonzero(sim_train)
    gap_idx = len(x) + np.arange(len(gap_x))

    # --- grouped k-fold over real recordings ---------------------------------------------------
    recordings = sorted(set(rec[is_real]))
    sizes = Counter(rec[is_real])
    k = min(args.folds, len(recordings))
    folds = grouped_folds(recordings, sizes, k) if k >= 2 else []
    oof_logits = np.zeros((len(x), 9), np.float32)
    oof_t = np.ones(len(x))
    fold_info = []
    for fi, held in enumerate(folds):
        out_fold = is_real & np.isin(rec, held)
        params, info = lib["train"](x_dev, y_dev, geo_dev, sim_idx,
                                    np.flatnonzero(is_real & ~out_fold), gap_idx,
                                    args.seed * 100 + fi + 1, f"fold {fi + 1}/{len(folds)}")
        t = fit_temperature(lib["predict_logits"](params, cal_x), cal_y)
        oof_logits[out_fold] = lib["predict_logits"](params, x[out_fold])
        oof_t[out_fold] = t
        sim_pred = lib["predict_logits"](params, x[sim_test]).argmax(axis=1)
        info.update(held=held, temperature=t, n_held=int(out_fold.sum()),
                    sim_acc=float((sim_pred == y[sim_test]).mean()))
        fold_info.append(info)
        acc = (oof_logits[out_fold].argmax(axis=1) == y[out_fold]).mean()
        log(f"fold {fi + 1}: held out {', '.join(held)}: real {acc:.4f}, T {t:.3f}")
        if args.fold_models:
            os.makedirs(args.fold_models, exist_ok=True)
            export_onnx(lib, params, t, os.path.join(args.fold_models, f"fold{fi + 1}.onnx"),
                        args.seed)
    if args.fold_models and folds:
        source = args.data or f"hawkeye dataset patches --count {args.frames} --seed {args.seed}"
        manifest = {"seed": args.seed, "commit": git_commit(), "data": source,
                    "folds": [{"model": f"fold{i + 1}.onnx", "recordings": list(held)}
                              for i, held in enumerate(folds)]}
        with open(os.path.join(args.fold_models, "folds.json"), "w") as fh:
            json.dump(manifest, fh, indent=1)
        log(f"fold models and folds.json in {args.fold_models}")

    # --- the shipped model: sim train + all real -----------------------------------------------
    params, final = lib["train"](x_dev, y_dev, geo_dev, sim_idx, np.flatnonzero(is_real), gap_idx,
                                 args.seed * 100, "final")
    cal_logits = lib["predict_logits"](params, cal_x)
    temperature = fit_temperature(cal_logits, cal_y)
    sim_logits = lib["predict_logits"](params, x[sim_test])
    log(f"final: T {temperature:.3f}, calibration NLL {nll(cal_logits, cal_y, 1.0):.4f} -> "
        f"{nll(cal_logits, cal_y, temperature):.4f}")

    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    probs_fn, ops = export_onnx(lib, params, temperature, args.out, args.seed)
    extra_ops = sorted(set(ops) - ALLOWED_OPS)
    assert not extra_ops, f"ops outside the runtime's list: {extra_ops}"
    import onnxruntime as ort

    sess = ort.InferenceSession(args.out, providers=["CPUExecutionProvider"])
    probe_mask = sim_test | is_real
    probe = x[probe_mask].astype(np.float32)[:, None]
    got = sess.run(["probs"], {"patch": probe})[0]
    want = np.concatenate([np.asarray(jax.jit(probs_fn)(jnp.asarray(probe[i:i + 1024])))
                           for i in range(0, len(probe), 1024)])
    diff = float(np.abs(got - want).max())
    # Probabilities: float32 convolutions summed in another order by the two runtimes.
    assert diff < 5e-4, diff
    one = sess.run(["probs"], {"patch": probe[:1]})[0]  # dynamic batch: N = 1 too
    assert one.shape == (1, 9) and np.abs(one - got[:1]).max() < 1e-5
    # The synthetic gap negatives held out and the failing two-plate gap patch, by the ONNX file.
    gap_ex = gap_example().astype(np.float32)[None, None]
    gap_ex_p = sess.run(["probs"], {"patch": gap_ex})[0][0]
    gap_tp = np.concatenate([sess.run(["probs"], {"patch": gap_tx[i:i + 1024].astype(np.float32)[:, None]})[0]
                             for i in range(0, len(gap_tx), 1024)]) if len(gap_tx) else np.zeros((0, 9))
    venv = runtime_venv_check(args.out, np.concatenate([probe[:512], gap_ex]),
                              np.concatenate([got[:512], gap_ex_p[None]]))
    size = os.path.getsize(args.out)
    assert size < 2_000_000, size
    log(f"exported {args.out} ({size} bytes, ops {sorted(set(ops))}); onnxruntime vs JAX max |diff| "
        f"{diff:.2e} on {len(probe)} held-out patches" +
        (f"; .venv onnxruntime {venv[0]} max |diff| {venv[1]:.2e}" if venv else ""))

    # --- figures -------------------------------------------------------------------------------
    sim_p_raw, sim_p = softmax(sim_logits), softmax(sim_logits / temperature)
    sim_pred = sim_p.argmax(axis=1)
    sim_acc = float((sim_pred == y[sim_test]).mean())
    sim_cm = confusion(y[sim_test], sim_pred)
    have_cv = bool(folds)
    ry = y[is_real]
    r_logits = oof_logits[is_real]
    r_p_raw = softmax(r_logits) if have_cv else None
    r_p = softmax(r_logits / oof_t[is_real][:, None]) if have_cv else None
    r_pred = r_p.argmax(axis=1) if have_cv else None
    gap_rej = gap_tp.argmax(axis=1) == NEG
    gap_acc = gap_tp[:, :NEG].max(axis=1) >= args.accept
    elapsed = time.time() - t_start
    log(f"sim held-out {sim_acc:.4f}" + (f", real (grouped CV) {(r_pred == ry).mean():.4f}"
                                         if have_cv else "") +
        f"; gap negatives held out: {gap_rej.mean():.4f} rejected, {gap_acc.mean():.4f} accepted; "
        f"gap patch " + " ".join(f"{n} {q:.3f}" for n, q in zip(CLASS_NAMES, gap_ex_p)) +
        f"; {elapsed:.0f} s")

    versions = ", ".join(f"{p} {version(p)}" for p in
                         ("jax", "jaxlib", "flax", "optax", "jax2onnx", "onnx", "onnxruntime", "numpy"))
    n_params = sum(int(np.prod(a.shape)) for a in jax.tree.leaves(params))

    def count_row(name, yy):
        c = Counter(yy.tolist())
        return f"| {name} | {len(yy)} | " + " | ".join(str(c.get(i, 0)) for i in range(9)) + " |"

    data_rows = [count_row("sim train (frames not held out)", y[sim_train]),
                 count_row("sim held-out (every 10th frame)", y[sim_test]),
                 count_row(f"calibration (sim, seed {args.seed + 1000}, x2: clean + augmented)", cal_y)]
    data_rows += [count_row(f"real `{r}`", y[rec == r]) for r in recordings]
    data_rows += [count_row(f"synthetic gap negatives, training (seed {args.seed + 2000})",
                            np.full(len(gap_x), NEG)),
                  count_row(f"synthetic gap negatives, held out (seed {args.seed + 3000})",
                            np.full(len(gap_tx), NEG))]
    gap_rows = []
    for ki, kname in enumerate(GAP_KINDS + ["**all**"]):
        m = gap_tkind == ki if ki < len(GAP_KINDS) else np.ones(len(gap_tx), bool)
        gap_rows.append(f"| {kname} | {m.sum()} | {frac(int(gap_rej[m].sum()), int(m.sum()))} | "
                        f"{frac(int(gap_acc[m].sum()), int(m.sum()))} |")
    ex_read = int(gap_ex_p.argmax())
    ex_verdict = ("rejected (negative)" if ex_read == NEG else
                  f"read as {CLASS_NAMES[ex_read]}" + (" but below the detector's threshold, so rejected"
                                                       if gap_ex_p[ex_read] < args.accept else ", ACCEPTED"))

    if have_cv:
        rec_rows = []
        for r in recordings:
            m = rec[is_real] == r
            pr, pn, nr, nn_ = plate_figures(ry[m], r_pred[m])
            fold = next(i for i, f in enumerate(folds) if r in f) + 1
            rec_rows.append(f"| `{r}` | {fold} | {m.sum()} | {frac(pr, pn)} | {frac(nr, nn_)} | "
                            f"{frac(int((r_pred[m] == ry[m]).sum()), int(m.sum()))} |")
        pr, pn, nr, nn_ = plate_figures(ry, r_pred)
        rec_rows.append(f"| **all real** | | {len(ry)} | {frac(pr, pn)} | {frac(nr, nn_)} | "
                        f"{frac(int((r_pred == ry).sum()), len(ry))} |")
        label_rows = []
        for i in range(9):
            m = ry == i
            if m.any():
                label_rows.append(f"| {CLASS_NAMES[i]} | {m.sum()} | "
                                  f"{frac(int((r_pred[m] == i).sum()), int(m.sum()))} |")
        fold_rows = [f"| {i + 1} | {', '.join(f'`{r}`' for r in f['held'])} | {f['n_held']} | "
                     f"{f['real']} | {f['temperature']:.3f} | {f['sim_acc']:.4f} | {f['seconds']:.0f} s |"
                     for i, f in enumerate(fold_info)]
        cv_md = f"""Every real recording is scored by a model trained without any frame of it (grouped {len(folds)}-fold
over {len(recordings)} recordings, same recipe as the shipped model; each fold's temperature is fitted on
the calibration set). A real figure from a recording that was in training would be no figure: frames
of one recording are nearly identical, so the shipped model (trained on every real recording) is not
scored on real data here at all.

| fold | held-out recordings | held-out patches | real patches in training | T | sim held-out acc | train time |
|---|---|---|---|---|---|---|
{chr(10).join(fold_rows)}

Per recording (plates: number read right; negatives: rejected as negative):

| recording | fold | patches | plates read right | negatives rejected | all |
|---|---|---|---|---|---|
{chr(10).join(rec_rows)}

Per label (real, out of fold):

| label | patches | right |
|---|---|---|
{chr(10).join(label_rows)}

Confusion matrix, real out of fold:

{confusion_md(confusion(ry, r_pred))}"""
        real_ece = f"| real, out of fold | {len(ry)} | {ece(r_p_raw, ry):.4f} | {ece(r_p, ry):.4f} |"
    else:
        cv_md = "(fewer than two real recordings: no grouped cross-validation)"
        real_ece = "| real | – | – | – |"

    boxes_note = "" if d["has_recording_column"] else (
        " This dump has no `recording` column (an older hawkeye build): recordings are derived from"
        " the image names, and the armor_boxes set is not in it.")
    report = f"""# Number classifier report

Produced by `tools/train_number.py` (JAX + flax + optax, exported with jax2onnx) at commit
{git_commit()}, seed {args.seed}; model `{os.path.relpath(args.out, ROOT)}` ({size} bytes, sha256 {sha256(args.out, 16)}),
{n_params} parameters. Input `patch` float32[N, 1, {PATCH_H}, {PATCH_W}] (grey 0-255 of the enemy-colour
channel, number region x ±4 cm, y ±5 cm of the plate), output `probs` float32[N, 9] (1, 2, 3, 4, 5,
outpost, sentry, base, negative); per-patch standardisation and the temperature are inside the graph.

- Versions: {versions}; Python {sys.version.split()[0]}.
- Patches: `{os.path.basename(exe)} dataset patches --count {d['meta']['frames']} --seed {d['meta']['seed']}`
  (sim and real) and `--count {v['meta']['frames']} --seed {v['meta']['seed']} --no-real` (calibration);
  hawkeye binary sha256 {sha256(exe, 12) if os.path.exists(exe) else 'n/a'}.{boxes_note}
- Split: sim by frame (the dump's own split, every 10th frame held out); real by recording (the csv's
  `split` column is ignored for real patches); calibration on its own sim dump, never on real data.
- Network: standardise, conv 3x3/2 x{args.widths[0]}, x{args.widths[1]}, x{args.widths[2]} (ReLU), dense {args.hidden} (ReLU,
  as a 5x4 convolution), dense 9, softmax. AdamW (lr {args.lr}, warmup + cosine, weight decay
  {args.weight_decay}), batch {args.batch}, {args.epochs} epochs = {final['steps']} steps; each epoch every sim
  training patch once plus {final['real_per_epoch']} draws from the {final['real']} real ones ({args.real_share:.0%}) and
  {final['gap_per_epoch']} from the {final['gap']} synthetic gap negatives ({args.gap_share:.0%});
  {args.augment_prob:.0%} of the patches augmented on the fly (perspective, corner, shift and scale jitter, low resolution,
  Gaussian/motion blur, stroke weight, exposure and gamma, contrast and black level, occlusion, glare and
  light bars at the sides, haze, read and shot
  noise, JPEG-like 8x8 DCT quantisation).
- Synthetic gap negatives (the view between two plates side by side: the right light bar of one
  paired with the left bar of the next), made once per run, seeded: dark patches (grey 5-60, noise)
  with zero, one or two vertical light bars within {SIDE_ZONE:.0f} px of the side edges (faint to saturated,
  1-4 px wide, half to full height, tilt, bloom, blur), sometimes a plate edge or sticker fragment by
  a bar, or a bright sticker fragment cut off at one side; nothing in the middle columns (a centred
  stroke is a "1"). They get the augmentation above except its geometric jitter.
- Times (2 shared cores): dumps {t_dump:.0f} s, shipped model {final['seconds']:.0f} s, cross-validation
  {sum(f['seconds'] for f in fold_info):.0f} s ({len(fold_info)} models), whole run {elapsed:.0f} s.
- Export: opset {OPSET}, ops {', '.join(sorted(set(ops)))}; onnxruntime {ort.__version__} against JAX on
  {len(probe)} held-out patches (sim held-out and real): max |diff| {diff:.1e}.""" + (
        f"\n  The runtime `.venv` (onnxruntime {venv[0]}) loads it too: max |diff| {venv[1]:.1e}." if venv else "") + f"""
- Seeded (dumps, numpy, JAX PRNG): rerunning with the same seed on the same machine gives a
  byte-identical ONNX file (compare the sha256 above); another CPU may differ in the last bits.

## Data (patches per class)

| set | patches | {' | '.join(CLASS_NAMES)} |
|---|---|{'---|' * 9}
{chr(10).join(data_rows)}

## Sim held-out (shipped model)

Accuracy {sim_acc:.4f} on {int(sim_test.sum())} patches of held-out frames.

{confusion_md(sim_cm)}

## Synthetic gap negatives (shipped model)

Held out: {len(gap_tx)} synthetic gap negatives of another seed (fragments from sim held-out plates),
scored by `{os.path.basename(args.out)}` with onnxruntime; the detector accepts a label at probability
≥ {args.accept} (`detector.min_label_confidence`).

| kind | patches | rejected (negative on top) | accepted by the detector (a label ≥ {args.accept}) |
|---|---|---|---|
{chr(10).join(gap_rows)}

The patch that `services/detector/tests/number_model.rs::patches_that_are_no_plate_are_rejected`
warps between two small plates side by side at 2 m (embedded in the script as `GAP_EXAMPLE`, never
trained on): {', '.join(f"{n} {q:.3f}" for n, q in zip(CLASS_NAMES, gap_ex_p))}; {ex_verdict}.

## Real, by recording (grouped cross-validation)

{cv_md}

## Calibration

Temperature {temperature:.4f} (shipped model), fitted by NLL on the calibration set (NLL
{nll(cal_logits, cal_y, 1.0):.4f} -> {nll(cal_logits, cal_y, temperature):.4f}). Expected calibration error, {ECE_BINS} equal-width
bins of the top probability:

| set | patches | ECE before | ECE after |
|---|---|---|---|
| sim held-out (shipped model) | {int(sim_test.sum())} | {ece(sim_p_raw, y[sim_test]):.4f} | {ece(sim_p, y[sim_test]):.4f} |
{real_ece}

The calibration set is sim (clean and augmented): its temperature sees the sim errors only, not
the sim-to-real gap, so it cannot correct the real out-of-fold calibration.
"""
    with open(args.report + ".tmp", "w") as f:
        f.write(report)
    os.replace(args.report + ".tmp", args.report)
    log(f"report {args.report}; {elapsed:.0f} s")


if __name__ == "__main__":
    main()
