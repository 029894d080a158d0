"""The SRR-Net ONNX graph has the form ONNX Runtime runs fast (issue 16), with parity to eager.

What was slow, profiled at n, 640 px: ScatterND from the prototype tail's in-place border fix
(traced through torch.export), 6-D Transposes of the phase interleave (two when traced in
channels_last) and a DFL softmax over a non-last axis (two hidden transposes).
"""

import pytest
import torch

from harvest.export.export import export_model, prepare
from harvest.export.files import load_onnx
from harvest.export.wrappers import example_input

onnx = pytest.importorskip("onnx")
pytest.importorskip("onnxruntime")


def _ops(path) -> list[str]:
    return [node.op_type for node in onnx.load(str(path)).graph.node]


@pytest.mark.parametrize("exporter", ["legacy", "dynamo"])
def test_srrnet_onnx_graph_has_no_scatter_and_one_phase_interleave(checkpoints, tmp_path, exporter):
    if exporter == "dynamo":
        pytest.importorskip("onnxscript")
    result = export_model("srrnet", checkpoints["srrnet"], "onnx", out=tmp_path / "m.onnx", onnx_exporter=exporter)
    assert result.parity_ok and max(result.max_rel_error.values()) <= 1e-4, result.max_rel_error
    ops = _ops(result.path)
    assert not {"ScatterND", "ScatterElements"} & set(ops), sorted(set(ops))
    softmax_axes = [a.i for n in onnx.load(str(result.path)).graph.node if n.op_type == "Softmax"
                    for a in n.attribute if a.name == "axis"]
    assert softmax_axes and all(axis in (-1, 3) for axis in softmax_axes), softmax_axes  # (B, A, 4, 16)
    # the phase interleave is one DepthToSpace (legacy: emitted; dynamo: rewritten), no 6-D Transpose
    assert ops.count("DepthToSpace") == 1
    transposes_6d = [n for n in onnx.load(str(result.path)).graph.node if n.op_type == "Transpose"
                     and len(next(a.ints for a in n.attribute if a.name == "perm")) == 6]
    assert not transposes_6d



def test_every_conv_runs_in_onnx_runtimes_blocked_layout(checkpoints, tmp_path):
    """ONNX Runtime runs a Conv in its blocked NCHWc layout only when the channel counts fit its block:
    the prototype tail's border correction was one more input channel of the tail's conv (c_in + 1),
    which left the network's largest conv in plain NCHW (docs/results/onnx_profile.md). After ONNX
    Runtime's own graph optimisation every Conv of the file must be an NCHWc one."""
    import onnxruntime as ort

    path = export_model("srrnet", checkpoints["srrnet"], "onnx", out=tmp_path / "m.onnx").path
    options = ort.SessionOptions()
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    options.optimized_model_filepath = str(tmp_path / "optimized.onnx")
    ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    convs = [node for node in onnx.load(str(tmp_path / "optimized.onnx")).graph.node if node.op_type == "Conv"]
    blocked = [node for node in convs if node.domain == "com.microsoft.nchwc"]
    if not blocked:
        pytest.skip("this CPU's ONNX Runtime does not use the NCHWc layout (no AVX2 kernels)")
    assert len(blocked) == len(convs), [node.name for node in convs if node.domain != "com.microsoft.nchwc"]

def test_fuse_depth_to_space_rewrites_only_the_dcr_chain():
    """The rewrite turns reshape → DCR permute → reshape into one DepthToSpace with equal outputs,
    and leaves a permutation that is not DCR alone."""
    import numpy as np
    import onnxruntime as ort
    from onnx import TensorProto, helper, numpy_helper

    from harvest.export.onnx_rewrite import fuse_depth_to_space

    def model(perm):
        nodes = [helper.make_node("Reshape", ["x", "s6"], ["a"]),
                 helper.make_node("Transpose", ["a"], ["b"], perm=perm),
                 helper.make_node("Reshape", ["b", "s4"], ["y"])]
        inits = [numpy_helper.from_array(np.array([-1, 2, 2, 3, 4, 5], np.int64), "s6"),
                 numpy_helper.from_array(np.array([-1, 3, 8, 10], np.int64), "s4")]
        graph = helper.make_graph(nodes, "g", [helper.make_tensor_value_info("x", TensorProto.FLOAT, [None, 12, 4, 5])],
                                  [helper.make_tensor_value_info("y", TensorProto.FLOAT, None)], inits)
        return helper.make_model(graph, opset_imports=[helper.make_opsetid("", 18)])

    x = np.random.default_rng(0).random((2, 12, 4, 5)).astype(np.float32)
    dcr = model([0, 3, 4, 1, 5, 2])
    want = ort.InferenceSession(dcr.SerializeToString(), providers=["CPUExecutionProvider"]).run(None, {"x": x})[0]
    assert fuse_depth_to_space(dcr) == 1
    assert [n.op_type for n in dcr.graph.node] == ["DepthToSpace"] and not dcr.graph.initializer
    got = ort.InferenceSession(dcr.SerializeToString(), providers=["CPUExecutionProvider"]).run(None, {"x": x})[0]
    np.testing.assert_array_equal(got, want)
    other = model([0, 3, 4, 1, 2, 5])  # another interleave: not DepthToSpace
    assert fuse_depth_to_space(other) == 0 and len(other.graph.node) == 3


def test_srrnet_onnx_protos_match_eager_including_the_border(checkpoints, tmp_path):
    """The border correction of the sub-pixel tail: the prototype maps' edge rows and columns, where
    the upsampling bias differs from the interior, match eager (both exporters use it)."""
    result = export_model("srrnet", checkpoints["srrnet"], "onnx", out=tmp_path / "m.onnx", onnx_exporter="legacy")
    module = prepare("srrnet", checkpoints["srrnet"])[0]
    x = example_input("srrnet", 64, batch=1, seed=3)
    with torch.no_grad():
        want = module(x)[module.output_names.index("protos")].numpy()
    session = load_onnx(result.path)[0]
    got = session.run(None, {session.get_inputs()[0].name: x.numpy()})[module.output_names.index("protos")]
    scale = abs(want).max()
    for edge in (got[..., 0, :] - want[..., 0, :], got[..., -1, :] - want[..., -1, :],
                 got[..., :, 0] - want[..., :, 0], got[..., :, -1] - want[..., :, -1]):
        assert abs(edge).max() <= 1e-5 * scale
