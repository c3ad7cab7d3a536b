"""Record the default plan on the virtual rig: samples per second and MB per sample.

Targets (issue 4): the default `make all` recording < 500 MB and <= 3 minutes on 2 cores.
Run: `python benchmarks/bench_record.py [--grid N] [--random K]` (default: params.toml's plan).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from pipeline.config import load_params
from pipeline.config.params import Params
from pipeline.record import record
from pipeline.recording import message_counts


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--params", default="params.toml")
    ap.add_argument("--grid", type=int, default=None)
    ap.add_argument("--random", type=int, default=None)
    args = ap.parse_args()
    params = load_params(args.params)
    with tempfile.TemporaryDirectory(dir="data" if Path("data").is_dir() else None) as tmp:
        out = Path(tmp) / "bench.mcap"
        t0 = time.perf_counter()
        r = record(Params.of(params), out, grid=args.grid, random=args.random, quiet=True)
        wall = time.perf_counter() - t0
        counts = message_counts(out)
    mb = r.size / 1e6
    frames = sum(v for k, v in counts.items() if k.endswith("/color/image_raw"))
    print(f"plan: {r.samples} samples, {frames} colour+depth frame pairs, {len(counts)} topics")
    print(f"wall time:          {wall:8.1f} s      (target <= 180 s for the default plan)")
    print(f"samples per second: {r.samples / wall:8.2f}")
    print(f"recording size:     {mb:8.1f} MB     (target < 500 MB)")
    print(f"MB per sample:      {mb / r.samples:8.3f}")
    print(f"serial retries:     {r.retried:8d}")


if __name__ == "__main__":
    main()
