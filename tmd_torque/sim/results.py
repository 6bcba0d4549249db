"""The results store of the simulated evaluation: ``OUT/results.json``, atomic and resumable.

Document::

    {"format": "tmd_torque/sim-evaluate", "version": 1,
     "config": {...the evaluation's configuration, "methods": [sources in order]},
     "grasps": {"<index>": grasp record (``evaluate.evaluate_grasp``)},
     "source_ids": {source: identity or null}, "runs": [{engine, workers, address, ...}],
     "grasp_ids": {"<index>": fingerprint of the grasp the record was made for}}

* ``ResultsStore.open(out_dir, config)``: the existing file (its list of sources extended by
  the configuration's) or a new document; ValueError if the file was made with another
  configuration (anything but the list of sources differs: F_g, force grid, seed, simulation).
* Every record is merged (``merge_record``: a rerun with more sources adds the missing ones to
  a grasp's record; closing, F_g^max and F_g are the same for the same grasp and seeds) and the
  whole document is written atomically (temp file + rename, ``tmd_torque.atomic``) after every
  grasp, so a killed run loses only the grasps in flight and a rerun skips the done ones
  (``missing_methods``).
* ``refresh_changed_sources``: the results of a source whose identity (e.g. the network's
  weights hash) differs from the recorded one are dropped so that they are recomputed.
* ``forget_changed_grasps``: a record whose grasp fingerprint (``grasp_fingerprint``: SHA-256
  of the grasp's JSON object) differs from the grasp now at its index is dropped, so that a
  results folder resumed with another grasp set (grown, shrunk, resampled) never mixes records
  of different grasps under one index. Files written before fingerprints were recorded are
  adopted as they are (their indices cannot be checked) and checked from then on.
* Every run appends ``{engine, workers, address, methods, started_utc, n_new, wall_s,
  finished}`` to ``runs`` (``start_run`` / ``finish``).
"""

from __future__ import annotations

import hashlib
import json
import logging
import time
from pathlib import Path

from tmd_torque.atomic import atomic_write_text

log = logging.getLogger(__name__)

RESULTS_NAME = "results.json"
RESULTS_FORMAT = "tmd_torque/sim-evaluate"


def atomic_json(path: Path, doc: dict) -> None:
    """Write ``doc`` as JSON (no NaN) atomically to ``path``."""
    atomic_write_text(path, json.dumps(doc, indent=1, allow_nan=False))


def load_results(path) -> dict:
    """The results file of ``evaluate`` (ValueError if it is not one)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no results file {path}")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not a JSON results file: {exc}") from exc
    if not isinstance(doc, dict) or doc.get("format") != RESULTS_FORMAT \
            or not isinstance(doc.get("grasps"), dict):
        raise ValueError(f"{path}: not a {RESULTS_FORMAT} results file")
    return doc


def grasp_fingerprint(grasp) -> str:
    """SHA-256 (hex, first 16 digits) of the grasp's canonical JSON object (``Grasp.to_dict``
    with sorted keys): equal for the same grasp, different for any other pose, joint angles,
    object or metadata."""
    text = json.dumps(grasp.to_dict(), sort_keys=True, allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def _config_key(d: dict) -> dict:
    """A configuration for comparison: everything but the list of sources (sources can be
    added to an existing results file; each grasp record then gets the missing ones)."""
    d = json.loads(json.dumps(d))
    d.pop("methods", None)
    return d


def missing_methods(rec: dict | None, methods) -> tuple[str, ...] | None:
    """The sources of ``methods`` a grasp record still lacks (all of them for no record);
    None if nothing is to do (every source present, or the grasp was skipped)."""
    if rec is None:
        return tuple(methods)
    if rec.get("skipped"):
        return None
    miss = tuple(m for m in methods if m not in rec.get("methods", {}))
    return miss or None


def merge_record(old: dict | None, new: dict) -> dict:
    """A grasp record with the sources of ``new`` added to ``old`` (same grasp, same seeds:
    the closing, F_g^max and F_g are identical, so only the per-source parts are added)."""
    if old is None or old.get("skipped") or new.get("skipped"):
        return new
    out = dict(old)
    out["methods"] = {**old.get("methods", {}), **new.get("methods", {})}
    out["warnings"] = list(dict.fromkeys(old.get("warnings", []) + new.get("warnings", [])))
    out["wall_time_s"] = float(old.get("wall_time_s", 0.0)) + float(new.get("wall_time_s", 0.0))
    return out


def n_evaluated(doc: dict, methods) -> int:
    """Grasps of ``doc`` evaluated (not skipped) with every source in ``methods``."""
    return sum(1 for r in doc["grasps"].values()
               if not r.get("skipped") and missing_methods(r, methods) is None)


def source_identity(source) -> str | None:
    """What makes a source's results reproducible beyond its name, or None: the network's
    weights hash and output scale (``NetworkTorques.identity``); None for the optimizer and
    the baselines, whose torques are fixed by the code."""
    ident = getattr(source, "identity", None)
    return None if ident is None else str(ident)


def refresh_changed_sources(doc: dict, sources: dict) -> list[str]:
    """Drop the per-grasp results of every source whose identity (``source_identity``) differs
    from the one recorded in ``doc["source_ids"]`` (or was never recorded), so that they are
    recomputed: a results file evaluated with older network weights must not be summarised as
    the new weights'. Records the current identities; returns the names dropped."""
    ids = doc.setdefault("source_ids", {})
    dropped = []
    for name, src in sources.items():
        cur = source_identity(src)
        if cur is None or ids.get(name) == cur:
            ids[name] = cur
            continue
        n = 0
        for rec in doc["grasps"].values():
            if name in rec.get("methods", {}):
                del rec["methods"][name]
                n += 1
        if n:
            log.warning("evaluate: %d results of %s were made by %s, not %s: recomputing them",
                        n, name, ids.get(name), cur)
            dropped.append(name)
        ids[name] = cur
    return dropped


class ResultsStore:
    """The results document at ``path`` and the record of the run under way (module
    docstring)."""

    def __init__(self, path: Path, doc: dict):
        self.path, self.doc = Path(path), doc
        self.run: dict | None = None
        self._t0 = time.monotonic()

    @classmethod
    def open(cls, out_dir, config: dict) -> ResultsStore:
        """The store of ``out_dir`` for the configuration ``config`` (a dict with
        ``methods``): the existing file, its sources extended, or a new document."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        path = out / RESULTS_NAME
        if path.is_file():
            doc = load_results(path)
            if _config_key(doc.get("config", {})) != _config_key(config):
                raise ValueError(f"{path} was made with another configuration; use another "
                                 "--out")
            have = list(doc["config"].get("methods", []))
            doc["config"]["methods"] = have + [m for m in config["methods"] if m not in have]
        else:
            doc = {"format": RESULTS_FORMAT, "version": 1, "config": config, "grasps": {}}
        doc.setdefault("runs", [])
        return cls(path, doc)

    def forget_changed_grasps(self, fingerprints: dict) -> list[int]:
        """Drop the record of every index whose recorded grasp fingerprint differs from
        ``fingerprints[index]`` (module docstring); record the fingerprints of the indices
        given. Returns the indices dropped (sorted)."""
        ids = self.doc.setdefault("grasp_ids", {})
        dropped = []
        for index, fp in fingerprints.items():
            key = str(index)
            old = ids.get(key)
            if old is not None and old != fp and key in self.doc["grasps"]:
                del self.doc["grasps"][key]
                dropped.append(int(index))
            ids[key] = fp
        if dropped:
            log.warning("evaluate: %d records in %s were made for other grasps at the same "
                        "indices (the grasp set changed): recomputing them", len(dropped),
                        self.path)
        return sorted(dropped)

    def missing(self, index: int, methods) -> tuple[str, ...] | None:
        """``missing_methods`` of grasp ``index``'s record."""
        return missing_methods(self.doc["grasps"].get(str(index)), methods)

    def n_evaluated(self, methods) -> int:
        return n_evaluated(self.doc, methods)

    @property
    def n_skipped(self) -> int:
        return sum(1 for r in self.doc["grasps"].values() if r.get("skipped"))

    def start_run(self, engine: str, workers: int, address: str | None) -> dict:
        """Append this run's record to ``doc["runs"]`` (wall time updated with every write)."""
        self._t0 = time.monotonic()
        self.run = {"engine": engine, "workers": int(workers), "address": address,
                    "methods": list(self.doc["config"]["methods"]),
                    "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                    "n_new": 0, "wall_s": 0.0, "finished": False}
        self.doc.setdefault("runs", []).append(self.run)
        return self.run

    def record(self, index: int, rec: dict) -> None:
        """Merge one grasp's record into the document and write it atomically."""
        key = str(index)
        self.doc["grasps"][key] = merge_record(self.doc["grasps"].get(key), rec)
        self.run["n_new"] += 1
        self.run["wall_s"] = time.monotonic() - self._t0
        atomic_json(self.path, self.doc)

    def finish(self) -> None:
        """Mark the run finished and write the document."""
        self.run["wall_s"] = time.monotonic() - self._t0
        self.run["finished"] = True
        atomic_json(self.path, self.doc)
