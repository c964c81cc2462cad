"""codiff.Study from Python: a user's method beside the built-in ones, scored the same way."""
import os
import unittest

import numpy as np

import codiff

SOURCE = os.environ["CODIFF_SOURCE_DIR"]
GOLDEN = os.path.join(SOURCE, "tests/golden")
# A small study: three evaluated ticks of the golden scene, two noise levels, a 100 ms delay.
SPEC = {
    "scenario": os.path.join(GOLDEN, "intersection.yaml"),
    "seeds": [3],
    "frames": 11,
    "scan_every": 5,
    "delay_ms": 100,
    "weights": os.path.join(GOLDEN, "models/pointpillars_cpu.pt"),
    "methods": ["none", "late"],
    "aligners": ["none", "pcm"],
    "noise": [0.0, 0.4],
}


def pose_matrix(pose):
    x, y, z, yaw = pose
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0, x], [s, c, 0, y], [0, 0, 1, z], [0, 0, 0, 1]])


def late_in_python(ego, messages):
    """Late fusion from what a receiver has: each sender's boxes moved from its frame into the
    ego's by the poses the ego believes, the ego's own boxes beside them, one rotated NMS."""
    placed = [ego.boxes]
    for m in messages:
        X = np.linalg.inv(pose_matrix(ego.pose)) @ pose_matrix(m.pose)
        boxes = m.boxes.copy()
        boxes[:, :3] = boxes[:, :3] @ X[:3, :3].T + X[:3, 3]
        yaw = boxes[:, 6] + (m.pose[3] - ego.pose[3])
        boxes[:, 6] = np.arctan2(np.sin(yaw), np.cos(yaw))
        placed.append(boxes)
    boxes = np.concatenate(placed)
    return boxes[codiff.nms(boxes, ego.nms_iou, ego.max_detections)]


def rows_by_cell(result):
    return {(r["method"], r["aligner"], r["noise"]): r for r in result["rows"]}


class StudyTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        study = codiff.Study(SPEC)
        study.add_method("late_py", late_in_python)
        cls.result = study.run()
        cls.rows = rows_by_cell(cls.result)

    def test_late_written_in_python_scores_as_the_built_in_late(self):
        compared = 0
        for (method, aligner, noise), row in self.rows.items():
            if method != "late":
                continue
            mine = self.rows[("late_py", aligner, noise)]
            self.assertNotIn("failed", mine)
            for ap in ["ap30", "ap50", "ap70"]:
                self.assertAlmostEqual(mine[ap], row[ap], delta=1e-9, msg=(aligner, noise, ap))
            self.assertEqual(mine["ground_truth"], row["ground_truth"])
            self.assertEqual(mine["messages_per_frame"], row["messages_per_frame"])
            compared += 1
        self.assertEqual(compared, 4)  # 2 aligners x 2 noise levels
        self.assertGreater(self.rows[("late", "none", 0.0)]["ap50"], 0.0)
        self.assertIn("late_py", self.result["table"])

    def test_to_ego_places_boxes_as_the_numpy_transform_does(self):
        boxes = np.array([[10.0, -2.0, 0.5, 4.5, 1.9, 1.6, 0.3, 0.9],
                          [-5.0, 7.0, 0.2, 4.0, 1.8, 1.5, -3.0, 0.4]])
        ego, sender = np.array([1.0, 2.0, 1.7, 0.4]), np.array([30.0, -8.0, 1.9, 2.9])
        got = codiff.to_ego(boxes, sender, ego)
        want = late_in_python(
            type("Ego", (), {"boxes": np.zeros((0, 8)), "pose": ego, "nms_iou": 1.0,
                             "max_detections": 100}),
            [type("M", (), {"boxes": boxes, "pose": sender})])
        order = np.argsort(-got[:, 7])
        np.testing.assert_allclose(got[order], want, atol=1e-9)

    def test_points_to_ego_moves_points_as_the_pose_transform_does(self):
        rng = np.random.default_rng(5)
        points = rng.uniform(-40, 40, size=(50, 4)).astype(np.float32)
        ego, sender = np.array([1.0, 2.0, 1.7, 0.4]), np.array([30.0, -8.0, 1.9, 2.9])
        got = codiff.points_to_ego(points, sender, ego)
        X = np.linalg.inv(pose_matrix(ego)) @ pose_matrix(sender)
        want = points[:, :3].astype(np.float64) @ X[:3, :3].T + X[:3, 3]
        np.testing.assert_allclose(got[:, :3], want, atol=1e-4)  # float32 points
        np.testing.assert_array_equal(got[:, 3], points[:, 3])
        with self.assertRaises(codiff.Error) as e:
            codiff.points_to_ego(points, sender[:3], ego)
        self.assertIn("points_to_ego: sender_pose: expected [x, y, z, yaw]", str(e.exception))

    def test_a_failing_method_fails_its_own_cells_and_leaves_the_others_as_they_were(self):
        def raiser(ego, messages):
            if ego.frame.endswith(":5"):
                raise ValueError("boom")
            return ego.boxes

        def nan(ego, messages):
            boxes = ego.boxes.copy()
            if len(boxes):
                boxes[0, 0] = np.nan
            return boxes

        study = codiff.Study(SPEC, noise=[0.0])
        study.add_method("raiser", raiser)
        study.add_method("nan_boxes", nan)
        study.add_method("wrong_shape", lambda ego, messages: np.zeros((3, 7)))
        result = study.run()
        rows = rows_by_cell(result)
        for aligner in ["none", "pcm"]:
            self.assertEqual(rows[("raiser", aligner, 0.0)]["failed"],
                             "method 'raiser' at frame 3:5: ValueError: boom")
            self.assertIsNone(rows[("raiser", aligner, 0.0)]["ap50"])
            self.assertIn("method 'nan_boxes' at frame 3:0: box 0 has a non-finite value",
                          rows[("nan_boxes", aligner, 0.0)]["failed"])
            self.assertIn("method 'wrong_shape' at frame 3:0: expected boxes as an (N x 8) array",
                          rows[("wrong_shape", aligner, 0.0)]["failed"])
            self.assertIn("got shape (3, 7)", rows[("wrong_shape", aligner, 0.0)]["failed"])
            # The built-in cells are those of the study without the failing methods.
            for ap in ["ap30", "ap50", "ap70"]:
                self.assertEqual(rows[("late", aligner, 0.0)][ap],
                                 self.rows[("late", aligner, 0.0)][ap])
        self.assertIn("FAILED raiser/none @ 0: method 'raiser' at frame 3:5: ValueError: boom",
                      result["table"])
        # No comparison or standing names a failed cell.
        for c in result["comparisons"]:
            self.assertNotIn("raiser", c["cell"] + c["baseline"])

    def test_ctrl_c_in_a_method_stops_the_study(self):
        def interrupted(ego, messages):
            raise KeyboardInterrupt

        study = codiff.Study(SPEC, noise=[0.0], aligners=["none"])
        study.add_method("interrupted", interrupted)
        with self.assertRaises(KeyboardInterrupt):
            study.run()

    def test_bad_specs_and_methods_are_codiff_errors(self):
        with self.assertRaises(codiff.Error) as e:
            codiff.Study(SPEC, methodz=["late"])
        self.assertIn("unknown key 'methodz'", str(e.exception))
        with self.assertRaises(codiff.Error) as e:
            codiff.Study(dict(SPEC, noise=[0.0, 0.0])).run()
        self.assertIn("noise", str(e.exception))
        study = codiff.Study(SPEC)
        with self.assertRaises(codiff.Error) as e:
            study.add_method("late", late_in_python)
        self.assertIn("'late' is a built-in method", str(e.exception))
        with self.assertRaises(codiff.Error) as e:
            study.add_method("mine", late_in_python, message="features")
        self.assertIn("expected boxes | points", str(e.exception))


if __name__ == "__main__":
    unittest.main()
