"""Dataset generation on Ray (Sec. IV-B at scale): one task per object, sharded, resumable.

Layout of a dataset folder DIR::

    DIR/manifest.json          format, label config, split definition, one record per object:
                               {spec, split, family, status: done | failed, reason, shard,
                                sha256, n_grasps, n_labels, n_optimal, n_held, times}
    DIR/labels/<object_id>.npz one compressed label shard per object (``labels.LABEL_FIELDS``)

Label shard format (``pack_label_shard`` / ``load_shard``). Version 2 (what ``pack_label_shard``
writes) is an npz of a few members: ``meta`` (UTF-8 JSON: the version, every text field, and
for each numeric field its dtype, shape and offset), and one flat array per numeric dtype
(``data_f8``, ``data_i4``, ``data_b1``) holding those fields concatenated. Version 1 (ds_v1, ds_v2
and ds_v3 until ``data migrate``) stored every field as its own npz member, text as numpy's
UTF-32 strings: 29 members each paying a zip and npy header, and four bytes per character of
the sampler's grasps as JSON. Version 2 holds the same arrays (``load_shard`` returns them with
the same dtypes, shapes and values, bit for bit) in 69 % of the bytes (ds_v3's 1496 shards:
38.3 -> 26.3 MB; byte-shuffling the floats before deflate gained only 0.6 % more on 131 shards,
so it is not done). Reading accepts both versions; ``migrate`` rewrites version 1 as 2.

Engine: Ray core (``tmd_torque.parallel.RayExecutor``): a local instance with ``workers`` CPUs
(default: all cores), or ``address`` ("auto" or "ray://host:port") joins an existing cluster
unchanged (the package is shipped to the workers). One task =
one object (``labels.label_object``), retried by Ray if its worker dies (``max_retries``); the
task returns the shard's bytes and only the driver writes files, so workers need no shared file
system.

Reliability:
* every shard is written atomically (temp file + rename, ``tmd_torque.atomic``) as it arrives;
  the manifest is rewritten atomically at most every ``MANIFEST_INTERVAL_S`` seconds and at the
  end (at paper scale it is ~15 MB, and rewriting it after every shard would make the driver
  the bottleneck of a cluster); a ``kill -9`` of the driver loses at most the objects in flight
  (and the failures recorded since the last rewrite, which are tried again): the shards
  written since then are listed by ``reconcile`` on the next start;
* on start the driver reconciles the folder: shards listed with a matching hash are done; a
  shard present but not yet listed (killed between the two writes) is validated by loading it
  and then listed; stray temp files are removed; everything else is submitted again;
* an object that fails (unreadable or open mesh, too big for the hand) is recorded with its
  reason and skipped; it never stops the run (``--retry-failed`` tries those again);
* determinism: an object's labels depend only on (seed, object id) (``labels``), not on the
  number of workers or the order of completion.
"""

from __future__ import annotations

import hashlib
import io
import json
import logging
import time
from pathlib import Path

import numpy as np

from tmd_torque import parallel
from tmd_torque.atomic import atomic_write, atomic_write_text
from tmd_torque.data import split as split_mod
from tmd_torque.data.labels import LABEL_FIELDS, LabelConfig, label_object, object_seed

log = logging.getLogger(__name__)

MANIFEST = "manifest.json"
#: the driver rewrites the manifest at most this often while results arrive (module docstring)
MANIFEST_INTERVAL_S = 5.0
FORMAT = "tmd_torque/dataset-labels"
VERSION = 1


def sha256_file(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def shard_bytes(arrays: dict) -> bytes:
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return buf.getvalue()


def read_npz(path, what: str, required) -> dict:
    """The arrays of an npz shard (no pickles); ValueError naming the file if it is corrupt or
    misses one of the ``required`` fields."""
    path = path if hasattr(path, "read") else Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception as exc:  # zipfile / numpy raise many kinds for a damaged file
        raise ValueError(f"{path}: not a readable {what} ({type(exc).__name__}: {exc})"
                         ) from exc
    missing = [k for k in required if k not in arrays]
    if missing:
        raise ValueError(f"{path}: {what} misses fields {missing}")
    return arrays


SHARD_VERSION = 2


def pack_label_shard(arrays: dict) -> dict:
    """The npz members of a version-2 label shard holding ``arrays`` (module docstring)."""
    meta: dict = {"version": SHARD_VERSION, "text": {}, "text_arrays": {}, "numeric": {}}
    blocks: dict[str, list] = {}
    for name in sorted(arrays):
        v = np.asarray(arrays[name])
        if v.dtype.kind == "U":
            if v.ndim == 0:
                meta["text"][name] = {"dtype": v.dtype.str, "value": str(v)}
            else:
                meta["text_arrays"][name] = {"dtype": v.dtype.str, "shape": list(v.shape),
                                             "values": v.ravel().tolist()}
        elif v.dtype.kind in "fiub":
            key = f"data_{v.dtype.kind}{v.dtype.itemsize}"
            parts = blocks.setdefault(key, [])
            meta["numeric"][name] = {"dtype": v.dtype.str, "shape": list(v.shape),
                                     "member": key, "offset": int(sum(x.size for x in parts))}
            parts.append(v.ravel().astype(v.dtype.newbyteorder("<"), copy=False))
        else:
            raise ValueError(f"label field {name!r}: dtype {v.dtype} cannot be stored")
    out = {"meta": np.frombuffer(json.dumps(meta, separators=(",", ":"), allow_nan=False)
                                 .encode("utf-8"), dtype=np.uint8)}
    for key, parts in blocks.items():
        out[key] = np.concatenate(parts)
    return out


def unpack_label_shard(members: dict, source="label shard") -> dict:
    """The arrays of a label shard from its npz members (version 1 or 2); ValueError if the
    members do not form a valid shard."""
    if "meta" not in members:
        return dict(members)  # version 1: the fields are the members
    try:
        meta = json.loads(members["meta"].tobytes().decode("utf-8"))
        if meta.get("version") != SHARD_VERSION:
            raise ValueError(f"unsupported shard version {meta.get('version')!r}")
        out = {}
        for name, t in meta["text"].items():
            out[name] = np.array(t["value"], dtype=t["dtype"])
        for name, t in meta["text_arrays"].items():
            out[name] = np.array(t["values"], dtype=t["dtype"]).reshape(t["shape"])
        for name, t in meta["numeric"].items():
            flat = members[t["member"]]
            n = int(np.prod(t["shape"], dtype=np.int64))
            off = int(t["offset"])
            if off < 0 or off + n > flat.size or flat.ndim != 1:
                raise ValueError(f"field {name!r} lies outside {t['member']}")
            out[name] = flat[off:off + n].astype(t["dtype"], copy=True).reshape(t["shape"])
    except (KeyError, TypeError, AttributeError, UnicodeDecodeError,
            json.JSONDecodeError) as exc:
        raise ValueError(f"{source}: corrupt label shard meta ({type(exc).__name__}: {exc})"
                         ) from exc
    except ValueError as exc:
        raise ValueError(f"{source}: {exc}") from exc
    return out


def label_shard_bytes(arrays: dict) -> bytes:
    """The bytes of a version-2 label shard of ``arrays``."""
    return shard_bytes(pack_label_shard(arrays))


def shard_version(path) -> int:
    """1 or 2: the format of the label shard at ``path`` (ValueError if unreadable)."""
    members = read_npz(path, "label shard", ())
    return SHARD_VERSION if "meta" in members else 1


def load_shard(path) -> dict:
    """The arrays of a label shard (version 1 or 2, module docstring); ValueError naming the
    file if it is corrupt or incomplete."""
    path = Path(path)
    return _shard_arrays(read_npz(path, "label shard", ()), path)


def _shard_arrays(members: dict, path) -> dict:
    """The label arrays of a shard's npz ``members`` (read from ``path``), fields checked."""
    arrays = unpack_label_shard(members, source=path)
    missing = [k for k in LABEL_FIELDS if k not in arrays]
    if missing:
        raise ValueError(f"{path}: label shard misses fields {missing}")
    return arrays


def _task(entry_dict: dict, cfg_dict: dict) -> dict:
    """Body of one Ray task: label one object; never raises for a bad object."""
    entry = split_mod.ObjectEntry(**entry_dict)
    t0 = time.perf_counter()
    try:
        arrays, summary = label_object(entry, LabelConfig.from_dict(cfg_dict))
    except (ValueError, FileNotFoundError, RuntimeError) as exc:
        return {"object_id": entry.object_id, "ok": False,
                "reason": f"{type(exc).__name__}: {exc}"[:300],
                "wall_s": time.perf_counter() - t0}
    return {"object_id": entry.object_id, "ok": True, "data": label_shard_bytes(arrays),
            "summary": summary, "wall_s": time.perf_counter() - t0}


def read_manifest(out_dir) -> dict | None:
    p = Path(out_dir) / MANIFEST
    if not p.is_file():
        return None
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"{p}: corrupt manifest ({exc}); move it away to rebuild it from the "
                         "shards") from exc
    if doc.get("format") != FORMAT:
        raise ValueError(f"{p}: not a {FORMAT} manifest")
    return doc


def write_manifest(out_dir, doc: dict) -> None:
    atomic_write_text(Path(out_dir) / MANIFEST, json.dumps(doc, indent=1, sort_keys=True))


def reconcile(out_dir, doc: dict) -> dict:
    """Bring the manifest in line with the shards on disk (module docstring)."""
    out = Path(out_dir)
    labels = out / "labels"
    labels.mkdir(parents=True, exist_ok=True)
    for tmp in labels.glob(".*.tmp"):
        tmp.unlink()
    objects = doc["objects"]
    for oid, rec in list(objects.items()):
        if rec.get("status") == "done":
            p = out / rec["shard"]
            sha = sha256_file(p) if p.is_file() else None
            nxt = rec.pop("sha256_next", None)  # an interrupted ``migrate``: old or new file
            if nxt is not None and sha == nxt:
                rec["sha256"] = nxt
            elif sha is None or sha != rec.get("sha256"):
                log.warning("%s: shard missing or changed; it will be regenerated", oid)
                rec.update(status="pending", sha256=None)
    for p in sorted(labels.glob("*.npz")):
        oid = p.stem
        rec = objects.get(oid)
        if rec is None or rec.get("status") == "done":
            continue
        try:
            arrays = load_shard(p)
        except ValueError as exc:
            log.warning("%s; removing it", exc)
            p.unlink()
            continue
        summary = json.loads(str(arrays["summary_json"]))
        rec.update(_done_record(p.relative_to(out), sha256_file(p), summary))
    return doc


def _arrays_equal(a: dict, b: dict) -> bool:
    """Same field names, dtypes, shapes and values (NaN equal to NaN), bit for bit."""
    if sorted(a) != sorted(b):
        return False
    for k in a:
        x, y = np.asarray(a[k]), np.asarray(b[k])
        if x.dtype != y.dtype or x.shape != y.shape or x.tobytes() != y.tobytes():
            return False
    return True


def migrate(out_dir, progress: bool = True) -> dict:
    """Rewrite the version-1 label shards of a dataset as version 2 (module docstring).

    Every new shard is read back and compared with the old one field by field, bit for bit,
    before it replaces it; the labels do not change, only their bytes (so the shard hashes in
    the manifest, and a dataset hash made of them, change). Crash-safe: the new hashes are
    first recorded as ``sha256_next`` beside the old ones, then the shards are replaced one by
    one (atomically), then the manifest is rewritten with the new hashes; ``reconcile`` (and a
    rerun of ``migrate``) accepts a shard matching either hash. Returns counts and bytes."""
    from tqdm import tqdm

    out = Path(out_dir)
    doc = read_manifest(out)
    if doc is None:
        raise ValueError(f"{out}: no {MANIFEST}")
    doc = reconcile(out, doc)
    todo = []
    res = {"shards": 0, "migrated": 0, "already_v2": 0, "bytes_before": 0, "bytes_after": 0}
    done = [rec for _, rec in sorted(doc["objects"].items()) if rec["status"] == "done"]
    for rec in tqdm(done, desc="check", unit="shard", disable=not progress):
        p = out / rec["shard"]
        res["shards"] += 1
        res["bytes_before"] += p.stat().st_size
        members = read_npz(p, "label shard", ())
        old = _shard_arrays(members, p)
        if "meta" in members:  # already version 2
            res["already_v2"] += 1
            res["bytes_after"] += p.stat().st_size
            continue
        data = label_shard_bytes(old)
        new = unpack_label_shard(read_npz(io.BytesIO(data), "label shard", ()))
        if not _arrays_equal(old, new):
            raise RuntimeError(f"{p}: the version-2 shard would not hold the same arrays; "
                               "nothing was changed")
        rec["sha256_next"] = hashlib.sha256(data).hexdigest()
        todo.append((p, data))
        res["bytes_after"] += len(data)
    write_manifest(out, doc)  # both hashes recorded: any file state below is recognised
    if not todo:
        return res
    for p, data in tqdm(todo, desc="rewrite", unit="shard", disable=not progress):
        atomic_write(p, lambda tmp, d=data: Path(tmp).write_bytes(d))
    for rec in done:
        if "sha256_next" in rec:
            rec["sha256"] = rec.pop("sha256_next")
    write_manifest(out, doc)
    res["migrated"] = len(todo)
    return res


def _done_record(shard_rel, sha: str, summary: dict) -> dict:
    return {"status": "done", "reason": None, "shard": str(shard_rel), "sha256": sha,
            **{k: summary[k] for k in ("n_grasps", "n_labels", "n_optimal", "n_held")},
            "times": summary["times"]}


def generate(out_dir, n_objects: int, seed: int = 0, *, workers: int | None = None,
             address: str | None = None, config: LabelConfig | None = None,
             include_ycb: bool = True, retry_failed: bool = False,
             max_objects_this_run: int | None = None, progress: bool = True,
             sequence: str = "proc") -> dict:
    """Generate (or finish) the dataset in ``out_dir``; returns the manifest document.

    ``sequence``: the procedural objects, ``proc`` (the original families, ds_v1-ds_v3) or
    ``hh`` (the household families, ``data.split.household_entry``, with the held-out families
    in the ``family_test`` split); recorded in the manifest (absent: ``proc``) and fixed for
    the folder.

    ``n_objects`` is the number of objects in total: with ``include_ycb`` all YCB objects and
    procedural ones for the rest (so at least as many as there are YCB objects), else
    procedural ones only. Raises ValueError for fewer objects than the YCB set."""
    if include_ycb:
        from tmd_torque.objects.loader import ycb_names

        n_ycb = len(ycb_names())
        if n_objects < n_ycb:
            raise ValueError(f"{n_objects} objects in total are fewer than the {n_ycb} YCB "
                             f"objects a dataset with YCB holds (all of them): ask for at least "
                             f"{n_ycb}, or procedural objects only (--ycb none)")
    cfg = config or LabelConfig(seed=seed)
    if cfg.seed != seed:
        raise ValueError("config.seed must equal seed")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    entries = split_mod.dataset_objects(n_objects, seed, include_ycb=include_ycb,
                                        sequence=sequence)
    doc = read_manifest(out)
    cfg_d = cfg.to_dict()
    if doc is None:
        doc = {"format": FORMAT, "version": VERSION, "label_config": cfg_d,
               "n_objects": n_objects, "include_ycb": include_ycb,
               "split": {"ycb_test": list(split_mod.YCB_TEST), "ycb_val": list(split_mod.YCB_VAL),
                         "procedural_seed": split_mod.PROCEDURAL_SEED,
                         "procedural_ranges": split_mod.PROCEDURAL_RANGE},
               "objects": {}}
        if sequence != "proc":  # a proc manifest stays as ds_v1-ds_v3 wrote it
            doc["sequence"] = sequence
    elif doc.get("sequence", "proc") != sequence:
        raise ValueError(f"{out / MANIFEST} holds the {doc.get('sequence', 'proc')!r} object "
                         f"sequence, not {sequence!r}; use another --out")
    elif (LabelConfig.from_dict(doc["label_config"]).to_dict()
          != json.loads(json.dumps(cfg_d))):
        raise ValueError(f"{out / MANIFEST} was made with another label configuration "
                         f"{doc['label_config']}; use another --out")
    doc["n_objects"] = max(int(doc.get("n_objects", 0)), n_objects)
    for e in entries:
        doc["objects"].setdefault(e.object_id, {**e.to_dict(), "status": "pending"})
    doc = reconcile(out, doc)
    write_manifest(out, doc)
    wanted = {e.object_id for e in entries}
    todo = [e for e in entries if doc["objects"][e.object_id]["status"] == "pending"
            or (retry_failed and doc["objects"][e.object_id]["status"] == "failed")]
    # a fixed pseudo-random order (crc32 of the id) mixes splits and families, so a run that
    # is stopped early (or --max-objects) still leaves every split represented
    todo.sort(key=lambda e: object_seed(e.object_id))
    if max_objects_this_run is not None:
        todo = todo[:max_objects_this_run]
    n_done0 = sum(1 for k, r in doc["objects"].items() if k in wanted and r["status"] != "pending")
    if not todo:
        log.info("dataset %s complete: nothing to do", out)
        return doc
    return _run(parallel.RayExecutor(workers, address, object_store_mb=256), out, doc, todo,
                cfg_d, len(entries), n_done0, progress)


def _run(executor, out: Path, doc: dict, todo, cfg_d, n_total: int, n_done0: int,
         progress: bool) -> dict:
    samples = sum(int(r.get("n_labels", 0)) for r in doc["objects"].values()
                  if r["status"] == "done")
    t0 = time.monotonic()
    s0 = samples
    written = -float("inf")

    def on_result(res: dict) -> dict:
        nonlocal samples, written
        rec = doc["objects"][res["object_id"]]
        if res["ok"]:
            rel = Path("labels") / f"{res['object_id']}.npz"
            data = res["data"]
            atomic_write(out / rel, lambda tmp, d=data: Path(tmp).write_bytes(d))
            rec.update(_done_record(rel, hashlib.sha256(data).hexdigest(), res["summary"]))
            samples += res["summary"]["n_labels"]
        else:
            rec.update(status="failed", reason=res["reason"])
        if time.monotonic() - written >= MANIFEST_INTERVAL_S:
            write_manifest(out, doc)
            written = time.monotonic()
        rate = (samples - s0) / max(1e-9, time.monotonic() - t0)
        return {"samples": samples, "samples_per_s": f"{rate:.2f}"}

    try:
        parallel.map_tasks(_task, [(e.to_dict(), cfg_d) for e in todo], on_result,
                           executor=executor, progress=progress, desc="objects", total=n_total,
                           initial=n_done0, unit="obj")
    finally:  # also on an interrupt or a task error: what arrived is listed
        write_manifest(out, doc)
    return doc


def card(doc: dict) -> dict:
    """The dataset card: counts per split and family, grasps, labels per status, statistics."""
    import collections

    objs = doc["objects"].values()
    per = collections.defaultdict(lambda: collections.Counter())
    for r in objs:
        per[(r["split"], r["family"])][r["status"]] += 1
    done = [r for r in objs if r["status"] == "done"]
    tot = {k: sum(int(r.get(k, 0)) for r in done)
           for k in ("n_grasps", "n_labels", "n_optimal", "n_held")}
    times = collections.Counter()
    for r in done:
        times.update({k: v for k, v in r.get("times", {}).items()})
    return {
        "objects": {"done": len(done), "failed": sum(r["status"] == "failed" for r in objs),
                    "pending": sum(r["status"] == "pending" for r in objs)},
        "by_split_family": {f"{s}/{f}": dict(c) for (s, f), c in sorted(per.items())},
        **tot, "cpu_time_s": dict(times),
        "failures": collections.Counter(
            (r.get("reason") or "")[:60] for r in objs if r["status"] == "failed"),
    }


def dataset_grasps(out_dir, splits=("test",)) -> list:
    """The sampled grasps (nominal, as the sampler returned them) of the done objects of
    ``splits``, with ``meta`` naming object_id, split and family: the grasp set of an evaluation
    on the dataset's held-out objects (grasps with F_g^max < 0.1 N included; the evaluation
    skips those itself)."""
    from tmd_torque.grasps.format import grasps_from_json

    doc = read_manifest(out_dir)
    if doc is None:
        raise ValueError(f"{out_dir}: no {MANIFEST}")
    out = []
    for oid, rec in sorted(doc["objects"].items()):
        if rec["status"] != "done" or rec["split"] not in splits:
            continue
        a = load_shard(Path(out_dir) / rec["shard"])
        text = str(a["grasps_json"])
        if text == "[]":  # an object without grasps (``labels._to_arrays``)
            continue
        for g in grasps_from_json(text, source=rec["shard"]):
            g.meta.update(object_id=oid, split=rec["split"], family=rec["family"])
            out.append(g)
    return out


def label_statistics(out_dir) -> dict:
    """Statistics of the labels of a dataset (for its card): per status, held share, the rigid-
    bound ratio of the optimal labels, F_g and |tau| quantiles, label sources."""
    import collections

    t = label_table(out_dir)
    ok = t["status"] == "optimal"
    status = collections.Counter(
        s.split(":")[0] for s in t["status"].tolist())
    q = (0, 10, 50, 90, 100)

    def qs(v):
        v = np.asarray(v, dtype=float)
        v = v[np.isfinite(v)]
        return {f"q{k}": float(np.percentile(v, k)) for k in q} if len(v) else None

    ratio = t["bound_ratio"][ok]
    per_split = {}
    for sp in sorted(set(t["split"].tolist())):
        m = t["split"] == sp
        per_split[sp] = {"labels": int(m.sum()), "optimal": int((ok & m).sum()),
                         "held": int((t["held"] & m).sum()),
                         "grasps": int(len(set(zip(t["object_id"][m].tolist(),
                                                   t["grasp_index"][m].tolist(), strict=True))))}
    return {
        "labels": int(len(ok)), "per_status": dict(status),
        "optimal_held_share": float(t["held"][ok].mean()) if ok.any() else None,
        "at_rigid_bound_share": float(np.mean(ratio <= 1 + 1e-3)) if len(ratio) else None,
        "rigid_bound_ratio": qs(ratio),
        "f_g_n": qs(t["f_g_n"]), "max_abs_tau_nm": qs(np.abs(t["tau_nm"][ok]).max(axis=1)),
        "sources": dict(collections.Counter(t["source"].tolist())),
        "per_split": per_split,
    }


def label_table(out_dir, splits=None) -> dict:
    """All labels of the done shards as flat arrays (one row per label), with the grasp-level
    fields repeated per label: the training/evaluation view of the dataset."""
    doc = read_manifest(out_dir)
    if doc is None:
        raise ValueError(f"{out_dir}: no {MANIFEST}")
    cols: dict[str, list] = {}
    for oid, rec in sorted(doc["objects"].items()):
        if rec["status"] != "done" or (splits and rec["split"] not in splits):
            continue
        a = load_shard(Path(out_dir) / rec["shard"])
        gi = a["label_grasp"]
        n = len(gi)
        if n == 0:
            continue
        row = {"object_id": np.full(n, oid), "split": np.full(n, rec["split"]),
               "family": np.full(n, rec["family"]), "grasp_index": gi}
        for k in ("q_closed_rad", "p_hand_object_m", "quat_xyzw_object_hand", "f_g_max_n",
                  "n_contacts"):
            row[k] = a[k][gi]
        for k in ("f_g_n", "tau_nm", "status", "objective", "bound_ratio", "held",
                  "translation_mm", "rotation_deg", "sim_verified", "source"):
            row[k] = a[k]
        for k, v in row.items():
            cols.setdefault(k, []).append(v)
    if not cols:
        raise ValueError(f"{out_dir}: no labels in splits {splits}")
    return {k: np.concatenate(v) for k, v in cols.items()}
