"""Time numpy's float32 matrix products for the Q-network layer shapes and print GFLOP/s as JSON.

The shapes are those of `benches/nn.rs` and `rl bench nn`: one 256 -> 256 dense layer over
12,800 rows (256 states x 50 sampled actions), in PyTorch's nn.Linear layout (W is [out, in]):
  forward   Y  = X @ W.T    [12800 x 256] @ [256 x 256]^T
  backward  dX = dY @ W     [12800 x 256] @ [256 x 256]
  backward  dW = dY.T @ X   [256 x 12800] @ [12800 x 256]
Each product is 2 * 12800 * 256 * 256 FLOPs. numpy hands the transposes to BLAS sgemm as flags
(no copies). Every thread count runs in a child process with OPENBLAS_NUM_THREADS set (numpy's
OpenBLAS reads it at import), and each product is timed as the best of `--repeats` rounds.

Usage: python tools/bench_numpy_sgemm.py [--threads 1,2] [--repeats 7] [--rows 12800] [--width 256]
"""
import argparse
import ctypes
import glob
import json
import os
import subprocess
import sys
import time


def openblas_info():
    """The OpenBLAS library numpy loaded, its kernel (core name) and thread count, via ctypes."""
    import numpy as np

    libs = glob.glob(os.path.join(os.path.dirname(np.__file__), "..", "numpy.libs", "*openblas*.so*"))
    info = {"numpy": np.__version__}
    for path in libs:
        lib = ctypes.CDLL(path)
        for corename, threads in (("scipy_openblas_get_corename64_", "scipy_openblas_get_num_threads64_"),
                                  ("openblas_get_corename", "openblas_get_num_threads")):
            if hasattr(lib, corename):
                fn = getattr(lib, corename)
                fn.restype = ctypes.c_char_p
                info["openblas_core"] = fn().decode()
                info["openblas_threads"] = getattr(lib, threads)()
                return info
    return info


def child(rows, width, repeats):
    import numpy as np

    rng = np.random.default_rng(0)
    x = rng.standard_normal((rows, width), dtype=np.float32)
    w = rng.standard_normal((width, width), dtype=np.float32)
    dy = rng.standard_normal((rows, width), dtype=np.float32)
    y = np.empty((rows, width), dtype=np.float32)
    dx = np.empty((rows, width), dtype=np.float32)
    dw = np.empty((width, width), dtype=np.float32)
    ops = {
        "forward_xwt": lambda: np.matmul(x, w.T, out=y),
        "backward_dx_dyw": lambda: np.matmul(dy, w, out=dx),
        "backward_dw_dytx": lambda: np.matmul(dy.T, x, out=dw),
    }
    flops = 2.0 * rows * width * width
    best = {}
    for name, op in ops.items():
        op()  # warm up (thread pool, page faults)
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            op()
            times.append(time.perf_counter() - t0)
        best[name] = min(times)
    out = {name: flops / t / 1e9 for name, t in best.items()}
    out["forward_backward"] = 3 * flops / sum(best.values()) / 1e9
    return {"gflops": out, **openblas_info()}


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--threads", default="1,2")
    p.add_argument("--repeats", type=int, default=7)
    p.add_argument("--rows", type=int, default=12800)
    p.add_argument("--width", type=int, default=256)
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    a = p.parse_args()
    if a.child:
        print(json.dumps(child(a.rows, a.width, a.repeats)))
        return
    result = {"shape": {"rows": a.rows, "in": a.width, "out": a.width}, "threads": {}}
    for t in [int(s) for s in a.threads.split(",")]:
        env = dict(os.environ, OPENBLAS_NUM_THREADS=str(t), OMP_NUM_THREADS=str(t))
        out = subprocess.run([sys.executable, __file__, "--child", "--rows", str(a.rows), "--width", str(a.width),
                              "--repeats", str(a.repeats)], env=env, check=True, capture_output=True, text=True)
        r = json.loads(out.stdout)
        result["threads"][str(t)] = r["gflops"]
        result["threads"][str(t)]["openblas_threads"] = r.get("openblas_threads")
        for key in ("numpy", "openblas_core"):
            if key in r:
                result[key] = r[key]
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
