"""Writes the files OpenCOOD's `inference.py --save_npy` writes, for a dataset split of codiff's.

    opencood_npy.py SPLIT_DIR OUT_DIR MODE

Independent of codiff: OpenCOOD's conventions re-implemented from its code's definitions:
  samples  BaseDataset.__init__: scenario folders sorted, agent folders sorted as strings with
           the first moved to the end when it is an RSU (negative id), the first of them the ego,
           its .yaml names sorted the timestamps; index = position over scenarios, then stamps.
  gt       IntermediateFusionDataset: partners within COM_RANGE 70 m (lidar_pose x, y) of the
           ego; every vehicle their files list (union by id), as x1_to_x2(object pose, ego
           lidar_pose) with the object pose location + center and angle [roll, yaw, pitch];
           kept when all 8 corners lie in GT_RANGE [-140, -40, -3, 140, 40, 1] (x, y, z).
  corners  boxes_to_corners_3d: template (+-l/2, +-w/2, +-h/2) in the order
           (+,-,-) (+,+,-) (-,+,-) (-,-,-) then the same at +h/2, rotated about z by the heading.
The predictions are a perfect detector's after NMS: every vehicle those partners' files list
(what their points hit, as the testbed's visible ground truth), with its corners in OPV2V's
x, y range [-140.8, -40, 140.8, 40] (no z limit: tall vehicles too), but not the ego's own
vehicle (codiff's world_%06d.json names its actor); saved in float32 as OpenCOOD's tensors are.
MODE changes them:
  perfect     scores 1 in %04d_score.npy
  unscored    no score files
  legacy_gt   the ground truth saved as '%04d_gt.npy_test' (numpy writes %04d_gt.npy_test.npy)
  shifted     every file under the index of the next sample (the last under 0): a wrong order
  yflip       predictions at (x, -y) with heading -yaw, corners in OpenCOOD's order: the boxes
              of a frame mixed up with CARLA's left-handedness
  mirrored    prediction corners with y negated and not reordered (boxes of the other handedness)
  nan         one prediction corner NaN
Also writes OUT_DIR/samples.txt: "index scenario ego stamp" per sample.
"""
import json
import math
import os
import sys

import numpy as np

COM_RANGE = 70.0
GT_RANGE = [-140, -40, -3, 140, 40, 1]
TEMPLATE = [(1, -1, -1), (1, 1, -1), (-1, 1, -1), (-1, -1, -1),
            (1, -1, 1), (1, 1, 1), (-1, 1, 1), (-1, -1, 1)]


def parse_yaml(path):
    """The subset of YAML an OPV2V agent file uses: nested block maps, scalars, [a, b] lists."""
    root = {}
    stack = [(-1, root)]
    with open(path) as f:
        for raw in f:
            if not raw.strip():
                continue
            indent = len(raw) - len(raw.lstrip(' '))
            key, _, value = raw.strip().partition(':')
            value = value.strip()
            while stack[-1][0] >= indent:
                stack.pop()
            parent = stack[-1][1]
            if value == '':
                parent[key] = {}
                stack.append((indent, parent[key]))
            elif value.startswith('['):
                parent[key] = [float(v) for v in value.strip('[]').split(',') if v.strip()]
            else:
                parent[key] = value
    return root


def x_to_world(pose):
    x, y, z, roll, yaw, pitch = pose
    cy, sy = math.cos(math.radians(yaw)), math.sin(math.radians(yaw))
    cr, sr = math.cos(math.radians(roll)), math.sin(math.radians(roll))
    cp, sp = math.cos(math.radians(pitch)), math.sin(math.radians(pitch))
    return np.array([[cp * cy, cy * sp * sr - sy * cr, -cy * sp * cr - sy * sr, x],
                     [sy * cp, sy * sp * sr + cy * cr, -sy * sp * cr + cy * sr, y],
                     [sp, -cp * sr, cp * cr, z],
                     [0, 0, 0, 1]])


def samples(split):
    out = []
    for scenario in sorted(d for d in os.listdir(split) if os.path.isdir(os.path.join(split, d))):
        folder = os.path.join(split, scenario)
        cavs = sorted(d for d in os.listdir(folder) if os.path.isdir(os.path.join(folder, d)))
        if int(cavs[0]) < 0:
            cavs = cavs[1:] + [cavs[0]]
        stamps = sorted(f[:-len('.yaml')] for f in os.listdir(os.path.join(folder, cavs[0]))
                        if f.endswith('.yaml') and 'additional' not in f)
        for stamp in stamps:
            out.append((scenario, cavs, stamp))
    return out


def corners(center, size, heading):
    c, s = math.cos(heading), math.sin(heading)
    return [[center[0] + c * u * size[0] / 2 - s * v * size[1] / 2,
             center[1] + s * u * size[0] / 2 + c * v * size[1] / 2,
             center[2] + w * size[2] / 2] for u, v, w in TEMPLATE]


def ground_truth(split, scenario, cavs, stamp):
    """OpenCOOD's ground truth and the perfect detector's boxes, each (centre, size, heading,
    corners) in the ego's frame."""
    files = {cav: parse_yaml(os.path.join(split, scenario, cav, stamp + '.yaml')) for cav in cavs}
    ego_pose = files[cavs[0]]['lidar_pose']
    vehicles = {}
    for cav in cavs:
        pose = files[cav]['lidar_pose']
        if math.hypot(pose[0] - ego_pose[0], pose[1] - ego_pose[1]) > COM_RANGE:
            continue
        vehicles.update(files[cav].get('vehicles', {}))
    world_to_ego = np.linalg.inv(x_to_world(ego_pose))
    with open(os.path.join(split, scenario, 'world_%s.json' % stamp)) as f:
        ego_uid = [a['actor_uid'] for a in json.load(f)['agents'] if str(a['id']) == cavs[0]][0]
    boxes, perfect = [], []
    for uid in sorted(vehicles, key=int):
        v = vehicles[uid]
        pose = [v['location'][i] + v['center'][i] for i in range(3)] + v['angle']
        m = world_to_ego @ x_to_world(pose)
        size = [2 * e for e in v['extent']]
        box = corners(m[:3, 3], size, math.atan2(m[1, 0], m[0, 0]))
        entry = (m[:3, 3], size, math.atan2(m[1, 0], m[0, 0]), box)
        if all(GT_RANGE[k] <= p[k] <= GT_RANGE[k + 3] for p in box for k in range(3)):
            boxes.append(entry)
        if int(uid) != ego_uid and all(abs(p[0]) <= 140.8 and abs(p[1]) <= 40 for p in box):
            perfect.append(entry)
    return boxes, perfect


def save(path, array):
    np.save(path, np.asarray(array, dtype=np.float32).reshape(-1, 8, 3) if 'score' not in path
            else np.asarray(array, dtype=np.float32))


def main():
    split, out, mode = sys.argv[1:4]
    os.makedirs(out, exist_ok=True)
    listed = samples(split)
    with open(os.path.join(out, 'samples.txt'), 'w') as f:
        for i, (scenario, cavs, stamp) in enumerate(listed):
            f.write('%d %s %s %s\n' % (i, scenario, cavs[0], stamp))
    for i, (scenario, cavs, stamp) in enumerate(listed):
        boxes, perfect = ground_truth(split, scenario, cavs, stamp)
        gt = [b[3] for b in boxes]
        pred = [list(map(list, b[3])) for b in perfect]
        if mode == 'yflip':
            pred = [corners([c[0], -c[1], c[2]], size, -h) for c, size, h, _ in perfect]
        elif mode == 'mirrored':
            pred = [[[x, -y, z] for x, y, z in b] for b in pred]
        elif mode == 'nan' and i == 1 and pred:
            pred[0][5][1] = float('nan')
        index = (i + 1) % len(listed) if mode == 'shifted' else i
        gt_name = '%04d_gt.npy_test' if mode == 'legacy_gt' else '%04d_gt.npy'
        save(os.path.join(out, '%04d_pred.npy' % index), pred)
        save(os.path.join(out, gt_name % index), gt)
        np.save(os.path.join(out, '%04d_pcd.npy' % index), np.zeros((1, 4), dtype=np.float32))
        if mode != 'unscored':
            save(os.path.join(out, '%04d_score.npy' % index), [1.0] * len(pred))


if __name__ == '__main__':
    main()
