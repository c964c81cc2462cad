"""A method as a TorchScript file: `codiff run --methods none,late,mine=mine.pt` loads it with
libtorch, checks its signature before any episode, and scores it beside the built-in ones; one
that returns bad boxes fails its own cells. The same module through codiff.Study's add_method
(Python at run time) scores identically: both paths hand it the same points. A features module
is handed the maps the built-in feature methods fuse: F-Cooper's max written in TorchScript,
its fused map decoded by the run's heads, gives fcooper's boxes exactly."""
import json
import os
import subprocess
import sys
import tempfile
import unittest
from typing import List

import numpy as np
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


class MaxFuse(torch.nn.Module):
    """F-Cooper's fusion (docs/torchscript.md): the element-wise max over the ego's map and the
    senders' warped maps where they have data; the run's heads decode it."""

    def __init__(self):
        super().__init__()
        self.codiff_signature = "features"

    def forward(self, ego_map: torch.Tensor, sender_maps: torch.Tensor, masks: torch.Tensor,
                ages: torch.Tensor) -> torch.Tensor:
        others = torch.where(masks > 0.5, sender_maps,
                             torch.full_like(sender_maps, float("-inf")))
        return torch.cat([ego_map, others]).amax(0, keepdim=True)


class Inputs(torch.nn.Module):
    """A box per sender, far from the ego, that reports what forward was handed: x 100 + k,
    y its age, z the cells its mask covers, l 1 if the mask is of 0s and 1s and the map is 0
    outside it, w h yaw the map's C H W."""

    def __init__(self):
        super().__init__()
        self.codiff_signature = "features"

    def forward(self, ego_map: torch.Tensor, sender_maps: torch.Tensor, masks: torch.Tensor,
                ages: torch.Tensor) -> torch.Tensor:
        out = torch.zeros(sender_maps.shape[0], 8)
        for k in range(sender_maps.shape[0]):
            m = masks[k]
            binary = bool(((m == 0) | (m == 1)).all())
            clean = binary and bool((sender_maps[k] * (1 - m) == 0).all())
            out[k] = torch.tensor([100.0 + k, float(ages[k]), float(m.sum()), float(clean),
                                   float(ego_map.shape[1]), float(ego_map.shape[2]),
                                   float(ego_map.shape[3]), 0.5])
        return out


class BadFeatures(torch.nn.Module):
    """Once any sender is placed: a [1, 7] tensor, a map of half the width, a NaN map, or a
    raise."""

    def __init__(self, what: str):
        super().__init__()
        self.codiff_signature = "features"
        self.what = what

    def forward(self, ego_map: torch.Tensor, sender_maps: torch.Tensor, masks: torch.Tensor,
                ages: torch.Tensor) -> torch.Tensor:
        if ages.numel() == 0:
            return ego_map
        if self.what == "shape":
            return torch.zeros(1, 7)
        if self.what == "map":
            return ego_map[:, :, :, : ego_map.shape[3] // 2]
        if self.what == "raise":
            raise ValueError("no senders wanted")  # the source goes on below the raise
        return torch.full_like(ego_map, float("nan"))


class ListOfMaps(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.codiff_signature = "features"

    def forward(self, ego_map: torch.Tensor, sender_maps: List[torch.Tensor],
                masks: torch.Tensor, ages: torch.Tensor) -> torch.Tensor:
        return ego_map


def zero_shot_models(folder):
    """A models folder holding the golden detector alone: fcooper finds no fusion weights there
    and runs zero-shot on the detector's, as a TorchScript method does."""
    os.symlink(WEIGHTS, os.path.join(folder, "pointpillars_cpu.pt"))
    return folder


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
                             ("one_argument", OneArgument()), ("no_signature", NoSignature()),
                             ("maxfuse", MaxFuse()), ("inputs", Inputs()),
                             ("fshape", BadFeatures("shape")), ("fmap", BadFeatures("map")),
                             ("fnan", BadFeatures("nan")), ("fraise", BadFeatures("raise")),
                             ("list_of_maps", ListOfMaps())]:
            cls.files[name] = os.path.join(cls.dir.name, name + ".pt")
            torch.jit.script(module).save(cls.files[name])
        cls.models = zero_shot_models(tempfile.mkdtemp(dir=cls.dir.name))
        out = os.path.join(cls.dir.name, "run")
        mine = ["cells", "nan", "shape", "maxfuse", "fshape", "fmap", "fnan", "fraise"]
        methods = ["none", "late", "fcooper"] + [f"{n}={cls.files[n]}" for n in mine]
        cls.outcome = subprocess.run(RUN + ["--methods", ",".join(methods), "--out", out],
                                     capture_output=True, text=True,
                                     env=dict(os.environ, CODIFF_MODELS_DIR=cls.models))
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

    def test_max_fusion_in_torchscript_scores_as_fcooper(self):
        self.assertEqual(self.outcome.returncode, 0, self.outcome.stderr)
        self.assertIn("fcooper zero-shot on the detector's weights", self.outcome.stdout)
        keys = ["ap30", "ap50", "ap70", "ground_truth", "by_distance", "by_occlusion",
                "mbit_per_message", "messages_per_frame", "age_ms"]
        for aligner in ["none", "pcm"]:
            for noise in [0.0, 0.4]:
                fcooper, mine = (self.rows[(m, aligner, noise)] for m in ["fcooper", "maxfuse"])
                self.assertNotIn("failed", mine)
                for key in keys:
                    self.assertEqual(mine[key], fcooper[key], (aligner, noise, key))
                self.assertGreater(mine["messages_per_frame"], 0)
                self.assertGreater(mine["ap50"], 0.05)

    def test_a_features_method_that_fails_fails_only_its_own_cells(self):
        frame = r"^method '{0}' at frame 3:\d+ \(.*{0}\.pt\): "
        shape = r"\[1, \d+, \d+, \d+\]"
        expected = {
            "fshape": r"forward returned Float \[1, 7\], expected a floating \[B, 8\] tensor "
                      r"\(x, y, z, l, w, h, yaw, score\) or a fused map " + shape +
                      " as ego_map$",
            "fmap": r"forward returned Float \[1, \d+, \d+, \d+\], expected a floating fused "
                    r"map " + shape + " as ego_map or a floating \[B, 8\] tensor of boxes$",
            "fnan": r"forward returned a NaN or infinite value$",
            # The error the module raised and the line of its source, not the interpreter's
            # "The following operation failed" that heads libtorch's message.
            "fraise": r"forward failed: builtins.ValueError: no senders wanted \(File "
                      r"\".*test_torchscript\.py\", line \d+, in forward\)$",
        }
        for aligner in ["none", "pcm"]:
            for noise in [0.0, 0.4]:
                for name, text in expected.items():
                    self.assertRegex(self.rows[(name, aligner, noise)]["failed"],
                                     frame.format(name) + text, (aligner, noise))
                for ok in ["late", "fcooper", "maxfuse", "cells"]:
                    self.assertNotIn("failed", self.rows[(ok, aligner, noise)])

    def test_a_features_file_with_another_forward_is_refused_before_any_episode(self):
        f = self.files["list_of_maps"]
        message = self.refused("bad=" + f)
        self.assertEqual(message.count("\n"), 0, message)
        self.assertIn(f"--methods: 'bad={f}': {f}: codiff_signature 'features' needs "
                      "forward(self, ego_map: Tensor, sender_maps: Tensor, masks: Tensor, "
                      "ages: Tensor) -> Tensor, got forward(", message)

    def test_the_maps_a_features_method_is_handed_tick_by_tick(self):
        # Through codiff.Channel and codiff.fuse: every box of the TorchScript max fusion is
        # fcooper's, and the inputs are as documented: one warped map per placed sender, its
        # age, a mask of 0s and 1s with the map 0 outside it, and the ego map's shape.
        os.environ["CODIFF_MODELS_DIR"] = self.models
        try:
            methods = ["none", "fcooper", "maxfuse=" + self.files["maxfuse"],
                       "inputs=" + self.files["inputs"]]
            with codiff.World(SCENARIO, seed=3, overrides={"frames": 11}) as world:
                channel = codiff.Channel(world, weights=WEIGHTS, methods=methods,
                                         aligners=["none", "pcm"], noise=[0.4], delay_ms=100)
                fused, differs = 0, 0
                for tick in world:
                    messages = channel.receive(tick)
                    for aligner in ["none", "pcm"]:
                        fcooper = codiff.fuse("fcooper", tick, messages, aligner=aligner)
                        mine = codiff.fuse("maxfuse", tick, messages, aligner=aligner)
                        np.testing.assert_array_equal(mine, fcooper)
                        alone = codiff.fuse("none", tick, messages, aligner=aligner)
                        differs += not np.array_equal(alone, fcooper)
                        inputs = codiff.fuse("inputs", tick, messages, aligner=aligner)
                        placed = [p for p in messages.placed(aligner) if not p["refused"]]
                        self.assertEqual(inputs.shape, (len(placed), 8))
                        ages = sorted(m.age for m in messages)
                        for row in inputs:
                            self.assertAlmostEqual(row[1], ages[0], delta=1e-6)
                            self.assertGreater(row[2], 0)
                            self.assertEqual(row[3], 1.0)
                            self.assertEqual(row[4:7].tolist(), inputs[0, 4:7].tolist())
                        fused += len(placed)
        finally:
            del os.environ["CODIFF_MODELS_DIR"]
        self.assertGreater(fused, 0)
        self.assertGreater(differs, 0)  # the senders' maps changed fcooper's boxes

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
