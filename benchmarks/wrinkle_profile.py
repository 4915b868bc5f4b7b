"""Benchmark: the flank wrinkles of a drape run, crest spacing and amplitude (issue 4).

    .venv/bin/python benchmarks/wrinkle_profile.py RUN_DIR [RUN_DIR ...] [--y 1.25 1.42]

For each run directory (of ``preform run drape``) and each output level, the crests
along the shell rows nearest Y = ``--y`` (in; default 1.25 and 1.42, across the flank
next to the holder's edge on the thesis mesh) between X = 1 and 7 in
(:func:`~dolfinx_preform.post.wrinkles.crest_profile`: quartic detrend, crest spacing,
half peak-to-peak amplitude, rms), with the level's largest wrinkling indicator. The
levels come from ``DIR/levels.npz``; a run that has none (it is still running, or older
than that file) is read from the frames of its last checkpoint, which hold the output
levels up to it. Results merge into benchmarks/results/wrinkles.json by the run
directory's name. Units: in, degrees.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from dolfinx_preform.post.wrinkles import crest_profile, read_levels_so_far

OUT = Path(__file__).resolve().parent / "results" / "wrinkles.json"


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("runs", nargs="+", type=Path)
    p.add_argument("--y", type=float, nargs="+", default=[1.25, 1.42])
    args = p.parse_args()
    data = json.loads(OUT.read_text()) if OUT.exists() else {}
    for run_dir in args.runs:
        lv, source = read_levels_so_far(run_dir)
        rec = {"source": source, "levels": {}}
        for i, d in enumerate(lv["penetration"]):
            w = np.asarray(lv["wrinkling"][i], float)
            entry = {
                "max_wrinkling_deg": float(np.nanmax(w)) if np.isfinite(w).any() else None,
                "lines": [crest_profile(lv["X"][i], lv["x"][i], y) for y in args.y],
            }
            rec["levels"][f"{d:g}"] = entry
            for line in entry["lines"]:
                sp = line["spacing"]
                print(
                    f"{run_dir.name} {d:g} in, Y = {line['y']:.3f}: {len(line['crests'])} crests,"
                    f" spacing {sp if sp is None else round(sp, 3)} in, amplitude "
                    f"{line['amplitude']:.4f} in, rms {line['rms']:.4f} in; indicator "
                    f"{entry['max_wrinkling_deg']}"
                )
        data[run_dir.name] = rec
    OUT.write_text(json.dumps(data, indent=1) + "\n")


if __name__ == "__main__":
    main()
