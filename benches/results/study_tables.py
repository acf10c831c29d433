#!/usr/bin/env python3
"""The GPU study table of docs/results-*.md from `rayflow study accel` CSVs: one row per GPU
configuration, G rays/s per ray kind, before and after, and the mismatches against the CPU.

    python3 benches/results/study_tables.py BEFORE/study.csv AFTER/study.csv [MORE.csv ...]

Configurations found only in the later files (variants) get an empty "before". The ratio is
after / before of the same configuration on the same rays.
"""
import csv
import sys

KINDS = ["primary", "shadow", "diffuse"]


def load(path):
    out = {}
    for r in csv.DictReader(open(path)):
        if r["device"] != "gpu":
            continue
        out.setdefault(r["config"], {})[r["ray_kind"]] = r
    return out


before = load(sys.argv[1])
after = {}
for p in sys.argv[2:]:
    for cfg, kinds in load(p).items():
        after.setdefault(cfg, {}).update(kinds)

configs = list(before) + [c for c in after if c not in before]
head = " | ".join(f"{k} before | {k} after | ×" for k in KINDS)
print(f"| config | {head} | mismatches before / after |")
print("|---|" + "---:|---:|---:|" * len(KINDS) + "---|")


def g(rows, k):
    r = rows.get(k) if rows else None
    return float(r["mrays_per_s"]) / 1000 if r else None


for cfg in configs:
    b, a = before.get(cfg), after.get(cfg)
    cells = []
    for k in KINDS:
        x, y = g(b, k), g(a, k)
        cells.append("–" if x is None else f"{x:.2f}")
        cells.append("–" if y is None else f"{y:.2f}")
        cells.append(f"{y / x:.2f}" if x and y else "–")
    mb = sum(int(r["mismatches"]) for r in (b or {}).values()) if b else "–"
    ma = sum(int(r["mismatches"]) for r in (a or {}).values()) if a else "–"
    print(f"| `{cfg}` | " + " | ".join(cells) + f" | {mb} / {ma} |")
