"""codiff.World from Python: ticks, zero-copy point views, the GIL, errors."""
import os
import subprocess
import tempfile
import threading
import time
import unittest

import numpy as np

import codiff

SOURCE = os.environ["CODIFF_SOURCE_DIR"]
BINARY = os.environ["CODIFF_BINARY_DIR"]
SCENARIO = os.path.join(SOURCE, "tests/golden/intersection.yaml")


def read_binary_pcd(path):
    """The fields of a binary PCD file, read from its header as the PCD format defines it."""
    with open(path, "rb") as f:
        data = f.read()
    header, fields, sizes, types, points = {}, [], [], [], 0
    offset = 0
    while True:
        end = data.index(b"\n", offset)
        line = data[offset:end].decode()
        offset = end + 1
        if line.startswith("#"):
            continue
        key, *values = line.split()
        header[key] = values
        if key == "DATA":
            break
    fields, sizes, types = header["FIELDS"], header["SIZE"], header["TYPE"]
    points = int(header["POINTS"][0])
    assert header["DATA"] == ["binary"], header["DATA"]
    kinds = {("F", "4"): "<f4", ("U", "2"): "<u2", ("I", "4"): "<i4", ("U", "1"): "u1",
             ("F", "8"): "<f8", ("U", "4"): "<u4", ("I", "2"): "<i2"}
    dtype = np.dtype([(n, kinds[(t, s)]) for n, s, t in zip(fields, sizes, types)])
    return np.frombuffer(data, dtype=dtype, count=points, offset=offset)


class WorldTest(unittest.TestCase):
    def test_ticks_carry_the_ground_truth_and_every_agents_sweep(self):
        with codiff.World(SCENARIO, seed=3, overrides={"frames": 2}) as world:
            self.assertEqual(world.frames, 2)
            ticks = list(world)
        self.assertEqual([t.tick for t in ticks], [0, 1])
        tick = ticks[1]
        self.assertAlmostEqual(ticks[1].t - ticks[0].t, world.step_length, places=9)
        actors = tick.actors
        self.assertEqual(actors["boxes"].shape, (len(actors["ids"]), 7))
        self.assertEqual(actors["velocities"].shape, (len(actors["ids"]), 3))
        self.assertGreater(len(actors["ids"]), 0)
        agents = tick.agents
        self.assertEqual(agents[0].id, 0)
        for agent in agents:
            n = len(agent)
            self.assertGreater(n, 1000)
            for field, dtype in [("x", np.float32), ("y", np.float32), ("z", np.float32),
                                 ("intensity", np.float32), ("ring", np.uint16),
                                 ("time", np.float32), ("label", np.int32)]:
                view = getattr(agent, field)
                self.assertEqual(view.dtype, dtype, field)
                self.assertEqual(view.shape, (n,), field)
                self.assertFalse(view.flags.writeable, field)
            self.assertEqual(agent.pose.shape, (4,))
        # A point labelled with an actor's uid lies inside or near that actor's box.
        ego = agents[0]
        uids = set(actors["uids"].tolist())
        hit = ego.label[ego.label >= 0]
        self.assertGreater(len(hit), 0)
        self.assertTrue(set(hit.tolist()) <= uids)

    def test_point_fields_are_views_of_the_ticks_memory_not_copies(self):
        with codiff.World(SCENARIO, seed=3, overrides={"frames": 1}) as world:
            tick = world.step()
        agent = tick.agents[0]
        a, b = agent.x, agent.x
        # Two reads of a field are the same memory: nothing is copied per access.
        self.assertEqual(a.__array_interface__["data"][0], b.__array_interface__["data"][0])
        self.assertIsNotNone(a.base)
        xyzi = agent.xyzi()
        self.assertEqual(xyzi.shape, (len(agent), 4))
        np.testing.assert_array_equal(xyzi, np.stack([agent.x, agent.y, agent.z,
                                                      agent.intensity], axis=1))
        # A view keeps the tick's data alive after the tick and agent are gone.
        x = agent.x.copy()
        view = agent.x
        del tick, agent
        np.testing.assert_array_equal(view, x)

    def test_a_ticks_points_equal_codiff_scans_pcd_of_the_same_tick_and_agent(self):
        with codiff.World(SCENARIO, seed=3, overrides={"frames": 3}) as world:
            ticks = list(world)
        with tempfile.TemporaryDirectory() as out:
            pcd = os.path.join(out, "scan.pcd")
            subprocess.run([os.path.join(BINARY, "codiff"), "scan", SCENARIO, "--frame", "2",
                            "--agent", "1", "--seed", "3", "--out", pcd],
                           check=True, capture_output=True)
            scan = read_binary_pcd(pcd)
        agent = next(a for a in ticks[2].agents if a.id == 1)
        self.assertEqual(len(scan), len(agent))
        for field in ["x", "y", "z", "intensity", "ring", "label"]:
            np.testing.assert_array_equal(scan[field], getattr(agent, field), err_msg=field)

    def test_step_releases_the_gil(self):
        stamps = []
        stop = threading.Event()

        def beat():
            while not stop.is_set():
                stamps.append(time.perf_counter())
                time.sleep(0.001)

        steps = []  # (start, end) of each step
        with codiff.World(SCENARIO, seed=3, overrides={"frames": 40}) as world:
            world.step()  # the first tick: the scene is built
            thread = threading.Thread(target=beat)
            thread.start()
            time.sleep(0.01)
            for _ in range(39):
                start = time.perf_counter()
                world.step()
                steps.append((start, time.perf_counter()))
            stop.set()
            thread.join()
        # A step that held the GIL would stop the beat for as long as it runs: the longest gap
        # between beats within it (or to its ends) would be the whole step. Released, the beat
        # goes on about every millisecond. Judged on the steps long enough to tell (>= 10 ms).
        judged = 0
        for start, end in steps:
            if end - start < 0.01:
                continue
            inside = [start] + [t for t in stamps if start < t < end] + [end]
            longest = max(b - a for a, b in zip(inside, inside[1:]))
            self.assertLess(longest, 0.5 * (end - start), (start, end))
            judged += 1
        self.assertGreater(judged, 5)

    def test_bad_input_is_a_codiff_error_with_the_one_line_message(self):
        with self.assertRaises(codiff.Error) as e:
            codiff.World(SCENARIO, overrides={"frame": 2})
        self.assertIn("World overrides", str(e.exception))
        self.assertIn("unknown key 'frame'", str(e.exception))
        with self.assertRaises(codiff.Error) as e:
            codiff.World(SCENARIO, overrides={"frames": "many"})
        self.assertIn("'frames'", str(e.exception))
        with self.assertRaises(codiff.Error) as e:
            codiff.World("/nonexistent/s.yaml")
        self.assertIn("/nonexistent/s.yaml", str(e.exception))
        with self.assertRaises(codiff.Error):
            codiff.World(SCENARIO, seed=-2)

    def test_one_world_at_a_time(self):
        world = codiff.World(SCENARIO, seed=3, overrides={"frames": 2})
        with self.assertRaises(codiff.Error) as e:
            codiff.World(SCENARIO, seed=3)
        self.assertIn("already running", str(e.exception))
        world.close()
        self.assertTrue(world.closed)
        self.assertIsNone(world.step())
        with codiff.World(SCENARIO, seed=3, overrides={"frames": 1}) as again:
            self.assertIsNotNone(again.step())
            self.assertIsNone(again.step())


if __name__ == "__main__":
    unittest.main()
