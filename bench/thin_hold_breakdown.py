"""Hold at F_g of an evaluation (``sim evaluate --methods optimizer``) split by grasp type,
fingers in contact, load share and pinch aim offset (docs/GROUND_TRUTH.md, section 18).

    scripts/tmd python bench/thin_hold_breakdown.py out/thin_hold_final \
        bench/data/thin_hold/grasps_final.json

Counts the usable grasps with torques (records skipped by the evaluation, or whose source gave
no torques, are left out); "held" = not broken at F_g. The aim offset of a pinch: the
horizontal distance of its planned aim point (``meta["aim_object_m"]``) from the centre of
mass's vertical (mm).
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path

import numpy as np


def rows_of(eval_dir: Path, grasp_file: Path) -> list[dict]:
    from tmd_torque.objects import load_object

    doc = json.loads((eval_dir / "results.json").read_text())
    grasps = json.loads(grasp_file.read_text())["grasps"]
    objs: dict = {}
    out = []
    for i, rec in doc["grasps"].items():
        m = (rec.get("methods") or {}).get("optimizer") or {}
        if rec.get("skipped") or "broke_at_f_g" not in m:
            continue
        g = grasps[int(i)]
        if g["object_spec"] != rec["object_spec"]:
            raise ValueError(f"record {i} is not grasp {i} of {grasp_file}")
        meta = g["meta"]
        t = meta.get("grasp_type", "power") + ("/rim" if meta.get("power_rim") else "")
        off = None
        if "aim_object_m" in meta:
            if g["object_spec"] not in objs:
                objs[g["object_spec"]] = load_object(g["object_spec"])
            c = objs[g["object_spec"]].com_object_m
            off = 1e3 * float(np.linalg.norm(np.asarray(meta["aim_object_m"])[:2] - c[:2]))
        out.append({"family": rec["family"], "type": t, "held": not m["broke_at_f_g"],
                    "fingers": len(rec["closed"]["fingers_in_contact"]),
                    "load": rec["f_g_n"] / rec["f_g_max_n"], "aim_offset_mm": off})
    return out


def table(rows: list[dict], key, title: str) -> list[str]:
    acc: dict = defaultdict(list)
    for r in rows:
        k = key(r)
        if k is not None:
            acc[k].append(r["held"])
    lines = [f"| {title} | n | held | hold at F_g |", "|---|---|---|---|"]
    for k in sorted(acc, key=str):
        v = acc[k]
        lines.append(f"| {k} | {len(v)} | {sum(v)} | {100.0 * np.mean(v):.1f} % |")
    return lines


def offset_bin(r: dict):
    off = r["aim_offset_mm"]
    if off is None:
        return None
    for lo, hi in ((0, 2), (2, 4), (4, 7), (7, 10)):
        if off < hi:
            return f"{lo}-{hi} mm"
    return ">= 10 mm"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("pairs", nargs="+", metavar="EVAL_DIR GRASP_FILE",
                    help="evaluation folders, each followed by its grasp file")
    args = ap.parse_args(argv)
    if len(args.pairs) % 2:
        ap.error("give EVAL_DIR GRASP_FILE pairs")
    rows = []
    for k in range(0, len(args.pairs), 2):
        rows += rows_of(Path(args.pairs[k]), Path(args.pairs[k + 1]))
    for key, title in ((lambda r: r["type"], "grasp type"),
                       (lambda r: f"{r['family']}, {r['type']}", "family, type"),
                       (lambda r: r["fingers"], "fingers in contact"),
                       (lambda r: "< 0.5" if r["load"] < 0.5 else ">= 0.5", "F_g / F_g^max"),
                       (offset_bin, "pinch aim offset")):
        print("\n".join(table(rows, key, title)) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
