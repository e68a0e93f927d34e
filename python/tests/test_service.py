"""The Python client against a running cofinet-service (the model engine on the CPU).

Needs the binaries: COFINET_SERVICE_BIN (cofinet-service) and COFINET_WEIGHTS_BIN (cofinet-weights, for a
generated scan pair with ground truth), e.g. ``target/debug``. Without them the tests are skipped, and reported as such;
with COFINET_REQUIRE_SERVICE=1 (set by .ci/run) a missing binary fails instead.
"""

import json
import os
import subprocess
import sys
import tempfile
import threading
import time
import unittest
from pathlib import Path

import numpy as np

import cofinet_client as cc

SERVICE_BIN = os.environ.get("COFINET_SERVICE_BIN")
COFINET_WEIGHTS_BIN = os.environ.get("COFINET_WEIGHTS_BIN")
SHARED = Path(__file__).resolve().parents[2] / ".." / "shared" / "data"


def rre_rte(t, gt):
    r = t[:3, :3].T @ gt[:3, :3]
    angle = np.degrees(np.arccos(np.clip((np.trace(r) - 1) / 2, -1, 1)))
    return angle, float(np.linalg.norm(t[:3, 3] - gt[:3, 3]))


def kitti_poses(path):
    rows = np.loadtxt(path, ndmin=2)
    return [np.vstack([r.reshape(3, 4), [0, 0, 0, 1]]) for r in rows]


class Service(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        missing = [
            n for n, v in [("COFINET_SERVICE_BIN", SERVICE_BIN), ("COFINET_WEIGHTS_BIN", COFINET_WEIGHTS_BIN)] if not v
        ]
        if missing:
            why = f"set {' and '.join(missing)} (the built binaries) to run the service tests"
            if os.environ.get("COFINET_REQUIRE_SERVICE") == "1":
                raise RuntimeError(why)
            raise unittest.SkipTest(why)
        cls.tmp = tempfile.TemporaryDirectory()
        seq = Path(cls.tmp.name) / "seq"
        subprocess.run(
            [COFINET_WEIGHTS_BIN, "synth-sequence", "--out", str(seq), "--frames", "2"], check=True, capture_output=True
        )
        cls.frames = [cc.read_ply(seq / f"frame_{i:06}.ply") for i in range(2)]
        cls.poses = kitti_poses(seq / "poses_gt.txt")
        cls.prefix = f"pytest{os.getpid()}"
        cls.env = dict(os.environ, COFINET_IOX2_PREFIX=f"pytest{os.getpid()}_")
        os.environ["COFINET_IOX2_PREFIX"] = cls.env["COFINET_IOX2_PREFIX"]
        cls.log = open(Path(cls.tmp.name) / "service.log", "w")  # noqa: SIM115 (open while the service runs)
        cls.service = subprocess.Popen(
            [SERVICE_BIN, "--engine", "model", "--device", "cpu", "--prefix", cls.prefix, "--idle-timeout", "300"],
            env=cls.env,
            stdout=cls.log,
            stderr=subprocess.STDOUT,
        )
        deadline = time.monotonic() + 120
        while True:
            try:
                cls.client = cc.Client(prefix=cls.prefix, timeout=120)
                if cls.client.status().ready:
                    break
            except cc.ServiceNotRunning:
                pass
            if cls.service.poll() is not None or time.monotonic() > deadline:
                cls.tearDownClass()
                raise RuntimeError(f"the service did not get ready: {Path(cls.log.name).read_text()}")
            time.sleep(0.2)

    @classmethod
    def tearDownClass(cls):
        client = getattr(cls, "client", None)
        if client is not None:
            client.close()
        cls.service.terminate()
        cls.service.wait(timeout=30)
        cls.log.close()
        cls.tmp.cleanup()

    def test_status_names_the_engine(self):
        s = self.client.status()
        self.assertTrue(s.ready)
        self.assertEqual(s.pid, self.service.pid)
        self.assertEqual(s.engine, "model")
        self.assertIn("cpu", s.device)

    def test_status_is_read_whole_while_another_client_registers(self):
        other = cc.Client(prefix=self.prefix, timeout=120)
        done, answered, errors = threading.Event(), [], []

        def register():
            try:
                while not done.is_set():
                    answered.append(other.register(self.frames[1], self.frames[0]).confident)
            except Exception as e:  # noqa: BLE001 (reported by the assertion below)
                errors.append(e)

        worker = threading.Thread(target=register)
        worker.start()
        try:
            deadline = time.monotonic() + 120
            queries = 0
            while (len(answered) < 3 or queries < 20) and not errors and time.monotonic() < deadline:
                s = self.client.status()
                queries += 1
                self.assertEqual((s.pid, s.engine, s.ready), (self.service.pid, "model", True))
                self.assertIn("cpu", s.device)
                self.assertLessEqual(s.queue_depth, s.queue_capacity)
        finally:
            done.set()
            worker.join()
            other.close()
        self.assertEqual(errors, [])
        self.assertGreaterEqual(len(answered), 3)

    def test_registers_a_generated_pair_to_its_ground_truth(self):
        src, tgt = self.frames[1], self.frames[0]
        r = self.client.register(src, tgt, correspondences=True)
        gt = np.linalg.inv(self.poses[0]) @ self.poses[1]
        rre, rte = rre_rte(r.transform, gt)
        self.assertTrue(r.confident, r.doubt)
        self.assertLess(rre, 2.0)
        self.assertLess(rte, 0.05)
        self.assertEqual(r.transform.shape, (4, 4))
        np.testing.assert_allclose(r.transform[3], [0, 0, 0, 1])
        self.assertEqual(r.information.shape, (6, 6))
        np.testing.assert_allclose(r.information, r.information.T)
        self.assertGreater(np.linalg.eigvalsh(r.information).min(), 0)
        c = r.correspondences
        self.assertGreater(len(c), 0)
        self.assertTrue((c["src"] < len(src)).all() and (c["tgt"] < len(tgt)).all())
        self.assertTrue(((c["confidence"] >= 0) & (c["confidence"] <= 1)).all())
        # The correspondences are true ones for the most part: under the ground truth most pairs lie within
        # a few point spacings (frames of ~7,000 points), far more than when their targets are shuffled.
        moved = src[c["src"]] @ gt[:3, :3].T + gt[:3, 3]
        near = np.linalg.norm(moved - tgt[c["tgt"]], axis=1) < 0.2
        shuffled = np.random.default_rng(0).permutation(c["tgt"])
        by_chance = np.linalg.norm(moved - tgt[shuffled], axis=1) < 0.2
        self.assertGreater(near.mean(), 0.5)
        self.assertGreater(near.mean(), 5 * by_chance.mean())
        self.assertGreater(r.timings["total"], 0)
        self.assertGreater(r.timings["service"], r.timings["total"] - 1)

    def test_matches_and_estimator_are_chosen_per_request(self):
        src, tgt = self.frames[1], self.frames[0]
        gt = np.linalg.inv(self.poses[0]) @ self.poses[1]
        for matches, estimator in [("learned", "ransac"), ("geometric", "clique"), ("geometric", "ransac")]:
            r = self.client.register(src, tgt, matches=matches, estimator=estimator)
            rre, rte = rre_rte(r.transform, gt)
            # One source of matches: the pose comes from it (the guess is the only other candidate).
            self.assertEqual(r.pose_source, matches, (matches, estimator))
            self.assertLess(rre, 2.0, (matches, estimator))
            self.assertLess(rte, 0.05, (matches, estimator))
        self.assertEqual(self.client.register(src, tgt, estimator="ransac").clique, 0)
        self.assertGreater(self.client.register(src, tgt, estimator="clique").clique, 0)
        with self.assertRaisesRegex(cc.InputError, "matches"):
            self.client.register(src, tgt, matches="all")
        with self.assertRaisesRegex(cc.InputError, "estimator"):
            self.client.register(src, tgt, estimator="teaser")

    def test_the_module_level_register_and_a_float64_input(self):
        src, tgt = self.frames[1].astype(np.float64), self.frames[0].tolist()
        prefix = os.environ.get(cc._client.SERVICE_PREFIX_ENV)
        os.environ[cc._client.SERVICE_PREFIX_ENV] = self.prefix
        try:
            r = cc.register(src, tgt)
        finally:
            if prefix is None:
                os.environ.pop(cc._client.SERVICE_PREFIX_ENV)
            else:
                os.environ[cc._client.SERVICE_PREFIX_ENV] = prefix
        self.assertTrue(r.confident, r.doubt)
        self.assertEqual(len(r.correspondences), 0)

    def test_bad_input_is_refused_before_sending(self):
        ok = self.frames[0]
        before = self.client.status()
        for src, why in [
            (ok[:, :2], "shape"),
            (np.zeros((0, 3)), "no points"),
            (np.array([["a", "b", "c"]]), "real numbers"),
            (np.zeros((4, 3), dtype=complex), "real numbers"),
        ]:
            with self.assertRaisesRegex(cc.InputError, why):
                self.client.register(src, ok)
        with self.assertRaisesRegex(cc.InputError, "preset"):
            self.client.register(ok, ok, preset="lunar")
        with self.assertRaisesRegex(cc.InputError, "guess"):
            self.client.register(ok, ok, guess=np.eye(3))
        for options, why in [
            ({"samples": -1}, "samples"),
            ({"samples": 2.5}, "samples"),
            ({"samples": True}, "samples"),
            ({"voxel_size": 1e39}, "voxel_size"),
            ({"guess": np.diag([1.0, 1.0, -1.0, 1.0])}, "reflection"),
            ({"guess": np.diag([1.1, 1.0, 1.0, 1.0])}, "orthonormal"),
            ({"guess": np.full((4, 4), np.nan)}, "non-finite"),
            ({"deadline": 0}, "deadline"),
            ({"voxel_size": float("nan")}, "voxel_size"),
        ]:
            with self.assertRaisesRegex(cc.InputError, why):
                self.client.register(ok, ok, **options)
        after = self.client.status()
        counts = [(x.requests_ok, x.requests_failed) for x in (before, after)]
        self.assertEqual(counts[0], counts[1], "nothing of the above reached the service")

    def test_the_service_answers_invalid_input_with_its_reason(self):
        bad = self.frames[0].copy()
        bad[3] = np.nan
        with self.assertRaises(cc.Rejected) as e:
            self.client.register(bad, self.frames[1], keep_invalid=True)
        self.assertEqual(e.exception.code, "invalid_input")
        self.assertIn("non-finite", e.exception.message)
        r = self.client.register(bad, self.frames[1])
        self.assertEqual(r.dropped, (1, 0))

    def test_the_example_script_registers_the_pair(self):
        example = Path(__file__).resolve().parents[1] / "examples" / "register_pair.py"
        seq = Path(self.tmp.name) / "seq"
        frames = [str(seq / "frame_000001.ply"), str(seq / "frame_000000.ply")]
        run = subprocess.run(
            [sys.executable, str(example), *frames, "--prefix", self.prefix, "--json"],
            check=False,
            env=self.env,
            capture_output=True,
            text=True,
            timeout=120,
        )
        self.assertEqual(run.returncode, 0, run.stderr)
        out = json.loads(run.stdout)
        rre, rte = rre_rte(np.array(out["transform"]), np.linalg.inv(self.poses[0]) @ self.poses[1])
        self.assertTrue(out["confident"] and rre < 2.0 and rte < 0.05, out)
        missing = subprocess.run(
            [sys.executable, str(example), "nowhere.ply", "nowhere.ply", "--prefix", self.prefix],
            check=False,
            env=self.env,
            capture_output=True,
            text=True,
            timeout=60,
        )
        self.assertEqual(missing.returncode, 2)
        self.assertIn("nowhere.ply", missing.stderr)

    def test_no_service_on_another_prefix(self):
        with self.assertRaises(cc.ServiceNotRunning):
            cc.Client(prefix=f"{self.prefix}-nobody")

    @unittest.skipUnless((SHARED / "pairs.json").exists(), "needs the real scan pairs in ../shared/data")
    def test_registers_a_real_3dmatch_pair(self):
        pairs = {p["name"]: p for p in json.loads((SHARED / "pairs.json").read_text())}
        p = pairs["3dmatch_redkitchen_005_to_004"]
        src, tgt = cc.read_ply(SHARED / p["src"]), cc.read_ply(SHARED / p["tgt"])
        self.assertEqual((len(src), len(tgt)), (p["n_src"], p["n_tgt"]))
        r = self.client.register(src, tgt, preset="indoor_light")
        rre, rte = rre_rte(r.transform, np.array(p["T_src_to_tgt"]))
        self.assertTrue(r.confident, r.doubt)
        self.assertLess(rre, 15.0)
        self.assertLess(rte, 0.3)


def require_service_bin(test):
    """Skips `test` without COFINET_SERVICE_BIN, or fails it where .ci/run requires the service."""
    if not SERVICE_BIN:
        if os.environ.get("COFINET_REQUIRE_SERVICE") == "1":
            raise RuntimeError("set COFINET_SERVICE_BIN")
        test.skipTest("set COFINET_SERVICE_BIN (the built binary) to run the service tests")


def start_service(prefix, env, *flags):
    """A service (`flags` after the prefix) and a client of it, once it is ready."""
    service = subprocess.Popen(
        [SERVICE_BIN, "--prefix", prefix, "--idle-timeout", "300", *flags],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and service.poll() is None:
        try:
            client = cc.Client(prefix=prefix, iox_prefix=env["COFINET_IOX2_PREFIX"], timeout=0.8)
            if client.status().ready:
                return service, client
        except (cc.ServiceNotRunning, cc.Timeout):
            time.sleep(0.1)
    service.kill()
    raise RuntimeError(f"the service {flags} did not get ready")


class Probe(unittest.TestCase):
    """A status probe holds no register slot: it answers while every slot is taken, and refuses to register."""

    def setUp(self):
        require_service_bin(self)

    def test_a_probe_answers_when_every_client_slot_is_taken(self):
        prefix = f"pyprobe{os.getpid()}"
        env = dict(os.environ, COFINET_IOX2_PREFIX=f"pyprobe{os.getpid()}_")
        service, client = start_service(prefix, env, "--engine", "echo", "--max-clients", "1")
        try:
            with self.assertRaises(cc.ClientError):
                cc.Client(prefix=prefix, iox_prefix=env["COFINET_IOX2_PREFIX"], timeout=5)
            probe = cc.Client.probe(prefix=prefix, iox_prefix=env["COFINET_IOX2_PREFIX"])
            self.assertTrue(probe.status().ready)
            with self.assertRaises(cc.ClientError):
                probe.register(np.zeros((3, 3), np.float32), np.zeros((3, 3), np.float32))
            probe.close()
            client.close()
        finally:
            service.terminate()
            service.wait(timeout=30)


class ServiceRestart(unittest.TestCase):
    """The service SIGKILLed and started again: a clear error within the timeout, then the same client
    works against the new service (the echo engine: the transform is the centroid shift)."""

    def setUp(self):
        require_service_bin(self)

    def test_a_killed_service_gives_a_clear_error_and_a_restarted_one_answers(self):
        prefix = f"pyrestart{os.getpid()}"
        env = dict(os.environ, COFINET_IOX2_PREFIX=f"pyrestart{os.getpid()}_")
        src = np.random.default_rng(1).uniform(-1, 1, (30, 3)).astype(np.float32)
        tgt = src + np.float32(0.25)
        first, client = start_service(prefix, env, "--engine", "echo")
        self.assertAlmostEqual(client.register(src, tgt).transform[0, 3], 0.25, places=5)
        first.kill()
        first.wait()
        t = time.monotonic()
        with self.assertRaises((cc.Timeout, cc.Disconnected, cc.ServiceNotRunning)) as e:
            client.register(src, tgt)
        self.assertLess(time.monotonic() - t, 0.8 + 0.5)
        self.assertIn(f"{prefix}/register/v{cc.PROTOCOL_VERSION}", str(e.exception))
        second, _ = start_service(prefix, env, "--engine", "echo")
        try:
            deadline = time.monotonic() + 10
            while True:
                try:
                    r = client.register(src, tgt)
                    break
                except cc.ClientError:
                    self.assertLess(time.monotonic(), deadline)
                    time.sleep(0.1)
            self.assertAlmostEqual(r.transform[0, 3], 0.25, places=5)
            self.assertTrue(client.status().ready)
        finally:
            second.terminate()
            second.wait(timeout=30)


if __name__ == "__main__":
    unittest.main()
