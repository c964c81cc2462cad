"""A small PyTorch model trained on frames streamed from codiff.World, then scored by
codiff.Study beside the built-in methods on a seed it was not trained on (docs/python.md).
The model: a BEV grid of the points, four convolutions, a CenterNet-like heatmap and boxes. Two
methods use it: bev_ego on the ego's points, bev_fus (early fusion) on the senders' points too.

  PYTHONPATH=build/python /usr/bin/python3 tests/python/example_torch_model.py [--steps 300]
"""
import argparse
import os

import numpy as np
import torch

import codiff

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..")
SCENARIO = os.path.join(ROOT, "scenarios/intersection.yaml")
TRAIN_SEEDS, HELD_OUT_SEED = [1, 2, 4, 5], 3  # episodes to train on; the one the Study scores
RANGE, CELL, OUT = 48.0, 1.0, 2.0  # m: the detector's grid; input cells; output cells
N, M = int(2 * RANGE / CELL), int(2 * RANGE / OUT)


def into(points, from_pose, to_pose):
    """(K x 3+) points in the frame whose world pose is from_pose, moved into to_pose's frame."""
    def matrix(pose):
        c, s = np.cos(pose[3]), np.sin(pose[3])
        return np.array([[c, -s, 0, pose[0]], [s, c, 0, pose[1]], [0, 0, 1, pose[2]], [0, 0, 0, 1]])
    X = np.linalg.inv(matrix(to_pose)) @ matrix(from_pose)
    return points[:, :3] @ X[:3, :3].T + X[:3, 3]


def grid(points):
    """(3 x N x N) BEV features of (K x 3+) points in the ego's frame, per 1 m cell: log count,
    log count above the ground, top height."""
    ix, iy = ((points[:, :2].T + RANGE) // CELL).astype(int)
    keep = (ix >= 0) & (ix < N) & (iy >= 0) & (iy < N)
    cell, z = ix[keep] * N + iy[keep], points[keep, 2]
    top = np.full(N * N, -3.0)
    np.maximum.at(top, cell, np.clip(z, -3.0, 3.0))
    features = [np.log1p(np.bincount(cell, minlength=N * N)),
                np.log1p(np.bincount(cell[z > -1.4], minlength=N * N)), top / 3.0]
    return np.stack(features).reshape(3, N, N).astype(np.float32)


def targets(boxes):
    """Heatmap (M x M output cells, 1 at each centre, Gaussian around it) and box targets
    (8 x M x M) of (K x 7) boxes x, y, z, l, w, h, yaw in the ego's frame."""
    heat, box = np.zeros((M, M), np.float32), np.zeros((8, M, M), np.float32)
    gx, gy = np.meshgrid(np.arange(M), np.arange(M), indexing="ij")
    for x, y, z, l, w, h, yaw in boxes:
        i, j = int((x + RANGE) // OUT), int((y + RANGE) // OUT)
        if 0 <= i < M and 0 <= j < M:
            heat = np.maximum(heat, np.exp(-((gx - i) ** 2 + (gy - j) ** 2) / 2.0))
            box[:, i, j] = [(x + RANGE) / OUT - i, (y + RANGE) / OUT - j, z, np.log(l), np.log(w),
                            np.log(h), np.sin(yaw), np.cos(yaw)]
    return heat.astype(np.float32), box


def episode(seed, frames=40, every=4):
    """Training samples of one World episode: each vehicle as the ego, alone and with every other
    agent's points. The labels use the true poses (agent.pose): fine for training; the methods
    below see only what a receiver has."""
    samples = []
    with codiff.World(SCENARIO, seed=seed, overrides={"frames": frames}) as world:
        for tick in world:
            if tick.tick % every:
                continue
            actors = tick.actors
            for ego in [a for a in tick.agents if a.kind == "vehicle"]:
                boxes = actors["boxes"].copy()
                boxes[:, :3] = into(boxes, np.zeros(4), ego.pose)
                boxes[:, 6] -= ego.pose[3]
                others = np.hypot(boxes[:, 0], boxes[:, 1]) > 3.0  # the ego's vehicle is none
                alone = ego.xyzi()
                fused = np.concatenate([alone[:, :3]] + [into(a.xyzi(), a.pose, ego.pose)
                                                         for a in tick.agents if a.id != ego.id])
                for points, sweeps in [(alone, [ego]), (fused, tick.agents)]:
                    hit = np.isin(actors["uids"], np.concatenate([a.label for a in sweeps]))
                    samples.append((grid(points), *targets(boxes[others & hit])))
    return samples


def network():
    """A few convolutions; per output cell a heatmap logit and a box (8 numbers, as targets)."""
    layers, width = [], 32
    for i, dilation in enumerate([1, 1, 2, 4]):  # the first halves the grid: N -> M cells
        layers += [torch.nn.Conv2d(3 if i == 0 else width, width, 3, stride=2 if i == 0 else 1,
                                   padding=dilation, dilation=dilation), torch.nn.ReLU()]
    head = torch.nn.Conv2d(width, 9, 1)
    torch.nn.init.constant_(head.bias[:1], -2.2)  # start near a heatmap of 0.1 everywhere
    return torch.nn.Sequential(*layers, head)


def loss_of(out, heat, box):
    """CenterNet's focal loss on the heatmap, L1 on the boxes at the centres."""
    p = torch.sigmoid(out[:, 0]).clamp(1e-4, 1 - 1e-4)
    centre = (heat == 1).float()
    focal = -(centre * (1 - p) ** 2 * torch.log(p)
              + (1 - centre) * (1 - heat) ** 4 * p ** 2 * torch.log(1 - p)).sum()
    l1 = (torch.abs(out[:, 1:] - box) * centre[:, None]).sum()
    return (focal + l1) / centre.sum().clamp(min=1)


def train(samples, steps, batch=4):
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    net = network()
    optimiser = torch.optim.Adam(net.parameters(), lr=2e-3)
    losses = []
    for _ in range(steps):
        pick = rng.choice(len(samples), batch, replace=False)
        x, heat, box = (torch.from_numpy(np.stack([samples[i][k] for i in pick])) for k in range(3))
        loss = loss_of(net(x), heat, box)  # a batch of 4 samples drawn at random
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        losses.append(loss.item())
    return net.eval(), losses


def detect(net, points, ego, k=50, min_score=0.05):
    """(K x 8) boxes in the ego's frame: the k best local maxima of the heatmap, after NMS."""
    with torch.no_grad():
        out = net(torch.from_numpy(grid(points))[None])[0]
    heat = torch.sigmoid(out[0])
    peaks = heat * (torch.nn.functional.max_pool2d(heat[None], 3, 1, 1)[0] == heat)
    scores, cells = peaks.flatten().topk(k)
    cells = cells[scores > min_score].numpy()
    i, j, r = cells // M, cells % M, out[1:].flatten(1)[:, cells].numpy()
    boxes = np.stack([(i + r[0]) * OUT - RANGE, (j + r[1]) * OUT - RANGE, r[2],
                      *np.exp(r[3:6]), np.arctan2(r[6], r[7]), heat.flatten()[cells].numpy()], 1)
    return boxes[codiff.nms(boxes, ego.nms_iou, ego.max_detections)]


def main(steps):
    torch.set_num_threads(2)
    samples = [s for seed in TRAIN_SEEDS for s in episode(seed)]
    net, losses = train(samples, steps)
    fifth = max(1, steps // 5)
    print(f"trained on seeds {TRAIN_SEEDS}: {len(samples)} samples, {steps} steps; mean loss "
          f"first 20 %: {np.mean(losses[:fifth]):.4f}, last 20 %: {np.mean(losses[-fifth:]):.4f}")

    def bev_ego(ego, messages):  # the ego's own points
        return detect(net, ego.points, ego)

    def bev_fus(ego, messages):  # early fusion: the senders' points, placed by believed poses
        return detect(net, np.concatenate([ego.points[:, :3]] + [
            into(m.points, m.pose, ego.pose) for m in messages]), ego)

    study = codiff.Study({"scenario": SCENARIO, "seeds": [HELD_OUT_SEED], "frames": 31,
                          "scan_every": 5, "methods": ["none", "late", "early"],
                          "aligners": ["none"], "noise": [0.0, 0.4]})
    study.add_method("bev_ego", bev_ego)
    study.add_method("bev_fus", bev_fus, message="points")  # messages[i].points: their sweeps
    result = study.run()
    print(result["table"])
    return losses, result


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300, help="training steps (batches of 4)")
    main(parser.parse_args().steps)
