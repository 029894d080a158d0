"""The export formats of issue 13 as candidates of ``benchmarks/export_latency.py``, and the INT8
accuracy drop of a trained SRR-Net (not a script: imported by export_latency.py).

    python benchmarks/export_latency.py --threads 2 --imgsz 640 --grasp-imgsz 96 --no-baselines \\
        --formats torchscript,exported,aoti,onnx,onnx-int8 --fault-data FAULT --grasp-data GRASP \\
        --srrnet-weights best.pt --name export_formats --results docs/results

Candidates (batch 1, interleaved with eager like the others): ``exported`` (the ``.pt2`` loaded
with ``torch.export.load(...).module()``), ``aoti`` (the AOTInductor package compiled here for
``--threads`` threads, ``aoti_load_package``), ``onnxruntime int8`` (the fp32 ONNX file quantized
with :mod:`harvest.export.quantize`: QDQ, per-channel, calibrated on ``--calib`` training images of
``--fault-data`` / ``--grasp-data`` at the timed input size, in the same session options as the
fp32 file), ``openvino`` (the IR of ``harvest export --format openvino``) and ``openvino int8`` (the
same graph quantized with NNCF, calibrated on the same images, decoding tail float: the path of
``--format openvino --int8``), both compiled as harvest compiles its IRs. Ratios: ``aoti / eager``,
``exported / eager``, ``onnx-int8 / onnx-fp32``, ``openvino-int8 / openvino-fp32``, ``openvino / onnx-fp32``.

Accuracy: with ``--srrnet-weights`` (a checkpoint trained on ``--fault-data``) the same weights are
timed, and ``harvest export --int8`` is run at the checkpoint's training size: box and mask
mAP50-95 of the fp32 and the INT8 ONNX model on the val split, from the file's ``meta.json``.
"""

from __future__ import annotations

import time
from pathlib import Path

NEW_FORMATS = ("exported", "aoti", "onnx-int8", "openvino", "openvino-int8")


def format_candidates(task: str, ckpt: Path, imgsz: int | None, folder: Path, threads: int, formats: list[str],
                      spinning: bool, calib_data: Path | None, calib: int, x) -> tuple[dict, dict, list[str]]:
    """(name → callable, name → export seconds, notes) for the :data:`NEW_FORMATS` in ``formats``."""
    from harvest.export.export import export_model, prepare
    from harvest.export.formats import write_file
    from harvest.export.formats import SUFFIX, load_exported_file

    out, seconds, notes = {}, {}, []
    for fmt in ("exported", "aoti"):
        if fmt in formats:
            start = time.perf_counter()
            path = export_model(task, ckpt, fmt, out=folder / f"{task}{SUFFIX[fmt]}", imgsz=imgsz).path
            seconds[fmt] = time.perf_counter() - start
            runner = load_exported_file(path, trust_code=True).module
            out[fmt] = lambda runner=runner: runner(x)
    if "onnx-int8" in formats:
        if task == "slip":
            notes.append("slip: no INT8 (ONNX Runtime's static quantization leaves the LSTM in float)")
        elif calib_data is None:
            notes.append(f"{task}: no INT8 column (pass --{'fault' if task == 'srrnet' else 'grasp'}-data "
                         "for calibration images)")
        else:
            import onnx

            from harvest.export.quantize import calibration_inputs, decode_tail_nodes, quantize_file

            start = time.perf_counter()
            module, _, size, window = prepare(task, ckpt, imgsz)
            meta = {"input": {"name": "images"}}  # the latency file needs no metadata
            fp32 = folder / f"{task}.calib.fp32.onnx"
            write_file("onnx", module, task, size, window, meta, fp32)
            int8 = folder / f"{task}.int8.onnx"
            exclude = decode_tail_nodes(onnx.load(str(fp32))) if task == "srrnet" else []
            quantize_file(fp32, int8, calibration_inputs(task, calib_data, size, calib), "images", exclude)
            seconds["onnx-int8"] = time.perf_counter() - start
            session = _session(int8, threads, spinning)
            feed = {"images": x.numpy()}
            out["onnxruntime int8"] = lambda: session.run(None, feed)
    if "openvino" in formats:  # the IR of `harvest export --format openvino`, compiled as harvest loads it
        start = time.perf_counter()
        path = export_model(task, ckpt, "openvino", out=folder / f"{task}.xml", imgsz=imgsz).path
        seconds["openvino"] = time.perf_counter() - start
        out["openvino"] = ov_call(path, threads, x.numpy())
    if "openvino-int8" in formats:
        if task == "slip" or calib_data is None:
            notes.append(f"{task}: no OpenVINO INT8 column" + (" (the LSTM stays float, as in ONNX)" if task == "slip"
                         else f" (pass --{'fault' if task == 'srrnet' else 'grasp'}-data for calibration images)"))
        else:
            import onnx

            from harvest.export.openvino import quantize_ir, require_openvino
            from harvest.export.quantize import calibration_inputs, decode_tail_nodes

            start = time.perf_counter()
            module, _, size, window = prepare(task, ckpt, imgsz)
            fp32 = folder / f"{task}.ovcalib.fp32.onnx"
            write_file("onnx", module, task, size, window, {"input": {"name": "images"}}, fp32)
            exclude = decode_tail_nodes(onnx.load(str(fp32))) if task == "srrnet" else []
            model = quantize_ir(fp32, calibration_inputs(task, calib_data, size, calib), exclude)
            int8 = folder / f"{task}.int8.xml"
            require_openvino().save_model(model, str(int8), compress_to_fp16=False)
            seconds["openvino-int8"] = time.perf_counter() - start
            out["openvino int8"] = ov_call(int8, threads, x.numpy())
    return out, seconds, notes


def ov_call(xml: Path, threads: int, x):
    """A zero-argument callable: one inference of the IR ``xml`` on the numpy batch ``x``, compiled with
    the CPU settings harvest's IRs get (:func:`harvest.export.openvino.compile_config`) — the same for
    ours and for ultralytics' IRs, so the two are timed alike."""
    from harvest.export.openvino import compile_config, require_openvino

    core = require_openvino().Core()
    compiled = core.compile_model(core.read_model(str(xml)), "CPU", compile_config(threads))
    request = compiled.create_infer_request()
    return lambda: request.infer([x])


def _session(path: Path, threads: int, spinning: bool):
    """An ONNX Runtime session for a file without ``meta.json`` (the INT8 latency candidate), in the
    options of :func:`harvest.export.export.load_onnx`."""
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.intra_op_num_threads, options.inter_op_num_threads = int(threads), 1
    options.add_session_config_entry("session.intra_op.allow_spinning", "1" if spinning else "0")
    return ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])


def format_ratios(timings: dict) -> dict[str, float]:
    """aoti / eager, exported / eager, onnx-int8 / onnx-fp32 (those timed)."""
    ratios = {}
    for name in ("aoti", "exported"):
        if name in timings:
            ratios[f"{name} / eager"] = timings[name].median_ms / timings["eager"].median_ms
    if "onnxruntime int8" in timings and "onnxruntime" in timings:
        ratios["onnx-int8 / onnx-fp32"] = timings["onnxruntime int8"].median_ms / timings["onnxruntime"].median_ms
    if "openvino int8" in timings and "openvino" in timings:
        ratios["openvino-int8 / openvino-fp32"] = timings["openvino int8"].median_ms / timings["openvino"].median_ms
    if "openvino" in timings and "onnxruntime" in timings:
        ratios["openvino / onnx-fp32"] = timings["openvino"].median_ms / timings["onnxruntime"].median_ms
    return ratios


def int8_accuracy(weights: Path, data: Path, folder: Path, calib: int, openvino: bool = False) -> dict:
    """``harvest export srrnet --format onnx --int8`` of a trained checkpoint at its training size:
    the quantization record (fp32 and INT8 box/mask mAP50-95 on val, drop) and the checkpoint's
    training budget (epochs, image size, train/val images); with ``openvino`` also ``--format
    openvino --int8`` (NNCF), its record under ``openvino_quantization``."""
    from harvest.datasets.seg_dataset import YoloSegDataset
    from harvest.engine.checkpoint import load_checkpoint
    from harvest.export.export import export_model

    ckpt = load_checkpoint(weights, expect={"task": "srrnet"})
    train = (ckpt.get("config") or {}).get("train") or {}
    start = time.perf_counter()
    result = export_model("srrnet", weights, "onnx", out=folder / "srrnet_trained.int8.onnx", int8=True,
                          data=data, calib=calib)
    budget = {"model": ckpt["model"], "epochs": int(ckpt.get("epoch", 0)), "imgsz": int(train.get("imgsz", 0)),
              "batch": train.get("batch"), "seed": train.get("seed"), "warmup_min_steps": train.get("warmup_min_steps"),
              "train_images": len(YoloSegDataset(data, "train", 64, verbose=False).entries),
              "val_images": len(YoloSegDataset(data, "val", 64, verbose=False).entries)}
    record = {"checkpoint": Path(weights).name, "training": budget, "quantization": result.quantization,
              "seconds": round(time.perf_counter() - start, 1)}
    if openvino:
        ov = export_model("srrnet", weights, "openvino", out=folder / "srrnet_trained.int8.xml", int8=True,
                          data=data, calib=calib)
        record["openvino_quantization"] = ov.quantization
    return record


def int8_lines(record: dict) -> list[str]:
    """Markdown lines for the INT8 accuracy record."""
    q, budget = record["quantization"], record["training"]
    ev = q["evaluation"]
    lines = [f"INT8 accuracy (SRR-Net {budget['model']}, {record['checkpoint']}: trained {budget['epochs']} epochs "
             f"at {budget['imgsz']} px, batch {budget['batch']}, seed {budget['seed']}, warm-up "
             f"{budget['warmup_min_steps']} steps, on {budget['train_images']} "
             f"train images of the --fault-data set; scored on {budget['val_images']} val images at {budget['imgsz']} px; "
             f"calibrated on {q['calibration']['images']} train images):", ""]
    tables = [("ONNX", ev)]
    if record.get("openvino_quantization"):
        tables.append(("OpenVINO", record["openvino_quantization"]["evaluation"]))
    for runtime, ev in tables:
        lines += [f"| metric (all classes, val) | fp32 {runtime} | INT8 {runtime} | drop (fp32 - int8) |", "|---|---|---|---|"]
        for key in ("box_mAP50_95", "mask_mAP50_95", "box_mAP50", "mask_mAP50"):
            if key in ev["fp32"]:
                lines.append(f"| {key} | {ev['fp32'][key]:.4f} | {ev['int8'][key]:.4f} | {ev['drop'][key]:+.4f} |")
        mae = ev["fp32"].get("ripeness_MAE")
        if mae is not None and mae == mae:  # a seg model has no ripeness MAE (None or NaN)
            lines.append(f"| ripeness_MAE (lower is better; drop = int8 - fp32) | {ev['fp32']['ripeness_MAE']:.4f} | "
                         f"{ev['int8']['ripeness_MAE']:.4f} | {ev['drop']['ripeness_MAE']:+.4f} |")
        lines.append("")
    return lines
