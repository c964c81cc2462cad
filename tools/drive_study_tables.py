#!/usr/bin/env python3
"""The closed-loop tables of README and docs/drive.md from drive sweeps' merged sweep.json.

    tools/drive_study_tables.py SWEEP_DIR [SWEEP_DIR ...]

Each SWEEP_DIR: `codiff sweep scenarios/drive/study_X.yaml --out SWEEP_DIR` (study_baselines,
study_methods, study_pull_out, study_noise, study_attackers). Prints each cell's row with its
channel (noise, delay, attack) and, for every method cell paired against its channel's none,
the two-sided exact sign test on the seeds where they differ. A sweep without a none cell
(study_attackers: ego-only fuses no message, so an attacker cannot change it) is paired by seed
with the none cell of the same scene, noise and delay in another of the folders.
"""
import json
import sys
from math import comb


def channel(job):
    parts = [f"σ {job['noise']:g}"]
    if job["delay_ms"] is not None:
        parts.append(f"{job['delay_ms']:g} ms")
    if job["attack"]:
        parts.append(job["attack"])
    return ", ".join(parts)


def rows(folder):
    out = {}
    for cell in json.load(open(folder + "/sweep.json"))["cells"]:
        job = cell["job"]
        scene = job["scene"].split("/")[-1][:-5]
        out[(scene, channel(job), cell["row"]["source"])] = (job, cell["row"])
    return out


def crashes(folder, job):
    """Seed -> whether the closed-loop episode of the job's cell collided."""
    episodes = json.load(open(f"{folder}/jobs/{job['name']}.json"))["episodes"]
    return {e["seed"]: e["end"] == "collision" for e in episodes if not e.get("open_loop")}


def paired_elsewhere(folders, folder, job):
    """(worse, better) against the none cell of the job's scene, noise and delay in any folder."""
    for other in folders:
        for (_, _, source), (none_job, _) in rows(other).items():
            same = all(none_job[k] == job[k] for k in ("scene", "noise", "delay_ms"))
            if source == "none" and same and not none_job["attack"]:
                mine, none = crashes(folder, job), crashes(other, none_job)
                worse = sum(mine[s] and not none[s] for s in mine)
                better = sum(none[s] and not mine[s] for s in mine)
                return worse, better
    return -1, -1


def sign_test(worse, better):
    n, k = worse + better, min(worse, better)
    return min(1.0, 2 * sum(comb(n, i) for i in range(k + 1)) / 2**n) if n else 1.0


def number(x, digits=2):
    return "–" if x is None else f"{x:.{digits}f}"


def main(argv):
    if len(argv) < 2:
        sys.exit(__doc__)
    for folder in argv[1:]:
        print(f"\n{folder}\n")
        print("| scene | channel | source | collisions [Wilson 95 %] | score | min TTC s | min dist m | "
              "hard brakes | crashed where ego-only did not / safe where it crashed | sign test p | "
              "closed-loop AP@0.5 | open-loop AP@0.5 | episodes/h |")
        print("|---|---|---|---|---:|---:|---:|---:|---|---:|---:|---:|---:|")
        for (scene, where, source), (job, r) in rows(folder).items():
            low, high = r["collision_rate_95"]
            worse, better = r["collided_where_none_did_not"], r["safe_where_none_collided"]
            if worse < 0 and source != "none":
                worse, better = paired_elsewhere(argv[1:], folder, job)
            paired = worse >= 0 and source != "none"
            print(f"| {scene} | {where} | {source} | {r['collisions']}/{r['episodes']} "
                  f"[{low:.2f}, {high:.2f}] | {r['mean_score']:.1f} | "
                  f"{number(r['median_min_ttc_s'])} | {number(r['median_min_distance_m'])} | "
                  f"{r['hard_brakes_per_episode']:.2f} | "
                  f"{f'{worse} / {better}' if paired else '–'} | "
                  f"{number(sign_test(worse, better), 3) if paired else '–'} | "
                  f"{number(r['closed_loop_ap50'], 3)} | {number(r.get('open_loop_ap50'), 3)} | "
                  f"{r['episodes_per_hour']:.0f} |")


if __name__ == "__main__":
    main(sys.argv)
