"""Camera hierarchy classifier: accuracy over many seeds, and time against the number of rays.

No installed peer (poselib, pycolmap, OpenCV) classifies cameras, so there is no side-by-side
comparison; the figures are raycam's alone, on one thread.

* synthetic: every class of seed Table 1 built from its entities (tests/classify/synth.py),
  120 rays, sigma 1e-4, 1e-3, 1e-2 of the scene, SEEDS seeds;
* devices: every raycam.sim device, every 16th pixel, sigma 1e-5, 1e-4, 1e-3 m, SEEDS seeds;
* time: classify() on the spherical mirror's rays at pixel steps 16, 8, 4.

    python benchmarks/bench_classify.py [--seeds 20] [--json out.json]
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter

import numpy as np

from common import ROOT, run_metadata, single_thread, time_call, write_json

single_thread()
sys.path.insert(0, str(ROOT / "tests"))

import raycam.sim as sim  # noqa: E402
from classify import synth  # noqa: E402
from raycam.classify import classify  # noqa: E402
from raycam.classify.devices import classify_device, device_rays, perturb_rays  # noqa: E402


def accuracy(seeds: int) -> tuple[list[str], dict]:
    rows, out = [], {}
    miss: Counter = Counter()
    total: Counter = Counter()
    for seed in range(seeds):
        for k, (kind, gen) in enumerate(synth.GENERATORS.items()):
            for j, sigma in enumerate((1e-4, 1e-3, 1e-2)):
                rng = np.random.default_rng([seed, k, j])
                rs = gen(rng, n=120)
                got = classify(rs.rays(sigma, rng), sigma, scene_scale=1.0).name
                total[("synthetic", sigma)] += 1
                miss[("synthetic", sigma)] += got != rs.name
        for k, name in enumerate(sim.DEVICES):
            dev = sim.device(name)
            for j, sigma in enumerate((1e-5, 1e-4, 1e-3)):
                got = classify_device(dev, sigma, np.random.default_rng([seed, 100 + k, j]), step=16).name
                total[("devices", sigma)] += 1
                if got != dev.true_class:
                    miss[("devices", sigma)] += 1
                    out.setdefault("device_misses", []).append([name, sigma, got])
    rows.append("| ray sets | sigma | runs | correct |")
    rows.append("|---|---|---|---|")
    for key in total:
        rows.append(f"| {key[0]} | {key[1]:g} | {total[key]} | {total[key] - miss[key]} |")
    out["accuracy"] = {f"{a}@{s:g}": [total[(a, s)], total[(a, s)] - miss[(a, s)]] for a, s in total}
    return rows, out


def timing() -> tuple[list[str], dict]:
    dev = sim.device("spherical-mirror")
    rows = ["| pixel step | rays | classify() median s | IQR s |", "|---|---|---|---|"]
    out = {}
    for step in (16, 8, 4):
        rays = perturb_rays(device_rays(dev, step), 1e-4, np.random.default_rng(0))
        t = time_call(lambda: classify(rays, 1e-4, scene_scale=1.0), repeats=3, warmup=1)
        rows.append(f"| {step} | {len(rays)} | {t['median_s']:.2f} | {t['iqr_s']:.2f} |")
        out[str(len(rays))] = t
    return rows, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    meta = run_metadata()
    acc_rows, acc = accuracy(args.seeds)
    t_rows, t = timing()
    print(f"commit {meta['commit']}, {meta['cpu']}, {meta['cores']} cores, threads {meta['threads']}\n")
    print("\n".join(acc_rows))
    if acc.get("device_misses"):
        print("\ndevice misses:", acc["device_misses"])
    print()
    print("\n".join(t_rows))
    write_json(args.json, {"meta": meta, **acc, "timing": t})


if __name__ == "__main__":
    main()
