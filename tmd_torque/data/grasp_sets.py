"""The grasp sets of the simulated evaluation (``tmd_torque.sim.evaluate``).

``v1``: a fixed, deterministic set of sampled grasps (``grasp_set``)
---------------------------------------------------------------------
Objects: ``n_procedural`` specs from ``tmd_torque.objects.procedural_family(default_rng(seed))``
plus the YCB objects ``ycb``; per object k the grasp sampler (``tmd_torque.grasps.sampler``,
``n_candidates`` candidates, generator ``default_rng([seed, k])``) and only grasps with
``min_contacts``..``max_contacts`` contacts (``grasps.contacts``) are kept. Sampling costs
about 1-3 s per object (64 candidates); the set is cached in a grasp file and regenerated when
the file's recorded settings differ (``meta["grasp_set"]`` of every grasp). The benchmark's
copy is committed as ``bench/data/grasp_set_v1.json`` (``V1_GRASP_FILE``). NOT the dataset's
test split.

``test``: test-split objects only (``grasp_set_test_split``)
-------------------------------------------------------------
All of ``split.YCB_TEST`` and ``n_procedural`` procedural test-range objects
(``test_split_objects``); per object ``sample_object_grasps`` (seeded by the object id), objects
larger than ``bounds.GRASPABLE_EXTENT_M`` skipped; cached in a grasp file, resumable.

``family_test``: family-held-out objects only (``grasp_set_family_test``)
--------------------------------------------------------------------------
Per held-out family (``split.HELD_OUT_FAMILIES``) the first ``n_per_family`` household objects
``hh-<k>`` of that family from the start of the test index range (``family_test_objects``);
sampled, filtered, cached and resumed as the ``test`` set (the same ``sample_object_grasps``).
Split ``family_test``: kinds of shape that no training or choice has seen.

``val``: the sampled grasps of the validation-split objects of datasets (``val_grasp_set``)
-------------------------------------------------------------------------------------------
For choosing the network's output scale by simulated outcome (never the test split).
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

import numpy as np

from tmd_torque import parallel
from tmd_torque.atomic import atomic_write_text
from tmd_torque.bounds import GRASPABLE_EXTENT_M
from tmd_torque.data import split
from tmd_torque.data.labels import object_seed
from tmd_torque.data.split import ObjectEntry
from tmd_torque.grasps.format import Grasp, load_grasps, save_grasps

log = logging.getLogger(__name__)

#: the benchmark's committed copy of the ``v1`` set (present in a source checkout)
V1_GRASP_FILE = Path(__file__).resolve().parents[2] / "bench" / "data" / "grasp_set_v1.json"
GRASP_SETS = ("v1", "test", "family_test", "val")

#: YCB objects of the default grasp set (graspable sizes for the hand).
DEFAULT_YCB = ("005_tomato_soup_can", "006_mustard_bottle", "010_potted_meat_can", "013_apple")


def _cached_grasp_set(path: Path, settings: dict):
    """The grasps of the file ``path`` when it exists and every grasp records ``settings``
    (``meta["grasp_set"]``), else None (the set is then built again)."""
    if not path.is_file():
        return None
    grasps = load_grasps(path)
    if grasps and all(g.meta.get("grasp_set") == settings for g in grasps):
        return grasps
    log.info("%s: recorded settings differ, regenerating", path)
    return None

def grasp_set(path, *, seed: int = 2024, n_procedural: int = 14, ycb=DEFAULT_YCB,
              n_candidates: int = 64, min_contacts: int = 5, max_contacts: int = 40,
              regenerate: bool = False) -> list[Grasp]:
    """The fixed grasp set of the module docstring, cached in the grasp file ``path``."""
    from tmd_torque.grasps.sampler import sample_grasps
    from tmd_torque.hand.kinematics import HandKinematics
    from tmd_torque.objects import load_object, procedural_family

    if not (1 <= min_contacts <= max_contacts) or n_candidates < 1 or n_procedural < 0:
        raise ValueError("need 1 <= min_contacts <= max_contacts, n_candidates >= 1, "
                         "n_procedural >= 0")
    path = Path(path)
    settings = {"seed": int(seed), "n_procedural": int(n_procedural), "ycb": list(ycb),
                "n_candidates": int(n_candidates), "min_contacts": int(min_contacts),
                "max_contacts": int(max_contacts)}
    cached = None if regenerate else _cached_grasp_set(path, settings)
    if cached is not None:
        return cached
    specs = procedural_family(np.random.default_rng(seed), n_procedural)
    specs += [f"ycb:{name}" for name in ycb]
    kin = HandKinematics()
    out: list[Grasp] = []
    t0 = time.monotonic()
    for k, spec in enumerate(specs):
        obj = load_object(spec)
        grasps = sample_grasps(obj, np.random.default_rng([seed, k]), n_candidates, kin=kin)
        kept = [g for g in grasps if min_contacts <= g.meta["n_contacts"] <= max_contacts]
        for g in kept:
            g.meta["grasp_set"] = settings
            g.meta["object_index"] = k
        out += kept
        log.info("grasp set: object %d/%d %s: %d of %d grasps kept (%.0f s)", k + 1, len(specs),
                 spec, len(kept), len(grasps), time.monotonic() - t0)
    if not out:
        raise ValueError("the grasp sampler found no grasp with the requested contact counts")
    save_grasps(path, out)
    return out


# --- the test-split grasp set -----------------------------------------------------------------
#: Version of the test-split grasp set's settings (a change regenerates cached files).
#: 2: sampled with the 0.25 mm contacts (``grasps.contacts.DEFAULT_THRESHOLD_M``, recorded as
#: ``contact_threshold_m``), 256 candidates as the dataset, no contact-count filter (the
#: sampler's F_g^max >= 0.5 N check is the filter; at 0.25 mm a grasp plans 3-5 contacts)
TEST_SET_VERSION = 2


def test_split_objects(n_procedural: int = 30, first_index: int | None = None,
                       n_ycb: int | None = None) -> list:
    """The objects of the test-split grasp set: all of ``split.YCB_TEST`` (``n_ycb``: its
    first ``n_ycb`` only) and ``n_procedural`` procedural objects of consecutive test-range
    indices from ``first_index`` (default: the start of the test range). ValueError for any
    index outside the test range."""
    lo, hi = split.PROCEDURAL_RANGE["test"]
    first = lo if first_index is None else int(first_index)
    if n_procedural < 0 or not (lo <= first and first + n_procedural <= hi):
        raise ValueError(f"procedural test indices must lie in [{lo}, {hi}); got {n_procedural} "
                         f"from {first}")
    if n_ycb is not None and not 0 <= n_ycb <= len(split.YCB_TEST):
        raise ValueError(f"n_ycb must be in 0..{len(split.YCB_TEST)}, got {n_ycb}")
    entries = [split.ycb_entry(n) for n in split.YCB_TEST[:n_ycb]]
    entries += [split.procedural_entry(k) for k in range(first, first + n_procedural)]
    bad = [e.object_id for e in entries if e.split != "test"]
    if bad:  # never evaluate on training or validation objects
        raise ValueError(f"not test-split objects: {bad}")
    return entries


def sample_object_grasps(entry_dict: dict, settings: dict, k: int) -> dict:
    """Grasps of one object of a sampled set (``test``, ``family_test``; the k-th of the
    set): ``sample_grasps`` with
    ``default_rng([seed, crc32(object_id), 7, attempt])``, kept if ``min_contacts..max_contacts``
    contacts; while fewer than ``min_grasps_per_object`` are kept, again with 4x the candidates
    (up to ``max_candidates``; the last attempt's grasps count). Objects larger than
    ``bounds.GRASPABLE_EXTENT_M`` are skipped with the reason. Returns {"object_id",
    "grasps": [grasp dicts], "n_sampled", "n_candidates", "skipped", "wall_s"}."""
    from tmd_torque.grasps.sampler import sample_grasps
    from tmd_torque.objects import load_object

    t0 = time.perf_counter()
    e = ObjectEntry(**entry_dict)
    res = {"object_id": e.object_id, "grasps": [], "n_sampled": 0, "skipped": None}
    obj = load_object(e.spec)
    ext = float(np.max(obj.extents_m))
    if ext > GRASPABLE_EXTENT_M:
        res.update(skipped=f"largest extent {ext:.3f} m > {GRASPABLE_EXTENT_M} m",
                   wall_s=time.perf_counter() - t0)
        return res
    n_cand, attempt, oseed = int(settings["n_candidates"]), 0, object_seed(e.object_id)
    while True:
        rng = np.random.default_rng([settings["seed"], oseed, 7, attempt])
        grasps = sample_grasps(obj, rng, n_cand)
        kept = [g for g in grasps
                if settings["min_contacts"] <= g.meta["n_contacts"] <= settings["max_contacts"]]
        if len(kept) >= settings["min_grasps_per_object"] \
                or 4 * n_cand > settings["max_candidates"]:
            break
        # few grasps (small objects: most candidates lack a stand-off or an opposition):
        # a fresh stream with 4x the candidates
        n_cand, attempt = 4 * n_cand, attempt + 1
    for g in kept:
        g.meta.update(grasp_set=settings, object_index=k, object_id=e.object_id, split=e.split,
                      family=e.family, n_candidates_used=n_cand)
    res.update(grasps=[g.to_dict() for g in kept], n_sampled=len(grasps), n_candidates=n_cand,
               wall_s=time.perf_counter() - t0)
    return res


def grasp_set_test_split(path, *, n_procedural: int = 40, first_index: int | None = None,
                         n_ycb: int | None = None, seed: int = 0, n_candidates: int = 256,
                         min_contacts: int = 1, max_contacts: int = 40,
                         min_grasps_per_object: int = 8,
                         max_candidates: int = 1536, regenerate: bool = False,
                         workers: int | None = None, address: str | None = None,
                         progress: bool = False) -> list[Grasp]:
    """The grasp set on test-split objects only (``test_split_objects``), cached in the grasp
    file ``path`` (regenerated when the recorded settings differ). Every grasp's meta has
    object_id, split ("test"), family, object_index and the settings (``grasp_set``).
    ``n_ycb``: only the first ``n_ycb`` YCB test objects (a smaller set; default all).

    Sampling costs ~2-170 s per object (measured on 2 shared cores); ``workers`` /
    ``address`` run one Ray task per object (``tmd_torque.parallel``). Objects finished
    so far are kept in ``<path>.partial.json`` so that an interrupted sampling resumes; when
    the set is complete they move to ``<path>.objects.json``, from which a set with more (or
    fewer) objects and otherwise the same settings reuses them (``_sampled_grasp_set``).
    """
    _check_sampling(n_candidates, min_contacts, max_contacts, min_grasps_per_object,
                    max_candidates)
    entries = test_split_objects(n_procedural, first_index, n_ycb)
    settings = {"kind": "test-split", "version": TEST_SET_VERSION,
                **_sampling_settings(entries, seed, n_candidates, min_contacts, max_contacts,
                                     min_grasps_per_object, max_candidates)}
    return _sampled_grasp_set(path, entries, settings, "test", regenerate=regenerate,
                              workers=workers, address=address, progress=progress)


def _check_sampling(n_candidates, min_contacts, max_contacts, min_grasps_per_object,
                    max_candidates) -> None:
    if not (1 <= min_contacts <= max_contacts) or not (1 <= n_candidates <= max_candidates) \
            or min_grasps_per_object < 0:
        raise ValueError("need 1 <= min_contacts <= max_contacts, 1 <= n_candidates <= "
                         "max_candidates and min_grasps_per_object >= 0")


def _sampling_settings(entries, seed, n_candidates, min_contacts, max_contacts,
                       min_grasps_per_object, max_candidates) -> dict:
    """The recorded sampling settings of a per-object sampled set (after ``kind`` and
    ``version``; the key order of the test set's files)."""
    from tmd_torque.grasps.contacts import DEFAULT_THRESHOLD_M

    return {"seed": int(seed), "contact_threshold_m": DEFAULT_THRESHOLD_M,
            "objects": [e.object_id for e in entries], "n_candidates": int(n_candidates),
            "min_contacts": int(min_contacts), "max_contacts": int(max_contacts),
            "min_grasps_per_object": int(min_grasps_per_object),
            "max_candidates": int(max_candidates)}


def _per_object(settings: dict) -> dict:
    """The settings that one object's sampling depends on: all but the set's object list."""
    return {k: v for k, v in settings.items() if k != "objects"}


def _reusable_objects(paths, settings: dict) -> dict:
    """Per-object sampling results (``sample_object_grasps``'s dicts by object id) that a set
    of ``settings`` can reuse: those of the files ``paths`` (a set's partial file and its
    objects file, ``_sampled_grasp_set``) recorded with the same per-object settings
    (``_per_object``), whatever their object list, so that a set grown (or shrunk) to other
    objects samples only the new ones. The results are the sampler's own dicts, so a reused
    object's grasps are bit for bit those of a fresh sampling."""
    reuse: dict = {}
    for p in paths:
        if not p.is_file():
            continue
        try:
            part = json.loads(p.read_text(encoding="utf-8"))
            if _per_object(part.get("settings") or {}) == _per_object(settings):
                reuse.update(part["objects"])
        except (ValueError, KeyError, TypeError, AttributeError) as exc:
            log.warning("%s unreadable (%s); not reused", p, exc)
    return reuse


def _sampled_grasp_set(path, entries, settings: dict, label: str, *, regenerate: bool,
                       workers, address, progress: bool) -> list[Grasp]:
    """The grasps of ``sample_object_grasps`` over ``entries`` with ``settings``, cached in
    ``path`` and resumable from ``<path>.partial.json`` (``grasp_set_test_split``); when the
    set is complete the per-object results move to ``<path>.objects.json``. Objects sampled
    before with the same per-object settings for another object list (either file) are
    reused (``_reusable_objects``), their grasps' ``grasp_set`` and ``object_index`` set to
    this set's (as a fresh sampling writes them)."""
    from tmd_torque.grasps.format import grasp_from_dict

    path = Path(path)
    cached = None if regenerate else _cached_grasp_set(path, settings)
    if cached is not None:
        return cached
    partial_path = path.with_name(path.name + ".partial.json")
    objects_path = path.with_name(path.name + ".objects.json")
    done: dict = {} if regenerate else _reusable_objects((objects_path, partial_path), settings)
    todo = [(e.to_dict(), settings, k) for k, e in enumerate(entries) if e.object_id not in done]
    if done and len(todo) < len(entries):
        log.info("%s grasp set: %d of %d objects sampled before, %d to sample", label,
                 len(entries) - len(todo), len(entries), len(todo))
    path.parent.mkdir(parents=True, exist_ok=True)

    def on_result(res: dict) -> None:
        done[res["object_id"]] = res
        atomic_write_text(partial_path, json.dumps({"settings": settings, "objects": done},
                                                   indent=1, allow_nan=False))
        log.info("%s grasp set: %s: %d of %d grasps kept (%d candidates)%s (%.0f s)", label,
                 res["object_id"], len(res["grasps"]), res["n_sampled"],
                 res.get("n_candidates", 0),
                 f", skipped: {res['skipped']}" if res["skipped"] else "", res["wall_s"])

    if todo:
        parallel.map_tasks(sample_object_grasps, todo, on_result,
                           executor=parallel.executor_for(workers, address), progress=progress,
                           desc="objects")
    out = []
    for k, e in enumerate(entries):
        for d in done[e.object_id]["grasps"]:
            g = grasp_from_dict(d)
            g.meta["grasp_set"], g.meta["object_index"] = settings, k
            out.append(g)
    if not out:
        raise ValueError(f"the grasp sampler found no grasp on the {label} grasp set's objects")
    save_grasps(path, out)
    atomic_write_text(objects_path, json.dumps({"settings": settings, "objects": done},
                                               indent=1, allow_nan=False))
    partial_path.unlink(missing_ok=True)
    return out


# --- the family-held-out grasp set --------------------------------------------------------------
#: Version of the family-held-out grasp set's settings (a change regenerates cached files).
FAMILY_TEST_SET_VERSION = 1
#: how many household indices ``family_test_objects`` scans per object it asks for at most
#: (about 1 index in 7 draws a held-out family)
_FAMILY_SCAN_PER_OBJECT = 200


def family_test_objects(n_per_family: int = 40, first_index: int | None = None) -> list:
    """The objects of the family-held-out grasp set: per held-out family
    (``split.HELD_OUT_FAMILIES``) the first ``n_per_family`` household objects ``hh-<k>``
    of that family with k >= ``first_index`` (default: the start of the test range, so that
    no object of the benches that look at the first indices of each family is among them),
    in index order. Every one is in the split ``family_test``. ValueError for a negative count
    or index."""
    lo = split.PROCEDURAL_RANGE["test"][0] if first_index is None else int(first_index)
    if isinstance(n_per_family, bool) or int(n_per_family) != n_per_family \
            or n_per_family < 0 or lo < 0:
        raise ValueError(f"need n_per_family >= 0 and first_index >= 0; got {n_per_family} "
                         f"from {lo}")
    want = {f: int(n_per_family) for f in split.HELD_OUT_FAMILIES}
    entries: list[ObjectEntry] = []
    k, limit = lo, lo + _FAMILY_SCAN_PER_OBJECT * max(1, int(n_per_family))
    while any(want.values()):
        if k >= limit:
            raise ValueError(f"fewer than {n_per_family} objects per held-out family in the "
                             f"household indices [{lo}, {limit})")
        e = split.household_entry(k)
        if e.split == split.FAMILY_TEST and want.get(e.family, 0) > 0:
            want[e.family] -= 1
            entries.append(e)
        k += 1
    bad = [e.object_id for e in entries if e.split != split.FAMILY_TEST]
    if bad:  # never evaluate generalisation on a family that training saw
        raise ValueError(f"not family_test objects: {bad}")
    return entries


def grasp_set_family_test(path, *, n_per_family: int = 40, first_index: int | None = None,
                          seed: int = 0, n_candidates: int = 256, min_contacts: int = 1,
                          max_contacts: int = 40, min_grasps_per_object: int = 8,
                          max_candidates: int = 1536, regenerate: bool = False,
                          workers: int | None = None, address: str | None = None,
                          progress: bool = False) -> list[Grasp]:
    """The grasp set on family-held-out objects only (``family_test_objects``), sampled,
    cached and resumed exactly as ``grasp_set_test_split`` (the same per-object sampling
    ``sample_object_grasps`` and defaults); every grasp's meta has object_id, split
    ("family_test"), family, object_index and the settings (``grasp_set``, kind
    ``family-test-split``)."""
    _check_sampling(n_candidates, min_contacts, max_contacts, min_grasps_per_object,
                    max_candidates)
    entries = family_test_objects(n_per_family, first_index)
    settings = {"kind": "family-test-split", "version": FAMILY_TEST_SET_VERSION,
                **_sampling_settings(entries, seed, n_candidates, min_contacts, max_contacts,
                                     min_grasps_per_object, max_candidates)}
    return _sampled_grasp_set(path, entries, settings, "family_test", regenerate=regenerate,
                              workers=workers, address=address, progress=progress)


def val_grasp_set(datasets) -> list[Grasp]:
    """The sampled grasps of the validation-split objects of the ``datasets``
    (``data.generate.dataset_grasps``); ValueError if there are none."""
    from tmd_torque.data.generate import dataset_grasps

    datasets = [datasets] if isinstance(datasets, (str, Path)) else list(datasets)
    grasps = [g for d in datasets for g in dataset_grasps(d, ("val",))]
    if not grasps:
        raise ValueError(f"no validation-split grasps in {[str(d) for d in datasets]}")
    return grasps


def load_grasp_set(kind: str, *, v1_file=None, datasets=(), test_file=None,
                   n_procedural: int = 40, n_ycb: int | None = None, n_per_family: int = 40,
                   n_candidates: int = 256,
                   workers: int | None = None, address: str | None = None,
                   progress: bool = False) -> tuple[list[Grasp], Path | None]:
    """(grasps, cache file) of the set ``kind`` (module docstring): ``v1`` from ``v1_file``
    (default ``V1_GRASP_FILE``), ``test`` (``n_procedural``, ``n_ycb``) and ``family_test``
    (``n_per_family``) cached in ``test_file`` (sampled on ``workers`` / ``address`` if
    given), ``val`` from ``datasets`` (no cache file)."""
    if kind == "v1":
        path = Path(v1_file) if v1_file is not None else V1_GRASP_FILE
        return grasp_set(path), path
    if kind == "val":
        return val_grasp_set(datasets), None
    if kind in ("test", "family_test"):
        if test_file is None:
            raise ValueError(f"the {kind} grasp set needs a cache file")
        common = {"n_candidates": n_candidates, "workers": workers, "address": address,
                  "progress": progress}
        if kind == "test":
            return grasp_set_test_split(test_file, n_procedural=n_procedural, n_ycb=n_ycb,
                                        **common), Path(test_file)
        return grasp_set_family_test(test_file, n_per_family=n_per_family,
                                     **common), Path(test_file)
    raise ValueError(f"unknown grasp set {kind!r}; one of {', '.join(GRASP_SETS)}")
