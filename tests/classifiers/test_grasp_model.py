"""The grasp network: registry, parameter count, forward shape, local ImageNet initialisation."""

import pytest
import torch
from torchvision.models import mobilenet_v3_small

from harvest.classifiers.grasp import MODEL_NAME, PARAMS_3_CLASSES, count_parameters, grasp_info, init_from_imagenet
from harvest.engine.registry import build_model, list_models
from harvest.errors import HarvestError


def test_registered_with_paper_parameter_count():
    assert MODEL_NAME in list_models()
    model = build_model(MODEL_NAME, num_classes=3)
    assert count_parameters(model) == (PARAMS_3_CLASSES, PARAMS_3_CLASSES) == (1_520_931, 1_520_931)
    assert build_model(MODEL_NAME, bn_momentum=0.1).features[0][1].momentum == 0.1
    with torch.no_grad():
        assert model.eval()(torch.zeros(2, 3, 64, 64)).shape == (2, 3)


def test_init_from_local_imagenet_state_dict(tmp_path):
    torch.manual_seed(0)
    imagenet = mobilenet_v3_small(weights=None)  # 1000 classes: stands in for the downloaded file
    path = tmp_path / "mobilenet_v3_small-imagenet.pth"
    torch.save(imagenet.state_dict(), path)
    model = build_model(MODEL_NAME, num_classes=3)
    fresh = init_from_imagenet(model, path)
    assert fresh == ["classifier.3.weight", "classifier.3.bias"]
    assert torch.equal(model.features[0][0].weight, imagenet.features[0][0].weight)
    assert torch.equal(model.classifier[0].weight, imagenet.classifier[0].weight)
    assert model.classifier[3].weight.shape == (3, 1024)


def test_init_refuses_other_networks(tmp_path):
    path = tmp_path / "resnet.pth"
    torch.save({"conv1.weight": torch.zeros(64, 3, 7, 7)}, path)
    with pytest.raises(HarvestError, match="MobileNetV3-Small"):
        init_from_imagenet(build_model(MODEL_NAME), path)


def test_info_table():
    table = grasp_info(imgsz=64)
    assert table.data["params"] == PARAMS_3_CLASSES and table.data["gflops"] > 0
    with pytest.raises(HarvestError, match="too small"):
        grasp_info(imgsz=8)
