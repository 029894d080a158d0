"""Run ONNX files through OpenCV DNN in whatever interpreter runs this script (no harvest, no torch).

    /work/cv410/bin/python tests/export/opencv_check.py OUT_DIR MODEL.onnx INPUT.npy [MODEL.onnx INPUT.npy ...]

For each pair, prints one JSON line ``{"onnx", "version", "loads", "reason"?}`` and, when the file
loads, saves its outputs (in the file's output order) as ``OUT_DIR/<stem>.<i>.npy``. Used by the
slow OpenCV 4.10 test (``make cv410-venv`` makes that interpreter: opencv-python-headless 4.10.0.84,
numpy, onnxruntime), which compares the outputs with ONNX Runtime's in the test's own process.
"""

import json
import sys
from pathlib import Path

import cv2
import numpy as np
import onnxruntime


def output_names(path: str) -> list[str]:
    session = onnxruntime.InferenceSession(path, providers=["CPUExecutionProvider"])
    return [o.name for o in session.get_outputs()]


def main(argv: list[str]) -> int:
    if len(argv) < 3 or len(argv) % 2 == 0:
        print("usage: opencv_check.py OUT_DIR MODEL.onnx INPUT.npy [MODEL.onnx INPUT.npy ...]", file=sys.stderr)
        return 2
    out_dir = Path(argv[0])
    out_dir.mkdir(parents=True, exist_ok=True)
    cv2.setNumThreads(1)
    for model, array in zip(argv[1::2], argv[2::2]):
        line = {"onnx": model, "version": cv2.__version__}
        try:
            net = cv2.dnn.readNetFromONNX(model)
            x = np.ascontiguousarray(np.load(array), dtype=np.float32)
            # a 3-d array would become a 2-d Mat with channels: keep every axis (harvest's opencv_parity.blob)
            net.setInput(cv2.Mat(x, wrap_channels=False) if x.ndim != 4 else x)
            outputs = net.forward(output_names(model))
        except cv2.error as exc:
            text = [t.strip(" >") for t in str(exc).strip().splitlines() if t.strip(" >")]
            line.update(loads=False, reason=(text[-1] if text else "cv2.error")[:300])
        else:
            line["loads"] = True
            for i, out in enumerate(outputs):
                np.save(out_dir / f"{Path(model).stem}.{i}.npy", np.asarray(out))
        print(json.dumps(line), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
