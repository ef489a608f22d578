#!/usr/bin/env python3
"""Time CHOLMOD (through PyPI's cholespy) on the systems of benches/geometry.rs.

    MESHSTYLE_BENCH_EXPORT=target/bench-meshes cargo bench --bench geometry
    pip install cholespy numpy
    OMP_NUM_THREADS=1 python3 benches/cholmod_baseline.py target/bench-meshes/*.obj

Builds M = I + 20 L (combinatorial Laplacian, as meshstyle does) from each OBJ and reports the
factorisation time and the best of 10 three-right-hand-side solves.
"""
import sys
import time

import numpy as np
from cholespy import CholeskySolverD, CholeskySolverF, MatrixType


def load_obj(path):
    vertices, faces = [], []
    with open(path) as f:
        for line in f:
            if line.startswith("v "):
                vertices.append(line.split()[1:4])
            elif line.startswith("f "):
                faces.append([int(t.split("/")[0]) for t in line.split()[1:4]])
    return np.array(vertices, dtype=np.float64), np.array(faces, dtype=np.int64) - 1


def main():
    lam = 20.0
    for path in sys.argv[1:]:
        v, f = load_obj(path)
        n = len(v)
        edges = np.unique(np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1), axis=0)
        degree = np.bincount(edges.ravel(), minlength=n).astype(np.float64)
        rows = np.concatenate([np.arange(n), edges[:, 0], edges[:, 1]]).astype(np.int32)
        cols = np.concatenate([np.arange(n), edges[:, 1], edges[:, 0]]).astype(np.int32)
        vals = np.concatenate([1.0 + lam * degree, np.full(2 * len(edges), -lam)])
        for name, solver_class, dtype in [("f32", CholeskySolverF, np.float32), ("f64", CholeskySolverD, np.float64)]:
            start = time.perf_counter()
            solver = solver_class(n, rows, cols, vals, MatrixType.COO)
            factor = time.perf_counter() - start
            b = v.astype(dtype).copy()
            x = np.zeros_like(b)
            times = []
            for _ in range(10):
                start = time.perf_counter()
                solver.solve(b, x)
                times.append(time.perf_counter() - start)
            print(f"{path}: n={n} CHOLMOD {name}: factor {factor:.2f} s, solve (3 rhs) {1e3 * min(times):.1f} ms")


if __name__ == "__main__":
    main()
