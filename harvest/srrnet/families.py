"""The SRR-Net families: each one object that answers every "which family?" question for its models.

    family("yolo26").registry_name("n")          # "srrnet26_n"
    family_of(model).end_to_end                  # True: top-k selection, no NMS
    family_of(model).build_loss(cfg, 2, "srr")   # E2ELoss (ProgLoss over one-to-many + one-to-one)

A :class:`Family` names its layer table and head (through its model class), its loss, its
post-processing (NMS or top-k), its export wrapper, its config defaults (``model.arch`` picks it) and
its name. Nothing else in harvest compares ``arch`` strings or asks a model whether it is end-to-end:
it asks :func:`family_of` or :func:`family`. Each model module declares its family beside its
network (``model.YOLO11``, ``model26.YOLO26``) with :func:`register_family`; this module holds the
type and the registry only, so every floor may ask it without an import circle. A new family is one
:func:`register_family` call (``tests/srrnet/test_families.py`` registers a toy third family without
editing another file).

What YOLO26 changes against YOLO11, in one place (the ``YOLO26`` object in ``model26.py``; its
layer-table patch ``LAYERS26`` sits above it):

- layers: SPPF with 3 chained pools and a residual, C3k inner blocks in the neck, an attention C3k2 last;
- head: direct box distances (``reg_max`` 1, no DFL), a one-to-one copy of every branch, Proto26 with a
  semantic branch (``Head26``); ``fuse()`` keeps only the one-to-one branches;
- loss: :class:`~harvest.srrnet.loss_e2e.E2ELoss`, ProgLoss from one-to-many to one-to-one over the epochs;
  the assigner floors small boxes at 16 px and scores anchors by box and mask overlap;
- post-processing: top-k of the one-to-one scores (:func:`~harvest.srrnet.postprocess.topk_select`), no NMS;
- export: decoding and top-k inside the graph (``SRRNetE2EExport``), flagged in ``meta.json`` (``META_KEY``);
- optimizer ``auto`` for long runs: MuSGD (YOLO11: SGD).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Callable

from harvest.errors import HarvestError

# meta.json ``postprocess`` flag of an exported end-to-end model: its outputs are final detections.
# A file format (consumers read it): the name stays.
META_KEY = "end2end"
# the modules that declare the shipped families (imported on the first question, as the model registry does)
_FAMILY_MODULES = ("harvest.srrnet.model", "harvest.srrnet.model26")
SCALE_NAMES = ("n", "s", "m")  # harvest.srrnet.model.SCALES, checked equal by the tests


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
        loss: ``(cfg, num_classes, variant, no_ripeness_classes) → criterion``, called as
            ``criterion(outputs, targets, image_size=, epoch=)``.
        export_wrapper: ``(fused model, imgsz, max_det) → module`` with ``output_names``; None: the
            export floor's wrapper for the post-processing (``harvest.export.wrappers``: per-anchor
            outputs for NMS, decoded top-k detections for end-to-end families).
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
    export_wrapper: Callable | None = None

    @property
    def layer_table(self) -> list:
        return self.model_class.layer_table

    @property
    def head(self) -> type:
        return self.model_class.head_class

    def registry_name(self, scale: str) -> str:
        """The registered constructor at ``scale`` (n | s | m)."""
        if scale not in SCALE_NAMES:
            raise HarvestError(f"unknown model scale '{scale}'; valid: {', '.join(SCALE_NAMES)}", "--model")
        return f"{self.registry_prefix}_{scale}"

    def model_spec(self, model_cfg: dict, num_classes: int) -> tuple[str, dict]:
        """(registry name, constructor kwargs) from a config's ``model`` section."""
        reg_max = self.reg_max if self.reg_max is not None else int(model_cfg["reg_max"])
        return self.registry_name(str(model_cfg["scale"])), {
            "num_classes": int(num_classes), "variant": model_cfg["variant"], "reg_max": reg_max,
            "num_masks": int(model_cfg["num_masks"]), "ripeness_max": float(model_cfg["ripeness_max"])}

    def build_loss(self, cfg: dict, num_classes: int, variant: str, no_ripeness_classes: tuple[int, ...] = ()):
        return self.loss(cfg, num_classes, variant, tuple(no_ripeness_classes))


@dataclass(frozen=True)
class FileFamily:
    """What post-processing needs of the family of an exported file whose network is not loaded
    (an ONNX detector must not import the model code): its registry name and ``end_to_end``."""

    model_name: str
    end_to_end: bool


_FAMILIES: dict[str, Family] = {}


def register_family(fam: Family) -> Family:
    """Make ``fam`` known by its name (``model.arch``) and its model class."""
    if fam.name in _FAMILIES and _FAMILIES[fam.name] is not fam:
        raise ValueError(f"SRR-Net family '{fam.name}' registered twice")
    _FAMILIES[fam.name] = fam
    # callers from before the family objects read the model's flag (tests, benchmarks)
    setattr(fam.model_class, META_KEY, fam.end_to_end)
    return fam


def _import_family_modules() -> None:
    for module in _FAMILY_MODULES:
        importlib.import_module(module)


def families() -> dict[str, Family]:
    """Every registered family by name, in registration order."""
    _import_family_modules()
    return dict(_FAMILIES)


def family(name: str) -> Family:
    """The family of ``model.arch`` / ``--arch`` value ``name``."""
    _import_family_modules()
    if name not in _FAMILIES:
        raise HarvestError(f"unknown SRR-Net architecture '{name}'; valid: {', '.join(_FAMILIES)}", "--arch")
    return _FAMILIES[name]


def family_of_model_name(model_name: str) -> Family | None:
    """The family of a registry name (``srrnet26_n`` → yolo26), e.g. an exported file's ``model``."""
    _import_family_modules()
    prefix = str(model_name).rpartition("_")[0]
    return next((fam for fam in _FAMILIES.values() if fam.registry_prefix == prefix), None)


def family_of(model, default: Family | None = None) -> Family | None:
    """The family of a model: its ``family`` attribute when it holds one, else its class (or nearest
    base class) among the registered ones, else that of the model a wrapper holds (``.model``:
    export wrappers, ``TupleOutputs``); ``default`` for anything else (an exported file's runner).
    Only registered families are asked: a model's module registered its family when it was imported."""
    by_class = {fam.model_class: fam for fam in _FAMILIES.values()}
    for _ in range(4):  # wrappers nest a few deep at most
        own = getattr(model, "family", None)
        if isinstance(own, (Family, FileFamily)):
            return own
        for cls in type(model).__mro__:
            if cls in by_class:
                return by_class[cls]
        model = getattr(model, "model", None)
        if model is None:
            break
    return default


def inference_form(model, one_to_many: bool = False):
    """``(fused model, one_to_many)``: the inference form of an SRR-Net (``model.fuse()``, in place).
    ``one_to_many`` (``--nms`` of eval/predict/export): a YOLO26-family model keeps its one-to-many
    head instead of its one-to-one head (``Head26.drop_one_to_one``), so its outputs are per-anchor
    and need NMS, as YOLO11's do; the returned flag says whether that happened (False for YOLO11)."""
    many = bool(one_to_many) and family_of(model).end_to_end
    if many:
        model.head.drop_one_to_one()
    return model.fuse(), many


def outputs_are_end_to_end(outputs: dict) -> bool:
    """Whether raw outputs of an unknown model are end-to-end (``o2o_*`` outputs of an unfused
    YOLO26-family model, or direct box distances, 4 per anchor); for callers holding outputs only."""
    if "o2o_box_logits" in outputs:
        return True
    return "box_logits" in outputs and outputs["box_logits"].shape[-1] == 4
