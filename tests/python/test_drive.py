"""codiff.Drive: a perception source written in Python drives the ego exactly as the built-in
method it re-implements (late fusion), on the same scene, seed and frames."""
import os
import unittest

import codiff
from test_study import late_in_python

SOURCE = os.environ["CODIFF_SOURCE_DIR"]
SCENE = os.path.join(SOURCE, "scenarios/drive/crossing.yaml")
WEIGHTS = os.path.join(SOURCE, "tests/golden/models/pointpillars_cpu.pt")


class DriveTest(unittest.TestCase):
    def test_late_written_in_python_drives_as_the_built_in_late(self):
        drive = codiff.Drive(SCENE, sources=["late"], seeds=[1], frames=70, weights=WEIGHTS)
        drive.add_method("late_drive_py", late_in_python)
        self.assertEqual(drive.sources, ["late", "late_drive_py"])
        result = drive.run()
        built_in, mine = result["episodes"]
        self.assertEqual(mine["source"], "late_drive_py/none")
        for key in ["end", "collided_with", "min_distance_m", "min_ttc_s", "hard_brakes",
                    "max_deceleration", "route_completion", "score"]:
            self.assertEqual(mine[key], built_in[key], key)
        rows = {r["source"]: r for r in result["rows"]}
        self.assertEqual(rows["late_drive_py/none"]["closed_loop_ap50"],
                         rows["late/none"]["closed_loop_ap50"])
        self.assertIn("late_drive_py", result["table"])

    def test_bad_settings_are_codiff_errors(self):
        with self.assertRaises(codiff.Error) as e:
            codiff.Drive(SCENE, methods=["late"])
        self.assertIn("Drive: methods: not a setting of a drive study", str(e.exception))
        with self.assertRaises(codiff.Error) as e:
            codiff.Drive(SCENE, sources=["truth-all", "truth-all"]).run()
        self.assertIn("'truth-all' is listed twice", str(e.exception))
        with self.assertRaises(codiff.Error) as e:
            codiff.Drive(os.path.join(SOURCE, "scenarios/intersection.yaml")).run()
        self.assertIn("'drive.typology': not set", str(e.exception))


if __name__ == "__main__":
    unittest.main()
