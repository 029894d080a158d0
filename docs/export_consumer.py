"""Run an exported SRR-Net with torch + torchvision only (harvest not needed).

    python export_consumer.py best.pt2 image.jpg [CONF]          # torch.export ExportedProgram
    python export_consumer.py best.aoti.pt2 image.jpg [CONF]     # AOTInductor package (this CPU)
    python export_consumer.py best.torchscript image.jpg [CONF]  # TorchScript (deprecated by torch)

Prints a JSON list of detections in original-image pixels: class, score, box xyxy, ripeness
(null for classes without ripeness, e.g. hand), ripe, mask_area (pixels). Both SRR-Net families:
an end-to-end (YOLO26, ``postprocess.end2end``) file already returns its top detections, so only
the score threshold applies; a YOLO11 file returns per-anchor outputs that need NMS.
"""
import json
import sys

import torch
import torch.nn.functional as F
from torchvision.io import read_image
from torchvision.ops import batched_nms


def load(model_path):
    """(model, meta) of a file from `harvest export --format exported|aoti|torchscript`, by its name."""
    if model_path.endswith(".aoti.pt2"):  # compiled ahead of time: no Python graph, metadata in the package
        model = torch._inductor.aoti_load_package(model_path)
        return model, json.loads(model.get_metadata()["meta.json"])
    extra = {"meta.json": ""}
    if model_path.endswith(".pt2"):
        model = torch.export.load(model_path, extra_files=extra).module()
    else:
        model = torch.jit.load(model_path, map_location="cpu", _extra_files=extra).eval()
    return model, json.loads(extra["meta.json"])


def detect(model_path, image_path, conf=None):
    model, meta = load(model_path)
    post, size = meta["postprocess"], meta["input"]["shape"][-1]
    conf = post["conf"] if conf is None else conf
    image = read_image(image_path)[:3].float() / 255  # (3, H, W) RGB in [0, 1]
    h, w = image.shape[1:]
    r = min(size / h, size / w)
    nh, nw = round(h * r), round(w * r)
    top, left = (size - nh) // 2, (size - nw) // 2
    x = torch.full((1, 3, size, size), meta["input"]["pad_value"] / 255)  # letterbox on grey
    x[0, :, top:top + nh, left:left + nw] = F.interpolate(image[None], (nh, nw), mode="bilinear", antialias=True)[0]
    with torch.no_grad():
        out = {o["name"]: t[0] for o, t in zip(meta["outputs"], model(x))}
    if post.get("end2end"):  # rows are the top-k detections by descending score: threshold, no NMS
        score, cls = out["scores"], out["classes"]
        keep = (score > conf).nonzero()[:, 0][:post["max_det"]]
    else:  # rows are anchors: best class, threshold, class-aware NMS
        score, cls = out["scores"].max(1)
        keep = (score > conf).nonzero()[:, 0]
        keep = keep[batched_nms(out["boxes"][keep], score[keep], cls[keep], post["iou"])][:post["max_det"]]
    sx, sy = nw / w, nh / h
    boxes = (out["boxes"][keep] - torch.tensor([left, top, left, top])) / torch.tensor([sx, sy, sx, sy])
    boxes = torch.stack([boxes[:, 0].clamp(0, w), boxes[:, 1].clamp(0, h), boxes[:, 2].clamp(0, w),
                         boxes[:, 3].clamp(0, h)], 1)
    masks = torch.zeros(len(keep), h, w, dtype=torch.bool)
    if "protos" in out and len(keep):  # coefficients x prototypes -> input size -> unpad -> original size
        logits = torch.einsum("nk,khw->nhw", out["mask_coeffs"][keep], out["protos"])
        logits = F.interpolate(logits[None], (size, size), mode="bilinear")[0, :, top:top + nh, left:left + nw]
        masks = F.interpolate(logits[None], (h, w), mode="bilinear")[0] > 0  # logit 0 = probability 0.5
        cols, rows = torch.arange(w) + 0.5, torch.arange(h)[:, None] + 0.5
        for m, (x1, y1, x2, y2) in zip(masks, boxes.tolist()):
            m &= (cols >= x1) & (cols < x2) & (rows >= y1) & (rows < y2)  # crop to the box
    ripeness = out["ripeness"].reshape(-1)[keep] if "ripeness" in out else torch.full((len(keep),), float("nan"))
    results = []
    for i, c in enumerate(cls[keep].tolist()):
        rip = None if (c in post["no_ripeness_classes"] or ripeness[i].isnan()) else float(ripeness[i])
        results.append({"class": meta["names"][c], "class_id": c, "score": float(score[keep[i]]),
                        "box": [float(v) for v in boxes[i]], "ripeness": rip,
                        "ripe": rip is not None and rip >= post["ripe_threshold"],
                        "mask_area": int(masks[i].sum())})
    return results


if __name__ == "__main__":
    if len(sys.argv) not in (3, 4):
        print("usage: python export_consumer.py MODEL(.pt2 | .aoti.pt2 | .torchscript) image.jpg [CONF]", file=sys.stderr)
        sys.exit(2)
    print(json.dumps(detect(sys.argv[1], sys.argv[2], float(sys.argv[3]) if len(sys.argv) > 3 else None)))
