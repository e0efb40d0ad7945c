"""Plan many problems: shards over Ray tasks (or one process), streamed to disk, resumable.

A problem is a JSON-serialisable mapping in the problem-file format (docs/problem-format.md)::

    {"id": "p7", "scene": "narrow_gap", "robot": "point2d", "start": [-3, -7], "goal": [3, 18],
     "problem": {"n_states": 15, "sigma_obs": 0.0055}, "planner": {"iterations": 15}, "seeds": 1}

(``scene`` a shipped name or an inline mapping ``{origin, shape, cell_size, obstacles: [...]}``;
``robot`` defaults to the scene's). :func:`plan_many` splits the list into shards of
``shard_size`` consecutive problems; each shard is one task that builds its problems, batches the
ones that share robot, scene and settings into one :class:`~torch_gvimp.Problem`, and solves them
together on its own CPU (or GPU). With ``out`` set, each finished shard is written to
``out/shard-XXXXX.npz`` atomically (temporary file + ``os.replace``) as soon as it arrives, and a
rerun with the same inputs skips the shards already on disk (resume after an interruption).
A problem that fails (bad settings, a solver error, a non-finite result) gets its error message
recorded; the rest of its shard goes on. A Ray task that fails itself (a crashed worker, a
cancellation from an interrupted run still on its way) is submitted once more; if it fails again
its problems record ``"worker failed: ..."``, and a resumed run computes that shard again.

Ray is optional (``pip install -e ".[distributed]"``); without it, or with ``backend="local"``,
the same shards run one after the other in this process.

Per problem, a record (dict) holds: ``index`` (position in the input), ``id``, ``error`` ("" when
it succeeded), ``mean`` (N, D), ``cov`` (N, D, D) marginal covariance blocks Σ[i, i], ``costs``
(dict of floats: prior, collision, entropy, total, ...), ``collision_free``, ``converged``,
``iterations``, ``seeds`` and ``best_seed`` (the seed with the lowest total objective is kept).
"""
from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field

import numpy as np

__all__ = ["PlanManyResult", "dataset_main", "load_results", "plan_many", "read_problems", "solve_shard"]

_FORMAT = "torch_gvimp.plan_many/1"
_SHARD = "shard-{:05d}.npz"
_TOP_KEYS = ("id", "robot", "scene", "start", "goal", "pair", "problem", "settings", "planner", "seeds", "seed",
             "dtype", "device")


# ---------------------------------------------------------------------------------------------
# problems in, problems built
# ---------------------------------------------------------------------------------------------

def read_problems(path) -> list[dict]:
    """Problems of a JSONL file: one JSON object per non-blank line (``#`` lines are comments).

    A line that is not a JSON object becomes ``{"_error": "line k: ..."}``, so that it is
    recorded as a failed problem and every line keeps its place."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"problem file not found: {path}")
    out = []
    with open(path, encoding="utf-8") as fh:
        for k, line in enumerate(fh, 1):
            text = line.strip()
            if not text or text.startswith("#"):
                continue
            try:
                obj = json.loads(text)
            except json.JSONDecodeError as err:
                out.append({"_error": f"line {k}: not valid JSON ({err.msg} at column {err.colno})", "id": f"line{k}"})
                continue
            if not isinstance(obj, dict):
                out.append({"_error": f"line {k}: expected a JSON object, got {type(obj).__name__}", "id": f"line{k}"})
                continue
            obj.setdefault("id", f"line{k}")
            out.append(obj)
    return out


def _overrides(spec: dict, device: str) -> dict:
    """Flat problem-file overrides (problem_file.load) of one problem mapping."""
    unknown = [k for k in spec if k not in _TOP_KEYS]
    if unknown:
        raise ValueError(f"unknown key(s) {unknown}; a problem has {', '.join(_TOP_KEYS)}")
    over = {}
    for k in ("robot", "scene", "start", "goal", "pair", "seeds", "seed", "dtype"):
        if k in spec:
            over[k] = spec[k]
    over["device"] = spec.get("device", device)
    over["strategy"] = "plain"         # one batch of many problems: the plain batched solve (seeds default 1)
    for group in ("problem", "settings"):
        sub = spec.get(group, {}) or {}
        if not isinstance(sub, dict):
            raise ValueError(f"{group} must be a mapping of Problem settings, got {sub!r}")
        for k, v in sub.items():
            over[f"problem.{k}"] = v
    sub = spec.get("planner", {}) or {}
    if not isinstance(sub, dict):
        raise ValueError(f"planner must be a mapping of planner settings, got {sub!r}")
    for k, v in sub.items():
        over[f"planner.{k}"] = v
    return over


def _build(spec: dict, planner, device: str, sdf_cache: dict):
    """(setup, planner) of one problem mapping; raises on any bad entry."""
    from . import problem_file

    if "_error" in spec:
        raise ValueError(spec["_error"])
    over = _overrides(spec, device)
    if planner is not None:
        own = {k.split(".", 1)[1]: v for k, v in over.items() if k.startswith("planner.")}
        over = {k: v for k, v in over.items() if not k.startswith("planner.")}
    setup = problem_file.load(None, over, warn=False)
    key = json.dumps(setup.spec["scene"], sort_keys=True)
    cached = sdf_cache.get(key)
    if cached is None:
        sdf_cache[key] = setup.scene.sdf
    if planner is not None:
        fields = {f.name for f in dataclasses.fields(planner)}
        bad = [k for k in own if k not in fields]
        if bad:
            raise ValueError(f"unknown planner setting(s) {bad} for {type(planner).__name__}")
        pl = dataclasses.replace(planner, **own) if own else planner
    else:
        pl = setup.planner
    return setup, pl, (sdf_cache[key] if cached is None else cached)


def _group_key(setup, planner) -> str:
    s = setup.spec
    keep = {k: s[k] for k in ("robot", "scene", "problem", "seeds", "dtype", "device")}
    keep["planner"] = repr(planner)
    return json.dumps(keep, sort_keys=True, default=str)


def _device_name(device: str) -> str:
    import torch
    if device in (None, "auto"):
        return "cuda" if torch.cuda.is_available() else "cpu"
    return device


# ---------------------------------------------------------------------------------------------
# one shard
# ---------------------------------------------------------------------------------------------

def _error_text(err: BaseException) -> str:
    text = f"{type(err).__name__}: {err}"
    return text if len(text) < 2000 else text[:2000] + " ..."


def _solve_group(members, planner, robot, sdf):
    """Solve problems that share robot, SDF and settings as one batch: {local index: record}."""
    import torch

    from .problem import Problem

    s0 = members[0][1]
    dtype, device = s0.dtype, s0.device
    starts = torch.stack([m[1].problem.start_state[0] for m in members])
    goals = torch.stack([m[1].problem.goal_state[0] for m in members])
    kw = dict(s0.spec["problem"])
    problem = Problem(robot, sdf, starts, goals, dtype=dtype, device=device, warn_collisions=False, **kw)
    K = s0.seeds
    if K > 1:
        init = torch.cat([m[1].initial_means().to(dtype=dtype, device=device) for m in members])
        result = planner.solve(problem, init_mean=init)
    else:
        result = planner.solve(problem)
    B = len(members)
    total = result.costs["total"].detach().reshape(B, K)
    safe = torch.where(torch.isfinite(total), total, torch.full_like(total, math.inf))
    best = safe.argmin(-1)
    out = {}
    cf = result.collision_free.reshape(B, K)
    conv = result.converged.reshape(B, K)
    mean = result.mean.detach().reshape(B, K, *result.mean.shape[1:])
    cov = result.marginal_covariances.detach().reshape(B, K, *result.marginal_covariances.shape[1:])
    for b, (j, _setup) in enumerate(members):
        k = int(best[b])
        rec = {"mean": mean[b, k].double().cpu().numpy(), "cov": cov[b, k].double().cpu().numpy(),
               "costs": {name: float(v.detach().reshape(B, K)[b, k]) for name, v in result.costs.items()},
               "collision_free": bool(cf[b, k]), "converged": bool(conv[b, k]), "iterations": int(result.iterations),
               "seeds": K, "best_seed": k, "error": ""}
        if not (np.isfinite(rec["mean"]).all() and np.isfinite(rec["cov"]).all() and math.isfinite(rec["costs"]["total"])):
            rec = {"error": "non-finite result (NaN or inf in the mean, covariances or objective)"}
        out[j] = rec
    return out


def solve_shard(problems: list[dict], planner=None, device: str = "auto", threads: int | None = None) -> list[dict]:
    """Plan one shard of problem mappings; returns one record per problem (in order).

    Problems that share robot, scene, settings and planner are solved as one batch; if the batch
    raises, its problems are retried one by one, so one bad problem only fails itself.

    Args:
        problems: problem mappings (see the module docstring).
        planner: a GVIPlanner / GPMP2 for every problem (each problem's ``planner`` entries
            override its fields); None: each problem's own (scene suggestions + its entries).
        device: "auto" (CUDA when available), "cpu" or "cuda[:k]"; a problem's ``device`` wins.
        threads: torch intra-op threads for this shard (None: leave as is).
    """
    import torch

    if threads is not None:
        torch.set_num_threads(max(1, int(threads)))
    t0 = time.perf_counter()
    dev = _device_name(device)
    records: list[dict | None] = [None] * len(problems)
    built, sdf_cache = {}, {}
    for j, spec in enumerate(problems):
        try:
            setup, pl, sdf = _build(spec, planner, dev, sdf_cache)
            built.setdefault(_group_key(setup, pl), []).append((j, setup, pl, sdf))
        except Exception as err:  # a bad problem is recorded, never fatal
            records[j] = {"error": _error_text(err)}
    for members in built.values():
        pl, robot, sdf = members[0][2], members[0][1].robot, members[0][3]
        pairs = [(j, s) for j, s, _, _ in members]
        try:
            with torch.no_grad():
                res = _solve_group(pairs, pl, robot, sdf)
        except Exception:
            res = {}
            for j, s, pl_j, sdf_j in members:
                try:
                    with torch.no_grad():
                        res.update(_solve_group([(j, s)], pl_j, s.robot, sdf_j))
                except Exception as err:
                    res[j] = {"error": _error_text(err)}
        for j, rec in res.items():
            records[j] = rec
    wall = time.perf_counter() - t0
    for j, rec in enumerate(records):
        rec.setdefault("error", "")
        rec["id"] = str(problems[j].get("id", "")) if isinstance(problems[j], dict) else ""
        rec["wall_time"] = wall / max(len(problems), 1)
    return records


# ---------------------------------------------------------------------------------------------
# shard files
# ---------------------------------------------------------------------------------------------

#: what a record holds for a problem that failed (and before the solver fills it in)
_RECORD_DEFAULTS = {"error": "", "collision_free": False, "converged": False, "iterations": 0, "seeds": 0,
                    "best_seed": -1, "wall_time": 0.0}


def _fingerprint(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:32]


def _atomic_save_npz(path: str, arrays: dict):
    from .files import atomic_write
    atomic_write(path, lambda fh: np.savez(fh, **arrays))


def _atomic_write_text(path: str, text: str):
    from .files import atomic_write
    atomic_write(path, lambda fh: fh.write(text.encode("utf-8")))


def _shard_arrays(shard: int, indices: list[int], records: list[dict], fingerprint: str, meta: dict) -> dict:
    m = len(records)
    names = sorted({k for r in records for k in r.get("costs", {})})
    arrays = {
        "index": np.asarray(indices, dtype=np.int64),
        "id": np.asarray([r.get("id", "") for r in records], dtype=np.str_),
        "error": np.asarray([r.get("error", "") for r in records], dtype=np.str_),
        "collision_free": np.asarray([bool(r.get("collision_free", False)) for r in records]),
        "converged": np.asarray([bool(r.get("converged", False)) for r in records]),
        "iterations": np.asarray([int(r.get("iterations", 0)) for r in records], dtype=np.int64),
        "seeds": np.asarray([int(r.get("seeds", 0)) for r in records], dtype=np.int64),
        "best_seed": np.asarray([int(r.get("best_seed", -1)) for r in records], dtype=np.int64),
        "wall_time": np.asarray([float(r.get("wall_time", 0.0)) for r in records]),
        "cost_names": np.asarray(names, dtype=np.str_),
        "meta": np.asarray(json.dumps({"format": _FORMAT, "shard": shard, "count": m, "fingerprint": fingerprint, **meta})),
    }
    for name in names:
        arrays["costs." + name] = np.asarray([r.get("costs", {}).get(name, np.nan) for r in records], dtype=np.float64)
    for j, r in enumerate(records):
        if not r.get("error") and "mean" in r:
            arrays[f"mean.{j}"] = np.asarray(r["mean"], dtype=np.float64)
            arrays[f"cov.{j}"] = np.asarray(r["cov"], dtype=np.float64)
    return arrays


def _read_shard(path: str) -> tuple[dict, list[dict]]:
    """(meta, records) of a shard file; raises ValueError if it is not a complete shard."""
    try:
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            if meta.get("format") != _FORMAT:
                raise ValueError(f"{path}: not a plan_many shard (format {meta.get('format')!r})")
            m = int(meta["count"])
            idx, ids, err = data["index"], data["id"], data["error"]
            if not (len(idx) == len(ids) == len(err) == m):
                raise ValueError(f"{path}: incomplete shard ({len(idx)} of {m} problems)")
            names = [str(n) for n in data["cost_names"]]
            costs = {n: data["costs." + n] for n in names}
            out = []
            for j in range(m):
                rec = {"index": int(idx[j]), "id": str(ids[j]), "error": str(err[j]),
                       "collision_free": bool(data["collision_free"][j]), "converged": bool(data["converged"][j]),
                       "iterations": int(data["iterations"][j]), "seeds": int(data["seeds"][j]),
                       "best_seed": int(data["best_seed"][j]), "wall_time": float(data["wall_time"][j]),
                       "shard": int(meta["shard"])}
                if not rec["error"]:
                    if f"mean.{j}" not in data.files:
                        raise ValueError(f"{path}: problem {rec['index']} has no mean")
                    rec["mean"], rec["cov"] = data[f"mean.{j}"], data[f"cov.{j}"]
                    rec["costs"] = {n: float(c[j]) for n, c in costs.items() if np.isfinite(c[j])}
                out.append(rec)
    except (OSError, KeyError, EOFError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: unreadable shard ({type(exc).__name__}: {exc})") from None
    except ValueError:
        raise
    except Exception as exc:  # zipfile.BadZipFile and friends from a truncated file
        raise ValueError(f"{path}: unreadable shard ({type(exc).__name__}: {exc})") from None
    return meta, out


def load_results(out_dir, *, strict: bool = True) -> list[dict]:
    """All records of a plan_many output folder, ordered by problem index.

    strict: raise ValueError when the manifest's problems are not each present exactly once
    (a run that is still incomplete)."""
    out_dir = os.fspath(out_dir)
    man_path = os.path.join(out_dir, "manifest.json")
    if not os.path.isfile(man_path):
        raise FileNotFoundError(f"{out_dir} has no manifest.json: not a plan_many output folder")
    with open(man_path, encoding="utf-8") as fh:
        manifest = json.load(fh)
    records = []
    for s in range(manifest["n_shards"]):
        path = os.path.join(out_dir, _SHARD.format(s))
        if not os.path.exists(path):
            if strict:
                raise ValueError(f"{out_dir}: shard {s} is missing (run incomplete; rerun to resume)")
            continue
        records.extend(_read_shard(path)[1])
    records.sort(key=lambda r: r["index"])
    if strict:
        idx = [r["index"] for r in records]
        if idx != list(range(manifest["n_problems"])):
            raise ValueError(f"{out_dir}: expected problems 0..{manifest['n_problems'] - 1} once each, "
                             f"found {len(idx)} records")
    return records


# ---------------------------------------------------------------------------------------------
# the driver
# ---------------------------------------------------------------------------------------------

@dataclass
class PlanManyResult:
    """What :func:`plan_many` did.

    records: one dict per problem, ordered by index (see the module docstring); computed /
    skipped: shard numbers solved in this run / found complete on disk; wall_time: seconds of
    this run; plans_per_second: problems solved in this run per second of planning (skipped ones
    and the start of a local Ray excluded);
    backend: "ray" or "local"; out: the output folder or None."""

    records: list
    computed: list = field(default_factory=list)
    skipped: list = field(default_factory=list)
    wall_time: float = 0.0
    plans_per_second: float = 0.0
    backend: str = "local"
    out: str | None = None

    @property
    def errors(self) -> dict:
        """index → error message of the problems that failed."""
        return {r["index"]: r["error"] for r in self.records if r.get("error")}


def _planner_fingerprint(planner):
    if planner is None:
        return None
    return {"type": type(planner).__name__, "repr": repr(planner)}


def _ray_available() -> bool:
    try:
        import ray  # noqa: F401
    except ImportError:
        return False
    return True


def _default_shard_size(n: int, workers: int) -> int:
    return max(1, min(64, math.ceil(n / max(1, 4 * workers))))


def _progress_bar(enabled, total, initial):
    if not enabled:
        return None
    from tqdm.auto import tqdm
    return tqdm(total=total, initial=initial, desc="plan_many", unit="problem", file=sys.stderr)


def plan_many(problems, planner=None, num_workers: int = 1, address: str | None = None, *, out=None,
              shard_size: int | None = None, device: str = "auto", backend: str = "auto",
              gpus_per_worker: float | None = None, threads_per_worker: int = 1, progress: bool = False,
              callback=None) -> PlanManyResult:
    """Plan a list of problems in shards, on Ray tasks when available, streaming shards to disk.

    Args:
        problems: list of problem mappings (JSON-serialisable, see the module docstring), or the
            path of a JSONL file of them.
        planner: a GVIPlanner / GPMP2 for every problem (per-problem ``planner`` entries override
            its fields), or None for each problem's own settings.
        num_workers: Ray tasks in flight at once (each plans one shard, batched, on one CPU, or
            on ``gpus_per_worker`` of a GPU).
        address: Ray cluster address (e.g. "ray://host:10001" or "auto"); None: an already
            initialised Ray, else a local one with ``num_workers`` CPUs.
        out: output folder: shards are written there as they finish, with ``manifest.json``; a
            rerun with the same problems, planner and shard size skips the shards already
            written. None: results in memory only.
        shard_size: problems per shard (default: ~4 shards per worker, at most 64 problems;
            on resume the stored size).
        device: "auto" (CUDA in the worker when it has one), "cpu" or "cuda".
        backend: "auto" (Ray when installed, else local), "ray" or "local" (one process).
        gpus_per_worker: GPUs reserved per Ray task (default: 1 if this machine has CUDA and
            device is not "cpu", else 0).
        threads_per_worker: torch threads per task.
        progress: tqdm bar on stderr.
        callback: called as ``callback(info)`` after each shard, info a dict (shard, done_shards,
            n_shards, done_problems, n_problems, errors, elapsed); an exception it raises stops
            the run (the shards written so far stay, so the next run resumes).
    Returns:
        :class:`PlanManyResult`.

    Example:
        >>> from torch_gvimp.distributed import plan_many
        >>> box = {"origin": [-5, -5], "shape": [40, 40], "cell_size": 0.25,
        ...        "obstacles": [{"type": "box", "center": [0, 0], "size": [2, 2]}]}
        >>> probs = [{"scene": box, "robot": {"name": "point2d", "radius": 0.5}, "start": [-4, y],
        ...           "goal": [4, -y], "problem": {"n_states": 6}, "planner": {"iterations": 3}}
        ...          for y in (0.5, 1.0, 1.5)]
        >>> res = plan_many(probs, backend="local", shard_size=2)
        >>> [r["mean"].shape for r in res.records], res.errors
        ([(6, 4), (6, 4), (6, 4)], {})
    """
    t_start = time.perf_counter()
    if isinstance(problems, (str, os.PathLike)):
        problems = read_problems(problems)
    problems = list(problems)
    if not isinstance(num_workers, int) or isinstance(num_workers, bool) or num_workers < 1:
        raise ValueError(f"num_workers must be an integer >= 1, got {num_workers!r}")
    if backend not in ("auto", "ray", "local"):
        raise ValueError(f"backend must be 'auto', 'ray' or 'local', got {backend!r}")
    if backend == "ray" and not _ray_available():
        raise ValueError("backend='ray' but ray is not installed: pip install -e \".[distributed]\" (or use backend='local')")
    use_ray = backend == "ray" or (backend == "auto" and _ray_available() and (num_workers > 1 or address is not None))
    try:
        json.dumps(problems)
    except (TypeError, ValueError) as err:
        raise ValueError(f"problems must be JSON-serialisable mappings ({err})") from None
    n = len(problems)

    manifest = None
    if out is not None:
        out = os.fspath(out)
        os.makedirs(out, exist_ok=True)
        man_path = os.path.join(out, "manifest.json")
        if os.path.isfile(man_path):
            with open(man_path, encoding="utf-8") as fh:
                manifest = json.load(fh)
            if shard_size is None:
                shard_size = int(manifest.get("shard_size", 0)) or None
    if shard_size is None:
        shard_size = _default_shard_size(n, num_workers)
    if not isinstance(shard_size, int) or shard_size < 1:
        raise ValueError(f"shard_size must be an integer >= 1, got {shard_size!r}")
    shards = [list(range(s, min(n, s + shard_size))) for s in range(0, n, shard_size)]
    shard_fp = [_fingerprint([problems[i] for i in idx] + [_planner_fingerprint(planner)]) for idx in shards]
    run_fp = _fingerprint({"shards": shard_fp, "n": n, "shard_size": shard_size})
    if out is not None:
        if manifest is not None and manifest.get("fingerprint") != run_fp:
            raise ValueError(f"{out} holds the results of a different run (other problems, planner or shard size: "
                             f"stored shard_size {manifest.get('shard_size')}, {manifest.get('n_problems')} problems); "
                             "use a new output folder, or delete this one to start over")
        if manifest is None:
            manifest = {"format": _FORMAT, "n_problems": n, "shard_size": shard_size, "n_shards": len(shards),
                        "fingerprint": run_fp, "shard_fingerprints": shard_fp, "planner": _planner_fingerprint(planner),
                        "created": time.strftime("%Y-%m-%dT%H:%M:%S")}
            _atomic_write_text(os.path.join(out, "manifest.json"), json.dumps(manifest, indent=1))

    results: dict[int, list[dict]] = {}
    skipped = []
    if out is not None:
        for s, idx in enumerate(shards):
            path = os.path.join(out, _SHARD.format(s))
            if not os.path.exists(path):
                continue
            try:
                meta, recs = _read_shard(path)
            except ValueError:
                continue                                      # damaged: recompute it
            crashed = all(str(r.get("error", "")).startswith(WORKER_FAILED) for r in recs)
            if meta.get("fingerprint") == shard_fp[s] and [r["index"] for r in recs] == idx and not crashed:
                results[s] = recs
                skipped.append(s)
    todo = [s for s in range(len(shards)) if s not in results]

    done_problems = sum(len(shards[s]) for s in skipped)
    bar = _progress_bar(progress, n, done_problems)
    computed: list[int] = []
    n_errors = [sum(1 for s in skipped for r in results[s] if r.get("error"))]
    t_run = time.perf_counter()

    def finish(s, recs, wall_dev):
        nonlocal done_problems
        for i, r in zip(shards[s], recs):
            r["index"], r["shard"] = i, s
            if not r.get("id"):
                r["id"] = str(i)
            for k, v in _RECORD_DEFAULTS.items():
                r.setdefault(k, v)
        if out is not None:
            meta = {"device": wall_dev, "written": time.strftime("%Y-%m-%dT%H:%M:%S")}
            _atomic_save_npz(os.path.join(out, _SHARD.format(s)), _shard_arrays(s, shards[s], recs, shard_fp[s], meta))
        results[s] = recs
        computed.append(s)
        done_problems += len(recs)
        n_errors[0] += sum(1 for r in recs if r.get("error"))
        if bar is not None:
            bar.update(len(recs))
            bar.set_postfix(shards=f"{len(results)}/{len(shards)}", errors=n_errors[0])
        if callback is not None:
            callback({"shard": s, "done_shards": len(results), "n_shards": len(shards), "done_problems": done_problems,
                      "n_problems": n, "errors": n_errors[0], "elapsed": time.perf_counter() - t_start})

    dev = device
    startup = [0.0]                  # seconds spent starting Ray (not counted in plans_per_second)
    try:
        if use_ray and todo:
            _run_ray(todo, shards, problems, planner, num_workers, address, dev, gpus_per_worker, threads_per_worker,
                     finish, startup)
        else:
            for s in todo:
                recs = solve_shard([problems[i] for i in shards[s]], planner, dev)
                finish(s, recs, _device_name(dev))
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - t_start
    records = [r for s in sorted(results) for r in results[s]]
    records.sort(key=lambda r: r["index"])
    solved = sum(len(shards[s]) for s in computed)
    run_time = time.perf_counter() - t_run - startup[0]
    if out is not None:
        summary = {"n_problems": n, "n_shards": len(shards), "computed_shards": len(computed), "skipped_shards": len(skipped),
                   "errors": {str(r["index"]): r["error"] for r in records if r.get("error")},
                   "collision_free": int(sum(bool(r.get("collision_free")) for r in records)),
                   "wall_time": wall, "plans_per_second": solved / run_time if run_time > 0 and solved else 0.0,
                   "ray_startup_s": startup[0], "backend": "ray" if use_ray else "local", "workers": num_workers}
        _atomic_write_text(os.path.join(out, "summary.json"), json.dumps(summary, indent=1))
    return PlanManyResult(records, sorted(computed), sorted(skipped), wall,
                          solved / run_time if run_time > 0 and solved else 0.0, "ray" if use_ray else "local", out)


#: the SIGTERM handler of a running ``torch-gvimp dataset`` (re-installed after ray.init)
_CLI_SIGTERM = None


def _run_ray(todo, shards, problems, planner, num_workers, address, device, gpus_per_worker, threads, finish, startup):
    import ray
    import torch

    started = False
    t0 = time.perf_counter()
    if address is not None and not ray.is_initialized():
        ray.init(address=address, ignore_reinit_error=True, log_to_driver=False)
        started = True
    elif not ray.is_initialized():
        ray.init(num_cpus=num_workers, include_dashboard=False, ignore_reinit_error=True, log_to_driver=False)
        started = True
    if started and _CLI_SIGTERM is not None:
        import signal                # ray.init installs its own SIGTERM handler; the CLI wants a clean stop
        signal.signal(signal.SIGTERM, _CLI_SIGTERM)
    startup[0] = time.perf_counter() - t0
    if gpus_per_worker is None:
        gpus_per_worker = 1 if (device != "cpu" and torch.cuda.is_available()) else 0
    remote = ray.remote(_remote_shard).options(num_cpus=max(1, threads), num_gpus=gpus_per_worker, max_retries=1)
    pending: dict = {}
    try:
        _schedule(ray, lambda s: remote.remote([problems[i] for i in shards[s]], planner, device, threads),
                  todo, num_workers, pending, finish,
                  lambda s, msg: [{"error": f"{WORKER_FAILED}{msg}", "id": str(problems[i].get("id", ""))}
                                  for i in shards[s]])
    except BaseException:
        if not started:              # an outside cluster: stop our tasks (ray.shutdown below does it otherwise)
            _cancel_and_wait(ray, list(pending))
        raise
    finally:
        if started:
            ray.shutdown()


#: times a shard is submitted before a failure of the task itself (not of one of its problems,
#: which is recorded in the shard) is recorded for every problem of the shard
SHARD_ATTEMPTS = 2
#: the start of the error recorded for the problems of a shard whose task failed SHARD_ATTEMPTS times;
#: such a shard is computed again when the run is resumed
WORKER_FAILED = "worker failed: "


def _schedule(ray, submit, todo, num_workers, pending, finish, failed_records) -> None:
    """Run the shards ``todo`` as Ray tasks, at most ``num_workers`` at once, calling
    ``finish(s, recs, device)`` as each ends. ``submit(s)`` starts shard s and returns its
    ObjectRef; ``pending`` (ref → shard) holds the running ones, so that a caller interrupted
    can cancel them. A task that raises (a worker that crashed, a cancellation of an interrupted
    run still on its way to the worker) is submitted again, up to :data:`SHARD_ATTEMPTS` times in
    all; then ``failed_records(s, message)`` are its records."""
    queue, attempts = list(todo), {}
    while queue or pending:
        while queue and len(pending) < num_workers:
            s = queue.pop(0)
            attempts[s] = attempts.get(s, 0) + 1
            pending[submit(s)] = s
        # a timeout, so that Ctrl-C / SIGTERM are handled while tasks run (ray.wait blocks in C++)
        ready, _ = ray.wait(list(pending), num_returns=1, timeout=0.5)
        for ref in ready:
            s = pending.pop(ref)
            try:
                recs, dev = ray.get(ref)
            except Exception as err:     # the task itself died, not one of its problems
                if attempts[s] < SHARD_ATTEMPTS:
                    queue.insert(0, s)
                    continue
                recs, dev = failed_records(s, _error_text(err).splitlines()[0]), "?"
            finish(s, recs, dev)


#: seconds an interrupted run waits for its cancelled tasks to end on an outside cluster
CANCEL_WAIT_S = 20.0


def _cancel_and_wait(ray, refs) -> None:
    """Cancel our tasks on an outside cluster and wait (at most :data:`CANCEL_WAIT_S`) until they
    have ended: a cancellation is delivered to the worker asynchronously, and one still on its way
    when a resumed run's task lands on the same worker interrupts that task instead."""
    cancelled = []
    for ref in refs:
        try:
            ray.cancel(ref)
            cancelled.append(ref)
        except Exception:            # already finished
            pass
    if cancelled:
        try:
            ray.wait(cancelled, num_returns=len(cancelled), timeout=CANCEL_WAIT_S)
        except Exception:            # the cluster went away meanwhile: nothing left to wait for
            pass


def _remote_shard(problems, planner, device, threads):
    recs = solve_shard(problems, planner, device, threads)
    return recs, _device_name(device)


# ---------------------------------------------------------------------------------------------
# command line: torch-gvimp dataset problems.jsonl --out DIR --workers K [--address ray://...]
# ---------------------------------------------------------------------------------------------

def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="torch-gvimp dataset",
        description="Plan every problem of a JSONL file (one problem mapping per line, problem-file format), "
                    "in shards over Ray workers (or this process without Ray), writing one .npz per shard to "
                    "--out as shards finish. Rerun the same command to resume an interrupted run.")
    p.add_argument("problems", help="JSONL file: one JSON object per line (scene, robot, start, goal, problem, planner, ...)")
    p.add_argument("--out", required=True, help="output folder (shard-XXXXX.npz, manifest.json, summary.json)")
    p.add_argument("--workers", type=int, default=1, help="parallel shard tasks (Ray workers), default 1")
    p.add_argument("--address", default=None, help="Ray cluster address, e.g. ray://host:10001 or auto")
    p.add_argument("--shard-size", type=int, default=None, help="problems per shard (default ~4 shards per worker, <= 64)")
    p.add_argument("--device", default="auto", help="auto (CUDA when the worker has one), cpu or cuda")
    p.add_argument("--backend", default="auto", choices=("auto", "ray", "local"), help="auto: Ray when installed")
    p.add_argument("--gpus-per-worker", type=float, default=None, help="GPUs per Ray task (default 1 with CUDA, else 0)")
    p.add_argument("--threads", type=int, default=1, help="torch threads per worker (default 1)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def dataset_main(argv=None) -> int:
    """``torch-gvimp dataset``: returns the exit code (0 done, 2 bad input, 130 interrupted)."""
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:          # argparse prints its own message
        return 0 if exc.code == 0 else 2
    import signal

    global _CLI_SIGTERM

    def on_term(signum, frame):      # a polite kill ends like Ctrl-C: the shards written stay, Ray shuts down
        raise KeyboardInterrupt
    try:
        old_term = signal.signal(signal.SIGTERM, on_term)
        _CLI_SIGTERM = on_term
    except ValueError:               # not the main thread
        old_term = None
    try:
        return _dataset(args)
    finally:
        _CLI_SIGTERM = None
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)


def _dataset(args) -> int:
    try:
        if args.workers < 1:
            raise ValueError(f"--workers must be >= 1, got {args.workers}")
        if args.shard_size is not None and args.shard_size < 1:
            raise ValueError(f"--shard-size must be >= 1, got {args.shard_size}")
        if args.threads < 1:
            raise ValueError(f"--threads must be >= 1, got {args.threads}")
        if args.address is not None and not _ray_available():
            raise ValueError("--address needs Ray: pip install -e \".[distributed]\"")
        problems = read_problems(args.problems)
        if not problems:
            raise ValueError(f"{args.problems} holds no problems (one JSON object per line)")
        dev = args.device.strip().lower()
        if dev not in ("auto", "cpu") and not dev.startswith("cuda"):
            raise ValueError(f"--device must be auto, cpu or cuda, got {args.device!r}")
        print(f"{len(problems)} problems from {args.problems} -> {args.out} "
              f"({args.workers} worker(s), backend {args.backend})", file=sys.stderr)
        res = plan_many(problems, None, args.workers, args.address, out=args.out, shard_size=args.shard_size,
                        device=dev, backend=args.backend, gpus_per_worker=args.gpus_per_worker,
                        threads_per_worker=args.threads, progress=not args.quiet)
    except KeyboardInterrupt:
        print(f"interrupted: the shards written so far are kept in {args.out}; rerun the same command to resume",
              file=sys.stderr)
        return 130
    except (ValueError, FileNotFoundError, OSError) as err:
        print(f"torch-gvimp dataset: error: {err}", file=sys.stderr)
        return 2
    n_err = len(res.errors)
    print(f"done: {len(res.records)} problems, {len(res.computed)} shard(s) planned, {len(res.skipped)} already on disk, "
          f"{n_err} failed, {res.plans_per_second:.2f} plans/s ({res.backend}) -> {args.out}", file=sys.stderr)
    for i, msg in list(res.errors.items())[:5]:
        print(f"  problem {i}: {msg}", file=sys.stderr)
    if n_err > 5:
        print(f"  ... {n_err - 5} more in {os.path.join(args.out, 'summary.json')}", file=sys.stderr)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(dataset_main())
