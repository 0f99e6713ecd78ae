#!/usr/bin/env python3
"""Write L04 policies as ONNX the way the suite reads them, with the contract metadata.

Two uses:
  * from PyTorch (users):  export_torch(actor, obs_size, "policy.onnx", metadata), with
    metadata = json.load(open("contract.json")) from `l04 policy contract > contract.json`
    runs torch.onnx.export on the trained actor, then stores the contract in metadata_props.
  * without PyTorch (fixtures, tests):  python3 tools/export_policy.py mlp --layers 10,16,16,6
    --activation elu --seed 0 --out m.onnx  writes a seeded MLP in the same graph form
    torch.onnx.export gives an nn.Sequential (Gemm transB=1 + activation, opset 17), optionally
    with the observation normalisation baked in (Sub mean, Div std) or as MatMul+Add.
    python3 tools/export_policy.py golden m.onnx --rows 16 --seed 1 --out m.golden.json
    evaluates it with onnxruntime on seeded observations (the reference the Rust tests match).

Needs `onnx` and `numpy` (and `onnxruntime` for golden); `torch` only for export_torch.
"""
import argparse
import json
import sys

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

OPSET = 17


def add_metadata(model, metadata):
    for key, value in sorted(metadata.items()):
        entry = model.metadata_props.add()
        entry.key, entry.value = key, str(value)
    return model


def export_torch(actor, obs_size, path, metadata):
    """torch.onnx.export of a trained actor (obs -> action), plus the contract metadata."""
    import torch

    actor = actor.eval()
    dummy = torch.zeros(1, obs_size)
    torch.onnx.export(actor, dummy, path, input_names=["obs"], output_names=["actions"], opset_version=OPSET,
                      dynamic_axes={"obs": {0: "batch"}, "actions": {0: "batch"}})
    model = onnx.load(path)
    onnx.save(add_metadata(model, metadata), path)


def mlp(layers, activation, seed, normalise=False, matmul=False, metadata=None, alpha=None):
    rng = np.random.default_rng(seed)
    nodes, inits = [], []
    current = "obs"
    if normalise:
        mean = rng.normal(0.0, 0.5, layers[0]).astype(np.float32)
        std = rng.uniform(0.5, 2.0, layers[0]).astype(np.float32)
        inits += [numpy_helper.from_array(mean, "obs_mean"), numpy_helper.from_array(std, "obs_std")]
        nodes += [helper.make_node("Sub", [current, "obs_mean"], ["centred"], name="norm_sub"),
                  helper.make_node("Div", ["centred", "obs_std"], ["normalised"], name="norm_div")]
        current = "normalised"
    for i, (n_in, n_out) in enumerate(zip(layers[:-1], layers[1:])):
        # torch's nn.Linear init: U(-1/sqrt(in), 1/sqrt(in)); weight stored (out, in) -> transB=1.
        bound = 1.0 / np.sqrt(n_in)
        w = rng.uniform(-bound, bound, (n_out, n_in)).astype(np.float32)
        b = rng.uniform(-bound, bound, n_out).astype(np.float32)
        out = "actions" if i == len(layers) - 2 else f"h{i}"
        pre = out if i == len(layers) - 2 else f"z{i}"
        if matmul:
            inits += [numpy_helper.from_array(w.T.copy(), f"w{i}"), numpy_helper.from_array(b, f"b{i}")]
            nodes += [helper.make_node("MatMul", [current, f"w{i}"], [f"m{i}"], name=f"matmul{i}"),
                      helper.make_node("Add", [f"m{i}", f"b{i}"], [pre], name=f"add{i}")]
        else:
            inits += [numpy_helper.from_array(w, f"w{i}"), numpy_helper.from_array(b, f"b{i}")]
            nodes.append(helper.make_node("Gemm", [current, f"w{i}", f"b{i}"], [pre], name=f"gemm{i}", transB=1))
        if i < len(layers) - 2:
            attrs = {}
            if activation in ("elu", "leakyrelu") and alpha is not None:
                attrs["alpha"] = alpha
            op = {"elu": "Elu", "relu": "Relu", "tanh": "Tanh", "leakyrelu": "LeakyRelu"}[activation]
            nodes.append(helper.make_node(op, [pre], [out], name=f"act{i}", **attrs))
            current = out
    graph = helper.make_graph(
        nodes, "actor",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["batch", layers[0]])],
        [helper.make_tensor_value_info("actions", TensorProto.FLOAT, ["batch", layers[-1]])],
        inits)
    model = helper.make_model(graph, producer_name="l04-export-policy", opset_imports=[helper.make_opsetid("", OPSET)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    return add_metadata(model, metadata or {})


def golden(path, rows, seed):
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.intra_op_num_threads = 1
    session = ort.InferenceSession(path, options, providers=["CPUExecutionProvider"])
    n = session.get_inputs()[0].shape[-1]
    obs = np.random.default_rng(seed).normal(0.0, 1.5, (rows, n)).astype(np.float32)
    actions = np.concatenate([session.run(None, {session.get_inputs()[0].name: obs[i:i + 1]})[0] for i in range(rows)])
    return {"observations": obs.tolist(), "actions": actions.tolist()}


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    m = sub.add_parser("mlp", help="write a seeded MLP")
    m.add_argument("--layers", required=True, help="widths, input first: 48,512,256,128,12")
    m.add_argument("--activation", default="elu", choices=["elu", "relu", "tanh", "leakyrelu"])
    m.add_argument("--alpha", type=float, help="Elu / LeakyRelu alpha (ONNX default if omitted)")
    m.add_argument("--seed", type=int, default=0)
    m.add_argument("--normalise", action="store_true", help="bake (obs - mean) / std in front")
    m.add_argument("--matmul", action="store_true", help="MatMul + Add instead of Gemm")
    m.add_argument("--metadata", action="append", default=[], metavar="KEY=VALUE")
    m.add_argument("--contract", help="JSON from `l04 policy contract`: the l04.* metadata params/ expect")
    m.add_argument("--out", required=True)
    g = sub.add_parser("golden", help="onnxruntime reference outputs")
    g.add_argument("model")
    g.add_argument("--rows", type=int, default=16)
    g.add_argument("--seed", type=int, default=1)
    g.add_argument("--out", required=True)
    a = p.parse_args()
    if a.cmd == "mlp":
        layers = [int(x) for x in a.layers.split(",")]
        meta = dict(kv.split("=", 1) for kv in a.metadata)
        if a.contract:
            with open(a.contract) as f:
                meta.update(json.load(f))
        onnx.save(mlp(layers, a.activation, a.seed, a.normalise, a.matmul, meta, a.alpha), a.out)
    else:
        with open(a.out, "w") as f:
            json.dump(golden(a.model, a.rows, a.seed), f)


if __name__ == "__main__":
    sys.exit(main())
