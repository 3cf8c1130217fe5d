"""The report's figures, drawn with matplotlib (Agg) and returned as ``data:image/png;base64`` URIs.

Every function takes an :class:`~reflectscan.report.experiments.ObjectRun`
(or sweep rows) and returns one URI; nothing is fetched or linked.
"""

from __future__ import annotations

import base64
import io

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from core.estimation import fold_profile  # noqa: E402
from core.session import srgb_encode, to_uint8  # noqa: E402
from reflectscan.commands.compare import difference_map  # noqa: E402

plt.rcParams.update({"font.size": 8, "figure.dpi": 100, "savefig.dpi": 100})


def uri(fig) -> str:
    """The figure as a PNG data URI (no metadata, so the bytes depend on the pixels only); closes it."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", bbox_inches="tight", metadata={"Software": None})
    plt.close(fig)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def image_uri(img: np.ndarray) -> str:
    """An (h, w, 3) uint8 image as a PNG data URI."""
    fig = plt.figure(figsize=(img.shape[1] / 100, img.shape[0] / 100))
    ax = fig.add_axes((0, 0, 1, 1))
    ax.imshow(img, interpolation="nearest")
    ax.axis("off")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    plt.close(fig)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def _albedo_image(a: np.ndarray | None, valid: np.ndarray) -> np.ndarray:
    if a is None:
        return np.zeros(valid.shape + (3,), np.uint8)
    return to_uint8(srgb_encode(np.clip(np.where(valid[..., None], np.nan_to_num(a), 0.0), 0, 1)))


def fig8(r) -> str:
    """Fig. 8 (a)-(f): albedo, range depth, diffuse and specular counts of the selection, both coverage curves."""
    fig, ax = plt.subplots(2, 3, figsize=(12, 6))
    ax[0, 0].imshow(_albedo_image(r.maps["ground_truth"]["albedo"], r.valid), aspect="auto")
    ax[0, 0].set_title("(a) true albedo")
    depth = np.where(r.valid, np.linalg.norm(np.nan_to_num(r.points[..., [0, 2]]), axis=-1), np.nan)
    im = ax[0, 1].imshow(depth, cmap="viridis", aspect="auto")
    fig.colorbar(im, ax=ax[0, 1], label="distance from the axis (mm)")
    ax[0, 1].set_title("(b) range image")
    for target, key, title in ((ax[0, 2], "diffuse selected", "(c) diffuse-only lights per pixel"),
                               (ax[1, 0], "specular selected", "(d) strong-specular lights per pixel")):
        im = target.imshow(np.where(r.valid, r.counts[key], np.nan).astype(float), cmap="magma", aspect="auto")
        fig.colorbar(im, ax=target)
        target.set_title(title)
    for a_, purpose, title in ((ax[1, 1], "diffuse", "(e) diffuse coverage"),
                               (ax[1, 2], "specular", "(f) specular coverage")):
        sel = r.curves[f"selected_{purpose}"]
        allc = r.curves[f"all_{purpose}"]
        a_.plot(np.arange(1, len(allc) + 1), 100 * np.asarray(allc), color="0.6", label="greedy over all 60")
        a_.plot(np.arange(1, len(sel) + 1), 100 * np.asarray(sel), "o-", ms=3, label="selected")
        a_.set_xlabel("lights")
        a_.set_ylabel("coverage (%)")
        a_.set_title(title)
        a_.legend(loc="lower right")
    for a_ in ax.ravel()[:4]:
        a_.set_xticks([])
        a_.set_yticks([])
    fig.suptitle(f"{r.name} {r.size[0]}x{r.size[1]}")
    return uri(fig)


def _fold_columns(r) -> tuple[np.ndarray, np.ndarray]:
    """Column order putting the crease in the middle, and the offsets (columns) of the valid run around it."""
    w = r.size[0]
    h = r.valid.shape[0]
    band = r.near_crease[int(0.4 * h):max(int(0.6 * h), int(0.4 * h) + 1)].any(0)
    if band.any():
        ang = 2 * np.pi * np.flatnonzero(band) / w
        centre = int(round(np.angle(np.exp(1j * ang).mean()) / (2 * np.pi) * w)) % w
    else:
        centre = w // 2
    order = (np.arange(w) + centre - w // 2) % w
    has = r.valid[:, order].any(0)
    lo = hi = w // 2
    while lo > 0 and has[lo - 1]:
        lo -= 1
    while hi < w - 1 and has[hi + 1]:
        hi += 1
    keep = np.arange(lo, hi + 1)
    return order[keep], keep - w // 2


def fold_figure(runs) -> str:
    """Fig. 9 and 10: albedo across the fold (median of rows 40-60 %), proposed, conventional and true."""
    fig, axes = plt.subplots(1, len(runs), figsize=(6 * len(runs), 3.6), squeeze=False)
    for ax, r in zip(axes[0], runs, strict=True):
        cols, offset = _fold_columns(r)
        chans = ("R", "G", "B") if _coloured(r) else ("mean",)
        for key, style, label in (("ground_truth", "-", "ground truth"), ("results", "o", "proposed"),
                                  ("conventional", "x", "conventional")):
            p = fold_profile(r.maps[key]["albedo"], r.valid)[cols]
            for c, ch in enumerate(chans):
                y = p.mean(-1) if ch == "mean" else p[:, c]
                colour = {"R": "tab:red", "G": "tab:green", "B": "tab:blue", "mean": "k"}[ch]
                ax.plot(offset, y, style, color=colour, ms=3, alpha=0.9 if key != "conventional" else 0.6,
                        label=f"{label}{'' if ch == 'mean' else ' ' + ch}")
        ax.axvline(0, color="0.7", lw=0.8)
        ax.set_xlabel("columns from the crease (region I left, region II right)")
        ax.set_ylabel("albedo")
        ax.set_title(f"{r.name}: albedo across the fold")
        ax.legend(fontsize=6, ncol=3)
    return uri(fig)


def _coloured(r) -> bool:
    a = r.maps["ground_truth"]["albedo"]
    return bool(a is not None and np.nanmax(np.abs(a[..., 0] - a[..., 2])[r.valid]) > 0.05)


def fig11(r) -> str:
    """Fig. 11: |proposed - conventional| and |proposed - true| albedo, summed over RGB."""
    m = r.maps
    pairs = [("results", "conventional", "|proposed - conventional|")]
    if m["ground_truth"]["albedo"] is not None:
        pairs += [("results", "ground_truth", "|proposed - true|"), ("conventional", "ground_truth",
                                                                      "|conventional - true|")]
    fig, axes = plt.subplots(1, len(pairs), figsize=(4.2 * len(pairs), 2.6), squeeze=False)
    vmax = None
    for ax, (a, b, title) in zip(axes[0], pairs, strict=True):
        d = difference_map(m[a]["albedo"], m[b]["albedo"])
        d = np.where(r.valid, d, np.nan)
        vmax = vmax or (float(np.nanpercentile(d, 99)) if np.isfinite(d).any() else 1.0) or 1.0
        im = ax.imshow(d, cmap="inferno", vmin=0, vmax=vmax, aspect="auto")
        ax.set_title(title)
        ax.set_xticks([])
        ax.set_yticks([])
        fig.colorbar(im, ax=ax)
    return uri(fig)


def fig12(r) -> str:
    """Fig. 12: renders under the light at (0, 0, 200) mm, estimated maps above, true maps below."""
    views = list(r.renders["results"])
    fig, axes = plt.subplots(2, len(views), figsize=(3 * len(views), 6))
    for row, key, label in ((0, "results", "estimated"), (1, "ground_truth", "true maps")):
        for col, view in enumerate(views):
            axes[row, col].imshow(r.renders[key][view])
            axes[row, col].set_title(f"{view}, {label}")
            axes[row, col].axis("off")
    return uri(fig)


def threshold_figure(rows: list[dict], cost: list[dict]) -> str:
    """Coverage and lights against th2 and th1 per object, and the Ks / sigma error of the cost object."""
    fig, ax = plt.subplots(2, 3, figsize=(13, 6.5))
    objs = sorted({r["object"] for r in rows})
    for sweep, row_ax, xl in (("th2", ax[0], "th2 (deg), th1 = max(20, th2 + 5)"),
                              ("th1", ax[1], "th1 (deg), th2 = 8")):
        for name in objs:
            rs = [r for r in rows if r["object"] == name and r["sweep"] == sweep]
            x = [r[sweep] for r in rs]
            row_ax[0].plot(x, [100 * r["specular_ratio_all"] for r in rs], "o-", ms=3, label=name)
            row_ax[1].plot(x, [r["n_lights"] for r in rs], "o-", ms=3, label=name)
        cs = [r for r in cost if r["sweep"] == sweep]
        x = [r[sweep] for r in cs]
        for key, label in (("ks_rel_median", "Ks, all pixels"), ("sigma_rel_median", "sigma, all pixels"),
                           ("ks_rel_median_direct", "Ks, directly estimated"),
                           ("sigma_rel_median_direct", "sigma, directly estimated")):
            row_ax[2].plot(x, [100 * r[key] for r in cs], "o-", ms=3, label=label)
        row_ax[0].axhspan(83.46, 89.17, color="tab:orange", alpha=0.2, label="paper 83-89 %")
        row_ax[0].set_ylabel("all-60 specular coverage (%)")
        row_ax[1].set_ylabel("lights selected")
        row_ax[2].set_ylabel(f"median |relative error| (%), {cs[0]['object'] if cs else ''}")
        for a_ in row_ax:
            a_.set_xlabel(xl)
            a_.legend(fontsize=6)
    return uri(fig)


def panel_figure(rows: list[dict]) -> str:
    """Per panel set-up: all-60 specular coverage and lights, per object (grouped bars)."""
    panels = list(dict.fromkeys(r["panel"] for r in rows))
    objs = list(dict.fromkeys(r["object"] for r in rows))
    fig, ax = plt.subplots(1, 2, figsize=(13, 3.8))
    w = 0.8 / max(len(objs), 1)
    for k, name in enumerate(objs):
        rs = {r["panel"]: r for r in rows if r["object"] == name}
        x = np.arange(len(panels)) + k * w
        ax[0].bar(x, [100 * rs[p]["specular_ratio_all"] for p in panels], w, label=name)
        ax[1].bar(x, [rs[p]["n_lights"] for p in panels], w, label=name)
    for a_, yl in zip(ax, ("all-60 specular coverage (%)", "lights selected"), strict=True):
        a_.set_xticks(np.arange(len(panels)) + 0.4 - w / 2, panels, rotation=20, ha="right")
        a_.set_ylabel(yl)
        a_.legend(fontsize=6)
    ax[0].axhspan(83.46, 89.17, color="tab:orange", alpha=0.2)
    return uri(fig)
