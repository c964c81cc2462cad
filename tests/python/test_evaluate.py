"""codiff.evaluate gives codiff eval's AP to the last digit on the same frames."""
import json
import os
import subprocess
import tempfile
import unittest

import numpy as np

import codiff

SOURCE = os.environ["CODIFF_SOURCE_DIR"]
BINARY = os.environ["CODIFF_BINARY_DIR"]
GOLDEN = os.path.join(SOURCE, "tests/golden")


def boxes_of(entries, with_score):
    rows = [list(b["center"]) + list(b["size"]) + [b["yaw"]] + ([b["score"]] if with_score else [])
            for b in entries]
    return np.array(rows, dtype=np.float64).reshape(-1, 8 if with_score else 7)


class EvaluateTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        out = os.path.join(cls.tmp.name, "detect")
        subprocess.run([os.path.join(BINARY, "codiff"), "detect",
                        os.path.join(GOLDEN, "intersection.yaml"), "--weights",
                        os.path.join(GOLDEN, "models/pointpillars_cpu.pt"), "--seeds", "3,4",
                        "--frames", "4", "--threads", "1", "--out", out],
                       check=True, capture_output=True)
        cls.detections, cls.truth = out + "_detections.json", out + "_gt_points.json"
        with open(cls.detections) as f:
            dets = {fr["id"]: fr["boxes"] for fr in json.load(f)["frames"]}
        with open(out + "_gt.json") as f:
            gt = json.load(f)
        # detect's ground truth does not say how many ego points each box has; give every box a
        # count (0..14), written for codiff eval and handed to evaluate alike, so that the
        # occlusion buckets are compared too.
        for fr in gt["frames"]:
            for i, b in enumerate(fr["boxes"]):
                b["ego_points"] = i % 15
        with open(cls.truth, "w") as f:
            json.dump(gt, f)
        gts = gt["frames"]
        cls.frames = []
        for fr in gts:
            boxes = fr["boxes"]
            frame = {"id": fr["id"], "detections": boxes_of(dets.get(fr["id"], []), True),
                     "ground_truth": boxes_of(boxes, False),
                     "visible": [b.get("visible", True) for b in boxes]}
            if all("ego_points" in b for b in boxes):
                frame["ego_points"] = [b["ego_points"] for b in boxes]
            if all("class" in b for b in boxes):
                frame["classes"] = [b["class"] for b in boxes]
            cls.frames.append(frame)

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def eval_cli(self, *flags):
        out = os.path.join(self.tmp.name, "eval")
        subprocess.run([os.path.join(BINARY, "codiff"), "eval", "--detections", self.detections,
                        "--gt", self.truth, "--out", out, *flags], check=True, capture_output=True)
        with open(out + ".json") as f:
            return json.load(f)

    def test_every_row_equals_codiff_evals(self):
        for sorting, invisible in [("global", "drop"), ("local", "ignore")]:
            mine = codiff.evaluate(self.frames, sorting=sorting, invisible=invisible)
            theirs = self.eval_cli("--sorting", sorting, "--invisible", invisible)
            self.assertEqual(mine["rows"], theirs["rows"], (sorting, invisible))
            self.assertGreater(len(mine["rows"]), 3)
            self.assertTrue(any(r["bucket"].startswith("ego:") for r in mine["rows"]))
        mine = codiff.evaluate(self.frames, range=[-20, -20, 20, 20])
        theirs = self.eval_cli("--range", "-20", "-20", "20", "20")
        self.assertEqual(mine["rows"], theirs["rows"])
        self.assertIn("AP", mine["table"])

    def test_bad_frames_are_codiff_errors_naming_the_frame_and_key(self):
        good = self.frames[0]
        cases = [
            (dict(good, detections=np.zeros((2, 7))), "frame 0 ('3:0'): 'detections'"),
            (dict(good, visible=[True]), "'visible': 1 values for"),
            (dict(good, colour=[]), "unknown key 'colour'"),
            ({"id": "x"}, "needs 'id' and 'ground_truth'"),
            (dict(good, ground_truth=np.full((1, 7), np.nan)), "non-finite value"),
        ]
        for frame, message in cases:
            with self.assertRaises(codiff.Error) as e:
                codiff.evaluate([frame])
            self.assertIn(message, str(e.exception))
        with self.assertRaises(codiff.Error) as e:
            codiff.evaluate(self.frames, sorting="random")
        self.assertIn("sorting", str(e.exception))


if __name__ == "__main__":
    unittest.main()
