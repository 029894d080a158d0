"""Per-frame adapters: same numbers as the training/eval code paths, eager = TorchScript, no per-frame input allocation."""

import numpy as np
import pytest
import torch

from harvest.export import adapters
from harvest.datasets.grasp import preprocess
from harvest.datasets.synth import features_from_masks, render_grasp_frame
from harvest.datasets.transforms import letterbox
from harvest.datasets.sample import Sample
from harvest.engine.checkpoint import FORMAT, FORMAT_VERSION, save_checkpoint
from harvest.engine.registry import build_model
from harvest.errors import HarvestError

MODELS = {
    "grasp": ("grasp_mobilenet_v3_small", {"num_classes": 3}, ["ripe", "empty", "unripe"]),
    "slip": ("slip_lstm", {}, ["normal", "slipping", "slipped"]),
    "srrnet": ("srrnet_n", {"num_classes": 2, "variant": "srr"}, ["strawberry", "background"]),
}


def tiny_checkpoint(path, task, names=None):
    """A random-weight harvest checkpoint of ``task`` (grasp/srrnet at imgsz 64)."""
    name, kwargs, default_names = MODELS[task]
    torch.manual_seed(0)
    model = build_model(name, **kwargs)
    for module in model.modules():  # non-trivial BatchNorm so outputs are not uniform
        if isinstance(module, torch.nn.BatchNorm2d):
            module.running_var.uniform_(0.5, 1.5)
            module.bias.data.normal_(0, 0.1)
    extra = {"imgsz": 64} if task == "srrnet" else {}
    if task == "slip":
        extra = {"mean": [0.2] * 7, "std": [0.3] * 7, "window": 5}
    if task == "grasp":  # a head with real weights, otherwise every frame gets the same 1/3s
        torch.nn.init.normal_(model.classifier[3].weight, 0, 0.5)
    ckpt = {"format": FORMAT, "format_version": FORMAT_VERSION, "task": task, "model": name,
            "model_kwargs": kwargs, "names": names or default_names, "state_dict": model.state_dict(),
            "ema": None, "epoch": 1, "config": {"train": {"imgsz": 64}}, "extra": extra}
    return save_checkpoint(ckpt, path)


@pytest.fixture(scope="module")
def ckpts(tmp_path_factory):
    root = tmp_path_factory.mktemp("adapter_ckpts")
    return {task: tiny_checkpoint(root / f"{task}.pt", task) for task in MODELS}


def frames(n, size=(160, 120), seed=0):
    rng = np.random.default_rng(seed)
    return [render_grasp_frame(i % 3, rng, size) for i in range(n)]


def test_grasp_matches_training_preprocessing_and_model(ckpts):
    classifier = adapters.load_grasp(ckpts["grasp"])
    model = build_model("grasp_mobilenet_v3_small", num_classes=3)
    model.load_state_dict(torch.load(ckpts["grasp"], weights_only=True)["state_dict"])
    model.eval()
    for image in frames(2) + frames(1, size=(48, 40)):  # shrink (area) and enlarge (linear)
        probs = classifier(image).copy()
        reference = preprocess(image, 64)
        assert torch.allclose(classifier.input, reference, atol=1e-5)
        with torch.no_grad():
            expected = torch.softmax(model(reference), -1)[0].numpy()
        np.testing.assert_allclose(probs, expected, atol=1e-5)
        assert probs.sum() == pytest.approx(1.0, abs=1e-5)


def test_grasp_reuses_its_buffers_across_frames(ckpts):
    classifier = adapters.load_grasp(ckpts["grasp"])
    ids = (classifier.input.data_ptr(), id(classifier.resized), id(classifier.probs))
    outputs = [classifier(image) for image in frames(4)]
    assert (classifier.input.data_ptr(), id(classifier.resized), id(classifier.probs)) == ids
    assert all(out is classifier.probs for out in outputs)


def test_eager_and_torchscript_agree(ckpts, tmp_path):
    from harvest.export.export import export_model

    grasp_ts = export_model("grasp", ckpts["grasp"], "torchscript", out=tmp_path / "grasp.torchscript").path
    slip_ts = export_model("slip", ckpts["slip"], "torchscript", out=tmp_path / "slip.torchscript").path
    assert adapters.is_torchscript(grasp_ts) and not adapters.is_torchscript(ckpts["grasp"])
    eager, scripted = adapters.load_grasp(ckpts["grasp"]), adapters.load_grasp(grasp_ts, trust_code=True)
    for image in frames(3):
        np.testing.assert_allclose(eager(image), scripted(image), atol=1e-4)
    slip_eager, slip_scripted = adapters.load_slip(ckpts["slip"]), adapters.load_slip(slip_ts, trust_code=True)
    rng = np.random.default_rng(1)
    for i in range(8):
        features = rng.random(7)
        a, b = slip_eager.push(features), slip_scripted.push(features)
        if i < 4:
            assert a is None and b is None  # the window of 5 is not full yet
        else:
            np.testing.assert_allclose(a, b, atol=1e-5)


def test_snap_features_equal_the_postprocess_masks(ckpts):
    """At a frame that fits the input unscaled, the masks are exactly SRR-Net's postprocess masks."""
    from harvest.srrnet.postprocess import Letterbox, postprocess

    snap = adapters.load_snap_features(ckpts["srrnet"], conf=0.0)
    image = frames(1, size=(64, 48))[0]
    features = snap(image).copy()
    assert snap.detections > 0
    expected_input = letterbox(Sample(image=image), 64)[0].image
    assert torch.allclose(snap.input[0], torch.from_numpy(expected_input).permute(2, 0, 1).float() / 255.0)
    with torch.no_grad():
        raw = snap.model.model(snap.input)
    det = postprocess(raw, (64, 64), [Letterbox((1.0, 1.0), (0.0, 8.0), (48, 64))], conf=0.0, iou=snap.iou,
                      max_det=snap.max_det)[0]
    fruit = det.masks[det.classes == 0].any(0)
    back = det.masks[det.classes == 1].any(0) & ~fruit
    np.testing.assert_allclose(features, features_from_masks(fruit, back), atol=1e-9)
    assert features[:3].sum() == pytest.approx(1.0)


def test_snap_features_without_detections_are_zero_box(ckpts):
    snap = adapters.load_snap_features(ckpts["srrnet"], conf=1.0)
    pointer = snap.input.data_ptr()
    for image in frames(3):
        out = snap(image)
        assert snap.detections == 0
        np.testing.assert_array_equal(out, [0, 1, 0, 0, 0, 0, 0])  # all gripper, no box
    assert snap.input.data_ptr() == pointer


def test_slip_path_resets_its_window(ckpts):
    snap = adapters.load_snap_features(ckpts["srrnet"], conf=0.0)
    path = adapters.SlipPath(snap, adapters.load_slip(ckpts["slip"]))
    outs = [path(image) for image in frames(6)]
    assert outs[:4] == [None] * 4 and outs[4] is not None
    path.reset()
    assert path(frames(1)[0]) is None


def test_wrong_models_are_refused(ckpts, tmp_path):
    with pytest.raises(HarvestError, match="expected 'slip'"):
        adapters.load_slip(ckpts["grasp"])
    with pytest.raises(HarvestError, match="not found"):
        adapters.load_grasp(tmp_path / "missing.pt")
    fault = tiny_checkpoint(tmp_path / "fault.pt", "srrnet", names=["strawberry", "hand"])
    with pytest.raises(HarvestError, match="SnapData"):
        adapters.load_snap_features(fault)
    with pytest.raises(HarvestError, match="multiple of 32"):
        adapters.load_snap_features(ckpts["srrnet"], imgsz=50)


def test_adapter_outputs_drive_the_monitors(ckpts):
    """Probability arrays straight from an adapter are read as classes (numpy vectors, not 'no signal')."""
    from harvest.runtime.monitors import WATCHING, GraspMonitor
    from harvest.runtime.perception import to_class

    classifier = adapters.load_grasp(ckpts["grasp"])
    image = frames(1)[0]
    probs = classifier(image)
    assert to_class(probs) == int(np.argmax(probs))
    monitor = GraspMonitor(2)
    monitor.update(classifier(image))
    assert monitor.update(classifier(image)) != WATCHING
