"""Would numpy pay in mental simulation? (issue 11; python benchmarks/bench_numpy.py)

One simulated step of the rover kb's dynamics and collision concepts — for every
object, the move-then-turn update of ^distance and ^angle (*dd, *da, turn) and the
in-collision-cone veracity — for K candidate intention sets at once (one search step
judges K sets from the same state) over n objects: as plain Python floats, the way
the generated code runs it, against numpy arrays of shape (K, n), the batched way.

It prints microseconds per step for all K candidates together; numpy wins only where
the arrays are large enough to pay for its per-call overhead.
"""

from __future__ import annotations

import math
import random
import sys
import timeit

import numpy as np

SIZES = ((4, 5), (8, 5), (8, 20), (32, 50))  # (K candidate sets, n objects)
D2R = math.pi / 180.0


def python_step(d, a, m, t, rr, orad):
    """Lists of per-candidate lists: the generated code's arithmetic, one float at a time."""
    sqrt, cos, sin, atan2 = math.sqrt, math.cos, math.sin, math.atan2
    out_d, out_a, cone = [], [], []
    for k in range(len(m)):
        mk, tk = m[k], t[k]
        dk, ak, ck = [], [], []
        for dist, ang, r in zip(d[k], a[k], orad, strict=True):
            nd = sqrt(max(0.0, dist * dist + mk * mk - 2.0 * dist * mk * cos(ang * D2R)))
            na = atan2(dist * sin(ang * D2R), dist * cos(ang * D2R) - mk) / D2R - tk
            ahead, aside, w = nd * cos(na * D2R), abs(nd * sin(na * D2R)), rr + r + 0.15
            v = 0.0 if ahead <= 0.0 or ahead > 2.5 or aside >= w else 1.0 - aside / w
            dk.append(nd)
            ak.append(na)
            ck.append(v)
        out_d.append(dk)
        out_a.append(ak)
        cone.append(ck)
    return out_d, out_a, cone


def numpy_step(d, a, m, t, rr, orad):
    """The same on (K, n) arrays: one ufunc call per operation for all candidates."""
    m, t = m[:, None], t[:, None]
    ra = a * D2R
    nd = np.sqrt(np.maximum(0.0, d * d + m * m - 2.0 * d * m * np.cos(ra)))
    na = np.arctan2(d * np.sin(ra), d * np.cos(ra) - m) / D2R - t
    rn = na * D2R
    ahead, aside, w = nd * np.cos(rn), np.abs(nd * np.sin(rn)), rr + orad + 0.15
    v = np.where((ahead <= 0.0) | (ahead > 2.5) | (aside >= w), 0.0, 1.0 - aside / w)
    return nd, na, v


def main() -> int:
    rng = random.Random(0)
    print(f"{'K sets':>6} {'n objects':>9} {'python us':>10} {'numpy us':>9} {'numpy/python':>13}")
    for k, n in SIZES:
        d = [[rng.uniform(0.5, 8.0) for _ in range(n)] for _ in range(k)]
        a = [[rng.uniform(-180.0, 180.0) for _ in range(n)] for _ in range(k)]
        m = [rng.uniform(-0.1, 0.1) for _ in range(k)]
        t = [rng.uniform(-5.0, 5.0) for _ in range(k)]
        orad = [rng.uniform(0.2, 0.4) for _ in range(n)]
        nd, na, nm, nt, no = np.array(d), np.array(a), np.array(m), np.array(t), np.array(orad)
        ref = python_step(d, a, m, t, 0.15, orad)
        got = numpy_step(nd, na, nm, nt, 0.15, no)
        assert all(np.allclose(np.array(x), y) for x, y in zip(ref, got, strict=True))
        number = max(20, 2000 // (k * n))
        py_args, np_args = (d, a, m, t, 0.15, orad), (nd, na, nm, nt, 0.15, no)
        tp = min(timeit.repeat(lambda x=py_args: python_step(*x), number=number, repeat=7)) / number
        tn = min(timeit.repeat(lambda x=np_args: numpy_step(*x), number=number, repeat=7)) / number
        print(f"{k:>6} {n:>9} {tp * 1e6:>10.1f} {tn * 1e6:>9.1f} {tn / tp:>12.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
