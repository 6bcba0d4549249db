"""Statistics and tables of an evaluation's results (paper Sec. V-B Fig. 5, Sec. V-C Fig. 7).

Input: a results document (``tmd_torque.sim.results``). Per torque source over its per-grasp
records (``source_stats``): the share holding at F_g; the tight-hold share (``tight_hold``:
held at F_g and not squeezed much harder than needed,

    held at F_g  and  F'_g <= F_g + max(1 N, 0.25 F_g),

the efficiency number; it replaces the share with |F'_g - F_g| <= 1 N, which counted light
objects that a source drops just above F_g); F'_g - F_g quantiles (N) and mean |F'_g - F_g|;
the share with F'_g >= F_g and holding the whole interval; movement q50/q90 (translation mm,
rotation deg) over the grasps that hold at F_g; mean |tau| (N m); the inference time of sources
that report it. Errors (the source gave no torques) count in ``n_error``, not in the shares.

* ``summary``: all grasps, per object family and per object; ``summary_markdown`` its tables;
* ``by_load``: per F_g bin (``LOAD_EDGES_N``); ``by_load_markdown`` one row per bin;
* ``by_family``: one source per object family with the sampler's yield and skip share and the
  goals each family misses; ``by_family_markdown`` its table;
* ``bootstrap``: an object-cluster bootstrap of the goal numbers (``BOOTSTRAP_METRICS``) with
  each source's difference to a reference; ``bootstrap_markdown`` its table.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass

import numpy as np


def _q(values, qs=(10, 25, 50, 75, 90)) -> dict:
    v = np.asarray(values, dtype=float)
    if v.size == 0:
        return {f"q{q}": None for q in qs}
    return {f"q{q}": float(np.percentile(v, q)) for q in qs}


#: the tight-hold tolerance F'_g - F_g <= max(TIGHT_ABS_N, TIGHT_REL F_g) (module docstring)
TIGHT_ABS_N = 1.0
TIGHT_REL = 0.25


def tight_hold(m: dict, f_g_n: float) -> bool:
    """Whether one source's record ``m`` of a grasp at F_g = ``f_g_n`` (N) is a tight hold:
    held at F_g and F'_g - F_g <= max(1 N, 0.25 F_g). A grasp that held the whole tested
    interval is not tight (its F'_g is only known to be >= F_g + extra_n, beyond the tolerance
    for extra_n = 10 N and F_g <= 20 N)."""
    return (not m["broke_at_f_g"] and not m["held_whole_interval"]
            and m["f_prime_minus_f_g_n"] <= max(TIGHT_ABS_N, TIGHT_REL * float(f_g_n)))


def source_stats(rows: list[dict], f_g_n) -> dict:
    """The statistics of one torque source over its per-grasp records ``rows`` of the grasps
    with F_g = ``f_g_n`` (N, one per row)."""
    if len(f_g_n) != len(rows):
        raise ValueError("source_stats needs one F_g per record")
    ok = [(m, f) for m, f in zip(rows, f_g_n, strict=True) if "error" not in m]
    tight = [tight_hold(m, f) for m, f in ok]
    ok = [m for m, _ in ok]
    dev = np.array([m["f_prime_minus_f_g_n"] for m in ok], dtype=float)
    hold = [m for m in ok if not m["broke_at_f_g"]]
    tau = [float(np.mean(np.abs(m["tau_nm"]))) for m in ok]
    return {
        "n": len(ok), "n_error": len(rows) - len(ok),
        "frac_hold_at_f_g": len(hold) / len(ok) if ok else None,
        # errors (e.g. the optimizer finds no torques) counted as not holding
        "frac_hold_at_f_g_incl_errors": len(hold) / len(rows) if rows else None,
        "f_prime_minus_f_g_n": _q(dev),
        "mean_abs_f_prime_minus_f_g_n": float(np.mean(np.abs(dev))) if dev.size else None,
        "frac_tight_hold": float(np.mean(tight)) if ok else None,
        "frac_f_prime_ge_f_g": float(np.mean(dev >= 0.0)) if dev.size else None,
        "frac_held_whole_interval": float(np.mean([m["held_whole_interval"] for m in ok]))
        if ok else None,
        "translation_mm": _q([m["translation_mm"] for m in hold], (50, 90)),
        "rotation_deg": _q([m["rotation_deg"] for m in hold], (50, 90)),
        "mean_abs_tau_nm": float(np.mean(tau)) if tau else None,
        # inference time of sources that report it (the network), s
        "compute_s": _q([m["compute_s"] for m in ok if "compute_s" in m], (50, 99)),
    }


def evaluated_records(doc: dict) -> list[dict]:
    return [r for r in doc["grasps"].values() if not r.get("skipped")]


def _family_of(rec: dict) -> str:
    return rec.get("family") or rec["object_spec"].split(":", 1)[0].split(";", 1)[0]


def _object_of(rec: dict) -> str:
    return rec.get("object_id") or rec["object_spec"]


def sources_present(doc: dict) -> list[str]:
    """The sources with at least one record in ``doc``, in the configuration's order."""
    recs = evaluated_records(doc)
    return [m for m in doc["config"]["methods"] if any(m in r.get("methods", {}) for r in recs)]


def _group_stats(recs: list[dict], methods) -> dict:
    out = {}
    for name in methods:
        sel = [r for r in recs if name in r.get("methods", {})]
        out[name] = source_stats([r["methods"][name] for r in sel], [r["f_g_n"] for r in sel])
    return out


def summary(doc: dict) -> dict:
    """Per source (``methods``): holding at F_g, the tight-hold share, F'_g - F_g quantiles
    (N), movement q50/q90 (mm, deg) over the grasps that hold at F_g, mean |tau| (N m);
    the same per object family (``by_family``) and per object (``by_object``)."""
    recs = evaluated_records(doc)
    methods = list(doc["config"]["methods"])
    noise = doc["config"].get("sensor_noise") or {}
    out = {"n_grasps": len(recs), "n_skipped": len(doc["grasps"]) - len(recs),
           # the sensor-noise level of the network sources' inputs (``perception.noise``)
           "sensor_noise": noise.get("level", "none") if isinstance(noise, dict) else str(noise),
           "n_objects": len({_object_of(r) for r in recs}), "methods": _group_stats(recs, methods),
           "by_family": {}, "by_object": {}}
    fams: dict[str, list] = collections.defaultdict(list)
    objs: dict[str, list] = collections.defaultdict(list)
    for r in recs:
        fams[_family_of(r)].append(r)
        objs[_object_of(r)].append(r)
    for fam in sorted(fams):
        rs = fams[fam]
        out["by_family"][fam] = {"n_grasps": len(rs), "n_objects": len({_object_of(r) for r in rs}),
                                 "methods": _group_stats(rs, methods)}
    for oid in sorted(objs):
        rs = objs[oid]
        out["by_object"][oid] = {"family": _family_of(rs[0]), "object_spec": rs[0]["object_spec"],
                                 "n_grasps": len(rs), "methods": _group_stats(rs, methods)}
    runs = doc.get("runs", [])
    out["runs"] = [{k: r.get(k) for k in ("engine", "workers", "n_new", "wall_s", "finished")}
                   for r in runs]
    return out


#: the ground truth's goals that ``by_family`` marks (docs/GROUND_TRUTH.md): hold at F_g on
#: >= 90 % of the grasps of every family; rotation q90 <= 3 deg and translation q90 <= 2 mm
#: over each split
HOLD_GOAL = 0.90
ROT_Q90_GOAL_DEG = 3.0
TRANSL_Q90_GOAL_MM = 2.0
#: the sampler's goal that ``by_family`` marks: skip share <= 10 % on every family
SKIP_GOAL = 0.10


def _family_row(recs: list[dict], method: str) -> dict:
    """One row of ``by_family`` over the visited records ``recs`` (skipped ones included)."""
    usable = [r for r in recs if not r.get("skipped")]
    sel = [r for r in usable if method in r.get("methods", {})]
    n_obj = len({_object_of(r) for r in recs})
    return {"n_objects": n_obj, "n_sampled": len(recs), "n_usable": len(usable),
            "usable_per_object": len(usable) / n_obj if n_obj else None,
            "skip_share": (len(recs) - len(usable)) / len(recs) if recs else None,
            "n_missing_method": len(usable) - len(sel),
            "stats": source_stats([r["methods"][method] for r in sel], [r["f_g_n"] for r in sel])}


def _set_rows(grasps) -> dict:
    """Per family of a grasp set (``tmd_torque.grasps.format.Grasp`` list): the objects the set
    was sampled on (its recorded ``grasp_set["objects"]`` where there is one, so that objects
    that kept no grasp count too; else the objects of its grasps), those with >= 1 grasp, and
    the grasps kept."""
    from tmd_torque.data.split import entry_from_id
    from tmd_torque.sim.evaluate import object_fields

    fam_of: dict[str, str] = {}
    kept: dict[str, int] = collections.Counter()
    listed: list[str] = []
    for g in grasps:
        f = object_fields(g)
        fam_of[f["object_id"]] = f["family"]
        kept[f["object_id"]] += 1
        for oid in (g.meta.get("grasp_set") or {}).get("objects") or ():
            if oid not in listed:
                listed.append(oid)
    for oid in listed:
        if oid not in fam_of:
            fam_of[oid] = entry_from_id(oid).family
    rows: dict[str, dict] = {}
    for oid, fam in fam_of.items():
        r = rows.setdefault(fam, {"n_objects": 0, "n_objects_with_grasps": 0, "n_grasps": 0})
        r["n_objects"] += 1
        r["n_objects_with_grasps"] += int(kept[oid] > 0)
        r["n_grasps"] += kept[oid]
    for r in rows.values():
        r["grasps_per_object"] = r["n_grasps"] / r["n_objects"]
    return rows


def by_family(doc: dict, method: str = "optimizer", grasps=None) -> dict:
    """The per-family table of one torque source ``method``: per object family of the visited
    grasps (the records of ``doc``, skipped ones included; the family from the grasp's object
    metadata) the objects, the sampled grasps the evaluation closed, the usable ones (F_g^max
    >= 0.1 N; their number per object is the yield), the skip share, and ``source_stats`` of
    ``method`` over the usable grasps (hold at F_g, tight-hold share, F'_g - F_g quantiles,
    movement q50 / q90 over the holding grasps); ``all``: the same over every visited grasp
    (the split). ``misses`` lists the goals a row misses (``HOLD_GOAL`` and ``SKIP_GOAL`` per
    family and split, "no usable grasp"; ``ROT_Q90_GOAL_DEG`` / ``TRANSL_Q90_GOAL_MM`` per
    split). With the evaluated grasp
    set ``grasps`` each family also gets ``set`` (``_set_rows``): the sampler's yield on all of
    the set's objects, evaluated or not. ValueError if ``method`` has no record."""
    recs = list(doc["grasps"].values())
    if not any(method in r.get("methods", {}) for r in recs):
        raise ValueError(f"no records of the source {method!r} in the results "
                         f"(sources: {', '.join(sources_present(doc)) or 'none'})")
    fams: dict[str, list] = collections.defaultdict(list)
    for r in recs:
        fams[_family_of(r)].append(r)
    sets = _set_rows(grasps) if grasps is not None else {}
    out = {"method": method, "splits": sorted({str(r.get("split")) for r in recs}),
           "families": {}, "all": _family_row(recs, method)}
    for fam in sorted(set(fams) | set(sets)):
        row = _family_row(fams.get(fam, []), method)
        if fam in sets:
            row["set"] = sets[fam]
        out["families"][fam] = row
    if sets:
        tot = {k: sum(v[k] for v in sets.values())
               for k in ("n_objects", "n_objects_with_grasps", "n_grasps")}
        tot["grasps_per_object"] = tot["n_grasps"] / tot["n_objects"] if tot["n_objects"] else None
        out["all"]["set"] = tot
    for key, row in [*out["families"].items(), ("all", out["all"])]:
        st, miss = row["stats"], []
        if st["frac_hold_at_f_g"] is None:
            miss.append("no usable grasp")
        elif st["frac_hold_at_f_g"] < HOLD_GOAL:
            miss.append("hold")
        if row["skip_share"] is not None and row["skip_share"] > SKIP_GOAL:
            miss.append("skip")
        if key == "all":
            if st["rotation_deg"]["q90"] is not None \
                    and st["rotation_deg"]["q90"] > ROT_Q90_GOAL_DEG:
                miss.append("rot. q90")
            if st["translation_mm"]["q90"] is not None \
                    and st["translation_mm"]["q90"] > TRANSL_Q90_GOAL_MM:
                miss.append("transl. q90")
        row["misses"] = miss
    return out


def by_family_markdown(bf: dict) -> str:
    """The table of ``by_family``: one row per family and one for the split."""
    has_set = "set" in bf["all"]
    head = ["family", "objects", "sampled", "usable (per object)", "skip share"]
    if has_set:
        head += ["set: objects (with grasps)", "set: grasps per object"]
    head += ["hold at F_g", "tight hold", "F'-F q10 / q50 / q90 (N)", "transl. q50 / q90 (mm)",
             "rot. q50 / q90 (deg)", "misses"]
    lines = [f"Source {bf['method']}, split(s) {', '.join(bf['splits'])}. Sampled: grasps the "
             "evaluation closed; usable: F_g^max >= 0.1 N; hold etc. over the usable grasps, "
             "movement over those that hold at F_g; misses: hold at F_g < "
             f"{100 * HOLD_GOAL:.0f} %, skip share > {100 * SKIP_GOAL:.0f} % (every row), "
             f"rot. q90 > {ROT_Q90_GOAL_DEG:g} deg, "
             f"transl. q90 > {TRANSL_Q90_GOAL_MM:g} mm (the split).", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]

    def row_md(key, r):
        st = r["stats"]
        d, t, ro = st["f_prime_minus_f_g_n"], st["translation_mm"], st["rotation_deg"]
        err = f" (+{st['n_error']} err)" if st["n_error"] else ""
        cells = [key, str(r["n_objects"]), str(r["n_sampled"]),
                 f"{r['n_usable']} ({_fmt(r['usable_per_object'], 1)})",
                 _fmt(r["skip_share"], pct=True)]
        if has_set:
            s_ = r.get("set")
            cells += ["-", "-"] if s_ is None else [
                f"{s_['n_objects']} ({s_['n_objects_with_grasps']})",
                _fmt(s_["grasps_per_object"], 1)]
        hold = st["frac_hold_at_f_g"]  # one decimal: 89.6 % is not "90 %" against the goal
        cells += [("-" if hold is None else f"{100 * hold:.1f} %") + err,
                  _fmt(st["frac_tight_hold"], pct=True),
                  f"{_fmt(d['q10'], 1)} / {_fmt(d['q50'], 1)} / {_fmt(d['q90'], 1)}",
                  f"{_fmt(t['q50'])} / {_fmt(t['q90'])}", f"{_fmt(ro['q50'])} / {_fmt(ro['q90'])}",
                  ", ".join(r["misses"]) or "-"]
        return "| " + " | ".join(cells) + " |"

    lines += [row_md(k, r) for k, r in bf["families"].items()]
    lines.append(row_md(f"**split ({', '.join(bf['splits'])})**", bf["all"]))
    return "\n".join(lines)


def _fmt(v, nd=2, pct=False) -> str:
    if v is None:
        return "-"
    return f"{100 * v:.0f} %" if pct else f"{v:.{nd}f}"


_MD_HEAD = ("| n | hold at F_g | tight hold | F'-F q10 / q50 / q90 (N) | "
            "transl. q50 / q90 (mm) | rot. q50 / q90 (deg) | mean abs tau (N m) |")


def _md_row(m: dict) -> str:
    d, t, r = m["f_prime_minus_f_g_n"], m["translation_mm"], m["rotation_deg"]
    n = f"{m['n']}" + (f" (+{m['n_error']} err)" if m["n_error"] else "")
    return (f"| {n} | {_fmt(m['frac_hold_at_f_g'], pct=True)} | "
            f"{_fmt(m['frac_tight_hold'], pct=True)} | "
            f"{_fmt(d['q10'], 1)} / {_fmt(d['q50'], 1)} / {_fmt(d['q90'], 1)} | "
            f"{_fmt(t['q50'])} / {_fmt(t['q90'])} | {_fmt(r['q50'])} / {_fmt(r['q90'])} | "
            f"{_fmt(m['mean_abs_tau_nm'], 3)} |")


#: F_g bins (N) of ``by_load``: light loads finely, where the 1 N floor of the tight-hold
#: tolerance applies (F_g < 4 N)
LOAD_EDGES_N = (0.0, 1.0, 2.0, 4.0, 7.0, 10.0, 20.0)


def by_load(doc: dict, edges=LOAD_EDGES_N) -> list[dict]:
    """``source_stats`` of every source over the evaluated grasps with F_g in [lo, hi) per bin
    of ``edges`` (N; the last bin includes its upper edge)."""
    recs, methods = evaluated_records(doc), sources_present(doc)
    out = []
    for k, (lo, hi) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
        last = k == len(edges) - 2
        sel = [r for r in recs if lo <= r["f_g_n"] < hi or (last and r["f_g_n"] == hi)]
        out.append({"f_g_lo_n": lo, "f_g_hi_n": hi, "n_grasps": len(sel),
                    "sources": _group_stats(sel, methods)})
    return out


def by_load_markdown(doc: dict, edges=LOAD_EDGES_N) -> str:
    """One row per F_g bin, one column per source: tight-hold share / share holding at F_g /
    rotation q90 (deg) over the holding grasps."""
    rows = by_load(doc, edges)
    methods = list(rows[0]["sources"]) if rows else sources_present(doc)
    lines = ["| F_g (N) | grasps | " + " | ".join(methods) + " |",
             "|---|---|" + "---|" * len(methods)]
    for b in rows:
        cells = []
        for m in methods:
            st = b["sources"][m]
            if not st["n"]:
                cells.append("-")
                continue
            rot = st["rotation_deg"]["q90"]
            cells.append(f"{100 * st['frac_tight_hold']:.0f} % / "
                         f"{100 * st['frac_hold_at_f_g']:.0f} % / "
                         f"{'-' if rot is None else f'{rot:.1f}'}")
        lines.append(f"| {b['f_g_lo_n']:g}-{b['f_g_hi_n']:g} | {b['n_grasps']} | "
                     + " | ".join(cells) + " |")
    return "\n".join(lines)


@dataclass(frozen=True)
class GoalMetric:
    """One goal number of ``bootstrap``: its ``source_stats`` entry, its table label, and
    whether larger is better (the shares) or smaller (the movement q90s)."""

    key: str
    sub: str | None
    label: str
    share: bool

    def of(self, st: dict):
        return st[self.key] if self.sub is None else st[self.key][self.sub]


BOOTSTRAP_METRICS = {
    "hold": GoalMetric("frac_hold_at_f_g", None, "hold at F_g (%)", True),
    "tight_hold": GoalMetric("frac_tight_hold", None, "tight hold (%)", True),
    "transl_q90_mm": GoalMetric("translation_mm", "q90", "transl. q90 (mm)", False),
    "rot_q90_deg": GoalMetric("rotation_deg", "q90", "rot. q90 (deg)", False)}


def bootstrap(doc: dict, *, n_boot: int = 2000, seed: int = 0, level: float = 0.9,
              reference: str | None = "baseline-scaled") -> dict:
    """How sure the goal numbers are: an object-cluster bootstrap of the evaluation.

    The grasps of one object are not independent (same shape, often similar grasps), so a
    replicate draws the n_obj OBJECTS with replacement (``default_rng(seed).integers(0, n_obj,
    (n_boot, n_obj))``, objects in sorted order) and takes all their grasps; every metric of
    ``BOOTSTRAP_METRICS`` is then ``source_stats`` of that multiset, for every source on the
    same replicate (paired: the sources ran the same grasps). Per source and metric: the point
    estimate (all grasps, = ``summary``), the central ``level`` interval of the replicates, and,
    for the sources other than ``reference``, the same for the difference source - reference
    with the share of replicates in which the source is better (larger for the shares, smaller
    for the movement q90s)."""
    if not 0.0 < level < 1.0 or n_boot < 1:
        raise ValueError("need 0 < level < 1 and n_boot >= 1")
    recs, methods = evaluated_records(doc), sources_present(doc)
    if reference is not None and reference not in methods:
        reference = None
    objs = sorted({_object_of(r) for r in recs})
    by_obj = collections.defaultdict(list)
    for r in recs:
        by_obj[_object_of(r)].append(r)
    draws = np.random.default_rng(seed).integers(0, len(objs), (n_boot, len(objs)))

    def stats_of(sel):
        return {m: {k: g.of(st) for k, g in BOOTSTRAP_METRICS.items()}
                for m, st in _group_stats(sel, methods).items()}

    point = stats_of(recs)
    reps = [stats_of([r for j in row for r in by_obj[objs[j]]]) for row in draws]
    lo_q, hi_q = 100 * (1 - level) / 2, 100 * (1 + level) / 2

    def interval(vals):
        v = np.array([np.nan if x is None else x for x in vals], dtype=float)
        v = v[np.isfinite(v)]
        return [float(np.percentile(v, lo_q)), float(np.percentile(v, hi_q))] if v.size else None

    out = {"n_boot": n_boot, "seed": seed, "level": level, "n_objects": len(objs),
           "n_grasps": len(recs), "reference": reference, "sources": {}}
    for m in methods:
        row = {}
        for k in BOOTSTRAP_METRICS:
            row[k] = {"point": point[m][k], "interval": interval([r[m][k] for r in reps])}
            if reference is not None and m != reference:
                d = [None if r[m][k] is None or r[reference][k] is None
                     else r[m][k] - r[reference][k] for r in reps]
                dv = np.array([x for x in d if x is not None], dtype=float)
                sign = 1.0 if BOOTSTRAP_METRICS[k].share else -1.0
                row[k]["minus_reference"] = {
                    "point": None if point[m][k] is None or point[reference][k] is None
                    else point[m][k] - point[reference][k],
                    "interval": interval(d),
                    "p_better": float(np.mean(sign * dv > 0)) if dv.size else None}
        out["sources"][m] = row
    return out


def bootstrap_markdown(b: dict) -> str:
    """A table of ``bootstrap``: per source and metric the point and its interval, and the
    difference to the reference with the share of replicates in which the source is better."""
    def f(k, v):
        return "-" if v is None else (f"{100 * v:.1f}" if BOOTSTRAP_METRICS[k].share
                                      else f"{v:.2f}")

    names = {k: g.label for k, g in BOOTSTRAP_METRICS.items()}
    lines = [f"Object-cluster bootstrap: {b['n_boot']} replicates of the {b['n_objects']} objects "
             f"({b['n_grasps']} grasps), central {100 * b['level']:.0f} % intervals"
             + (f"; difference to {b['reference']} with the share of replicates in which the "
                "source is better" if b["reference"] else "") + ".", "",
             "| source | " + " | ".join(names.values()) + " |", "|---|" + "---|" * len(names)]
    for m, row in b["sources"].items():
        cells = []
        for k in names:
            c = row[k]
            iv = c["interval"]
            lo, hi = (f(k, iv[0]), f(k, iv[1])) if iv else ("-", "-")
            cell = f"{f(k, c['point'])} [{lo}, {hi}]"
            d = c.get("minus_reference")
            if d is not None and d["point"] is not None:
                cell += f"; {'+' if d['point'] >= 0 else ''}{f(k, d['point'])}, better in " \
                        f"{100 * d['p_better']:.0f} %"
            cells.append(cell)
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def summary_markdown(doc_or_summary: dict, *, per_object: bool = True) -> str:
    """Markdown tables of ``summary``: all grasps per source, per family x source and (with
    ``per_object``) per object x source. Accepts a results document or its summary."""
    s = summary(doc_or_summary) if "grasps" in doc_or_summary else doc_or_summary
    methods = [m for m, st in s["methods"].items() if st["n"] or st["n_error"]]
    sep = "|" + "---|" * (_MD_HEAD.count("|") - 1)
    lines = [f"{s['n_grasps']} grasps on {s['n_objects']} objects ({s['n_skipped']} skipped: "
             "F_g^max < 0.1 N). Movement over the grasps that hold at F_g; errors: the source "
             "gave no torques (counted in n, not in the shares)."
             + ("" if s.get("sensor_noise", "none") == "none" else
                f" Sensor noise of the network sources' inputs: {s['sensor_noise']} "
                "(docs/SENSOR_NOISE.md)."), "",
             "| source " + _MD_HEAD, "|---" + sep]
    lines += [f"| {m} " + _md_row(s["methods"][m]) for m in methods]
    groups = [("family", s["by_family"])] + ([("object", s["by_object"])] if per_object else [])
    for label, table in groups:
        lines += ["", f"Per {label}:", "", f"| {label} | source " + _MD_HEAD, "|---|---" + sep]
        for key, g in table.items():
            for m in methods:
                st = g["methods"].get(m)
                if st and (st["n"] or st["n_error"]):
                    lines.append(f"| {key} | {m} " + _md_row(st))
    return "\n".join(lines) + "\n"
