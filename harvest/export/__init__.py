"""Export trained models to TorchScript or ONNX so a robot can run them without this package.

    harvest export srrnet --weights runs/srrnet/exp/weights/best.pt --format torchscript
    harvest export grasp  --weights best.pt --format onnx --imgsz 224

Data flow: a harvest checkpoint → :mod:`harvest.export.wrappers` (the eval-mode, Conv-BN-fused
network wrapped so it returns a fixed tuple of tensors) + :mod:`harvest.export.metadata` (what a
consumer needs: input size and normalisation, class names, thresholds, slip standardisation) →
:mod:`harvest.export.export` writes the file (TorchScript ``_extra_files["meta.json"]`` or ONNX
``metadata_props["meta.json"]``) and checks it against the eager model on a fixed input.
"""
