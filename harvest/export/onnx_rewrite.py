"""Rewrites of an exported ONNX graph, output for output equal: forms ONNX Runtime runs faster, and
forms OpenCV DNN reads correctly. :func:`rewrite_exported` applies all of them (both exporters).

:func:`fuse_depth_to_space`: the dynamo exporter writes SRR-Net's sub-pixel phase interleave
(:class:`harvest.srrnet.blocks.SubPixelTail`, ``reshape → permute → reshape``) as a 6-D Transpose
between two Reshapes; ONNX Runtime's CPU Transpose walks that permutation element by element and
the second Reshape copies. The same rearrangement is one ``DepthToSpace`` op in its DCR mode
(``tmp = reshape(x, [B, b, b, C/b², H, W]); transpose(tmp, [0, 3, 4, 1, 5, 2]); reshape(tmp, [B,
C/b², H·b, W·b])``, the ONNX operator's definition), which the legacy exporter already emits.
Profiled at n, 640 px, 2 threads: the Transpose + Reshape took ~5 % of the graph's time, the
DepthToSpace ~2 %.

:func:`drop_default_hardsigmoid_attributes`: the dynamo exporter writes ``HardSigmoid`` with both
``alpha`` (1/6) and ``beta`` (0.5, the ONNX default). OpenCV DNN's importer (4.10 and 5.1 measured)
fuses ``Mul(HardSigmoid(x), x)`` into ``HardSwish(x)`` when both attributes are written with those
values, and its matcher does not check that the Mul's other operand is the HardSigmoid's input: a
squeeze-excitation gate ``Mul(HardSigmoid(fc2), features)`` (MobileNetV3, the grasp classifier)
becomes ``HardSwish(fc2)``, a (B, C, 1, 1) tensor where (B, C, H, W) was meant, and the file loads
and returns wrong logits (ONNX Runtime [0.0019, -0.0048, 0.0032] vs OpenCV [0.0048, -0.0075,
0.0051] for an untrained 64 px grasp model). Leaving out the default ``beta`` (as the legacy
exporter does) means the same function to every runtime and keeps the matcher off.
"""

from __future__ import annotations

import numpy as np

DCR_PERM = [0, 3, 4, 1, 5, 2]
HARDSIGMOID_DEFAULTS = {"alpha": 0.2, "beta": 0.5}  # the ONNX operator's defaults (every opset)


def _constants(graph) -> dict[str, np.ndarray]:
    """name → value of the graph's initializers and Constant nodes."""
    from onnx import numpy_helper

    values = {init.name: numpy_helper.to_array(init) for init in graph.initializer}
    for node in graph.node:
        if node.op_type == "Constant" and node.attribute and node.attribute[0].name == "value":
            values[node.output[0]] = numpy_helper.to_array(node.attribute[0].t)
    return values


def fuse_depth_to_space(model) -> int:
    """In place: every ``Reshape([B, b, b, C, H, W]) → Transpose(perm [0, 3, 4, 1, 5, 2]) →
    Reshape([B, C, H·b, W·b])`` chain whose intermediate tensors feed nothing else becomes one
    ``DepthToSpace(blocksize=b, mode="DCR")``. Returns the number of chains rewritten.

    Args:
        model: an ``onnx.ModelProto`` (opset ≥ 11, where DepthToSpace has its ``mode``).
    """
    from onnx import helper

    graph = model.graph
    constants = _constants(graph)
    producer = {out: node for node in graph.node for out in node.output}
    consumers: dict[str, list] = {}
    for node in graph.node:
        for name in node.input:
            consumers.setdefault(name, []).append(node)
    outputs = {out.name for out in graph.output}

    def only_consumer(tensor: str):
        users = consumers.get(tensor, [])
        return users[0] if len(users) == 1 and tensor not in outputs else None

    rewrites = []
    for transpose in graph.node:
        if transpose.op_type != "Transpose":
            continue
        perm = next((list(a.ints) for a in transpose.attribute if a.name == "perm"), None)
        first = producer.get(transpose.input[0])
        last = only_consumer(transpose.output[0])
        if perm != DCR_PERM or first is None or first.op_type != "Reshape" or last is None or last.op_type != "Reshape":
            continue
        if only_consumer(first.output[0]) is not transpose:
            continue
        split, merged = constants.get(first.input[1]), constants.get(last.input[1])
        if split is None or merged is None or split.shape != (6,) or merged.shape != (4,):
            continue
        block, channels, height, width = int(split[1]), int(split[3]), int(split[4]), int(split[5])
        if (block < 2 or int(split[2]) != block
                or list(merged[1:]) != [channels, height * block, width * block]):
            continue
        fused = helper.make_node("DepthToSpace", [first.input[0]], [last.output[0]], blocksize=block, mode="DCR",
                                 name=f"{transpose.name}_depth_to_space")
        rewrites.append((first, transpose, last, fused))
    for first, transpose, last, fused in rewrites:
        index = list(graph.node).index(first)
        for node in (first, transpose, last):
            graph.node.remove(node)
        graph.node.insert(index, fused)
    if rewrites:  # the shape constants of the removed Reshapes (ONNX Runtime warns about unused ones)
        used = {name for node in graph.node for name in node.input} | outputs
        for init in [init for init in graph.initializer if init.name not in used]:
            graph.initializer.remove(init)
        for node in [n for n in graph.node if n.op_type == "Constant" and n.output[0] not in used]:
            graph.node.remove(node)
    return len(rewrites)


def drop_default_hardsigmoid_attributes(model) -> int:
    """In place: remove every ``HardSigmoid`` attribute whose value is the ONNX default (``alpha`` 0.2,
    ``beta`` 0.5), the same function as written out. Returns the number of attributes removed."""
    removed = 0
    for node in model.graph.node:
        if node.op_type != "HardSigmoid" or node.domain not in ("", "ai.onnx"):
            continue
        for attr in list(node.attribute):
            default = HARDSIGMOID_DEFAULTS.get(attr.name)
            if default is not None and np.float32(attr.f) == np.float32(default):
                node.attribute.remove(attr)
                removed += 1
    return removed


def rewrite_exported(model) -> dict[str, int]:
    """In place: every rewrite of this module on an exported ``onnx.ModelProto``; returns how many
    places each rewrote (``{"depth_to_space": n, "hardsigmoid_defaults": m}``)."""
    return {"depth_to_space": fuse_depth_to_space(model),
            "hardsigmoid_defaults": drop_default_hardsigmoid_attributes(model)}
