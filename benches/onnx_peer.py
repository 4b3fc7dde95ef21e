"""ONNX Runtime peer for terrain_nav's dense-feature benchmark.

Builds the same truncated EfficientNet-Lite0 (stem + blocks 0-7, batch-norm folded, TF SAME
padding, ReLU6) as an ONNX graph straight from the project's .safetensors weights, runs it with
onnxruntime on the CPU at a given thread count, and prints JSON: timings and the outputs' values
at taps 0, 2, 4, 7 so the Rust side can check agreement.

    python3 benches/onnx_peer.py WEIGHTS.safetensors IMAGE.rgb WIDTH HEIGHT THREADS RUNS OUT_PREFIX
"""
import json, struct, sys, time
import numpy as np
import onnx
from onnx import helper, TensorProto, numpy_helper
import onnxruntime as ort

BLOCKS = [(1, 3, 1, 32, 16), (6, 3, 2, 16, 24), (6, 3, 1, 24, 24), (6, 5, 2, 24, 40), (6, 5, 1, 40, 40),
          (6, 3, 2, 40, 80), (6, 3, 1, 80, 80), (6, 3, 1, 80, 80)]
TAPS = [0, 2, 4, 7]
EPS = 1e-3


def load_safetensors(path):
    raw = open(path, "rb").read()
    n = struct.unpack("<Q", raw[:8])[0]
    header = json.loads(raw[8:8 + n])
    base = 8 + n
    out = {}
    for k, v in header.items():
        if k == "__metadata__":
            continue
        a, b = v["data_offsets"]
        out[k] = np.frombuffer(raw[base + a:base + b], dtype="<f4").reshape(v["shape"])
    return out


def same(size, k, s):
    out = -(-size // s)
    total = max((out - 1) * s + k - size, 0)
    return out, total // 2, total - total // 2


def build(w, height, width):
    nodes, inits = [], []
    counter = [0]

    def name(p):
        counter[0] += 1
        return f"{p}{counter[0]}"

    def conv(x, h, wd, weight, bn, stride, group=1, act=True):
        g, b, m, v = (w[bn + s] for s in (".weight", ".bias", ".running_mean", ".running_var"))
        scale = g / np.sqrt(v + EPS)
        wf = (weight * scale[:, None, None, None]).astype(np.float32)
        bf = (b - m * scale).astype(np.float32)
        k = weight.shape[2]
        oh, pt, pb = same(h, k, stride)
        ow, pl, pr = same(wd, k, stride)
        wn, bn_ = name("w"), name("b")
        inits.extend([numpy_helper.from_array(wf, wn), numpy_helper.from_array(bf, bn_)])
        y = name("conv")
        nodes.append(helper.make_node("Conv", [x, wn, bn_], [y], kernel_shape=[k, k], strides=[stride, stride], pads=[pt, pl, pb, pr], group=group))
        if act:
            z = name("relu6")
            nodes.append(helper.make_node("Clip", [y, "zero", "six"], [z]))
            y = z
        return y, oh, ow

    inits.extend([numpy_helper.from_array(np.array(0.0, np.float32), "zero"), numpy_helper.from_array(np.array(6.0, np.float32), "six")])
    y, h, wd = conv("input", height, width, w["_conv_stem.weight"], "_bn0", 2)
    outputs = []
    for i, (e, k, s, cin, cout) in enumerate(BLOCKS):
        p = f"_blocks.{i}"
        x = y
        if e != 1:
            x, _, _ = conv(x, h, wd, w[p + "._expand_conv.weight"], p + "._bn0", 1)
        mid = cin * e
        x, h2, w2 = conv(x, h, wd, w[p + "._depthwise_conv.weight"], p + "._bn1", s, group=mid)
        x, _, _ = conv(x, h2, w2, w[p + "._project_conv.weight"], p + "._bn2", 1, act=False)
        if s == 1 and cin == cout:
            z = name("add")
            nodes.append(helper.make_node("Add", [x, y], [z]))
            x = z
        y, h, wd = x, h2, w2
        if i in TAPS:
            out = f"tap{i}"
            nodes.append(helper.make_node("Identity", [y], [out]))
            outputs.append(helper.make_tensor_value_info(out, TensorProto.FLOAT, [1, cout, h, wd]))
    graph = helper.make_graph(nodes, "efficientnet_lite0_blocks0_7", [helper.make_tensor_value_info("input", TensorProto.FLOAT, [1, 3, height, width])], outputs, inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    onnx.checker.check_model(model)
    return model


def main():
    weights, image, width, height, threads, runs, out = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5]), int(sys.argv[6]), sys.argv[7]
    w = load_safetensors(weights)
    rgb = np.fromfile(image, dtype=np.uint8).reshape(height, width, 3)
    x = ((rgb.astype(np.float32) - 127.0) / 128.0).transpose(2, 0, 1)[None]
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    sess = ort.InferenceSession(build(w, height, width).SerializeToString(), opts, providers=["CPUExecutionProvider"])
    res = sess.run(None, {"input": x})
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        sess.run(None, {"input": x})
        times.append(time.perf_counter() - t0)
    # Channels-last float32, as the Rust side stores them: OUT.tapN.f32 per tap.
    shapes = {}
    for t, r in zip(TAPS, res):
        a = np.ascontiguousarray(r[0].transpose(1, 2, 0), dtype="<f4")
        a.tofile(f"{out}.tap{t}.f32")
        shapes[f"tap{t}"] = list(a.shape)
    print(json.dumps({"onnxruntime": ort.__version__, "threads": threads, "median_ms": 1e3 * float(np.median(times)), "shapes": shapes}))


if __name__ == "__main__":
    main()
