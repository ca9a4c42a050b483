"""Cycle and resource ESTIMATE of the Quattro decoder kernel: the command line.

    python hls/cycle_model.py            markdown table (the one in hls/README.md)
    python hls/cycle_model.py --json     one JSON object per configuration
    python hls/cycle_model.py --write-readme   the table into hls/README.md

The model itself is quattro_ros.inference.fpga.cycles: it reads the loops,
pipelines and partitions of hls/include/*.h and hls/src/qk_decoder.cpp. Every
number is an ESTIMATE, not a synthesis result.
"""
import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a source tree without installing

from quattro_ros.inference.fpga import cycles as fpga_cycles  # noqa: E402


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--json", action="store_true", help="one JSON object per configuration, one per line")
    p.add_argument("--write-readme", action="store_true", help="write the report into hls/README.md")
    args = p.parse_args(argv)
    rows = fpga_cycles.configurations()
    if args.json:
        for r in rows:
            print(json.dumps(r))
        return 0
    text = fpga_cycles.report(rows)
    if args.write_readme:
        readme = Path(__file__).resolve().parent / "README.md"
        readme.write_text(fpga_cycles.with_report(readme.read_text(), text))
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
