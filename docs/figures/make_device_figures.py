"""One figure per simulated device: its projection rays in 3D (in the spirit of the seed's Fig. 1).

Usage:  PYTHONPATH=src python docs/figures/make_device_figures.py [OUTDIR]
Writes OUTDIR/<device>.png (default docs/figures/devices/), 100 dpi, matplotlib Agg.

Each figure shows a sparse fan of pixel rays (coloured by pixel position), the device's
physical parts (mirror surface, pinhole, sensor, slits, motion path) in grey, the camera-side
segments of catadioptric rays as thin grey lines, and the true incidence entities (centre,
axis, slits) in red.
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import raycam.sim as sim  # noqa: E402
from raycam.geometry import point_on_line  # noqa: E402

RAY_LENGTH = {"pinhole": 0.6, "central-1d": 0.6, "fisheye": 0.5, "fisheye-noncentral": 0.5,
              "spherical-mirror": 0.12, "hyperbolic-mirror": 0.1, "hyperbolic-mirror-misaligned": 0.1,
              "parabolic-mirror": 0.08, "stereo-rig": 0.5, "three-camera-rig": 0.5, "x-slit": 0.25,
              "pushbroom": 0.5, "noncentral-1d": 0.12}


def fan_pixels(dev: sim.Device, n: int = 9) -> np.ndarray:
    """A sparse grid of about n x n pixels inside the mask (per sub-image for rigs)."""
    if dev.is_1d:
        return np.c_[np.linspace(0, dev.width - 1, 25), np.zeros(25)]
    step = max(1, min(dev.width, dev.height) // n)
    if isinstance(dev, sim.Rig):
        step = max(1, min(dev.cams[0].width, dev.height) // 6)
    return dev.pixels(step)


def draw_quadric_mirror(ax, dev: sim.Catadioptric) -> None:
    """The mirror as the surface hit by a polar grid of camera rays (its physical extent)."""
    c = np.array([(dev.width - 1) / 2.0, (dev.height - 1) / 2.0])
    r = np.linspace(0, dev.image_radius * 0.9999 if dev.image_radius else 1, 14)
    phi = np.linspace(0, 2 * np.pi, 37)
    R, PHI = np.meshgrid(r, phi)
    uv = np.c_[c[0] + (R * np.cos(PHI)).ravel(), c[1] + (R * np.sin(PHI)).ravel()]
    P, _, hit = dev.mirror_hit(uv)
    P = P.reshape(R.shape + (3,))
    ax.plot_wireframe(P[..., 0], P[..., 2], -P[..., 1], color="0.6", linewidth=0.4)


def draw(dev: sim.Device, path: Path) -> None:
    fig = plt.figure(figsize=(4.4, 3.8))
    ax = fig.add_subplot(projection="3d")
    uv = fan_pixels(dev)
    rays, ok = dev.rays(uv)
    rays, uv = rays[ok], uv[ok]
    L = RAY_LENGTH.get(dev.name, 0.4)
    o, e = rays.origins, rays.points_at(np.full(len(rays), L))
    colours = plt.cm.viridis((uv[:, 0] + 0.37 * uv[:, 1]) / (dev.width + 0.37 * dev.height))
    # axes: x right, z forward (drawn as the plot's y), -y up (the plot's z)
    for a, b, col in zip(o, e, colours):
        ax.plot([a[0], b[0]], [a[2], b[2]], [-a[1], -b[1]], color=col, linewidth=0.7)
    if isinstance(dev, sim.Catadioptric):
        draw_quadric_mirror(ax, dev)
        cam = dev.camera_center
        if dev.K is not None:
            for p in o[:: max(1, len(o) // 40)]:
                ax.plot([cam[0], p[0]], [cam[2], p[2]], [-cam[1], -p[1]], color="0.75", linewidth=0.4)
            ax.scatter([cam[0]], [cam[2]], [-cam[1]], color="k", s=12)
        else:
            for p in o[:: max(1, len(o) // 40)]:
                ax.plot([p[0], p[0]], [0.0, p[2]], [-p[1], -p[1]], color="0.75", linewidth=0.4)
    else:
        ax.scatter(o[:, 0], o[:, 2], -o[:, 1], color="0.3", s=2)
    ent = dev.entities
    for X in ent["points"]:
        ax.scatter([X[0]], [X[2]], [-X[1]], color="red", s=30, depthshade=False)
    for line in ent["lines"]:
        d, m = line[:3], line[3:]
        if np.linalg.norm(d) == 0:  # a line at infinity: drawn as text
            ax.text2D(0.02, 0.02, f"+ line at infinity of the planes with normal {np.round(m, 3)}", transform=ax.transAxes,
                      color="red", fontsize=7)
            continue
        p0 = point_on_line(line[None])[0]
        s = 0.6 * L
        ax.plot([p0[0] - s * d[0], p0[0] + s * d[0]], [p0[2] - s * d[2], p0[2] + s * d[2]],
                [-(p0[1] - s * d[1]), -(p0[1] + s * d[1])], color="red", linewidth=1.8)
    ax.set_xlabel("x")
    ax.set_ylabel("z (forward)")
    ax.set_zlabel("-y (up)")
    ax.set_title(f"{dev.name}: {dev.true_class}", fontsize=10)
    pts = np.concatenate([o, e])
    mid, half = 0.5 * (pts.min(0) + pts.max(0)), 0.5 * (pts.max(0) - pts.min(0)).max()
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[2] - half, mid[2] + half)
    ax.set_zlim(-mid[1] - half, -mid[1] + half)
    ax.tick_params(labelsize=6)
    ax.view_init(elev=20, azim=-60)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv: list[str]) -> int:
    out = Path(argv[1]) if len(argv) > 1 else Path(__file__).resolve().parent / "devices"
    out.mkdir(parents=True, exist_ok=True)
    for name in sim.DEVICES:
        draw(sim.device(name), out / f"{name}.png")
        print(out / f"{name}.png")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
