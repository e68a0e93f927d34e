"""Registers two point clouds through a running cofinet-service and prints the transform.

    python register_pair.py SRC.ply TGT.ply [--preset indoor_3dmatch] [--icp | --no-icp] [--json]

SRC and TGT: PLY files (or .npy arrays of shape (N, 3)), in metres. The transform maps SRC into TGT.
Exit status: 0 registered, 1 not confident, 2 an error (no service, bad input, a rejection).
"""

import argparse
import json
import sys

import numpy as np

import cofinet_client as cc


def load(path: str) -> np.ndarray:
    return np.load(path) if path.endswith(".npy") else cc.read_ply(path)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("src")
    parser.add_argument("tgt")
    parser.add_argument(
        "--preset", default="default", choices=["default", "indoor_light", "indoor_3dmatch", "outdoor_kitti"]
    )
    parser.add_argument("--icp", action=argparse.BooleanOptionalAction, default=None, help="refine by ICP")
    parser.add_argument("--prefix", help="service name prefix (default: $COFINET_SERVICE_PREFIX or cofinet)")
    parser.add_argument("--json", action="store_true", help="one JSON document on stdout")
    args = parser.parse_args()
    try:
        src, tgt = load(args.src), load(args.tgt)
        with cc.Client(prefix=args.prefix) as client:
            r = client.register(src, tgt, preset=args.preset, icp=args.icp)
    except (cc.ClientError, OSError, ValueError) as e:
        print(f"register_pair: {e}", file=sys.stderr)
        return 2
    if args.json:
        out = {
            "transform": r.transform.tolist(),
            "confident": r.confident,
            "doubt": r.doubt,
            "inliers": r.inliers,
            "overlap": r.overlap,
            "information": r.information.tolist(),
            "timings_us": r.timings,
        }
        print(json.dumps(out))
    else:
        print(np.array2string(r.transform, precision=6, suppress_small=True))
        print(f"confident {r.confident}  inliers {r.inliers}  overlap {r.overlap:.3f}  " + (r.doubt or ""))
        print(f"engine {r.timings['total'] / 1e3:.1f} ms, service {r.timings['service'] / 1e3:.1f} ms")
    return 0 if r.confident else 1


if __name__ == "__main__":
    sys.exit(main())
