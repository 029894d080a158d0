"""The family objects (issue 20): every "which family?" question is answered by
harvest/srrnet/families.py, and a third family registered here (nowhere else) trains, validates,
predicts and exports through the ordinary entry points."""

import re
import subprocess
from pathlib import Path

import numpy as np
import pytest
import torch

import harvest
from harvest.engine.registry import build_model, register_model
from harvest.srrnet.families import SCALE_NAMES, Family, families, family, family_of, register_family
from harvest.srrnet.model import SCALES, YOLO11
from harvest.srrnet.model26 import YOLO26
from harvest.srrnet.model import LAYERS, SRRNet, model_spec, registry_name
from harvest.srrnet.model26 import LAYERS26, Head26, SRRNet26

PACKAGE = Path(harvest.__file__).parent
# where the words may still appear outside the family module, and why
NAMES_KEPT = {
    "srrnet/postprocess.py": "postprocess(end2end=...) keyword, kept for callers without the family",
    "export/wrappers.py": "SRRNetE2EExport.end2end, an attribute saved in TorchScript files",
    "export/adapters.py": "SnapFeatures.end2end, the former name of its end_to_end, read by callers",
}


def test_the_two_families_answer_what_differs():
    assert list(families())[:2] == ["yolo11", "yolo26"] and SCALE_NAMES == tuple(SCALES)
    assert (YOLO11.layer_table, YOLO26.layer_table, YOLO26.head) == (LAYERS, LAYERS26, Head26)
    assert (YOLO11.end_to_end, YOLO26.end_to_end) == (False, True)
    assert registry_name("yolo26", "s") == "srrnet26_s" == family("yolo26").registry_name("s")
    assert family_of(build_model("srrnet26_n", num_classes=2, variant="det")) is YOLO26
    assert family_of(build_model("srrnet_n", num_classes=2, variant="det")) is YOLO11
    assert family_of(object()) is None


def test_nothing_else_asks_which_family():
    """`grep -rn "end2end\\|arch ==" harvest/` finds only the family module (and the two kept names)."""
    out = subprocess.run(["grep", "-rn", "--include=*.py", r"end2end\|arch ==", str(PACKAGE)],
                         capture_output=True, text=True).stdout
    files = {Path(line.split(":", 1)[0]).relative_to(PACKAGE).as_posix() for line in out.splitlines()}
    assert files - set(NAMES_KEPT) == {"srrnet/families.py"}, out
    for rel in NAMES_KEPT:  # no getattr(model, "end2end") or arch comparison hides there
        assert not re.search(r"getattr\([^)]*end2end|arch ==", (PACKAGE / rel).read_text())


# ---- a toy third family: a narrower SPPF, NMS post-processing, the YOLO11 loss with its own floor


class ToyNet(SRRNet):
    """SRRNet with the YOLO26 layer table but the YOLO11 head (a family nobody ships)."""

    layer_table = LAYERS26


def toynet_n(num_classes: int = 2, variant: str = "srr", **kwargs) -> ToyNet:
    return ToyNet(num_classes=num_classes, scale="n", variant=variant, **kwargs)


def _toy_loss(cfg, num_classes, variant, no_ripeness_classes):
    from harvest.srrnet.loss import SRRLoss

    return SRRLoss.from_config(cfg, num_classes, variant, no_ripeness_classes=no_ripeness_classes)


def _toy_export(model, imgsz, max_det):
    from harvest.export.wrappers import SRRNetExport

    return SRRNetExport(model, imgsz)


TOY = Family(name="toy", registry_prefix="toynet", model_class=ToyNet, end_to_end=False, reg_max=None,
             min_box_side=4.0, mask_assign=False, long_run_optimizer="sgd", loss=_toy_loss,
             export_wrapper=_toy_export)


@pytest.fixture
def toy():
    """The toy family and its constructor, registered for one test only (other tests loop over the registries)."""
    from harvest.engine import registry
    from harvest.srrnet import families as family_module

    register_model("toynet_n")(toynet_n)
    register_family(TOY)
    yield TOY
    registry._MODELS.pop("toynet_n")
    family_module._FAMILIES.pop("toy")


def test_toy_family_answers_through_the_ordinary_calls(toy):
    from harvest.engine.config import load_config
    from harvest.srrnet.loss import SRRLoss, min_box_side

    cfg = load_config("srrnet", ["model.arch=toy"])
    assert model_spec(cfg["model"], 2)[0] == "toynet_n"
    assert min_box_side(cfg) == 4.0
    assert isinstance(TOY.build_loss(cfg, 2, "srr"), SRRLoss)


def test_toy_family_trains_validates_predicts_and_exports(toy, tmp_path):
    from harvest.datasets.synth import generate
    from harvest.engine.checkpoint import load_checkpoint
    from harvest.export.export import export_model
    from harvest.srrnet.predict import Predictor
    from harvest.srrnet.train import train_srrnet

    data = tmp_path / "fault"
    generate("fault", data, train=2, val=1, size="96x64", seed=2)
    result = train_srrnet(data, arch="toy", variant="det", epochs=1, imgsz=64, batch=2, seed=0,
                          out=tmp_path / "run")  # one epoch of one step, then val of best.pt
    ckpt = load_checkpoint(result["best"])
    assert ckpt["model"] == "toynet_n" and ckpt["config"]["model"]["arch"] == "toy"
    assert "box" in result["results"]["all"]
    predictor = Predictor.from_checkpoint(result["best"], imgsz=64, conf=0.0)
    assert family_of(predictor.model) is TOY
    det = predictor((np.arange(48 * 64 * 3) % 251).astype(np.uint8).reshape(48, 64, 3))
    assert det.boxes.shape[1] == 4
    exported = export_model("srrnet", result["best"], "torchscript", out=tmp_path / "toy.torchscript")
    assert exported.path.is_file() and not exported.metadata["postprocess"]["end2end"]
