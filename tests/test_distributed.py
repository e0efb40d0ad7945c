"""plan_many / torch-gvimp dataset: shards, streaming to disk, resume, error isolation, Ray."""
import json
import os

import numpy as np
import pytest
import torch

import torch_gvimp as tg
from torch_gvimp import distributed
from torch_gvimp.distributed import dataset_main, load_results, plan_many

BOX = {"origin": [-5, -5], "shape": [40, 40], "cell_size": 0.25,
       "obstacles": [{"type": "box", "center": [0, 0], "size": [2, 2]}]}
BROKEN = 7


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    old = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(old)


def problems(n=20, broken=BROKEN):
    rng = np.random.default_rng(0)
    out = []
    for i in range(n):
        y0, y1 = (float(v) for v in rng.uniform(-2.0, 2.0, 2))
        out.append({"id": f"p{i}", "scene": BOX, "robot": {"name": "point2d", "radius": 0.5},
                    "start": [-4.0, round(y0, 3)], "goal": [4.0, round(y1, 3)],
                    "problem": {"n_states": 6, "sigma_obs": 0.02, "epsilon": 0.3, "total_time": 2.0},
                    "planner": {"iterations": 4, "quadrature": "gh3", "temperature": 1.0, "high_temperature": None}})
    if broken is not None:
        out[broken]["start"] = [1.0]                    # one coordinate for a 2-D robot
    return out


def direct(spec):
    """The same problem planned on its own, without plan_many."""
    from torch_gvimp import problem_file
    over = {"scene": spec["scene"], "robot": spec["robot"], "start": spec["start"], "goal": spec["goal"]}
    over.update({f"problem.{k}": v for k, v in spec["problem"].items()})
    over.update({f"planner.{k}": v for k, v in spec["planner"].items()})
    setup = problem_file.load(None, over, warn=False)
    with torch.no_grad():
        return setup.planner.solve(setup.problem)


def assert_same(recs_a, recs_b, atol=1e-9):
    assert [r["index"] for r in recs_a] == [r["index"] for r in recs_b]
    for a, b in zip(recs_a, recs_b):
        assert a["error"] == b["error"]
        if not a["error"]:
            assert np.allclose(a["mean"], b["mean"], atol=atol, rtol=0)
            assert np.allclose(a["cov"], b["cov"], atol=atol, rtol=0)
            assert a["collision_free"] == b["collision_free"]
            for k in ("prior", "collision", "entropy", "total"):
                assert abs(a["costs"][k] - b["costs"][k]) <= atol * (1 + abs(a["costs"][k]))


@pytest.fixture(scope="module")
def local_run():
    return plan_many(problems(), backend="local", shard_size=3)


def test_local_plan_many_equals_each_problem_planned_alone(local_run):
    probs = problems()
    recs = local_run.records
    assert [r["index"] for r in recs] == list(range(20)) and [r["id"] for r in recs] == [p["id"] for p in probs]
    assert set(local_run.errors) == {BROKEN} and "2 joints" in local_run.errors[BROKEN]
    for i in (0, 5, 13, 19):
        r = direct(probs[i])
        assert np.allclose(recs[i]["mean"], r.mean[0].numpy(), atol=1e-9, rtol=0)
        assert np.allclose(recs[i]["cov"], r.marginal_covariances[0].numpy(), atol=1e-9, rtol=0)
        assert abs(recs[i]["costs"]["total"] - float(r.costs["total"][0])) < 1e-8
        assert recs[i]["mean"].shape == (6, 4) and recs[i]["cov"].shape == (6, 4, 4)
    assert local_run.backend == "local" and local_run.plans_per_second > 0


def test_interrupted_run_resumes_without_recomputing_finished_shards(tmp_path, local_run):
    out = tmp_path / "run"
    seen = []

    def stop_after_three(info):
        seen.append(info["shard"])
        if len(seen) == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        plan_many(problems(), backend="local", shard_size=3, out=out, callback=stop_after_three)
    files = sorted(f for f in os.listdir(out) if f.startswith("shard-"))
    assert files == [f"shard-{s:05d}.npz" for s in seen]
    stamps = {f: os.stat(out / f).st_mtime_ns for f in files}
    with pytest.raises(ValueError, match="missing"):
        load_results(out)                               # incomplete run: says so
    (out / ".tmp-crash.npz").write_bytes(b"half a file")  # what a kill during a write leaves
    res = plan_many(problems(), backend="local", out=out)   # shard size from the manifest
    assert res.skipped == sorted(seen) and sorted(res.computed) == [s for s in range(7) if s not in seen]
    assert {f: os.stat(out / f).st_mtime_ns for f in files} == stamps
    recs = load_results(out)
    assert [r["index"] for r in recs] == list(range(20))      # every problem exactly once
    assert_same(recs, local_run.records)
    again = plan_many(problems(), backend="local", out=out)
    assert again.computed == [] and len(again.skipped) == 7
    summary = json.loads((out / "summary.json").read_text())
    assert summary["n_problems"] == 20 and list(summary["errors"]) == [str(BROKEN)]


def test_damaged_shard_is_recomputed_and_other_runs_are_refused(tmp_path):
    out = tmp_path / "run"
    probs = problems(6, broken=None)
    plan_many(probs, backend="local", shard_size=2, out=out)
    path = out / "shard-00001.npz"
    path.write_bytes(path.read_bytes()[:100])           # truncated
    res = plan_many(probs, backend="local", out=out)
    assert res.computed == [1] and res.skipped == [0, 2]
    assert len(load_results(out)) == 6
    changed = problems(6, broken=None)
    changed[0]["goal"] = [4.0, 0.0]
    with pytest.raises(ValueError, match="different run"):
        plan_many(changed, backend="local", out=out)


class FailsOnOne(tg.GVIPlanner):
    """A planner that raises whenever its batch holds the start y = 1.234."""

    def solve(self, problem, *args, **kw):
        if (problem.start_state[:, 1] == 1.234).any():
            raise RuntimeError("deliberate failure")
        return super().solve(problem, *args, **kw)


def test_a_problem_that_fails_in_the_solver_does_not_take_its_batch_with_it():
    probs = problems(7, broken=None)
    for p in probs[:6]:
        del p["planner"]                                  # these use the planner passed in
    probs[2]["start"] = [-4.0, 1.234]
    planner = FailsOnOne(temperature=1.0, high_temperature=None, iterations=3, quadrature=tg.GaussHermite(3))
    res = plan_many(probs, planner, backend="local", shard_size=7)          # one batch of 6, one of 1
    assert set(res.errors) == {2} and "deliberate failure" in res.errors[2]
    assert all(r["mean"].shape == (6, 4) for r in res.records if r["index"] != 2)
    # the planner passed in, with a problem's own planner entries on top (iterations 4)
    assert [r["iterations"] for r in res.records] == [3, 3, 0, 3, 3, 3, 4]


def test_dataset_main_writes_resumes_and_reports_errors(tmp_path, capsys):
    src = tmp_path / "problems.jsonl"
    lines = [json.dumps(p) for p in problems(5, broken=None)]
    lines.insert(2, "{not json")
    src.write_text("\n".join(lines) + "\n\n")
    out = tmp_path / "ds"
    assert dataset_main([str(src), "--out", str(out), "--workers", "1", "--backend", "local", "--shard-size", "2",
                         "--quiet"]) == 0
    err = capsys.readouterr().err
    assert "6 problems" in err and "1 failed" in err and "not valid JSON" in err
    recs = load_results(out)
    assert len(recs) == 6 and recs[2]["error"].startswith("ValueError: line 3: not valid JSON")
    assert sum(1 for r in recs if not r["error"]) == 5
    assert dataset_main([str(src), "--out", str(out), "--backend", "local", "--quiet"]) == 0
    assert "0 shard(s) planned, 3 already on disk" in capsys.readouterr().err
    assert dataset_main([str(tmp_path / "nope.jsonl"), "--out", str(out)]) == 2
    assert "not found" in capsys.readouterr().err
    assert dataset_main([str(src), "--out", str(out), "--workers", "0"]) == 2
    assert dataset_main([str(src)]) == 2                 # --out is required
    assert dataset_main([str(src), "--out", str(out), "--shard-size", "4", "--backend", "local"]) == 2
    assert "different run" in capsys.readouterr().err


# ---------------------------------------------------------------------------------------------
# Ray (the `distributed` extra)
# ---------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def ray_two_workers():
    ray = pytest.importorskip("ray", reason="ray is not installed: pip install -e '.[distributed]'")
    if ray.is_initialized():
        ray.shutdown()
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


def test_ray_two_workers_equal_single_process_resume_and_broken_problem(ray_two_workers, local_run, tmp_path):
    out = tmp_path / "ray"
    seen = []

    def stop_after_two(info):
        seen.append(info["shard"])
        if len(seen) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        plan_many(problems(), num_workers=2, backend="ray", shard_size=3, out=out, callback=stop_after_two)
    assert ray_two_workers.is_initialized()             # an outside Ray is left running
    stamps = {s: os.stat(out / f"shard-{s:05d}.npz").st_mtime_ns for s in seen}
    res = plan_many(problems(), num_workers=2, backend="ray", out=out)
    assert res.backend == "ray" and set(seen) <= set(res.skipped) and len(res.skipped) + len(res.computed) == 7
    assert set(res.computed).isdisjoint(seen)
    assert {s: os.stat(out / f"shard-{s:05d}.npz").st_mtime_ns for s in seen} == stamps
    recs = load_results(out)
    assert [r["index"] for r in recs] == list(range(20))
    assert set(res.errors) == {BROKEN}
    assert_same(recs, local_run.records)


def test_without_ray_the_same_api_runs_in_process(monkeypatch):
    monkeypatch.setattr(distributed, "_ray_available", lambda: False)
    res = plan_many(problems(4, broken=None), num_workers=2, shard_size=2)     # backend auto
    assert res.backend == "local" and len(res.records) == 4 and not res.errors
    with pytest.raises(ValueError, match="ray is not installed"):
        plan_many(problems(2, broken=None), backend="ray")


def test_an_interrupted_run_waits_for_its_cancelled_tasks():
    """On an outside cluster the tasks still running are cancelled and waited for (a cancellation
    still on its way would interrupt the next run's task on that worker); a finished one is skipped."""
    log = []

    class FakeRay:
        def cancel(self, ref):
            if ref == "done":
                raise ValueError("already finished")
            log.append(("cancel", ref))

        def wait(self, refs, num_returns, timeout):
            log.append(("wait", tuple(refs), num_returns, timeout))
            return refs, []
    distributed._cancel_and_wait(FakeRay(), ["a", "done", "b"])
    assert log == [("cancel", "a"), ("cancel", "b"), ("wait", ("a", "b"), 2, distributed.CANCEL_WAIT_S)]
    log.clear()
    distributed._cancel_and_wait(FakeRay(), ["done"])
    assert log == []


class FlakyRay:
    """A stand-in for the ray module whose tasks finish at once; a task raises while its shard
    still has failures left in ``fail``."""

    def __init__(self, fail):
        self.fail, self.submitted = dict(fail), []

    def submit(self, s):
        self.submitted.append(s)
        ref = (s, len(self.submitted))
        if self.fail.get(s, 0) > 0:
            self.fail[s] -= 1
            ref = ref + ("crash",)
        return ref

    def wait(self, refs, num_returns, timeout):
        return refs[:num_returns], refs[num_returns:]

    def get(self, ref):
        if ref[-1] == "crash":
            raise RuntimeError(f"TaskCancelledError: task of shard {ref[0]} was cancelled\ndetails")
        return [{"error": "", "shard_was": ref[0]}], "cpu"


def test_a_task_that_fails_itself_is_submitted_again_then_recorded():
    fake, done = FlakyRay({1: 1, 2: 5}), {}
    distributed._schedule(fake, fake.submit, [0, 1, 2], 2, {}, lambda s, recs, dev: done.update({s: (recs, dev)}),
                          lambda s, msg: [{"error": distributed.WORKER_FAILED + msg}])
    # shard 1 crashed once and its second task's records are kept; shard 2 crashed on every
    # attempt and records the first line of the error, after SHARD_ATTEMPTS tasks
    assert done[0] == ([{"error": "", "shard_was": 0}], "cpu") and done[1] == ([{"error": "", "shard_was": 1}], "cpu")
    assert done[2] == ([{"error": "worker failed: RuntimeError: TaskCancelledError: task of shard 2 was cancelled"}], "?")
    assert sorted(fake.submitted) == [0, 1, 1] + [2] * distributed.SHARD_ATTEMPTS


def test_a_shard_whose_worker_failed_is_computed_again_on_resume(tmp_path):
    out = tmp_path / "run"
    probs = problems(4, broken=None)
    first = plan_many(probs, backend="local", shard_size=2, out=out)
    path = str(out / "shard-00001.npz")
    meta, recs = distributed._read_shard(path)
    crashed = [{"error": distributed.WORKER_FAILED + "RuntimeError: lost", "id": r["id"]} for r in recs]
    distributed._atomic_save_npz(path, distributed._shard_arrays(1, [2, 3], crashed, meta["fingerprint"], {}))
    assert set(load_results(out, strict=False)[i]["error"] != "" for i in (2, 3)) == {True}
    res = plan_many(probs, backend="local", out=out)
    assert res.computed == [1] and res.skipped == [0] and not res.errors
    assert_same(load_results(out), first.records)
