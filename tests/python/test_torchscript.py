"""A method as a TorchScript file: `codiff run --methods none,late,mine=mine.pt` loads it with
libtorch, checks its signature before any episode, and scores it beside the built-in ones; one
that returns bad boxes fails its own cells. The same module through codiff.Study's add_method
(Python at run time) scores identically: both paths hand it the same points."""
import json
import os
import subprocess
import sys
import tempfile
import unittest
from typing import List

import torch

import codiff

SOURCE = os.environ["CODIFF_SOURCE_DIR"]
sys.path.insert(0, os.path.join(SOURCE, "tools/bench"))
from torchscript_bench import torchscript_inputs  # noqa: E402 (after the path it is on)
CODIFF = os.path.join(os.environ["CODIFF_BINARY_DIR"], "codiff")
GOLDEN = os.path.join(SOURCE, "tests/golden")
SCENARIO = os.path.join(GOLDEN, "intersection.yaml")
WEIGHTS = os.path.join(GOLDEN, "models/pointpillars_cpu.pt")
RUN = [CODIFF, "run", SCENARIO, "--seeds", "3", "--frames", "11", "--scan-every", "5",
       "--weights", WEIGHTS, "--aligners", "none,pcm", "--noise", "0,0.4", "--delay", "100"]


class Cells(torch.nn.Module):
    """Boxes from points without a detector: 2 m BEV cells of the union of the ego's and the
    senders' points (all in E) holding >= 10 points 0.5..1.8 m above a vehicle's ground and none
    above it (buildings, trees), each a car-sized box scored by its count."""

    def __init__(self, senders: bool = True):
        super().__init__()
        self.codiff_signature = "points"
        self.senders = senders  # False: the ego's points alone

    def forward(self, ego_points: torch.Tensor, sender_points: List[torch.Tensor],
                ages: torch.Tensor) -> torch.Tensor:
        pts = torch.cat([ego_points] + sender_points) if self.senders else ego_points
        pts = pts[(pts[:, :2].abs().amax(1) < 60.0) & (pts[:, 2] > -1.3)]
        ij = torch.floor(pts[:, :2] / 2.0).long() + 30
        key = ij[:, 0] * 60 + ij[:, 1]
        low = pts[:, 2] < 0.0
        count = torch.zeros(3600).index_add_(0, key[low], torch.ones(int(low.sum())))
        tall = torch.zeros(3600).index_add_(0, key[~low], torch.ones(int((~low).sum())))
        cells = torch.nonzero((count >= 10) & (tall == 0)).flatten()
        out = torch.zeros(cells.numel(), 8)
        out[:, 0] = (torch.div(cells, 60, rounding_mode="floor") - 30).float() * 2.0 + 1.0
        out[:, 1] = (cells % 60 - 30).float() * 2.0 + 1.0
        out[:, 2:6] = torch.tensor([-1.0, 4.5, 1.9, 1.6])
        c = count[cells]
        out[:, 7] = c / (c + 50.0)
        return out


class Bad(torch.nn.Module):
    """Returns `what` once any sender is placed: NaN boxes or a [1, 7] tensor."""

    def __init__(self, what: str):
        super().__init__()
        self.codiff_signature = "points"
        self.what = what

    def forward(self, ego_points: torch.Tensor, sender_points: List[torch.Tensor],
                ages: torch.Tensor) -> torch.Tensor:
        if ages.numel() == 0:
            return torch.zeros(0, 8)
        if self.what == "nan":
            return torch.full((1, 8), float("nan"))
        return torch.zeros(1, 7)


class OneArgument(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.codiff_signature = "points"

    def forward(self, ego_points: torch.Tensor) -> torch.Tensor:
        return ego_points[:0, :1].repeat(1, 8)


class NoSignature(torch.nn.Module):
    def forward(self, ego_points: torch.Tensor, sender_points: List[torch.Tensor],
                ages: torch.Tensor) -> torch.Tensor:
        return torch.zeros(0, 8)


def rows_by_cell(result):
    return {(r["method"], r["aligner"], r["noise"]): r for r in result["rows"]}


def in_python(module):
    """`module` as a codiff.Study method, on the inputs the TorchScript path documents."""
    def fuse(ego, messages):
        with torch.no_grad():
            return module(*torchscript_inputs(ego, messages)).double().numpy()
    return fuse


class TorchScriptTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.dir = tempfile.TemporaryDirectory()
        cls.files = {}
        for name, module in [("cells", Cells()), ("nan", Bad("nan")), ("shape", Bad("shape")),
                             ("one_argument", OneArgument()), ("no_signature", NoSignature())]:
            cls.files[name] = os.path.join(cls.dir.name, name + ".pt")
            torch.jit.script(module).save(cls.files[name])
        out = os.path.join(cls.dir.name, "run")
        methods = ["none", "late"] + [f"{n}={cls.files[n]}" for n in ["cells", "nan", "shape"]]
        cls.outcome = subprocess.run(RUN + ["--methods", ",".join(methods), "--out", out],
                                 capture_output=True, text=True)
        with open(out + ".json") as f:
            cls.rows = rows_by_cell(json.load(f))

    @classmethod
    def tearDownClass(cls):
        cls.dir.cleanup()

    def refused(self, entry):
        run = subprocess.run(RUN + ["--methods", "none,late," + entry], capture_output=True,
                             text=True)
        self.assertNotEqual(run.returncode, 0)
        self.assertNotIn("run [", run.stderr)  # refused before any episode: no progress bar
        self.assertEqual(run.stdout, "")
        return run.stderr.strip()

    def test_a_torchscript_method_is_scored_beside_late(self):
        self.assertEqual(self.outcome.returncode, 0, self.outcome.stderr)
        for aligner in ["none", "pcm"]:
            for noise in [0.0, 0.4]:
                cells = self.rows[("cells", aligner, noise)]
                self.assertNotIn("failed", cells)
                self.assertGreater(cells["ap30"], 0.05)
                self.assertGreater(cells["messages_per_frame"], 0)
                self.assertIn(("late", aligner, noise), self.rows)
        self.assertIn("\ncells ", self.outcome.stdout)

    def test_bad_boxes_fail_only_the_methods_own_cells(self):
        for aligner in ["none", "pcm"]:
            nan = self.rows[("nan", aligner, 0.0)]["failed"]
            self.assertRegex(nan, r"^method 'nan' at frame 3:\d+ \(.*nan\.pt\): forward returned "
                                  r"a NaN or infinite value$")
            shape = self.rows[("shape", aligner, 0.0)]["failed"]
            self.assertRegex(shape, r"^method 'shape' at frame 3:\d+ \(.*shape\.pt\): forward "
                                    r"returned Float \[1, 7\], expected a floating \[B, 8\] tensor")
            self.assertNotIn("failed", self.rows[("late", aligner, 0.0)])
            self.assertNotIn("failed", self.rows[("cells", aligner, 0.0)])

    def test_a_file_that_is_no_points_method_is_refused_before_any_episode(self):
        f = self.files
        message = self.refused("bad=" + f["one_argument"])
        self.assertEqual(message.count("\n"), 0, message)
        self.assertIn(f"--methods: 'bad={f['one_argument']}': {f['one_argument']}: "
                      "codiff_signature 'points' needs forward(self, ego_points: Tensor, "
                      "sender_points: List[Tensor], ages: Tensor) -> Tensor, got forward(",
                      message)
        self.assertIn(f"{f['no_signature']}: no codiff_signature",
                      self.refused("bad=" + f["no_signature"]))
        self.assertIn(f"{SCENARIO}: not a TorchScript file", self.refused("bad=" + SCENARIO))
        self.assertIn("/nope.pt: no such file", self.refused("bad=/nope.pt"))
        self.assertIn("'late' is taken", self.refused("late=" + f["cells"]))
        self.assertIn(f"'a' was loaded from {f['cells']} in this process",
                      self.refused(f"a={f['cells']},a={f['nan']}"))

    def test_a_sweep_file_names_a_torchscript_method_as_a_run_does(self):
        sweep = os.path.join(self.dir.name, "sweep.yaml")
        for method, out in [("cells", "sweep_ok"), ("one_argument", "sweep_bad")]:
            with open(sweep, "w") as f:
                json.dump({"scenarios": [SCENARIO], "seeds": [3], "frames": 11, "scan_every": 5,
                           "weights": WEIGHTS, "aligners": ["none"], "noise": [0.0],
                           "methods": ["none", f"mine={self.files[method]}"]}, f)
            out = os.path.join(self.dir.name, out)
            run = subprocess.run([CODIFF, "sweep", sweep, "--out", out], capture_output=True,
                                 text=True)
            if method == "cells":
                self.assertEqual(run.returncode, 0, run.stderr)
                with open(os.path.join(out, "sweep.md")) as f:
                    self.assertRegex(f.read(), r"\| mine \| none \| 0\.00 \| 0\.0[1-9]")
            else:
                self.assertNotEqual(run.returncode, 0)
                self.assertIn(f"{sweep}: field 'methods': 'mine={self.files[method]}': "
                              f"{self.files[method]}: codiff_signature 'points' needs", run.stderr)
                self.assertFalse(os.path.exists(os.path.join(out, "jobs")))

    def test_the_torchscript_path_and_the_python_path_score_alike(self):
        # The same module, loaded by libtorch from its file and called from Python by
        # add_method: the same AP in every cell, so both hand it the same points. The ego-only
        # variant shows the senders' points change the score.
        spec = {"scenario": SCENARIO, "seeds": [3], "frames": 11, "scan_every": 5,
                "delay_ms": 100, "weights": WEIGHTS, "aligners": ["none", "pcm"],
                "noise": [0.0, 0.4], "methods": ["none", "cells=" + self.files["cells"]]}
        study = codiff.Study(spec)
        study.add_method("cells_py", in_python(Cells()), message="points")
        study.add_method("ego_cells_py", in_python(Cells(senders=False)), message="points")
        rows = rows_by_cell(study.run())
        for aligner in ["none", "pcm"]:
            for noise in [0.0, 0.4]:
                mine, py = rows[("cells", aligner, noise)], rows[("cells_py", aligner, noise)]
                for ap in ["ap30", "ap50", "ap70"]:
                    self.assertEqual(mine[ap], py[ap], (aligner, noise, ap))
                    self.assertEqual(mine[ap], self.rows[("cells", aligner, noise)][ap])
                self.assertEqual(mine["by_distance"], py["by_distance"])
                self.assertNotEqual(mine["ap30"], rows[("ego_cells_py", aligner, noise)]["ap30"])


if __name__ == "__main__":
    unittest.main()
