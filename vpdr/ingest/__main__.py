"""``python -m vpdr.ingest SRC DST [--ground-truth GTDIR]``: convert one capture folder."""

from __future__ import annotations

import argparse
import json
import logging
import sys

from vpdr.ingest.layouts import LAYOUTS, IngestConfig, ingest_sequence


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m vpdr.ingest", description=__doc__)
    ap.add_argument("src", help="capture folder (any supported layout)")
    ap.add_argument("dst", help="sequence folder to write (project layout)")
    ap.add_argument("--ground-truth", default=None, help="folder for reference poses (cameras.npz), if any")
    ap.add_argument("--layout", choices=LAYOUTS, default=None, help="skip detection")
    ap.add_argument("--depth-scale", type=float, default=1000.0, help="depth PNG units per metre")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    try:
        summary = ingest_sequence(
            a.src, a.dst, a.ground_truth, layout=a.layout, cfg=IngestConfig(depth_scale=a.depth_scale)
        )
    except (ValueError, FileNotFoundError) as e:
        logging.getLogger("vpdr.ingest").error("%s", e)
        return 2
    sys.stdout.write(json.dumps(summary) + "\n")  # machine-readable summary on stdout
    return 0


if __name__ == "__main__":
    sys.exit(main())
