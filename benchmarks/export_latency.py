"""Latency of the exported files against the eager model they came from (the named baseline).

    python benchmarks/export_latency.py --threads 2 --imgsz 640

For each model (SRR-Net n srr at ``--imgsz``, the grasp MobileNetV3-Small at ``--grasp-imgsz``, the
slip LSTM on one 5-frame window), batch 1: a checkpoint with fresh weights is written, exported
with ``harvest.export`` to TorchScript and ONNX, and three candidates are timed interleaved on the
same input:

- eager: the module that was exported (SRR-Net fused, with its box decoding), ``torch.inference_mode``;
- TorchScript: the exported file loaded with ``torch.jit.load``;
- ONNX Runtime: the exported file in an ``InferenceSession`` (CPU, ``--threads`` intra-op threads).

Prints median ms per candidate and the ratio to eager (below 1 = faster than eager).

SRR-Net's ONNX file is also timed against named baselines in ONNX Runtime (issue 16), where
ultralytics is importable (run with the Python of a venv that has it; the toolkit never imports
it): yolo11n-seg and yolo26n-seg built from their YAML with 2 classes and random weights, exported
with ultralytics' own exporter at its defaults (``model.export(format="onnx", imgsz=S)``: opset it
picks, no onnxslim; yolo11n-seg with external NMS — per-anchor decoded boxes, like ours), in the same session
options as SRR-Net's (:func:`ort_session`), interleaved with it. The SRR-Net file from the legacy
(TorchScript-based) exporter is listed too. Last lines: ``ratio ort srrnet-n / yolo11n-seg: X.XX``,
``... / yolo26n-seg``, and ``ratio ort srrnet-n / eager srrnet-n`` (and ``/ eager bf16 srrnet-n``: the
eager model under bf16 autocast, on a CPU with bf16 arithmetic). ``--results DIR`` writes the
table and ratios to ``DIR/export_latency.json`` / ``.md`` (``--name``) with the machine, load and commit.

``--models srrnet26`` times the YOLO26 family (issue 12): SRR-Net26-n srr's end-to-end ONNX file
(decoding and top-k inside) against ultralytics' yolo26n-seg exported NMS-free
(``nms=False``: its one-to-one head with the top-300 inside, output (1, 300, 6 + 32) and the
prototypes; at its default ``nms=None`` ultralytics 8.4 exports the one-to-many head for an
external NMS instead; the output shapes are printed), and against SRR-Net-n's (YOLO11) file with
random weights: ``ratio ort srrnet26-n / yolo26n-seg e2e`` and ``ratio ort srrnet26-n / srrnet-n``.
``--models srrnet26-seg`` does the same for the seg variant (no ripeness branch: the architecture
yolo26n-seg has), against SRR-Net-n seg: ``ratio ort srrnet26-n seg / ...``.

``--formats ...,openvino`` adds OpenVINO (issue 24): SRR-Net's IR from ``harvest export --format
openvino`` and, beside it, ultralytics' own OpenVINO exports of the same baselines (``format="openvino"``
at its defaults, fp32; needs openvino in the ultralytics venv: ``make ulvenv``), all compiled with the
CPU settings harvest's IRs get (f32 precision hint, latency hint, ``--threads``), interleaved with the
rest: ``ratio ov srrnet-n / yolo11n-seg``, ``... / yolo26n-seg``, ``ratio ov srrnet-n / ort srrnet-n``
(the YOLO26 family: ``ov srrnet26-n / yolo26n-seg e2e``). ``openvino-int8`` adds the NNCF-quantized IR
(calibrated like ``onnx-int8``): ``ratio <task> openvino-int8 / openvino-fp32``.

``--formats`` adds the formats of issue 13 (``exported``, ``aoti``, ``onnx-int8``; see
``benchmarks/export_formats.py``), with the lines ``ratio <task> aoti / eager``, ``exported / eager``,
``onnx-int8 / onnx-fp32``, and with ``--srrnet-weights`` the INT8 accuracy drop of a trained SRR-Net.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import (add_omp_wait_option, apply_omp_wait, load_average, machine_lines, make_random_checkpoint,  # noqa: E402
                    markdown_table, mean_sd_text, measure_interleaved, pool_timings, set_threads, write_result)

ORT_BASELINES = ("yolo11n-seg", "yolo26n-seg")  # ultralytics YAMLs, exported with ultralytics' exporter
# the YOLO26 baseline of SRR-Net26's end-to-end file: yolo26n-seg exported NMS-free (nms=False), top-k inside
ORT_E2E_BASELINE = "yolo26n-seg e2e"
ORT_OURS = "onnxruntime"  # SRR-Net's candidate name in ONNX Runtime (the default exporter)
OV_OURS = "openvino"  # SRR-Net's candidate name in OpenVINO (`harvest export --format openvino`)
OV_SUFFIX = " openvino"  # a baseline's name + this: ultralytics' OpenVINO export of it


# --models key → (task, model name, variant, table label stem, name in the ratio lines); srrnet26 is
# the YOLO26 family (issue 12), srrnet26-seg its seg variant (no ripeness branch, like yolo26n-seg)
MODELS = {"srrnet": ("srrnet", "srrnet_n", "srr", "srrnet-n srr", "srrnet-n"),
          "srrnet26": ("srrnet", "srrnet26_n", "srr", "srrnet26-n srr", "srrnet26-n"),
          "srrnet26-seg": ("srrnet", "srrnet26_n", "seg", "srrnet26-n seg", "srrnet26-n seg"),
          "grasp": ("grasp", None, None, "grasp mobilenet_v3_small", "grasp"),
          "slip": ("slip", None, None, "slip lstm 5x7", "slip")}


def candidates_for(task: str, imgsz: int | None, folder: Path, threads: int, formats: list[str],
                   spinning: bool, weights: Path | None = None, calib_data: Path | None = None,
                   calib: int = 100, key: str | None = None) -> dict:
    """name → zero-argument callable for one model (eager + each exported format); ``key`` (a
    :data:`MODELS` key, default ``task``) picks the model and the file names, ``weights`` (default:
    fresh random ones) and the INT8 calibration data serve the formats of export_formats.py."""
    from harvest.export.export import export_model, prepare
    from harvest.export.files import load_onnx, load_torchscript
    from harvest.export.wrappers import example_input

    key = key or task
    ckpt = weights or make_random_checkpoint(folder / f"{key}.pt", task, imgsz, MODELS[key][1], MODELS[key][2])
    module = prepare(task, ckpt, imgsz)[0]
    x = example_input(task, imgsz or 0, batch=1, seed=0)
    out = {"eager": lambda: module(x)}
    if "torchscript" in formats:
        ts_path = export_model(task, ckpt, "torchscript", out=folder / f"{key}.torchscript", imgsz=imgsz).path
        ts = load_torchscript(ts_path, trust_code=True)[0]
        out["torchscript"] = lambda: ts(x)
    if "onnx" in formats:
        onnx_path = export_model(task, ckpt, "onnx", out=folder / f"{key}.onnx", imgsz=imgsz).path
        session = load_onnx(onnx_path, threads=threads, allow_spinning=spinning)[0]
        feed = {session.get_inputs()[0].name: x.numpy()}
        out["onnxruntime"] = lambda: session.run(None, feed)
    from export_formats import format_candidates

    more, _, notes = format_candidates(task, ckpt, imgsz, folder, threads, formats, spinning, calib_data, calib, x)
    out.update(more)
    for note in notes:
        print(f"({note})")
    return out


def ort_session(path: Path, threads: int, spinning: bool):
    """An ONNX Runtime CPU session with the options of :func:`harvest.export.export.load_onnx`
    (``threads`` intra-op threads, 1 inter-op thread, spinning as given, ONNX Runtime's default
    graph optimisation level ORT_ENABLE_ALL), for any ONNX file — ours and the baselines alike."""
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.intra_op_num_threads, options.inter_op_num_threads = int(threads), 1
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    options.add_session_config_entry("session.intra_op.allow_spinning", "1" if spinning else "0")
    return ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])


# baseline name → (ultralytics YAML, export options): the defaults (external NMS), and YOLO26's NMS-free head
BASELINE_EXPORTS = {"yolo11n-seg": ("yolo11n-seg", {}), "yolo26n-seg": ("yolo26n-seg", {}),
                    ORT_E2E_BASELINE: ("yolo26n-seg", {"nms": False})}


def baseline_names(key: str) -> tuple[str, ...]:
    """The ultralytics ONNX baselines timed beside SRR-Net ``key``: both default exports for the
    YOLO11 family, yolo26n-seg's NMS-free export for the YOLO26 family's end-to-end file."""
    return ORT_BASELINES if key == "srrnet" else (ORT_E2E_BASELINE,)


def ultralytics_onnx_exports(folder: Path, imgsz: int, names=ORT_BASELINES, openvino: bool = False
                             ) -> tuple[dict[str, Path], str | None]:
    """{name: ONNX path} of the baselines ``names`` (:data:`BASELINE_EXPORTS` keys), exported by
    ultralytics itself, and a note (why there are none) — ({}, note) when ultralytics is not
    importable or its export fails. With ``openvino``, also ``{name + OV_SUFFIX: .xml path}``: the
    same model exported by ultralytics with ``format="openvino"`` (its fp32 IR, ``half=False``,
    ``int8=False``: its defaults), where OpenVINO is importable beside ultralytics."""
    import contextlib
    import os

    os.environ.setdefault("YOLO_OFFLINE", "1")  # no downloads, no hub checks
    try:
        from ultralytics import YOLO
        from ultralytics.nn.tasks import SegmentationModel
    except ImportError:
        return {}, ("no ONNX Runtime baselines: ultralytics is not importable here; pass "
                    "--ultralytics-python /path/to/venv/bin/python (a venv that has it)")
    paths = {}
    for name in names:
        yaml, extra = BASELINE_EXPORTS[name]
        try:
            yolo = YOLO(f"{yaml}.yaml", task="segment")
            args = yolo.model.args
            # the YAML's architecture with 2 classes, like SRR-Net on FaultData (random weights)
            yolo.model = SegmentationModel(f"{yaml}.yaml", nc=2, verbose=False)
            yolo.model.args, yolo.model.task = args, "segment"
            sub = Path(folder, name.replace(" ", "_"))
            sub.mkdir(exist_ok=True)
            with contextlib.chdir(sub):  # ultralytics writes the file beside the (YAML) model
                out = yolo.export(format="onnx", imgsz=imgsz, simplify=False, device="cpu", verbose=False, **extra)
            paths[name] = Path(sub, out)
        except Exception as exc:  # a baseline that cannot be built is reported, not fatal
            return paths, f"ultralytics could not export {name}: {type(exc).__name__}: {exc}"
        if openvino:
            try:
                import openvino as _  # noqa: F401  (ultralytics would try to pip-install it otherwise)
            except ImportError:
                return paths, "no OpenVINO baselines: openvino is not installed beside ultralytics"
            try:
                with contextlib.chdir(sub):
                    out = yolo.export(format="openvino", imgsz=imgsz, device="cpu", verbose=False, **extra)
                paths[name + OV_SUFFIX] = next(Path(sub, out).glob("*.xml"))
            except Exception as exc:
                return paths, f"ultralytics could not export {name} to OpenVINO: {type(exc).__name__}: {exc}"
    return paths, None


class CpuClock:
    """Wraps candidates to add up their process CPU time (all threads): on a loaded machine the
    wall time includes waiting for a core, the CPU time only the work (and the threads' wake-ups)."""

    def __init__(self):
        import time

        self._now = time.process_time
        self.seconds: dict[str, float] = {}
        self.calls: dict[str, int] = {}

    def wrap(self, name: str, fn):
        def timed():
            start = self._now()
            out = fn()
            self.seconds[name] = self.seconds.get(name, 0.0) + self._now() - start
            self.calls[name] = self.calls.get(name, 0) + 1
            return out

        return timed

    def mean_ms(self, name: str) -> float | None:
        return 1000.0 * self.seconds[name] / self.calls[name] if self.calls.get(name) else None


def baseline_exports_in(python: str, folder: Path, imgsz: int, names=ORT_BASELINES, openvino: bool = False
                        ) -> tuple[dict[str, Path], str | None]:
    """:func:`ultralytics_onnx_exports` run by another interpreter (a venv with ultralytics): this
    script with ``--export-baselines``, which prints the result as one JSON line."""
    import json
    import subprocess

    cmd = [python, str(Path(__file__).resolve()), "--export-baselines", str(folder), "--imgsz", str(imgsz),
           "--baseline-names", ",".join(names), *(["--formats", "onnx,openvino"] if openvino else [])]
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=1800)
        result = json.loads(done.stdout.strip().splitlines()[-1])
    except (OSError, subprocess.SubprocessError, ValueError, IndexError) as exc:
        return {}, f"{python} could not export the ultralytics baselines ({type(exc).__name__}: {exc})"
    return {name: Path(path) for name, path in result["paths"].items()}, result["note"]


def srrnet_ort_candidates(ckpt: Path, folder: Path, imgsz: int, threads: int, spinning: bool,
                          baselines: dict[str, Path], key: str = "srrnet") -> tuple[dict, list[str]]:
    """The ONNX Runtime candidates timed beside an SRR-Net's file, in the same session options
    (name → callable), plus notes (the baselines' output shapes). ``key`` ``srrnet`` (YOLO11
    family): its file from the legacy exporter and both default ultralytics exports; ``srrnet26``
    / ``srrnet26-seg`` (YOLO26 family, the end-to-end graph): yolo26n-seg's NMS-free export and
    SRR-Net-n's (YOLO11) file of the same variant with random weights, for the family ratio.
    ``baselines``: name → ONNX file of the ultralytics exports (:func:`ultralytics_onnx_exports`);
    those of :func:`baseline_names` that are there are timed."""
    from harvest.export.export import export_model
    from harvest.export.wrappers import example_input

    x = example_input("srrnet", imgsz, batch=1, seed=0).numpy()
    out, notes = {}, []
    if key == "srrnet":
        legacy = export_model("srrnet", ckpt, "onnx", out=folder / "srrnet_legacy.onnx", onnx_exporter="legacy",
                              imgsz=imgsz)
        session = ort_session(legacy.path, threads, spinning)
        out[f"{ORT_OURS} (legacy exporter)"] = lambda: session.run(None, {"images": x})
    else:
        sibling = make_random_checkpoint(folder / "srrnet.pt", "srrnet", imgsz, variant=MODELS[key][2])
        path = export_model("srrnet", sibling, "onnx", out=folder / "srrnet.onnx", imgsz=imgsz).path
        session_11 = ort_session(path, threads, spinning)
        out[f"{sibling_name(key)} onnxruntime"] = lambda: session_11.run(None, {"images": x})
    for name in baseline_names(key):
        if name not in baselines:
            continue
        base = ort_session(baselines[name], threads, spinning)
        feed = {base.get_inputs()[0].name: x}
        outputs = ", ".join(f"{o.name} {tuple(o.shape)}" for o in base.get_outputs())
        notes.append(f"{name} ONNX outputs: {outputs}")
        out[f"{name} onnxruntime"] = lambda base=base, feed=feed: base.run(None, feed)
        if name + OV_SUFFIX in baselines:
            from export_formats import ov_call

            out[f"{name} openvino"] = ov_call(baselines[name + OV_SUFFIX], threads, x)
    return out, notes


def sibling_name(key: str) -> str:
    """SRR-Net-n's (YOLO11) candidate timed beside a YOLO26-family ``key``: the same variant."""
    return "srrnet-n" if MODELS[key][2] == "srr" else f"srrnet-n {MODELS[key][2]}"


def bf16_candidate(eager) -> tuple[dict, str | None]:
    """{"eager bf16": callable}: the ``eager`` candidate under bf16 autocast, as ``harvest predict
    --half`` runs it on the CPU; ({}, why) where the CPU has no native bf16 (harvest runs fp32 there)."""
    from harvest.engine.precision import resolve_precision

    precision = resolve_precision("bf16", device="cpu", warn=False)
    if precision.fallback:
        return {}, f"no eager bf16 row: {precision.fallback}"

    def call():
        with precision.autocast():
            return eager()

    return {"eager bf16": call}, None


RATIO_KINDS = {"p10": "ratio of 10th percentiles ", "cpu": "ratio of CPU time "}  # ratio key prefix → line text


def _ratios_against(timings: dict, cpu_ms: dict[str, float] | None, mine: str, label: str,
                    others: dict[str, str]) -> dict[str, float]:
    """``p10 <label> / <other>`` and ``cpu <label> / <other>`` for every other, then the medians
    ``<label> / <other>``: candidate ``mine`` against each ``others`` candidate (label → name)."""
    ratios = {}
    for other, name in others.items():
        ratios[f"p10 {label} / {other}"] = timings[mine].p10_ms / timings[name].p10_ms
        if cpu_ms and cpu_ms.get(mine) and cpu_ms.get(name):
            ratios[f"cpu {label} / {other}"] = cpu_ms[mine] / cpu_ms[name]
    for other, name in others.items():
        ratios[f"{label} / {other}"] = timings[mine].median_ms / timings[name].median_ms
    return ratios


def ort_ratios(timings: dict, cpu_ms: dict[str, float] | None = None, key: str = "srrnet") -> dict[str, float]:
    """``ort <ours> / <baseline>`` per baseline timed (ours: ``srrnet-n``, ``srrnet26-n`` …, by
    ``key``) and ``... / eager <ours>``: medians of wall time, the figures the targets are stated
    in; before them the same ratios of the 10th percentiles (``p10 …``) and of the CPU time per call
    (``cpu …``; ``cpu_ms``: name → ms), which other processes on a loaded CPU distort less (they
    only ever add wall time; CPU time excludes the waiting). Then :func:`ov_ratios`. Printed by
    :func:`ratio_line`."""
    ratios = {}
    if ORT_OURS in timings:
        ours = MODELS[key][4]
        siblings = (sibling_name(key),) if key != "srrnet" else ()
        others = {name: f"{name} onnxruntime" for name in (*ORT_BASELINES, ORT_E2E_BASELINE, *siblings)
                  if f"{name} onnxruntime" in timings}
        others[f"eager {ours}"] = "eager"
        if "eager bf16" in timings:
            others[f"eager bf16 {ours}"] = "eager bf16"
        ratios = _ratios_against(timings, cpu_ms, ORT_OURS, f"ort {ours}", others)
    return ratios | ov_ratios(timings, cpu_ms, key)


def ov_ratios(timings: dict, cpu_ms: dict[str, float] | None = None, key: str = "srrnet") -> dict[str, float]:
    """``ov <ours> / <baseline>``: SRR-Net's IR against ultralytics' IR of each baseline timed, both
    compiled alike (:func:`export_formats.ov_call`), and ``ov <ours> / ort <ours>`` — with the
    ``p10`` / ``cpu`` variants as in :func:`ort_ratios`."""
    if OV_OURS not in timings:
        return {}
    ours = MODELS[key][4]
    others = {name: f"{name} openvino" for name in (*ORT_BASELINES, ORT_E2E_BASELINE)
              if f"{name} openvino" in timings}
    if ORT_OURS in timings:
        others[f"ort {ours}"] = ORT_OURS
    return _ratios_against(timings, cpu_ms, OV_OURS, f"ov {ours}", others)


def ratio_line(name: str, values: list[float]) -> str:
    """``ratio [of 10th percentiles | of CPU time] <label>: <mean ± SD over the repeats>`` for an
    :func:`ort_ratios` key."""
    kind, _, label = name.partition(" ")
    if kind in RATIO_KINDS:
        return f"{RATIO_KINDS[kind]}{label}: {mean_sd_text(values)}"
    return f"ratio {name}: {mean_sd_text(values)}"


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=2, help="torch and ONNX Runtime intra-op threads")
    parser.add_argument("--imgsz", type=int, default=640, help="SRR-Net input side")
    parser.add_argument("--grasp-imgsz", type=int, default=224, help="grasp classifier input side")
    parser.add_argument("--rounds", type=int, default=15, help="timed rounds per candidate (median reported)")
    parser.add_argument("--repeats", type=int, default=1,
                        help="repeat each model's whole interleaved measurement; ratios as mean ± SD over repeats")
    parser.add_argument("--warmup", type=int, default=3, help="untimed calls per candidate first")
    parser.add_argument("--models", default="srrnet,grasp,slip",
                        help="comma-separated subset of srrnet, srrnet26 (the YOLO26 family), srrnet26-seg, grasp, slip")
    parser.add_argument("--quick", action="store_true", help="SRR-Net at 320, grasp at 128, 5 rounds")
    parser.add_argument("--results", default=None, help="folder for export_latency.json/.md (e.g. docs/results)")
    parser.add_argument("--no-baselines", action="store_true", help="skip the ultralytics ONNX Runtime baselines")
    parser.add_argument("--ultralytics-python", default=None,
                        help="Python of a venv with ultralytics that exports the baselines (default: this one)")
    parser.add_argument("--export-baselines", default=None, help=argparse.SUPPRESS)  # internal: see baseline_exports_in
    parser.add_argument("--baseline-names", default=",".join(ORT_BASELINES), help=argparse.SUPPRESS)
    parser.add_argument("--formats", default="torchscript,onnx",
                        help="comma-separated: torchscript, onnx, exported, aoti, onnx-int8, openvino, openvino-int8 "
                        "(export_formats.py; openvino also exports ultralytics' baselines to OpenVINO)")
    parser.add_argument("--name", default="export_latency", help="file name of the --results files")
    parser.add_argument("--srrnet-weights", default=None, help="time this SRR-Net checkpoint (and measure its INT8 "
                        "accuracy drop on --fault-data) instead of random weights")
    parser.add_argument("--fault-data", default=None, help="FaultData: SRR-Net INT8 calibration (train) and scoring (val)")
    parser.add_argument("--grasp-data", default=None, help="GraspData: grasp INT8 calibration images (train split)")
    parser.add_argument("--calib", type=int, default=100, help="INT8 calibration images")
    add_omp_wait_option(parser)
    args = parser.parse_args(argv)
    if args.export_baselines:
        import json

        paths, note = ultralytics_onnx_exports(Path(args.export_baselines), args.imgsz,
                                               [n for n in args.baseline_names.split(",") if n],
                                               openvino="openvino" in args.formats.split(","))
        print(json.dumps({"paths": {k: str(v) for k, v in paths.items()}, "note": note}))
        return
    if args.quick:
        args.imgsz, args.grasp_imgsz, args.rounds, args.warmup = 320, 128, 5, 2

    apply_omp_wait(args.omp_wait)  # before torch is imported
    import torch

    set_threads(args.threads)
    formats = [f.strip() for f in args.formats.split(",") if f.strip()]
    try:
        import onnxruntime  # noqa: F401
    except ImportError:
        print("(onnxruntime not installed: pip install 'harvestflex[export]' for the ONNX column)")
        formats = [f for f in formats if not f.startswith("onnx")]
    sizes = {"srrnet": args.imgsz, "grasp": args.grasp_imgsz, "slip": None}
    keys = [m.strip() for m in args.models.split(",") if m.strip()]
    unknown = [k for k in keys if k not in MODELS]
    if unknown:
        raise SystemExit(f"error: unknown --models {unknown}; known: {', '.join(MODELS)}")
    labels = {k: f"{stem} {sizes[task]}" if sizes[task] else stem for k, (task, _, _, stem, _) in MODELS.items()}
    print("# Exported models vs eager (batch 1, CPU)\n")
    for line in machine_lines(args.threads):
        print(line + "  ")
    print(f"\nmedian of {args.rounds} interleaved rounds; ratio = candidate / eager\n")
    rows, notes, ratio_lines, ratios, ratio_repeats = [], [], [], {}, {}
    load_before = load_average()
    with tempfile.TemporaryDirectory() as tmp, torch.inference_mode():
        baselines = {}  # ultralytics' ONNX exports, once for every SRR-Net model timed against them
        wanted = [n for n in BASELINE_EXPORTS if any(n in baseline_names(k) for k in keys if MODELS[k][0] == "srrnet")]
        if wanted and "onnx" in formats and not args.no_baselines:
            folder = Path(tmp, "baselines")
            folder.mkdir()
            openvino = "openvino" in formats
            baselines, note = (baseline_exports_in(args.ultralytics_python, folder, args.imgsz, wanted, openvino)
                               if args.ultralytics_python
                               else ultralytics_onnx_exports(folder, args.imgsz, wanted, openvino))
            notes += [note] if note else []
        for key in keys:
            task = MODELS[key][0]
            folder = Path(tmp, key)
            folder.mkdir()
            spinning = args.omp_wait != "passive"
            with torch.inference_mode(False):  # exporting traces outside inference mode
                calib_data = {"srrnet": args.fault_data, "grasp": args.grasp_data}.get(task)
                weights = Path(args.srrnet_weights) if key == "srrnet" and args.srrnet_weights else None
                fns = candidates_for(task, sizes[task], folder, args.threads, formats, spinning, weights,
                                     Path(calib_data) if calib_data else None, args.calib, key=key)
                if task == "srrnet" and "onnx" in formats and not args.no_baselines:
                    ckpt = weights or folder / f"{key}.pt"
                    extra, task_notes = srrnet_ort_candidates(ckpt, folder, sizes[task], args.threads, spinning,
                                                              baselines, key=key)
                    fns.update(extra)
                    notes += [n for n in task_notes if n not in notes]
            if task == "srrnet":
                extra, note = bf16_candidate(fns["eager"])
                fns.update(extra)
                notes += [note] if note else []
            repeats = []  # (timings, CPU ms per call) of each repeat of the whole interleaved measurement
            for _ in range(max(1, args.repeats)):
                clock = CpuClock()
                timed = measure_interleaved({n: clock.wrap(n, f) for n, f in fns.items()}, rounds=args.rounds,
                                            warmup=args.warmup)
                repeats.append((timed, {n: clock.mean_ms(n) for n in timed}))
            timings = pool_timings([t for t, _ in repeats])
            cpu_ms = {n: sum(c[n] for _, c in repeats) / len(repeats) for n in timings}
            base = timings["eager"].median_ms
            for name, timing in timings.items():
                rows.append([labels[key], name, f"{timing.median_ms:.2f}", timing.spread(),
                             f"{cpu_ms[name]:.2f}", f"{timing.median_ms / base:.2f}"])
            if task == "srrnet":
                per_repeat = [ort_ratios(t, c, key) for t, c in repeats]
                for name in per_repeat[0]:
                    values = [r[name] for r in per_repeat]
                    ratios[name] = sum(values) / len(values)
                    if len(values) > 1:
                        ratio_repeats[name] = values
                    ratio_lines.append(ratio_line(name, values))
            from export_formats import format_ratios

            for name, value in format_ratios(timings).items():
                ratios[f"{key} {name}"] = value
                ratio_lines.append(f"ratio {key} {name}: {value:.2f}")
        int8_record, int8_md = None, ""
        if args.srrnet_weights and args.fault_data:
            from export_formats import int8_accuracy, int8_lines

            with torch.inference_mode(False):
                int8_record = int8_accuracy(Path(args.srrnet_weights), Path(args.fault_data), Path(tmp), args.calib,
                                            openvino="openvino-int8" in formats)
            int8_md = "\n".join(int8_lines(int8_record))
    columns = ["model", "runtime", "median ms", "p10-p90 ms", "CPU ms/call (all threads)", "ratio vs eager"]
    table = markdown_table(columns, rows)
    load_after = load_average()
    print(table)
    for note in notes:
        print(f"\n({note})")
    print(f"\nload average after the run: {load_after}")
    for line in ratio_lines:
        print(line)
    if int8_md:
        print("\n" + int8_md)
    if args.results:
        srrnet_weights = f"weights {args.srrnet_weights}" if args.srrnet_weights else "random weights"
        family = " (srrnet26 / srrnet26-seg: SRR-Net26-n srr / seg, the YOLO26 family's end-to-end graph, random " \
            "weights)" if any(k.startswith("srrnet26") for k in keys) else ""
        inputs = (f"Inputs: batch 1, models {', '.join(keys)}; SRR-Net-n srr at {args.imgsz} px (2 classes, "
                  f"{srrnet_weights}){family}, "
                  f"grasp at {args.grasp_imgsz} px and slip with random weights, "
                  f"{args.threads} threads, OMP wait {args.omp_wait}, {args.rounds} interleaved rounds; "
                  f"load average (1/5/15 min) {load_before} before, {load_after} after. Computed: every "
                  "other column (median and p10-p90 wall ms over rounds, mean process CPU ms per call, "
                  "ratio = median / eager median of the same model) and the ratio lines.")
        markdown = "\n\n".join([inputs, table, *[f"({n})" for n in notes], "\n".join(ratio_lines),
                                *([int8_md] if int8_md else [])])
        data = {"rows": [dict(zip(columns, row)) for row in rows], "ratios": ratios, "ratio_repeats": ratio_repeats,
                "notes": notes,
                "formats": formats, "int8_accuracy": int8_record,
                "load_average_before": load_before, "load_average_after": load_after,
                "settings": {"imgsz": args.imgsz, "grasp_imgsz": args.grasp_imgsz, "threads": args.threads,
                             "rounds": args.rounds, "repeats": args.repeats, "omp_wait": args.omp_wait,
                             "srrnet_weights": args.srrnet_weights, "calib": args.calib}}
        for path in write_result(args.results, args.name, data, markdown, threads=args.threads):
            print(f"wrote {path}")


if __name__ == "__main__":
    main()
