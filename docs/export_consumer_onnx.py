"""Run an exported SRR-Net ONNX file with onnxruntime + numpy only (no torch, no harvest).

    python export_consumer_onnx.py best.onnx frame.npy [CONF]     # frame: (H, W, 3) uint8 RGB array

On a robot, pass the camera frame to ``detect`` directly. Prints the same JSON as
export_consumer.py: class, score, box xyxy (original pixels), ripeness, ripe, mask_area. Both
SRR-Net families: an end-to-end (YOLO26) file's rows are already its top detections (threshold
only); a YOLO11 file's rows are anchors (threshold + NMS).
"""
import json
import sys

import numpy as np
import onnxruntime as ort


def nms(boxes, scores, iou):
    """Greedy NMS: indices kept, by descending score (boxes pre-offset per class)."""
    area = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
    order, keep = scores.argsort(kind="stable")[::-1], []
    while order.size:
        i, rest = order[0], order[1:]
        keep.append(i)
        wh = np.clip(np.minimum(boxes[i, 2:], boxes[rest, 2:]) - np.maximum(boxes[i, :2], boxes[rest, :2]), 0, None)
        inter = wh[:, 0] * wh[:, 1]
        order = rest[inter / (area[i] + area[rest] - inter + 1e-9) <= iou]
    return np.array(keep, dtype=np.int64)


def bilinear(maps, ys, xs):
    """Sample (n, h, w) maps at pixel-centre coordinates ys (H,), xs (W,) → (n, H, W), edges clamped."""
    h, w = maps.shape[1:]
    y, x = np.clip(ys - 0.5, 0, h - 1), np.clip(xs - 0.5, 0, w - 1)
    y0, x0 = np.floor(y).astype(int), np.floor(x).astype(int)
    y1, x1 = np.minimum(y0 + 1, h - 1), np.minimum(x0 + 1, w - 1)
    wy, wx = (y - y0)[:, None], (x - x0)[None, :]
    top = maps[:, y0][:, :, x0] * (1 - wx) + maps[:, y0][:, :, x1] * wx
    bottom = maps[:, y1][:, :, x0] * (1 - wx) + maps[:, y1][:, :, x1] * wx
    return top * (1 - wy) + bottom * wy


def detect(model_path, image, conf=None):
    session = ort.InferenceSession(model_path, providers=["CPUExecutionProvider"])
    meta = json.loads(session.get_modelmeta().custom_metadata_map["meta.json"])
    post, size = meta["postprocess"], meta["input"]["shape"][-1]
    conf = post["conf"] if conf is None else conf
    h, w = image.shape[:2]
    r = min(size / h, size / w)
    nh, nw = round(h * r), round(w * r)
    top, left = (size - nh) // 2, (size - nw) // 2
    rows = np.minimum(((np.arange(nh) + 0.5) * h / nh).astype(int), h - 1)  # nearest-neighbour resize
    cols = np.minimum(((np.arange(nw) + 0.5) * w / nw).astype(int), w - 1)  # (cv2.resize is better if present)
    canvas = np.full((size, size, 3), meta["input"]["pad_value"], np.uint8)
    canvas[top:top + nh, left:left + nw] = image[rows][:, cols]
    x = canvas.transpose(2, 0, 1)[None].astype(np.float32) / 255
    out = {o["name"]: t[0] for o, t in zip(meta["outputs"], session.run(None, {meta["input"]["name"]: x}))}
    if post.get("end2end"):  # rows are the top-k detections by descending score: threshold, no NMS
        score, cls = out["scores"], out["classes"]
        keep = np.nonzero(score > conf)[0][:post["max_det"]]
    else:  # rows are anchors: best class, threshold, class-aware NMS
        score, cls = out["scores"].max(1), out["scores"].argmax(1)
        cand = np.nonzero(score > conf)[0]
        offset = (cls[cand] * 4 * size)[:, None]  # class-aware NMS: classes never overlap
        keep = cand[nms(out["boxes"][cand] + offset, score[cand], post["iou"])][:post["max_det"]]
    sx, sy = nw / w, nh / h
    boxes = (out["boxes"][keep] - [left, top, left, top]) / [sx, sy, sx, sy]
    boxes = np.clip(boxes, 0, [w, h, w, h])
    masks = np.zeros((len(keep), h, w), bool)
    if "protos" in out and len(keep):  # sample coefficients x prototypes at every original pixel centre
        logits = np.einsum("nk,khw->nhw", out["mask_coeffs"][keep], out["protos"])
        stride = size / out["protos"].shape[-1]
        ys, xs = ((np.arange(h) + 0.5) * sy + top) / stride, ((np.arange(w) + 0.5) * sx + left) / stride
        masks = bilinear(logits, ys, xs) > 0
        cy, cx = np.arange(h)[:, None] + 0.5, np.arange(w)[None, :] + 0.5
        for m, (x1, y1, x2, y2) in zip(masks, boxes):
            m &= (cx >= x1) & (cx < x2) & (cy >= y1) & (cy < y2)  # crop to the box
    ripeness = out["ripeness"].reshape(-1)[keep] if "ripeness" in out else np.full(len(keep), np.nan)
    results = []
    for i, c in enumerate(cls[keep].tolist()):
        rip = None if (c in post["no_ripeness_classes"] or np.isnan(ripeness[i])) else float(ripeness[i])
        results.append({"class": meta["names"][c], "class_id": c, "score": float(score[keep[i]]),
                        "box": [float(v) for v in boxes[i]], "ripeness": rip,
                        "ripe": rip is not None and rip >= post["ripe_threshold"],
                        "mask_area": int(masks[i].sum())})
    return results


if __name__ == "__main__":
    if len(sys.argv) not in (3, 4):
        print("usage: python export_consumer_onnx.py best.onnx frame.npy [CONF]", file=sys.stderr)
        sys.exit(2)
    frame = np.load(sys.argv[2])
    print(json.dumps(detect(sys.argv[1], frame, float(sys.argv[3]) if len(sys.argv) > 3 else None)))
