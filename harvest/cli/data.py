"""``harvest data synth|check|labelme|coco|export-coco|export-yolo|masks|show|stats`` (harvest.datasets)."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from harvest.cli.common import data_app, emit, check_table_out
from harvest.errors import HarvestError

# the split keeps images of one group together; shared by every importer
GROUP_OPTION = typer.Option(None, "--group", metavar="REGEX", help="Images whose file stems give the same "
                            "REGEX match (its first group, else the whole match) go to the same split. Default: "
                            "Roboflow's '<source>_jpg.rf.<hash>' versions of one photo stay together; other "
                            "names split by image.")

@data_app.command("synth")
def data_synth(
    kind: str = typer.Argument(..., help="fault | grasp | snap | slip."),
    out: Path = typer.Option(..., "--out", help="New, empty folder to write the dataset into."),
    train: Optional[int] = typer.Option(None, "--train", help="Train images (slip: sequences). Default: paper's size."),
    val: Optional[int] = typer.Option(None, "--val", help="Val images (slip: sequences). Default: paper's size."),
    size: Optional[str] = typer.Option(None, "--size", help="S or WxH pixels (default 640x480; slip 160x120 masks)."),
    seed: int = typer.Option(0, "--seed", help="Same seed, byte-identical files."),
    depth: bool = typer.Option(False, "--depth", help="fault: also aligned 16-bit depth (depth/<split>/), "
                               "camera.yaml and ground-truth 3-D points (truth/<split>.jsonl) for 'harvest locate'."),
    depth_noise: bool = typer.Option(True, "--depth-noise/--no-depth-noise", help="With --depth: D455-like noise, "
                                     "edge holes and flying pixels (default), or exact planes."),
    approach: int = typer.Option(0, "--approach", help="With --depth: N gripper-approach sequences (split 'test') "
                                 "with known x-y offsets, some below and some above the 10 mm tolerance."),
) -> None:
    """Generate synthetic FaultData, GraspData, SnapData or SlipData in the paper's formats."""
    from harvest.datasets.synth import generate, summary_table

    emit(summary_table(generate(kind, out, train, val, size, seed, depth, depth_noise, approach)), None)


@data_app.command("check")
def data_check(
    data: Path = typer.Argument(..., help="Data YAML or folder (fault/snap), GraspData folder, or SlipData CSV."),
    kind: Optional[str] = typer.Option(None, "--kind", help="fault|grasp|snap|slip (detected when omitted)."),
    strict: bool = typer.Option(False, "--strict", help="Exit with status 2 when any problem is found."),
) -> None:
    """Validate every image and label; print one line per problem and a summary. Changes nothing."""
    from harvest.datasets.check import check_dataset

    report = check_dataset(data, kind)
    typer.echo(report.to_text())
    if strict and not report.ok:  # the contract's one error line, after the listed problems
        raise HarvestError(f"{len(report.problems)} problem(s) found (--strict); fix the files listed above",
                           report.data)


@data_app.command("labelme")
def data_labelme(
    src: Path = typer.Argument(..., help="Folder of Labelme 5.x JSON files (searched recursively)."),
    out: Path = typer.Option(..., "--out", help="New, empty folder for the FaultData layout."),
    val_fraction: float = typer.Option(0.2, "--val-fraction", help="Share of images in the val split."),
    seed: int = typer.Option(0, "--seed", help="Seed of the train/val split."),
    group: Optional[str] = GROUP_OPTION,
) -> None:
    """Convert Labelme polygons/rectangles (+ ripeness) to FaultData with a data YAML. Copies images."""
    from harvest.datasets.labelme import convert_labelme

    typer.echo(convert_labelme(src, out, val_fraction, seed, group=group).to_text())



@data_app.command("coco")
def data_coco(
    annotations: Path = typer.Argument(..., metavar="ANNOTATIONS.json", help="COCO instance-segmentation JSON "
                                       "(the train split with --val-annotations)."),
    images: Path = typer.Option(..., "--images", help="Folder the JSON's file_name entries are relative to."),
    out: Path = typer.Option(..., "--out", help="New, empty folder for the FaultData layout."),
    classes: Optional[str] = typer.Option(None, "--classes", help="CATEGORY=CLASS,... (CLASS a name or an id into "
                                                                  "--names); default: one class per category."),
    names: Optional[str] = typer.Option(None, "--names", help="Output class names in id order, e.g. strawberry,hand."),
    ripeness_map: Optional[str] = typer.Option(None, "--ripeness-map", help="CATEGORY=RIPENESS,..., e.g. "
                                               "\"b_green=0.0,b_half_ripened=0.5,b_fully_ripened=1.0\"."),
    ripeness_attr: str = typer.Option("ripeness", "--ripeness-attr", help="Per-annotation attribute holding the "
                                      "ripeness (in 'attributes' or the annotation); used first when present."),
    val_annotations: Optional[Path] = typer.Option(None, "--val-annotations", help="COCO JSON of the val split "
                                                   "(the split then comes from the files, not --val-fraction)."),
    val_images: Optional[Path] = typer.Option(None, "--val-images", help="Image folder of --val-annotations "
                                              "(default: --images, then the folder of VAL.json)."),
    val_fraction: float = typer.Option(0.2, "--val-fraction", help="Share of images in val (seeded)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the train/val split."),
    group: Optional[str] = GROUP_OPTION,
) -> None:
    """Convert COCO polygons / RLE (+ ripeness) to FaultData; iscrowd regions are dropped and counted. Copies images."""
    from harvest.datasets.coco import convert_coco

    name_list = [n.strip() for n in names.split(",") if n.strip()] if names else None
    typer.echo(convert_coco(annotations, images, out, classes, name_list, ripeness_map, ripeness_attr,
                            val_annotations, val_images, val_fraction, seed, group).to_text())


@data_app.command("export-coco")
def data_export_coco(
    data: Path = typer.Argument(..., help="Dataset YAML or folder (FaultData / SnapData layout)."),
    out: Optional[Path] = typer.Option(None, "--out", help="Folder for <split>.json (default <root>/annotations)."),
    split: Optional[List[str]] = typer.Option(None, "--split", help="Split(s) to export (default: all)."),
) -> None:
    """Write the COCO instance-segmentation JSON of each split (polygons in pixels, ripeness as an attribute)."""
    from harvest.datasets.coco import export_coco

    for path in export_coco(data, out, split or None):
        typer.echo(f"wrote {path}")


@data_app.command("masks")
def data_masks(
    img_dir: Path = typer.Argument(..., help="Folder of images (searched recursively)."),
    label_dir: Path = typer.Argument(..., help="Folder of instance-ID PNGs, LABEL_DIR/<image name>.png "
                                               "(pixel value = instance id, 0 = background)."),
    out: Path = typer.Option(..., "--out", help="New, empty folder for the FaultData layout."),
    class_map: Optional[str] = typer.Option(None, "--class-map", help="ID ranges to classes, e.g. "
                                            "\"1-99=strawberry,100-199=hand\" (default: every id is strawberry)."),
    names: Optional[str] = typer.Option(None, "--names", help="Output class names in id order, e.g. strawberry,hand."),
    val_fraction: float = typer.Option(0.2, "--val-fraction", help="Share of images in val (seeded)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the train/val split."),
    group: Optional[str] = GROUP_OPTION,
) -> None:
    """Convert instance-ID PNGs (StrawDI style) to FaultData: one polygon per instance's visible part. Copies images."""
    from harvest.datasets.masks import convert_masks

    name_list = [n.strip() for n in names.split(",") if n.strip()] if names else None
    typer.echo(convert_masks(img_dir, label_dir, out, class_map, name_list, val_fraction, seed, group).to_text())


@data_app.command("show")
def data_show(
    data: Path = typer.Argument(..., help="Dataset YAML or folder (FaultData / SnapData layout)."),
    out: Path = typer.Option(Path("grid.png"), "--out", help="PNG file for the grid."),
    split: str = typer.Option("val", "--split", help="Split to show."),
    n: int = typer.Option(16, "-n", "--n", help="Number of images (the first n by path)."),
    tile: int = typer.Option(256, "--tile", help="Side of each grid cell in pixels."),
) -> None:
    """Draw the labels (masks, class, ripeness) of the first n images of a split into one grid PNG."""
    from harvest.datasets.views import show_dataset

    typer.echo(show_dataset(data, out, split, n, tile)[1])


@data_app.command("stats")
def data_stats(
    data: Path = typer.Argument(..., help="Dataset YAML or folder (FaultData / SnapData layout)."),
    out: Optional[Path] = typer.Option(None, "--out", help="PNG file for the figure (4 panels)."),
    split: Optional[str] = typer.Option(None, "--split", help="One split only (default: all)."),
    table: Optional[Path] = typer.Option(None, "--table", help="Also write the tables (.json, .csv or .md)."),
) -> None:
    """Instances per class, ripeness histogram, box-size histogram, instances per image: tables + one figure."""
    from harvest.datasets.views import dataset_stats, plot_stats
    check_table_out(table)
    if out is not None and out.suffix.lower() != ".png":
        raise HarvestError("--out must be a .png file", out)
    tables, facts = dataset_stats(data, split)
    emit(tables, table)
    if out is not None:
        typer.echo(f"wrote {plot_stats(facts, out)}")


@data_app.command("export-yolo")
def data_export_yolo(
    data: Path = typer.Argument(..., help="Dataset YAML or folder (FaultData / SnapData / any layout harvest reads)."),
    out: Path = typer.Option(..., "--out", help="New, empty folder for the ultralytics YOLO-seg copy."),
    split: Optional[List[str]] = typer.Option(None, "--split", help="Split(s) to export (default: all)."),
    copy: bool = typer.Option(False, "--copy", help="Copy the images (default: hard links, copies across "
                                                    "file systems)."),
    ripeness: str = typer.Option("sidecar", "--ripeness", help="sidecar: plain '<cls> x1 y1 ...' rows plus "
                                 "ripeness/<split>/<stem>.txt (harvest reads it back); inline: the paper's "
                                 "'<cls> <ripeness> x1 y1 ...' rows (the reverse path)."),
) -> None:
    """Write a plain ultralytics YOLO-seg copy (data.yaml, images/, labels/) with the ripeness in a sidecar."""
    from harvest.datasets.export_yolo import export_yolo

    typer.echo(export_yolo(data, out, split or None, copy, ripeness).to_text())
