#!/usr/bin/env python3
"""rayflow's time to a relMSE against a peer CPU renderer's, from a bench's results.json.

Reads the results of benches/suites/cpu-vs-peer.toml (time-budget runs of `path` and
`hybrid`), interpolates each variant's time to every error level in log-log between the
runs that bracket it (as `rayflow bench`'s summary does), does the same for the peer's
anchor points, and prints each bar: `path` at most the peer's time to the same error,
`hybrid` at most a quarter of it. A level outside a curve's runs is extrapolated along its
last segment and marked so.

    python3 scripts/cpu_vs_peer.py target/bench/cpu-vs-peer/results.json

The anchors: Mitsuba 3.9.1 `llvm_ad_rgb`, 2 threads, on the 2-core development machine
(seconds, relMSE against the same reference). A scene without anchors is reported without
bars; add its points with --anchor SCENE:SECONDS:RELMSE (repeatable).
"""

import argparse
import json
import math
import sys

ANCHORS = {
    "cornell-teapot": [(6.1, 3.50e-4), (22.3, 9.16e-5)],
}
LEVELS = [2e-4, 5e-5]
BARS = {"path": 1.0, "hybrid": 0.25}


def time_to(points, level):
    """(seconds, extrapolated) to reach `level` on the curve `points` [(seconds, error)]."""
    pts = sorted(p for p in points if p[0] > 0 and p[1] > 0)
    if len(pts) < 2:
        return None, False
    for (t0, e0), (t1, e1) in zip(pts, pts[1:]):
        if (e0 - level) * (e1 - level) <= 0 and e0 != e1:
            return log_interp(t0, e0, t1, e1, level), False
    # Outside the runs: along the end segment nearest the level.
    (t0, e0), (t1, e1) = (pts[-2], pts[-1]) if level < pts[-1][1] else (pts[0], pts[1])
    if e0 == e1:
        return None, True
    return log_interp(t0, e0, t1, e1, level), True


def log_interp(t0, e0, t1, e1, level):
    s = (math.log(level) - math.log(e0)) / (math.log(e1) - math.log(e0))
    return math.exp(math.log(t0) + s * (math.log(t1) - math.log(t0)))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("results", help="results.json of the cpu-vs-peer suite")
    ap.add_argument("--anchor", action="append", default=[], metavar="SCENE:SECONDS:RELMSE")
    a = ap.parse_args()
    anchors = {k: list(v) for k, v in ANCHORS.items()}
    for spec in a.anchor:
        try:
            scene, t, e = spec.split(":")
            anchors.setdefault(scene, []).append((float(t), float(e)))
        except ValueError:
            sys.exit(f"--anchor {spec}: expected SCENE:SECONDS:RELMSE")
    try:
        with open(a.results) as f:
            results = json.load(f)
    except (OSError, json.JSONDecodeError) as e:
        sys.exit(f"{a.results}: {e}")
    curves = {}
    for r in results.get("runs", []):
        if r.get("status") != "ok" or r.get("seconds") is None or r.get("rel_mse") is None:
            continue
        curves.setdefault((r["scene"], r["variant"]), []).append((r["seconds"], r["rel_mse"]))
    if not curves:
        sys.exit(f"{a.results}: no finished runs with a time and a relMSE")
    print("| scene | variant | relMSE | rayflow s | peer s | ratio | bar | met |")
    print("|---|---|---:|---:|---:|---:|---:|---|")
    for (scene, variant), pts in sorted(curves.items()):
        for level in LEVELS:
            t, ext = time_to(pts, level)
            peer, pext = (None, False)
            if scene in anchors:
                peer, pext = time_to(anchors[scene], level)
            ts = "—" if t is None else f"{t:.2f}{' (extrap.)' if ext else ''}"
            ps = "—" if peer is None else f"{peer:.2f}{' (extrap.)' if pext else ''}"
            if t is not None and peer is not None:
                ratio = t / peer
                bar = BARS.get(variant)
                met = "—" if bar is None else ("yes" if ratio <= bar else "no")
                print(f"| {scene} | {variant} | {level:.0e} | {ts} | {ps} | {ratio:.2f} | "
                      f"{'—' if bar is None else f'≤ {bar:g}'} | {met} |")
            else:
                print(f"| {scene} | {variant} | {level:.0e} | {ts} | {ps} | — | — | no anchor |")


if __name__ == "__main__":
    main()
