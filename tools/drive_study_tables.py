#!/usr/bin/env python3
"""The closed-loop tables of README and docs/drive.md from drive sweeps' merged sweep.json.

    tools/drive_study_tables.py BASELINES_DIR METHODS_DIR

BASELINES_DIR: `codiff sweep scenarios/drive/study_baselines.yaml --out BASELINES_DIR`;
METHODS_DIR: the same with study_methods.yaml. Prints each cell's row and, for every method
cell paired against none, the two-sided exact sign test on the seeds where they differ.
"""
import json
import sys
from math import comb


def rows(folder):
    out = {}
    for cell in json.load(open(folder + "/sweep.json"))["cells"]:
        scene = cell["job"]["scene"].split("/")[-1][:-5]
        out[(scene, cell["row"]["source"])] = cell["row"]
    return out


def sign_test(worse, better):
    n, k = worse + better, min(worse, better)
    return min(1.0, 2 * sum(comb(n, i) for i in range(k + 1)) / 2**n) if n else 1.0


def number(x, digits=2):
    return "–" if x is None else f"{x:.{digits}f}"


def main(argv):
    if len(argv) != 3:
        sys.exit(__doc__)
    print("| sweep | scene | source | collisions [Wilson 95 %] | score | episodes/h | "
          "worse / better than none | sign test p | closed-loop AP@0.5 | open-loop AP@0.5 |")
    print("|---|---|---|---|---:|---:|---|---:|---:|---:|")
    for folder in argv[1:]:
        for (scene, source), r in rows(folder).items():
            low, high = r["collision_rate_95"]
            worse, better = r["collided_where_none_did_not"], r["safe_where_none_collided"]
            paired = worse >= 0 and source != "none"
            print(f"| {folder} | {scene} | {source} | {r['collisions']}/{r['episodes']} "
                  f"[{low:.2f}, {high:.2f}] | {r['mean_score']:.1f} | "
                  f"{r['episodes_per_hour']:.0f} | {f'{worse} / {better}' if paired else '–'} | "
                  f"{number(sign_test(worse, better), 3) if paired else '–'} | "
                  f"{number(r['closed_loop_ap50'], 3)} | {number(r.get('open_loop_ap50'), 3)} |")


if __name__ == "__main__":
    main(sys.argv)
