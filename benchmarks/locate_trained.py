"""``harvest locate`` with a trained SRR-Net on synthetic RGB-D data: point, relative-error, decision and
tracking figures against the renderer's ground truth (issue 22).

    python benchmarks/locate_trained.py [--work DIR] [--train 240] [--val 40] [--approach 20]
        [--size 320x240] [--imgsz 320] [--epochs 30] [--seed 0] [--results docs/results] [--allow-dirty]

The stages, each a harvest command (so the training run records the commit that trained it):

1. ``harvest data synth fault --depth --approach N``: FaultData-style RGB-D images with aligned 16-bit
   depth (D455-like noise), ``camera.yaml`` and the true 3-D point, box and identity of every instance;
   split ``test`` holds N approach sequences of 6 frames (the gripper rising under a ripe fruit at a
   designed x–y offset, both sides of the 10 mm tolerance).
2. ``harvest train srrnet`` on its train split (validation on val).
3. ``harvest locate --weights best.pt --source images/<split> --truth truth/<split>.jsonl`` on val
   (independent scenes) and on test (the approach sequences); and ``--labels`` on test, the same bridge
   fed the label polygons, as the reference that separates the model's error from the geometry's.

Figures (``summary.json`` → ``truth`` of each locate run; definitions in docs/locate.md): 3-D point
error, x–y error of ``Δ = p − e`` against the true ``Δ``, agreement of the compensation decision with
the one the true points give (all frames, and frames whose true ``max(|Δx|, |Δy|)`` is more than 3 mm
from the tolerance), ID switches per 100 frames, MOTA and IDF1 on the approach sequences. The goals
are the issue's: Δ error median ≤ 5 mm, agreement ≥ 95 % away from the tolerance, ≤ 1 ID switch per
100 frames. Stages whose output exists in ``--work`` are reused (delete the folder to start over).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import machine_lines, markdown_table, write_result  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
GOALS = {"delta_xy_error_median_mm": 5.0, "decision_agreement_away_from_tolerance": 0.95,
         "id_switches_per_100_frames": 1.0}


def harvest(*args) -> None:
    cmd = [sys.executable, "-c", "from harvest.cli import app; app()", *map(str, args)]
    print("$ harvest", " ".join(map(str, args)), flush=True)
    subprocess.run(cmd, check=True, cwd=REPO)


def training_sha(run: Path) -> str | None:
    import yaml

    args = run / "args.yaml"
    return str(yaml.safe_load(args.read_text()).get("git_sha")) if args.is_file() else None


def figures(summary: dict) -> dict:
    t = summary["truth"]
    m = t.get("tracking") or {}
    point, delta = t.get("point_error_mm", {}), t.get("delta_xy_error_mm", {})
    return {"frames": summary["counts"]["frames"], "instances_paired": t["instances_paired"],
            "instances_unpaired": t["instances_unpaired"], "instances_without_point": t["instances_without_point"],
            "point_error_median_mm": point.get("median"), "point_error_p90_mm": point.get("p90"),
            "delta_xy_error_median_mm": delta.get("median"), "delta_xy_error_p90_mm": delta.get("p90"),
            "decisions": t["decisions"], "decision_agreement": t["decision_agreement"],
            "decisions_away_from_tolerance": t["decisions_away_from_tolerance"],
            "decision_agreement_away_from_tolerance": t["decision_agreement_away_from_tolerance"],
            "id_switches": m.get("id_switches"), "id_switches_per_100_frames": m.get("id_switches_per_100_frames"),
            "mota": m.get("mota"), "idf1": m.get("idf1"), "tracking_fn": m.get("fn"), "tracking_fp": m.get("fp"),
            "tracking_gt": m.get("gt")}


def _f(value, digits=2):
    return "n/a" if value is None else (f"{value:.{digits}f}" if isinstance(value, float) else str(value))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", default="/tmp/harvest_locate_trained")
    parser.add_argument("--train", type=int, default=240)
    parser.add_argument("--val", type=int, default=40)
    parser.add_argument("--approach", type=int, default=20)
    parser.add_argument("--size", default="320x240")
    parser.add_argument("--imgsz", type=int, default=320)
    parser.add_argument("--epochs", type=int, default=30)
    parser.add_argument("--batch", type=int, default=16)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--results", default=str(REPO / "docs" / "results"))
    parser.add_argument("--allow-dirty", action="store_true", help="write --results from uncommitted code (marked)")
    args = parser.parse_args(argv)
    dirty = subprocess.run(["git", "status", "--porcelain", "--", "harvest", "benchmarks"], cwd=REPO,
                           capture_output=True, text=True).stdout.strip()
    if dirty and not args.allow_dirty:
        raise SystemExit("error: harvest/ or benchmarks/ has uncommitted changes; commit first (the artifact must "
                         "name the code that wrote it) or pass --allow-dirty")
    work = Path(args.work).resolve()
    work.mkdir(parents=True, exist_ok=True)
    data, run = work / "data", work / "srrnet"
    if not (data / "data.yaml").is_file():
        harvest("data", "synth", "fault", "--out", data, "--train", args.train, "--val", args.val, "--size", args.size,
                "--seed", args.seed, "--depth", "--approach", args.approach)
    best = run / "weights" / "best.pt"
    if not best.is_file():
        harvest("train", "srrnet", "--data", data, "--model", "n", "--imgsz", args.imgsz, "--epochs", args.epochs,
                "--batch", args.batch, "--seed", args.seed, "--out", run)
    runs = {"model on val (independent scenes)": ("val", best), "model on test (approach sequences)": ("test", best),
            "label polygons on test (reference)": ("test", None)}
    results = {}
    for name, (split, weights) in runs.items():
        out = work / ("locate_" + split + ("_labels" if weights is None else ""))
        if not (out / "summary.json").is_file():
            common = ["--camera", data / "camera.yaml", "--depth", data / "depth" / split, "--out", out,
                      "--truth", data / "truth" / f"{split}.jsonl"]
            if weights is None:
                harvest("locate", *common, "--data", data, "--split", split, "--labels")
            else:
                harvest("locate", *common, "--weights", weights, "--source", data / "images" / split)
        results[name] = figures(json.loads((out / "summary.json").read_text()))

    val = best_row(run / "results.csv")
    model_test = results["model on test (approach sequences)"]
    checks = {"delta_xy_error_median_mm": model_test["delta_xy_error_median_mm"],
              "decision_agreement_away_from_tolerance": model_test["decision_agreement_away_from_tolerance"],
              "id_switches_per_100_frames": model_test["id_switches_per_100_frames"]}
    goals = {k: {"goal": GOALS[k], "measured": v,
                 "met": None if v is None else (v >= GOALS[k] if k.startswith("decision") else v <= GOALS[k])}
             for k, v in checks.items()}
    # few ID switches mean nothing when few objects are tracked at all: that goal also needs the tracks
    # to cover >= 90 % of the object instances (1 - FN / GT)
    gt, fn = model_test["tracking_gt"], model_test["tracking_fn"]
    coverage = None if not gt else 1 - fn / gt
    goals["id_switches_per_100_frames"]["track_coverage"] = coverage
    goals["id_switches_per_100_frames"]["met"] = bool(goals["id_switches_per_100_frames"]["met"]
                                                       and coverage is not None and coverage >= 0.9)
    command = (f"python benchmarks/locate_trained.py --work {args.work} --train {args.train} --val {args.val} "
               f"--approach {args.approach} --size {args.size} --imgsz {args.imgsz} --epochs {args.epochs} "
               f"--batch {args.batch} --seed {args.seed}")
    rows = [[name, r["frames"], f"{r['instances_paired']} / {r['instances_unpaired']} / {r['instances_without_point']}",
             _f(r["point_error_median_mm"]), _f(r["point_error_p90_mm"]), _f(r["delta_xy_error_median_mm"]),
             _f(r["delta_xy_error_p90_mm"]),
             f"{_f(r['decision_agreement'], 3)} ({r['decisions']})",
             f"{_f(r['decision_agreement_away_from_tolerance'], 3)} ({r['decisions_away_from_tolerance']})",
             _f(r["id_switches_per_100_frames"]), _f(r["mota"], 3), _f(r["idf1"], 3)] for name, r in results.items()]
    md = "\n".join([
        f"Synthetic RGB-D FaultData {args.size} (seed {args.seed}): {args.train} train / {args.val} val images, "
        f"{args.approach} approach sequences of 6 frames (split test). SRR-Net-n trained {args.epochs} epochs at "
        f"{args.imgsz} px by `harvest train srrnet` (commit {training_sha(run)}); best.pt = epoch {val.get('epoch')}: "
        f"val box mAP50-95 {_f(val.get('val_box_mAP50_95'), 3)}, mask {_f(val.get('val_mask_mAP50_95'), 3)} "
        f"(strawberry box {_f(val.get('val_strawberry_box_mAP50_95'), 3)}, hand box "
        f"{_f(val.get('val_hand_box_mAP50_95'), 3)}).", "",
        "Inputs: the data generator's settings and the training budget (above). Computed: every column below "
        "(`harvest locate --truth`, against the renderer's ground truth). Instances: paired / not paired / paired "
        "without a point. Point and Δ errors in mm (arm frame). Decisions: agreement with the decision of the true "
        "points (frames scored); 'away from T': frames whose true max(|Δx|, |Δy|) is more than 3 mm from 10 mm.", "",
        markdown_table(["detections", "frames", "instances", "point median", "point p90", "Δ x-y median",
                        "Δ x-y p90", "decisions agree", "away from T", "ID sw / 100 fr", "MOTA", "IDF1"], rows), "",
        "Goals (issue 22, on the approach sequences with the model): "
        + "; ".join(f"{k} {'≥' if k.startswith('decision') else '≤'} {g['goal']}: {_f(g['measured'], 3)} "
                    f"({'met' if g['met'] else 'not met'})" for k, g in goals.items()), "",
        *machine_lines(), "", f"command: {command}"])
    data_out = {"settings": vars(args) | {"work": args.work}, "training_commit": training_sha(run),
                "best_epoch": val,
                "locate": results, "goals": goals, "command": command}
    if dirty:
        data_out["uncommitted_changes"] = True
    paths = write_result(args.results, "locate_trained", data_out, md, allow_dirty=args.allow_dirty)
    print(md)
    print("wrote", *paths)
    return 0


def best_row(results_csv: Path) -> dict:
    """The results.csv row of the best fitness (the epoch best.pt holds)."""
    import pandas as pd

    if not results_csv.is_file():
        return {}
    frame = pd.read_csv(results_csv)
    row = frame.loc[frame["val_fitness"].idxmax()]
    return {k: (int(v) if k == "epoch" else None if v != v else float(v)) for k, v in row.items()}


if __name__ == "__main__":
    os.environ.setdefault("PYTHONHASHSEED", "0")
    sys.exit(main())
