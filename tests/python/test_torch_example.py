"""The worked example (example_torch_model.py) runs: its PyTorch model trains on frames streamed
from codiff.World, its loss falls, and codiff.Study scores its two methods beside the built-in
ones. Fewer training steps than the example's default, to keep the test short."""
import math
import os
import re
import subprocess
import sys
import tempfile
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))
STEPS = 50
AP = r"(\S+)\s+(\S+)\s+(\S+)"  # AP@0.3, AP@0.5, AP@0.7


class TorchExampleTest(unittest.TestCase):
    def test_the_model_trains_and_the_study_scores_it_beside_the_built_in_methods(self):
        with tempfile.TemporaryDirectory() as cwd:  # the example runs from any folder
            run = subprocess.run([sys.executable, os.path.join(HERE, "example_torch_model.py"),
                                  "--steps", str(STEPS)], cwd=cwd, capture_output=True, text=True)
        self.assertEqual(run.returncode, 0, run.stderr)
        out = run.stdout
        loss = re.search(rf"{STEPS} steps; mean loss first 20 %: (\S+), last 20 %: (\S+)", out)
        self.assertIsNotNone(loss, out)
        first, last = float(loss.group(1)), float(loss.group(2))
        self.assertLess(last, 0.8 * first, out)
        self.assertNotIn("FAILED", out)
        table = out[:out.index("AP@0.5 by distance")]  # the main table, not the breakdowns
        for method in ["none", "late", "early", "bev_ego", "bev_fus"]:
            rows = re.findall(rf"(?m)^{method}\s+\S+\s+(0\.00|0\.40)\s+{AP}\s", table)
            self.assertEqual([r[0] for r in rows], ["0.00", "0.40"], (method, table))
            for row in rows:
                for ap in map(float, row[1:]):
                    self.assertTrue(math.isfinite(ap) and 0.0 <= ap <= 1.0, (method, row))
        # Trained, the net finds some of the cars it was not trained on (held-out seed).
        bev = re.search(rf"(?m)^bev_ego\s+\S+\s+0\.00\s+{AP}\s", table)
        self.assertGreater(float(bev.group(1)), 0.0, out)


if __name__ == "__main__":
    unittest.main()
