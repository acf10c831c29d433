#!/usr/bin/env python3
"""The per-scene tables of docs/results-*.md from a hybrid-vs-path results.csv.

    python3 benches/results/hybrid_tables.py benches/results/h100-hybrid-vs-path/results.csv

For each scene and budget: both integrators' samples, relMSE and worst pixel, their ratio
(above 1: the hybrid wins; ✗ where it does not, and a hybrid worst pixel above path's), the
hybrid's mean luminance against the reference and its cache. Then the count of cases that
meet each bar of the suite.
"""
import csv
import sys

rows = list(csv.DictReader(open(sys.argv[1])))
runs = {(r["scene"], r["variant"], r["budget"]): r for r in rows}
scenes = list(dict.fromkeys(r["scene"] for r in rows))
budgets = list(dict.fromkeys(r["budget"] for r in rows))
wins = worst_ok = low_spp = low_spp_3x = cases = 0
for scene in scenes:
    print(f"### {scene}\n")
    print("| budget | `path` spp | `path` relMSE | `path` worst pixel | `hybrid` spp | `hybrid` relMSE"
          " | `hybrid` worst pixel | path / hybrid | `hybrid` mean luminance | cache (records) |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for b in budgets:
        p, h = runs.get((scene, "path", b)), runs.get((scene, "hybrid", b))
        if not p or not h or p["status"] != "ok" or h["status"] != "ok":
            continue
        cases += 1
        ratio = float(p["rel_mse"]) / float(h["rel_mse"])
        wp, wh = float(p["worst_pixel_rel_se"]), float(h["worst_pixel_rel_se"])
        wins += ratio >= 1
        worst_ok += wh <= wp
        if float(p["spp"]) < 32:
            low_spp += 1
            low_spp_3x += ratio >= 3
        lum = 100 * (float(h["mean_lum_test"]) / float(h["mean_lum_ref"]) - 1)
        cache = f"{1000 * float(h['cache_build_seconds']):.0f} ms ({h['cache_records']})"
        print(f"| {b} s | {float(p['spp']):.0f} | {float(p['rel_mse']):.2e} | {wp:.2e}"
              f" | {float(h['spp']):.0f} | {float(h['rel_mse']):.2e} | {wh:.2e}{'' if wh <= wp else ' ✗'}"
              f" | {ratio:.2f}×{'' if ratio >= 1 else ' ✗'} | {lum:+.3f} % | {cache} |")
    print()
print(f"hybrid relMSE <= path's: {wins} of {cases}; worst pixel <= path's: {worst_ok} of {cases};"
      f" at least 3x where path has < 32 spp: {low_spp_3x} of {low_spp}")
