#!/usr/bin/env python3
"""onnxruntime's latency on the same ONNX files the Rust bench times (1 thread, batch 1)."""
import glob
import sys
import time

import numpy as np
import onnxruntime as ort

for path in sorted(glob.glob(f"{sys.argv[1]}/*.onnx")):
    options = ort.SessionOptions()
    options.intra_op_num_threads = 1
    options.inter_op_num_threads = 1
    try:
        s = ort.InferenceSession(path, options, providers=["CPUExecutionProvider"])
    except Exception:
        continue
    inp = s.get_inputs()[0]
    obs = np.array([[((i * 37 % 11) - 5.0) * 0.2 for i in range(inp.shape[-1])]], dtype=np.float32)
    for _ in range(2000):
        s.run(None, {inp.name: obs})
    times = []
    for _ in range(20000):
        t = time.perf_counter()
        s.run(None, {inp.name: obs})
        times.append((time.perf_counter() - t) * 1e6)
    times.sort()
    print(f"ort   {path.split('/')[-1]:<28} median {times[len(times) // 2]:7.2f} µs  p99 {times[len(times) * 99 // 100]:7.2f} µs")
