"""The SRR-Net families: each one object that answers every "which family?" question for its models.

    family("yolo26").registry_name("n")          # "srrnet26_n"
    family_of(model).end_to_end                  # True: top-k selection, no NMS
    family_of(model).build_loss(cfg, 2, "srr")   # E2ELoss (ProgLoss over one-to-many + one-to-one)
    family_of(model).export_module(model, 640)   # SRRNetE2EExport (decoding and top-k inside)

A :class:`Family` names its layer table and head (through its model class), its loss, its
post-processing (NMS or top-k), its export wrapper, its config defaults (``model.arch`` picks it) and
its name. Nothing else in harvest compares ``arch`` strings or asks a model whether it is end-to-end:
it asks :func:`family_of` or :func:`family`. A new family is one :func:`register_family` call (see
``tests/srrnet/test_families.py``, which registers a toy third family without editing another file).

What YOLO26 changes against YOLO11, in one place (``YOLO26`` below; the layer-table patch is
``harvest.srrnet.model26.LAYERS26``):

- layers: SPPF with 3 chained pools and a residual, C3k inner blocks in the neck, an attention C3k2 last;
- head: direct box distances (``reg_max`` 1, no DFL), a one-to-one copy of every branch, Proto26 with a
  semantic branch (``Head26``); ``fuse()`` keeps only the one-to-one branches;
- loss: :class:`~harvest.srrnet.loss_e2e.E2ELoss`, ProgLoss from one-to-many to one-to-one over the epochs;
  the assigner floors small boxes at 16 px and scores anchors by box and mask overlap;
- post-processing: top-k of the one-to-one scores (:func:`~harvest.srrnet.postprocess.topk_select`), no NMS;
- export: decoding and top-k inside the graph (``SRRNetE2EExport``), flagged in ``meta.json``;
- optimizer ``auto`` for long runs: MuSGD (YOLO11: SGD).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from torch import nn

from harvest.errors import HarvestError
from harvest.srrnet.model import SCALES, SRRNet
from harvest.srrnet.model26 import SRRNet26

# meta.json ``postprocess`` flag of an exported end-to-end model: its outputs are final detections.
# A file format (consumers read it): the name stays.
META_KEY = "end2end"


def _one_to_many_loss(cfg: dict, num_classes: int, variant: str, no_ripeness_classes: tuple[int, ...]):
    from harvest.srrnet.loss import SRRLoss

    return SRRLoss.from_config(cfg, num_classes, variant, no_ripeness_classes=no_ripeness_classes)


def _end_to_end_loss(cfg: dict, num_classes: int, variant: str, no_ripeness_classes: tuple[int, ...]):
    from harvest.srrnet.loss_e2e import E2ELoss

    return E2ELoss.from_config(cfg, num_classes, variant, no_ripeness_classes=no_ripeness_classes)


def _per_anchor_export(model: nn.Module, imgsz: int, max_det: int) -> nn.Module:
    from harvest.export.wrappers import SRRNetExport

    return SRRNetExport(model, imgsz)


def _detections_export(model: nn.Module, imgsz: int, max_det: int) -> nn.Module:
    from harvest.export.wrappers import SRRNetE2EExport

    return SRRNetE2EExport(model, imgsz, max_det)


@dataclass(frozen=True)
class Family:
    """One SRR-Net family.

    Attributes:
        name: its ``model.arch`` / ``--arch`` value. registry_prefix: registry names are ``<prefix>_<scale>``.
        model_class: the network (its ``layer_table`` and ``head_class``).
        end_to_end: post-processing is the top-k of one-to-one scores (True) or NMS (False).
        reg_max: DFL bins fixed by the family (1: direct distances), or None to read ``model.reg_max``.
        min_box_side: px, the assigner's small-box floor when ``loss.min_box_side`` is null.
        mask_assign: whether seg/srr assignment adds mask IoU when ``loss.mask_assign`` is null.
        long_run_optimizer: what ``train.optimizer: auto`` picks for runs of 10000+ steps.
        loss: ``(cfg, num_classes, variant, no_ripeness_classes) → criterion``; the criterion is called as
            ``criterion(outputs, targets, image_size=, epoch=)``.
        export_wrapper: ``(fused model, imgsz, max_det) → module`` with ``output_names``, for export.
    """

    name: str
    registry_prefix: str
    model_class: type
    end_to_end: bool
    reg_max: int | None
    min_box_side: float
    mask_assign: bool
    long_run_optimizer: str
    loss: Callable
    export_wrapper: Callable

    @property
    def layer_table(self) -> list:
        return self.model_class.layer_table

    @property
    def head(self) -> type:
        return self.model_class.head_class

    def registry_name(self, scale: str) -> str:
        """The registered constructor at ``scale`` (n | s | m)."""
        if scale not in SCALES:
            raise HarvestError(f"unknown model scale '{scale}'; valid: {', '.join(SCALES)}", "--model")
        return f"{self.registry_prefix}_{scale}"

    def model_spec(self, model_cfg: dict, num_classes: int) -> tuple[str, dict]:
        """(registry name, constructor kwargs) from a config's ``model`` section."""
        reg_max = self.reg_max if self.reg_max is not None else int(model_cfg["reg_max"])
        return self.registry_name(str(model_cfg["scale"])), {
            "num_classes": int(num_classes), "variant": model_cfg["variant"], "reg_max": reg_max,
            "num_masks": int(model_cfg["num_masks"]), "ripeness_max": float(model_cfg["ripeness_max"])}

    def build_loss(self, cfg: dict, num_classes: int, variant: str, no_ripeness_classes: tuple[int, ...] = ()):
        return self.loss(cfg, num_classes, variant, tuple(no_ripeness_classes))

    def export_module(self, model: nn.Module, imgsz: int, max_det: int = 300) -> nn.Module:
        """The export wrapper around a fused model in its export forms."""
        return self.export_wrapper(model, int(imgsz), int(max_det))


_FAMILIES: dict[str, Family] = {}


def register_family(fam: Family) -> Family:
    """Make ``fam`` known by its name (``model.arch``) and its model class."""
    if fam.name in _FAMILIES and _FAMILIES[fam.name] is not fam:
        raise ValueError(f"SRR-Net family '{fam.name}' registered twice")
    _FAMILIES[fam.name] = fam
    # callers from before the family objects (and saved TorchScript wrappers) read the model's flag
    fam.model_class.end2end = fam.end_to_end
    return fam


def families() -> dict[str, Family]:
    """Every registered family by name, in registration order."""
    return dict(_FAMILIES)


def family(name: str) -> Family:
    """The family of ``model.arch`` / ``--arch`` value ``name``."""
    if name not in _FAMILIES:
        raise HarvestError(f"unknown SRR-Net architecture '{name}'; valid: {', '.join(_FAMILIES)}", "--arch")
    return _FAMILIES[name]


def family_of(model, default: Family | None = None) -> Family | None:
    """The family of a model: its ``family`` attribute when it holds one, else its class (or nearest
    base class) among the registered ones, else that of the model a wrapper holds (``.model``:
    export wrappers, ``TupleOutputs``); ``default`` for anything else (an exported file's runner)."""
    by_class = {fam.model_class: fam for fam in _FAMILIES.values()}
    for _ in range(4):  # wrappers nest a few deep at most
        own = getattr(model, "family", None)
        if isinstance(own, Family):
            return own
        for cls in type(model).__mro__:
            if cls in by_class:
                return by_class[cls]
        model = getattr(model, "model", None)
        if model is None:
            break
    return default


def family_of_outputs(outputs: dict) -> bool:
    """Whether raw outputs of an unknown model are end-to-end (True: ``o2o_*`` outputs of an unfused
    YOLO26-family model, or direct box distances, 4 per anchor); for callers that hold outputs only."""
    if "o2o_box_logits" in outputs:
        return True
    return "box_logits" in outputs and outputs["box_logits"].shape[-1] == 4


YOLO11 = register_family(Family(
    name="yolo11", registry_prefix="srrnet", model_class=SRRNet, end_to_end=False, reg_max=None,
    min_box_side=0.0, mask_assign=False, long_run_optimizer="sgd", loss=_one_to_many_loss,
    export_wrapper=_per_anchor_export))
# ultralytics 8.4 floors GT sides at its second stride (16 px) and scores YOLO26-seg anchors by box
# and mask overlap; the paper's YOLO11 keeps the assigner of the ultralytics it was trained with
YOLO26 = register_family(Family(
    name="yolo26", registry_prefix="srrnet26", model_class=SRRNet26, end_to_end=True, reg_max=1,
    min_box_side=16.0, mask_assign=True, long_run_optimizer="musgd", loss=_end_to_end_loss,
    export_wrapper=_detections_export))
