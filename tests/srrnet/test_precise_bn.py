"""SRR-Net training saves weights whose BatchNorm statistics are their own (train.precise_bn, issue 26)."""

from __future__ import annotations

import pytest
import torch
from torch.nn.modules.batchnorm import _BatchNorm

from harvest.datasets.synth import generate
from harvest.engine.batchnorm import recalibrate_batchnorm
from harvest.engine.checkpoint import build_from_checkpoint, load_checkpoint
from harvest.errors import HarvestError
from harvest.srrnet.train import precise_bn_loader, train_srrnet


@pytest.fixture(scope="module")
def tiny_fault(tmp_path_factory):
    root = tmp_path_factory.mktemp("fault") / "data"
    generate("fault", root, train=8, val=3, size="96x64", seed=3)
    return root


def _stats(model) -> list[torch.Tensor]:
    return [t.clone() for m in model.modules() if isinstance(m, _BatchNorm) for t in (m.running_mean, m.running_var)]


def _train(root, out, precise_bn: int):
    torch.set_num_threads(1)
    return train_srrnet(root, model="n", variant="seg", epochs=1, imgsz=64, batch=4, seed=0, device="cpu",
                        out=out, overrides=[f"train.precise_bn={precise_bn}", "val.max_images_cpu=0"])


def _epoch_items(root, run_dir, seed: int = 0):
    """The run's training items (its augmentation settings from args.yaml), as the trainer builds them."""
    import yaml

    from harvest.datasets.seg_dataset import YoloSegDataset
    from harvest.srrnet.ddp import EpochItems

    cfg = yaml.safe_load((run_dir / "args.yaml").read_text())["config"]
    t = cfg["train"]
    dataset = YoloSegDataset(root, "train", t["imgsz"], augment=True, augment_cfg=cfg["augment"], seed=seed,
                             verbose=False)
    return EpochItems(dataset, t["epochs"], t["close_mosaic"]), t


def test_the_saved_statistics_are_those_of_the_saved_weights_on_that_epochs_training_images(tiny_fault, tmp_path):
    on = _train(tiny_fault, tmp_path / "on", 256)
    off = _train(tiny_fault, tmp_path / "off", 0)
    saved_on = build_from_checkpoint(load_checkpoint(on["best"]), on["best"])
    saved_off = build_from_checkpoint(load_checkpoint(off["best"]), off["best"])
    # the same weights: the recomputation touches statistics only, never the training
    for a, b in zip(saved_on.parameters(), saved_off.parameters()):
        assert torch.equal(a, b)
    items, t = _epoch_items(tiny_fault, on["run_dir"])
    recomputed = build_from_checkpoint(load_checkpoint(off["best"]), off["best"])
    recalibrate_batchnorm(recomputed, precise_bn_loader(items, 0, t), torch.device("cpu"), 256)
    for a, b in zip(_stats(saved_on), _stats(recomputed)):
        torch.testing.assert_close(a, b)
    # without it the file holds the running averages of older weights, which differ
    assert any(not torch.allclose(a, b, atol=1e-3) for a, b in zip(_stats(saved_off), _stats(recomputed)))
    # and un-augmented images would give other statistics: the trainer uses the epoch's augmented ones
    plain = build_from_checkpoint(load_checkpoint(off["best"]), off["best"])
    letterboxed = [(batch["images"],) for batch in _plain_batches(tiny_fault, t)]
    recalibrate_batchnorm(plain, letterboxed, torch.device("cpu"), 256)
    assert any(not torch.allclose(a, b, atol=1e-3) for a, b in zip(_stats(saved_on), _stats(plain)))


def _plain_batches(root, t):
    from harvest.datasets.seg_dataset import YoloSegDataset, collate

    dataset = YoloSegDataset(root, "train", t["imgsz"], augment=False, verbose=False)
    items = [dataset[i] for i in range(len(dataset))]
    return [collate(items[i:i + t["batch"]], mask_stride=4) for i in range(0, len(items), t["batch"])]


def test_the_calibration_images_are_that_epochs_training_images_spread_over_the_split(tiny_fault, tmp_path):
    run = _train(tiny_fault, tmp_path / "run", 3)
    items, t = _epoch_items(tiny_fault, run["run_dir"])
    t = {**t, "precise_bn": 3, "batch": 2}
    loader = precise_bn_loader(items, 0, t)
    assert loader.dataset.indices == [0, 4, 7]
    batches = list(loader)
    assert [b.shape[0] for b in batches] == [2, 1] and batches[0].shape[1:] == (3, 64, 64)
    # exactly the images the epoch trained on (item (epoch, index) of the training pipeline) ...
    from harvest.datasets.seg_dataset import collate

    expected = collate([items[(0, i)] for i in (0, 4)], mask_stride=4)["images"]
    assert torch.equal(batches[0], expected)
    # ... which another epoch augments differently
    assert not torch.equal(next(iter(precise_bn_loader(items, 1, t))), batches[0])
    assert precise_bn_loader(items, 0, {**t, "precise_bn": 0}) is None


@pytest.mark.parametrize("value, message", [(-1, "must be a number of images >= 0"), (True, "expects an integer"),
                                            (1.5, "expects an integer"), ("all", "expects an integer")])
def test_a_bad_precise_bn_is_refused_before_training(tiny_fault, tmp_path, value, message):
    with pytest.raises(HarvestError, match=f"train.precise_bn {message}"):
        train_srrnet(tiny_fault, epochs=1, imgsz=64, batch=4, device="cpu", out=tmp_path / "run",
                     overrides=[f"train.precise_bn={value}"])
    assert not (tmp_path / "run").exists()


def test_save_period_keeps_each_epochs_weights(tiny_fault, tmp_path):
    torch.set_num_threads(1)
    result = train_srrnet(tiny_fault, model="n", variant="seg", epochs=2, imgsz=64, batch=4, seed=0, device="cpu",
                          out=tmp_path / "run", overrides=["train.save_period=1", "train.precise_bn=4"])
    weights = result["last"].parent
    assert sorted(p.name for p in weights.glob("epoch*.pt")) == ["epoch1.pt", "epoch2.pt"]
    last = load_checkpoint(result["last"])
    first, second = load_checkpoint(weights / "epoch1.pt"), load_checkpoint(weights / "epoch2.pt")
    assert (first["epoch"], second["epoch"]) == (1, 2) and second["optimizer"] is None
    for key, value in last["ema"]["state_dict"].items():
        assert torch.equal(second["ema"]["state_dict"][key], value), key
    assert any(not torch.equal(first["ema"]["state_dict"][k], v) for k, v in last["ema"]["state_dict"].items())


def test_no_epoch_files_by_default(tiny_fault, tmp_path):
    result = _train(tiny_fault, tmp_path / "run", 0)
    assert not list(result["last"].parent.glob("epoch*.pt"))


@pytest.mark.parametrize("arch, both", [("yolo26", True), ("yolo11", False)])
def test_val_one_to_many_logs_the_second_head_of_yolo26_only(tiny_fault, tmp_path, monkeypatch, arch, both):
    """val.one_to_many: a YOLO26 run also scores its one-to-many head (NMS) each epoch and logs it as
    val_o2m_* beside the one-to-one columns; a YOLO11 run (one head) is validated once, as before."""
    import csv

    import harvest.srrnet.val as val
    from harvest.srrnet.val import metrics_row

    calls, real = [], val.validate

    def spy(*args, **kwargs):
        result = real(*args, **kwargs)
        calls.append((bool(kwargs.get("one_to_many")), metrics_row(result)))
        return result

    monkeypatch.setattr(val, "validate", spy)
    torch.set_num_threads(1)
    run = train_srrnet(tiny_fault, model="n", variant="seg", epochs=1, imgsz=64, batch=4, seed=0, device="cpu",
                       out=tmp_path / arch, overrides=[f"model.arch={arch}", "val.one_to_many=true",
                                                       "val.max_images_cpu=0"])
    flags = [flag for flag, _ in calls]  # the epoch's validation, then the final table's of best.pt
    assert flags[:2] == [False, True] if both else True not in flags
    assert flags.count(True) == int(both)
    with open(run["run_dir"] / "results.csv", newline="") as fh:
        (row,) = list(csv.DictReader(fh))
    o2m_columns = [k for k in row if k.startswith("val_o2m_")]
    assert bool(o2m_columns) == both
    for flag, metrics in calls[:2]:
        prefix = "val_o2m_" if flag else "val_"
        for key in ("box_mAP50_95", "mask_mAP50_95", "fitness"):
            assert float(row[prefix + key]) == pytest.approx(metrics[key], abs=1e-6)
