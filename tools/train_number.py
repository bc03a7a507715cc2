#!/usr/bin/env python3
"""Trains hawkeye's number classifier and exports it to ONNX (models/number.onnx).

    .venv/bin/python tools/train_number.py            # dump patches, train, export, report
    .venv/bin/python tools/train_number.py --data DIR # train on an existing dump

1. Patches: `hawkeye dataset patches` renders arena frames over a spread of conditions, runs the
   detector's candidate stage and warps every candidate's number region exactly as the detector's
   ONNX classifier does (32x40 grey, enemy-colour channel), labelled from the ground truth
   (unmatched candidates are negatives); real patches come from ../shared/data/armor_real,
   split into train and test by image.
2. Augmentation of the training patches: blur, noise, exposure, small perspective jitter,
   partial occlusion, glare.
3. A small MLP (scikit-learn) on per-patch standardised pixels.
4. Export as a plain ONNX graph (standardisation, two dense layers, softmax):
   input `patch` float32[N, 1, 40, 32] (grey values 0-255), output `probs` float32[N, 9] in the
   order 1, 2, 3, 4, 5, outpost, sentry, base, negative. Checked against scikit-learn with
   onnxruntime.
5. models/number_report.md: held-out accuracy (sim and real), confusion matrices.

Runs in well under 20 minutes on 2 cores. Requirements: tools/requirements.txt (installed into
.venv by scripts/setup.sh).
"""

import argparse
import csv
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from scipy import ndimage

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CLASS_LABELS = [1, 2, 3, 4, 5, 6, 7, 8, 0]
CLASS_NAMES = ["1", "2", "3", "4", "5", "outpost", "sentry", "base", "negative"]
PATCH_H, PATCH_W = 40, 32
# Per-patch standardisation: (x - mean) / max(std, STD_FLOOR), grey levels.
STD_FLOOR = 8.0


def log(msg):
    print(f"train_number: {msg}", file=sys.stderr, flush=True)


def dump_patches(out, frames, seed):
    exe = os.path.join(ROOT, "target", "release", "hawkeye")
    if not os.path.exists(exe):
        log("building hawkeye (cargo build --release -p hawkeye)")
        subprocess.run(["cargo", "build", "--release", "-p", "hawkeye"], cwd=ROOT, check=True)
    cmd = [exe, "dataset", "patches", "--out", out, "--count", str(frames), "--seed", str(seed)]
    log(" ".join(cmd))
    subprocess.run(cmd, check=True)


def load(data):
    with open(os.path.join(data, "meta.json")) as f:
        meta = json.load(f)
    assert (meta["patch_h"], meta["patch_w"]) == (PATCH_H, PATCH_W), meta
    assert meta["class_labels"] == CLASS_LABELS, meta
    with open(os.path.join(data, "patches.csv")) as f:
        rows = list(csv.DictReader(f))
    x = np.fromfile(os.path.join(data, "patches.u8"), dtype=np.uint8)
    x = x.reshape(-1, PATCH_H, PATCH_W)
    assert len(rows) == len(x), (len(rows), len(x))
    y = np.array([CLASS_LABELS.index(int(r["label"])) for r in rows])
    return x, y, rows, meta


def features(x):
    """Per-patch standardised pixels, float32[N, H*W] (the exported graph does the same)."""
    f = x.reshape(len(x), -1).astype(np.float32)
    mean = f.mean(axis=1, keepdims=True)
    f = f - mean
    std = np.sqrt((f * f).mean(axis=1, keepdims=True))
    return f / np.maximum(std, STD_FLOOR)


def homography(src, dst):
    a = []
    for (x, y), (u, v) in zip(src, dst):
        a.append([x, y, 1, 0, 0, 0, -u * x, -u * y, -u])
        a.append([0, 0, 0, x, y, 1, -v * x, -v * y, -v])
    _, _, vt = np.linalg.svd(np.array(a, dtype=np.float64))
    h = vt[-1].reshape(3, 3)
    return h / h[2, 2]


def augment(p, rng):
    """One random variant of a patch (float grey, 0-255)."""
    p = p.astype(np.float32)
    h, w = p.shape
    # Small perspective jitter: move each corner by up to 1.5 px.
    if rng.random() < 0.7:
        src = np.array([[0, 0], [w - 1, 0], [w - 1, h - 1], [0, h - 1]], dtype=np.float64)
        dst = src + rng.uniform(-1.5, 1.5, size=(4, 2))
        hm = homography(dst, src)  # output pixel -> input pixel
        yy, xx = np.mgrid[0:h, 0:w]
        pts = np.stack([xx.ravel(), yy.ravel(), np.ones(h * w)])
        m = hm @ pts
        sx, sy = m[0] / m[2], m[1] / m[2]
        p = ndimage.map_coordinates(p, [sy, sx], order=1, mode="nearest").reshape(h, w)
    # Blur: Gaussian or horizontal motion.
    r = rng.random()
    if r < 0.25:
        p = ndimage.gaussian_filter(p, rng.uniform(0.4, 1.3))
    elif r < 0.4:
        p = ndimage.uniform_filter1d(p, int(rng.integers(2, 6)), axis=1)
    # Exposure: gain and gamma.
    if rng.random() < 0.7:
        gain = np.exp(rng.uniform(np.log(0.45), np.log(1.8)))
        gamma = rng.uniform(0.75, 1.35)
        p = 255.0 * (np.clip(p, 0, 255) / 255.0) ** gamma * gain
    # Partial occlusion: a dark or bright rectangle.
    if rng.random() < 0.2:
        oh, ow = int(rng.integers(h // 6, h // 3)), int(rng.integers(w // 5, w // 2))
        y0, x0 = int(rng.integers(0, h - oh)), int(rng.integers(0, w - ow))
        p[y0:y0 + oh, x0:x0 + ow] = rng.uniform(0, 60) if rng.random() < 0.6 else rng.uniform(150, 255)
    # Glare: a bright blob or a bright band at a side (a lamp or the other colour's glow).
    if rng.random() < 0.25:
        yy, xx = np.mgrid[0:h, 0:w]
        if rng.random() < 0.5:
            cy, cx = rng.uniform(0, h), rng.uniform(0, w)
            s = rng.uniform(2, 9)
            p = p + rng.uniform(40, 180) * np.exp(-((yy - cy) ** 2 + (xx - cx) ** 2) / (2 * s * s))
        else:
            cx = rng.choice([rng.uniform(-3, 3), rng.uniform(w - 4, w + 2)])
            p = p + rng.uniform(30, 150) * np.exp(-((xx - cx) ** 2) / (2 * rng.uniform(1.5, 4) ** 2))
    # Sensor noise.
    if rng.random() < 0.6:
        p = p + rng.normal(0, rng.uniform(1, 8), size=p.shape)
    return np.clip(p, 0, 255).astype(np.uint8)


def confusion(y_true, y_pred):
    m = np.zeros((9, 9), dtype=int)
    for t, p in zip(y_true, y_pred):
        m[t, p] += 1
    return m


def confusion_md(m):
    lines = ["| true \\ predicted | " + " | ".join(CLASS_NAMES) + " |",
             "|---" * 10 + "|"]
    for i, row in enumerate(m):
        if row.sum() == 0:
            continue
        lines.append(f"| {CLASS_NAMES[i]} | " + " | ".join(str(v) for v in row) + " |")
    return "\n".join(lines)


def export_onnx(clf, path):
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    (w1, w2), (b1, b2) = clf.coefs_, clf.intercepts_
    inits = [
        numpy_helper.from_array(np.array([-1, PATCH_H * PATCH_W], dtype=np.int64), "flat_shape"),
        numpy_helper.from_array(np.array([STD_FLOOR], dtype=np.float32), "std_floor"),
        numpy_helper.from_array(w1.astype(np.float32), "w1"),
        numpy_helper.from_array(b1.astype(np.float32), "b1"),
        numpy_helper.from_array(w2.astype(np.float32), "w2"),
        numpy_helper.from_array(b2.astype(np.float32), "b2"),
        numpy_helper.from_array(np.array([1], dtype=np.int64), "axis1"),
    ]
    nodes = [
        helper.make_node("Reshape", ["patch", "flat_shape"], ["flat"]),
        helper.make_node("ReduceMean", ["flat", "axis1"], ["mean"], keepdims=1),
        helper.make_node("Sub", ["flat", "mean"], ["centred"]),
        helper.make_node("Mul", ["centred", "centred"], ["sq"]),
        helper.make_node("ReduceMean", ["sq", "axis1"], ["var"], keepdims=1),
        helper.make_node("Sqrt", ["var"], ["std"]),
        helper.make_node("Max", ["std", "std_floor"], ["scale"]),
        helper.make_node("Div", ["centred", "scale"], ["x"]),
        helper.make_node("MatMul", ["x", "w1"], ["h1"]),
        helper.make_node("Add", ["h1", "b1"], ["h1b"]),
        helper.make_node("Relu", ["h1b"], ["a1"]),
        helper.make_node("MatMul", ["a1", "w2"], ["h2"]),
        helper.make_node("Add", ["h2", "b2"], ["logits"]),
        helper.make_node("Softmax", ["logits"], ["probs"], axis=1),
    ]
    graph = helper.make_graph(
        nodes,
        "hawkeye_number",
        [helper.make_tensor_value_info("patch", TensorProto.FLOAT, ["N", 1, PATCH_H, PATCH_W])],
        [helper.make_tensor_value_info("probs", TensorProto.FLOAT, ["N", len(CLASS_LABELS)])],
        inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 18)],
                              producer_name="hawkeye tools/train_number.py")
    model.ir_version = 8
    model.doc_string = ("hawkeye number classifier: patch float32[N,1,40,32] grey 0-255 -> "
                        "probs float32[N,9] (1,2,3,4,5,outpost,sentry,base,negative)")
    onnx.checker.check_model(model)
    onnx.save(model, path)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", help="existing `hawkeye dataset patches` output (default: dump anew)")
    ap.add_argument("--frames", type=int, default=6000, help="arena frames to render")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--augment", type=int, default=2, help="augmented copies per training patch")
    ap.add_argument("--real-oversample", type=int, default=30,
                    help="augmented copies per real training patch")
    ap.add_argument("--hidden", type=int, default=128)
    ap.add_argument("--epochs", type=int, default=40)
    ap.add_argument("--out", default=os.path.join(ROOT, "models", "number.onnx"))
    ap.add_argument("--report", default=os.path.join(ROOT, "models", "number_report.md"))
    args = ap.parse_args()
    t_start = time.time()
    rng = np.random.default_rng(args.seed)

    tmp = None
    data = args.data
    if data is None:
        tmp = tempfile.TemporaryDirectory(prefix="hawkeye-patches-")
        data = tmp.name
        dump_patches(data, args.frames, args.seed)
    x, y, rows, meta = load(data)
    src = np.array([r["source"] for r in rows])
    split = np.array([r["split"] for r in rows])
    log(f"{len(x)} patches ({(src == 'sim').sum()} sim, {(src == 'real').sum()} real)")

    train = split == "train"
    xt, yt = [x[train]], [y[train]]
    for _ in range(args.augment):
        xt.append(np.stack([augment(p, rng) for p in x[train]]))
        yt.append(y[train])
    real_train = np.flatnonzero(train & (src == "real"))
    for _ in range(args.real_oversample):
        xt.append(np.stack([augment(p, rng) for p in x[real_train]]))
        yt.append(y[real_train])
    xt, yt = np.concatenate(xt), np.concatenate(yt)
    log(f"training on {len(xt)} patches ({time.time() - t_start:.0f} s)")

    from sklearn.neural_network import MLPClassifier

    clf = MLPClassifier(hidden_layer_sizes=(args.hidden,), activation="relu", alpha=1e-4,
                        batch_size=256, learning_rate_init=1e-3, max_iter=args.epochs,
                        random_state=args.seed, verbose=False)
    # Every class must be present for the output layer to have 9 columns.
    assert set(yt) == set(range(9)), sorted(set(yt))
    import warnings
    from sklearn.exceptions import ConvergenceWarning
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        clf.fit(features(xt), yt)
    t_train = time.time() - t_start
    log(f"trained in {t_train:.0f} s")

    export_onnx(clf, args.out)
    import onnxruntime as ort

    sess = ort.InferenceSession(args.out, providers=["CPUExecutionProvider"])
    test = ~train
    probe = x[test][:2000].astype(np.float32)[:, None]
    got = sess.run(None, {"patch": probe})[0]
    want = clf.predict_proba(features(x[test][:2000]))
    diff = float(np.abs(got - want).max())
    assert diff < 1e-4, diff
    log(f"exported {args.out} ({os.path.getsize(args.out)} bytes); onnxruntime vs sklearn max diff {diff:.2e}")

    def evaluate(mask):
        if mask.sum() == 0:
            return None, None
        p = sess.run(None, {"patch": x[mask].astype(np.float32)[:, None]})[0]
        pred = p.argmax(axis=1)
        return float((pred == y[mask]).mean()), confusion(y[mask], pred)

    sim_acc, sim_cm = evaluate(test & (src == "sim"))
    real_acc, real_cm = evaluate(test & (src == "real"))
    real_tr_acc, _ = evaluate(train & (src == "real"))
    train_acc = float((clf.predict(features(x[train])) == y[train]).mean())
    elapsed = time.time() - t_start
    counts = {CLASS_NAMES[k]: int((y == k).sum()) for k in range(9)}
    report = f"""# Number classifier report

Produced by `tools/train_number.py` (seed {args.seed}); model `models/number.onnx`
({os.path.getsize(args.out)} bytes), input `patch` float32[N, 1, {PATCH_H}, {PATCH_W}] (grey 0-255 of the
enemy-colour channel, number region x ±4 cm, y ±5 cm of the plate), output `probs` float32[N, 9]
(1, 2, 3, 4, 5, outpost, sentry, base, negative).

- Data: {len(x)} patches, {(src == 'sim').sum()} from {meta['frames']} arena frames (`hawkeye dataset patches`),
  {(src == 'real').sum()} real (../shared/data/armor_real); per class: {counts}.
- Split: sim by frame (every 10th frame held out), real by image (about one image in three held out).
- Training: {len(xt)} patches after augmentation (x{args.augment} copies; real training patches
  x{args.real_oversample}: blur, noise, exposure, perspective jitter, occlusion, glare); MLP
  {PATCH_H * PATCH_W}-{args.hidden}-9 (ReLU, Adam, {clf.n_iter_} epochs), {t_train:.0f} s; whole run {elapsed:.0f} s.
- onnxruntime against scikit-learn on held-out patches: max |diff| {diff:.1e}.

| split | patches | accuracy |
|---|---|---|
| sim train (unaugmented) | {int((train & (src == 'sim')).sum())} | {train_acc:.4f} (train incl. real) |
| sim held-out | {int((test & (src == 'sim')).sum())} | {sim_acc:.4f} |
| real train | {int((train & (src == 'real')).sum())} | {real_tr_acc if real_tr_acc is not None else float('nan'):.4f} |
| real held-out | {int((test & (src == 'real')).sum())} | {real_acc if real_acc is not None else float('nan'):.4f} |

## Confusion matrix, sim held-out

{confusion_md(sim_cm)}

## Confusion matrix, real held-out

{confusion_md(real_cm) if real_cm is not None else "(no real data)"}
"""
    with open(args.report, "w") as f:
        f.write(report)
    log(f"sim held-out {sim_acc:.4f}, real held-out {real_acc}; report {args.report}; {elapsed:.0f} s")


if __name__ == "__main__":
    main()
