#!/usr/bin/python3
"""A TorchScript method's cost inside the C++ runner against the same model's forward in Python,
on the same inputs, measured in one run.

    PYTHONPATH=build/python /usr/bin/python3 tools/bench/torchscript_bench.py [--seeds 3,4]

One codiff.Study runs two methods on the same frames: "ts", the model scripted and saved with
torch.jit.save and given as ts=FILE (libtorch loads and calls it, no Python), and "py", the same
model (the eager nn.Module, same weights) called by add_method with the senders' points moved
into E as the TorchScript path documents. Both see every frame's same points, the same libtorch
and its threads (the study's `threads`). Printed per aligner: ts's fuse ms (the runner's whole
fusion of the cell: the tensors built from the sweeps and the forward), py's forward alone
(timed around model(...)) and py's fuse ms, and the ratio ts fuse / py forward: the C++ path's
whole cost against Python's forward alone."""
import argparse
import os
import statistics
import tempfile
import time
import warnings
from typing import List

import numpy as np
import torch

import codiff

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


class PointGrid(torch.nn.Module):
    """A learnt-looking point method: a per-point MLP, max-pooled into a 0.8 m BEV grid of
    102.4 m, a convolutional head, the 50 best cells as boxes (untrained: random weights)."""

    def __init__(self):
        super().__init__()
        self.codiff_signature = "points"
        self.mlp = torch.nn.Sequential(torch.nn.Linear(4, 16), torch.nn.ReLU(),
                                       torch.nn.Linear(16, 32), torch.nn.ReLU())
        self.head = torch.nn.Sequential(torch.nn.Conv2d(32, 32, 3, padding=1), torch.nn.ReLU(),
                                        torch.nn.Conv2d(32, 8, 1))

    def forward(self, ego_points: torch.Tensor, sender_points: List[torch.Tensor],
                ages: torch.Tensor) -> torch.Tensor:
        pts = torch.cat([ego_points] + sender_points)
        pts = pts[(pts[:, :2].abs().amax(1) < 51.2)]
        ij = torch.floor(pts[:, :2] / 0.8 + 64.0).long()
        cell = ij[:, 0] * 128 + ij[:, 1]
        f = self.mlp(pts)
        bev = torch.zeros(128 * 128, 32).index_reduce_(0, cell, f, "amax", include_self=True)
        out = self.head(bev.t().reshape(1, 32, 128, 128))[0].reshape(8, -1)
        score, best = torch.sigmoid(out[7]).topk(50)
        o = out[:, best]
        boxes = torch.empty(50, 8)
        boxes[:, 0] = (torch.div(best, 128, rounding_mode="floor") - 64).float() * 0.8 + 0.4
        boxes[:, 1] = (best % 128 - 64).float() * 0.8 + 0.4
        boxes[:, 0:2] += torch.tanh(o[0:2]).t() * 0.4
        boxes[:, 2] = o[2] - 1.0
        boxes[:, 3:6] = torch.exp(o[3:6].t().clamp(-1, 1)) * torch.tensor([4.5, 1.9, 1.6])
        boxes[:, 6] = o[6]
        boxes[:, 7] = score
        return boxes


def pose_matrix(pose):
    x, y, z, yaw = pose
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0, x], [s, c, 0, y], [0, 0, 1, z], [0, 0, 0, 1]])


def torchscript_inputs(ego, messages):
    """What the runner hands a points-level TorchScript method (docs/torchscript.md), built from
    what a codiff.Study method receives: the ego's points, each sender's points moved from its
    frame into E by the poses the ego believes, their ages."""
    senders = []
    for m in messages:
        X = np.linalg.inv(pose_matrix(ego.pose)) @ pose_matrix(m.pose)
        p = m.points.astype(np.float64)
        p[:, :3] = p[:, :3] @ X[:3, :3].T + X[:3, 3]
        senders.append(torch.from_numpy(p.astype(np.float32)))
    ages = torch.tensor([m.age for m in messages], dtype=torch.float32)
    return torch.from_numpy(ego.points), senders, ages


def timed_in_python(model, forward_ms, points):
    def fuse(ego, messages):
        ego_points, senders, ages = torchscript_inputs(ego, messages)
        with torch.inference_mode():
            start = time.perf_counter()
            boxes = model(ego_points, senders, ages)
            forward_ms.append(1000.0 * (time.perf_counter() - start))
        points.append(len(ego_points) + sum(len(s) for s in senders))
        return boxes.double().numpy()
    return fuse


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--scenario", default=os.path.join(ROOT, "tests/golden/intersection.yaml"))
    parser.add_argument("--weights",
                        default=os.path.join(ROOT, "tests/golden/models/pointpillars_cpu.pt"))
    parser.add_argument("--seeds", default="3,4")
    parser.add_argument("--frames", type=int, default=21)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    warnings.filterwarnings("ignore", "index_reduce")  # beta in torch 1.13, as it says
    torch.manual_seed(0)
    model = PointGrid().eval()
    with tempfile.TemporaryDirectory() as tmp:
        file = os.path.join(tmp, "point_grid.pt")
        torch.jit.script(model).save(file)
        forward_ms, points = [], []
        study = codiff.Study({
            "scenario": args.scenario, "weights": args.weights, "frames": args.frames,
            "seeds": [int(s) for s in args.seeds.split(",")], "scan_every": 5,
            "threads": args.threads, "aligners": ["none", "pcm"], "noise": [0.2],
            "methods": ["none", "ts=" + file]})
        study.add_method("py", timed_in_python(model, forward_ms, points), message="points")
        rows = {(r["method"], r["aligner"]): r for r in study.run()["rows"]}
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads; "
          f"{len(forward_ms)} forwards in Python over {statistics.mean(points):.0f} points each")
    py_forward = statistics.mean(forward_ms)  # both of py's cells, every frame
    for aligner in ["none", "pcm"]:
        ts, py = rows[("ts", aligner)]["fuse_ms"], rows[("py", aligner)]["fuse_ms"]
        print(f"{aligner:5s} ts fuse {ts:8.1f} ms   py forward {py_forward:8.1f} ms   "
              f"py fuse {py:8.1f} ms   ts fuse / py forward {ts / py_forward:.3f}")

if __name__ == "__main__":
    main()
