"""codiff.Channel and codiff.fuse: the messages of a World's ticks and the built-in methods fused
on them give the AP codiff run gives on the same cell; a message carries what a receiver has."""
import os
import unittest

import numpy as np

import codiff

SOURCE = os.environ["CODIFF_SOURCE_DIR"]
GOLDEN = os.path.join(SOURCE, "tests/golden")
SCENARIO = os.path.join(GOLDEN, "intersection.yaml")
WEIGHTS = os.path.join(GOLDEN, "models/pointpillars_cpu.pt")
METHODS = ["none", "late", "early", "attfuse"]
ALIGNERS = ["none", "pcm"]
# Settings the channel and the study share: σ 0.4, every message 100 ms old.
SETTINGS = {"weights": WEIGHTS, "methods": METHODS, "aligners": ALIGNERS, "noise": [0.4],
            "delay_ms": 100}
FRAMES = 11
SEED = 3


class ChannelTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        # Every cell fused from Python, tick by tick; the same ticks' messages kept for checks.
        cls.frames = {(m, a): [] for m in METHODS for a in ALIGNERS}
        cls.receptions = []
        cls.ticks = []
        with codiff.World(SCENARIO, seed=SEED, overrides={"frames": FRAMES}) as world:
            channel = codiff.Channel(world, **SETTINGS)
            cls.range = channel.range
            for tick in world:
                messages = channel.receive(tick)
                truth = channel.truth(messages)
                for key in cls.frames:
                    boxes = codiff.fuse(key[0], tick, messages, aligner=key[1])
                    cls.frames[key].append(dict(truth, detections=boxes))
                alone = codiff.fuse("late", tick, messages.only([]), aligner="none")
                true_poses = {a.id: a.pose for a in tick.agents}
                cls.receptions.append((messages, alone, true_poses, messages.placed("pcm")))
                cls.ticks.append(tick)
                cls.last = (channel, tick, messages)
        study = codiff.Study(dict(SETTINGS, scenario=SCENARIO, seeds=[SEED], frames=FRAMES))
        cls.rows = {(r["method"], r["aligner"]): r for r in study.run()["rows"]}

    def test_every_cell_scores_as_codiff_run_scores_it(self):
        for (method, aligner), frames in self.frames.items():
            result = codiff.evaluate(frames, range=self.range)
            overall = {r["iou"]: r for r in result["rows"] if r["bucket"] == "all"}
            row = self.rows[(method, "-" if method == "none" else aligner)]
            for iou, key in [(0.3, "ap30"), (0.5, "ap50"), (0.7, "ap70")]:
                self.assertAlmostEqual(overall[iou]["ap"], row[key], delta=1e-12,
                                       msg=(method, aligner, iou))
            self.assertEqual(overall[0.5]["ground_truth"], row["ground_truth"])
        self.assertGreater(self.rows[("late", "pcm")]["ap50"], 0.0)

    def test_a_message_carries_the_received_pose_never_the_true_one(self):
        moved = 0
        for messages, _, true_poses, _ in self.receptions[2:]:  # once 100 ms old ones exist
            self.assertGreaterEqual(len(messages), 2)
            for m in messages:
                self.assertFalse(hasattr(m, "true_pose"))
                self.assertAlmostEqual(m.age, 0.1, delta=1e-9)
                self.assertEqual(m.boxes.shape[1], 8)
                self.assertEqual(m.points.shape[1], 4)
                # σ 0.4 m: a received position equal to the true one would be a leak.
                moved += np.linalg.norm(m.pose[:2] - true_poses[m.sender][:2]) > 1e-6
        self.assertGreater(moved, 0)

    def test_late_over_no_message_is_ego_only(self):
        for (messages, alone, _, _), none in zip(self.receptions, self.frames[("none", "none")]):
            np.testing.assert_array_equal(alone, none["detections"])

    def test_placed_gives_each_message_a_pose_or_a_reason(self):
        for messages, _, _, placed in self.receptions:
            self.assertEqual(sorted(p["sender"] for p in placed),
                             sorted(m.sender for m in messages))
            for p in placed:
                self.assertTrue(p["refused"] or p["pose"].shape == (4,))

    def test_the_detector_detects_as_the_ego_did(self):
        channel, tick, messages = self.last
        ego = next(a for a in tick.agents if a.id == 0)
        boxes = codiff.Detector(WEIGHTS).detect(ego)
        np.testing.assert_allclose(boxes, self.frames[("none", "none")][-1]["detections"],
                                   atol=1e-5)

    def test_bad_use_is_a_codiff_error(self):
        channel, tick, messages = self.last
        with self.assertRaises(codiff.Error) as e:
            codiff.fuse("fcooper", tick, messages)
        self.assertIn("method 'fcooper' is not one of the run's (none | late | early | attfuse)",
                      str(e.exception))
        with self.assertRaises(codiff.Error) as e:
            codiff.fuse("late", tick, messages, aligner="coalign")
        self.assertIn("aligner 'coalign' is not one of the run's", str(e.exception))
        with self.assertRaises(codiff.Error) as e:
            codiff.fuse("late", tick, [])
        self.assertIn("an empty list names no channel", str(e.exception))
        with self.assertRaises(codiff.Error) as e:
            codiff.fuse("late", tick, self.receptions[0][0])
        self.assertIn("the messages are of tick 0, not of tick 10", str(e.exception))
        with self.assertRaises(codiff.Error) as e:
            codiff.fuse("late", self.ticks[0], self.receptions[0][0])
        self.assertIn("the messages are of frame 3:0; the channel has received later ticks",
                      str(e.exception))
        with self.assertRaises(codiff.Error) as e:
            messages.only([7])
        self.assertIn("agent 7 sent no message the ego let in at frame 3:10", str(e.exception))

    def test_a_channel_takes_every_tick_in_order_and_its_own_settings(self):
        with codiff.World(SCENARIO, seed=SEED, overrides={"frames": 3}) as world:
            for bad, text in [({"frames": 5}, "frames: the World decides it"),
                              ({"noise": [0.0, 0.4]}, "noise: one level per Channel, got 2"),
                              ({"methodz": ["late"]}, "unknown key 'methodz'")]:
                with self.assertRaises(codiff.Error) as e:
                    codiff.Channel(world, weights=WEIGHTS, **bad)
                self.assertIn(text, str(e.exception))
            channel = codiff.Channel(world, weights=WEIGHTS, methods=["none", "late"])
            first = channel.receive(world.step())
            world.step()
            with self.assertRaises(codiff.Error) as e:
                channel.receive(world.step())
            self.assertIn("tick 2 after tick 0: give it every tick of the World, in order",
                          str(e.exception))
            self.assertEqual(first.frame, "3:0")


if __name__ == "__main__":
    unittest.main()
