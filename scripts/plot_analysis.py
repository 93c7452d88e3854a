#!/usr/bin/env python3
"""Figures of the hopperflow analysis stage (needs python3-matplotlib and python3-numpy).

    plot_analysis.py analyze ANALYSIS_DIR
        reads ANALYSIS_DIR/{summary.json, field.csv, profiles.csv, spectrum_*.csv} and writes
        velocity_field.png  the (rho, phi) velocity field with iso-velocity contours (paper Fig. 2)
        profiles.png        v_c(rho), v_w(rho) on log-log axes with the power-law fits (Figs. 3a/4a)
        lmf.png             the Local Mass Flow Index I_LMF(rho) (Figs. 3b/4b)
        spectra.png         power spectra with background, threshold and peaks

    plot_analysis.py compare --out OUTDIR [--label L]... ANALYSIS_DIR...
        overlays several runs: compare_profiles.png, compare_lmf.png, compare_fields.png,
        compare_spectra.png

Every figure written is announced on stdout as "figure: PATH" (hopperflow analyze reads these).
`hopperflow analyze` runs this script itself; it can also be run by hand on an analysis directory.
"""

import argparse
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import colors  # noqa: E402

SPECTRUM_SERIES = ["orifice_speed", "bulk_speed", "orifice_flux", "reinsertion"]


def load_csv(path):
    return np.genfromtxt(path, delimiter=",", names=True, dtype=float)


def load_run(adir):
    with open(os.path.join(adir, "summary.json")) as f:
        summary = json.load(f)
    run = {"dir": adir, "summary": summary}
    run["field"] = load_csv(os.path.join(adir, summary["field"]["csv"]))
    run["profiles"] = load_csv(os.path.join(adir, summary["profiles"]["csv"]))
    run["spectra"] = {}
    for name, spec in summary.get("spectra", {}).get("series", {}).items():
        if "csv" in spec and os.path.exists(os.path.join(adir, spec["csv"])):
            run["spectra"][name] = load_csv(os.path.join(adir, spec["csv"]))
    return run


def quantity_label(summary):
    q = summary.get("options", {}).get("quantity", "speed")
    return {"speed": "mean speed <|v|> (m/s)",
            "velocity": "modulus of the mean velocity |<v>| (m/s)"}.get(
                q, "mean radial inflow <-v_rho> (m/s)")


def default_label(summary):
    h = summary["hopper"]
    return "D=%gR, alpha=%g°" % (round(h["orifice_over_grain_radius"], 2), h["alpha_deg"])


def save(fig, path):
    fig.savefig(path, dpi=130, bbox_inches="tight")
    plt.close(fig)
    print("figure: " + os.path.abspath(path))
    sys.stdout.flush()


def field_arrays(run):
    """Cell-centre and corner arrays (n_rho x n_phi) of the velocity field."""
    f = run["field"]
    s = run["summary"]["field"]
    nr, nphi = int(s["rho_bins"]), int(s["phi_bins"])
    order = np.lexsort((f["i_phi"], f["i_rho"]))
    f = f[order]
    v = f["v"].reshape(nr, nphi)
    valid = f["valid"].reshape(nr, nphi) > 0
    rho_c = f["rho"].reshape(nr, nphi)
    phi_c = np.radians(f["phi_deg"].reshape(nr, nphi))
    rho_e = np.append(f["rho_lo"].reshape(nr, nphi)[:, 0], f["rho_hi"].reshape(nr, nphi)[-1, 0])
    phi_e = np.radians(
        np.append(f["phi_lo_deg"].reshape(nr, nphi)[0, :], f["phi_hi_deg"].reshape(nr, nphi)[0, -1])
    )
    return np.ma.masked_where(~valid | ~np.isfinite(v), v), rho_c, phi_c, rho_e, phi_e


def log_norm(vals):
    good = np.asarray(vals)[np.isfinite(vals) & (np.asarray(vals) > 0)]
    if good.size == 0:
        return colors.Normalize(0, 1), None
    lo, hi = np.percentile(good, 1), good.max()
    if not hi > lo:
        hi = lo * 1.01 + 1e-12
    levels = np.geomspace(lo, hi, 12)
    return colors.LogNorm(lo, hi), levels


def label_colorbar(cb, levels):
    if levels is not None:
        cb.set_ticks(levels[::2])
        cb.set_ticklabels(["%.3g" % x for x in levels[::2]])
        cb.ax.minorticks_off()


def draw_field_section(ax, run, norm, levels, cmap, title=None):
    """Meridional half-section x = rho sin(phi), z = rho cos(phi), mirrored to both sides."""
    v, rho_c, phi_c, rho_e, phi_e = field_arrays(run)
    R, P = np.meshgrid(rho_e, phi_e, indexing="ij")
    X, Z = R * np.sin(P), R * np.cos(P)
    Xc, Zc = rho_c * np.sin(phi_c), rho_c * np.cos(phi_c)
    vpos = np.ma.masked_where(np.ma.getmaskarray(v) | (v.filled(0) <= 0), v)
    marked = np.ma.masked_where(~np.ma.getmaskarray(vpos), np.ones(vpos.shape))
    mesh = None
    for sign in (1, -1):
        ax.pcolormesh(sign * X, Z, marked, cmap=colors.ListedColormap(["0.8"]), shading="flat")
        mesh = ax.pcolormesh(sign * X, Z, vpos, norm=norm, cmap=cmap, shading="flat")
    if levels is not None and vpos.count() > 4:
        # One grid across the axis (mirrored columns), so the contours join at x = 0.
        Xf = np.concatenate([-Xc[:, ::-1], Xc], axis=1)
        Zf = np.concatenate([Zc[:, ::-1], Zc], axis=1)
        Vf = np.ma.concatenate([vpos[:, ::-1], vpos], axis=1)
        try:
            ax.contour(Xf, Zf, Vf, levels=levels, colors="k", linewidths=0.5)
        except ValueError:
            pass
    h = run["summary"]["hopper"]
    phw = np.radians(h["phi_wall_deg"])
    ztop = rho_e[-1] * np.cos(0)
    zo = h["z_orifice_m"]
    for sign in (1, -1):
        ax.plot([sign * zo * np.tan(phw), sign * ztop * np.tan(phw)], [zo, ztop], "k-", lw=1.2)
    ax.plot([-zo * np.tan(phw), zo * np.tan(phw)], [zo, zo], "k:", lw=1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    if title:
        ax.set_title(title, fontsize=10)
    return mesh


def plot_field(run, out):
    s = run["summary"]
    v, rho_c, phi_c, rho_e, phi_e = field_arrays(run)
    norm, levels = log_norm(v.compressed())
    cmap = plt.get_cmap("viridis").copy()
    cmap.set_bad("0.85")
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 5.2), gridspec_kw={"width_ratios": [1, 1.3]})
    mesh = a1.pcolormesh(np.degrees(phi_e), rho_e, v, norm=norm, cmap=cmap, shading="flat")
    if levels is not None and v.count() > 4:
        try:
            a1.contour(np.degrees(phi_c), rho_c, v, levels=levels, colors="k", linewidths=0.6)
        except ValueError:
            pass
    a1.set_xlabel("phi (deg from the axis)")
    a1.set_ylabel("rho (m from the vertex)")
    a1.set_facecolor("0.85")
    a1.set_title("grid over (rho, phi); grey = marked (< %d samples)" % s["field"]["min_samples"],
                 fontsize=9)
    draw_field_section(a2, run, norm, levels, cmap, "meridional section (mirrored)")
    cb = fig.colorbar(mesh, ax=[a1, a2], shrink=0.85)
    label_colorbar(cb, levels)
    cb.set_label(quantity_label(s) + ", cell + neighbours")
    fig.suptitle("Velocity field, %s: iso-velocity contours on log-spaced levels"
                 % default_label(s), fontsize=11)
    path = os.path.join(out, "velocity_field.png")
    save(fig, path)
    return path


def fit_line(fit, rmin, rmax):
    if not fit or not fit.get("ok"):
        return None
    r = np.geomspace(fit.get("rho_min_m", rmin), fit.get("rho_max_m", rmax), 50)
    return r, fit["a"] * r ** (-fit["n"])


def fmt_fit(fit):
    if not fit or not fit.get("ok"):
        return "no fit"
    return "n = %s" % fit.get("formatted", "%.3f" % fit["n"])


def draw_profiles(ax, run, color=None, label=None, with_fits=True, markers=True):
    p, s = run["profiles"], run["summary"]
    fits = s["fits"]
    kw = dict(ms=3.5, capsize=1.5, elinewidth=0.8)
    lab_c = ("centre " if label is None else label + " centre") + " (%s)" % fmt_fit(fits["center"])
    lab_w = ("wall " if label is None else label + " wall") + " (%s)" % fmt_fit(fits["wall"])
    ok_c = np.isfinite(p["v_c"]) & (p["v_c"] > 0)
    ok_w = np.isfinite(p["v_w"]) & (p["v_w"] > 0)
    c1 = ax.errorbar(p["rho"][ok_c], p["v_c"][ok_c], yerr=np.nan_to_num(p["v_c_err"][ok_c]),
                     fmt="o-" if markers else "-", color=color, lw=1.4, label=lab_c, **kw)
    col = c1[0].get_color()
    ax.errorbar(p["rho"][ok_w], p["v_w"][ok_w], yerr=np.nan_to_num(p["v_w_err"][ok_w]),
                fmt="s--" if markers else "--", color=col, lw=1.2, mfc="none", label=lab_w, **kw)
    if with_fits:
        for key in ("center", "wall"):
            fl = fit_line(fits[key], fits["rho_min_m"], fits["rho_max_m"])
            if fl:
                ax.plot(fl[0], fl[1], "-", color="k", lw=0.8, alpha=0.7)
    return col


def plot_profiles(run, out):
    s = run["summary"]
    fits = s["fits"]
    fig, ax = plt.subplots(figsize=(6.4, 5))
    draw_profiles(ax, run)
    if fits["rho_max_m"] > fits["rho_min_m"]:
        ax.axvspan(fits["rho_min_m"], fits["rho_max_m"], color="0.9", zorder=0, label="fit range")
        # Reference slope -2 (incompressible) through the centre fit's midpoint.
        fc = fits["center"]
        if fc.get("ok"):
            rm = np.sqrt(fits["rho_min_m"] * fits["rho_max_m"])
            r = np.geomspace(fits["rho_min_m"], fits["rho_max_m"], 10)
            ax.plot(r, fc["a"] * rm ** (-fc["n"]) * (r / rm) ** -2 * 1.5, ":", color="0.4",
                    label="slope -2 (incompressible)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("rho (m from the cone vertex)")
    ax.set_ylabel(quantity_label(s))
    ax.set_title("Centre (solid) and wall (dashed) profiles, %s" % default_label(s), fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    path = os.path.join(out, "profiles.png")
    save(fig, path)
    return path


def draw_lmf(ax, run, color=None, label=None):
    p = run["profiles"]
    ok = np.isfinite(p["lmf"])
    h = ax.errorbar(p["rho"][ok], p["lmf"][ok], yerr=np.nan_to_num(p["lmf_err"][ok]), fmt="o-",
                    ms=3.5, capsize=1.5, color=color, label=label)
    return h[0].get_color()


def plot_lmf(run, out):
    s = run["summary"]
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    col = draw_lmf(ax, run, label="I_LMF(rho) = v_w / v_c")
    m = s["mass_flow_index"]
    if m.get("value") is not None:
        ax.hlines(m["value"], m["rho_min_m"], m["rho_max_m"], colors=col, linestyles="--",
                  label="I_MF = %.3f over rho %.3g..%.3g m (%s)"
                  % (m["value"], m["rho_min_m"], m["rho_max_m"], m["regime"]))
    ax.axhline(1.0, color="0.5", lw=0.8)
    ax.axhline(0.3, color="r", lw=0.8, ls=":", label="funnel flow below 0.3")
    f = s["fits"]
    if f["rho_max_m"] > f["rho_min_m"]:
        ax.axvspan(f["rho_min_m"], f["rho_max_m"], color="0.92", zorder=0)
    ax.set_xlabel("rho (m from the cone vertex)")
    ax.set_ylabel("I_LMF")
    ax.set_ylim(0, max(1.2, np.nanmax(np.append(run["profiles"]["lmf"], 1.0)) * 1.05))
    ax.set_title("Local Mass Flow Index, %s" % default_label(s), fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    path = os.path.join(out, "lmf.png")
    save(fig, path)
    return path


def plot_spectra(run, out):
    s = run["summary"]
    names = [n for n in SPECTRUM_SERIES if n in run["spectra"]]
    if not names:
        return None
    f_r = s["spectra"]["reinsertion_forcing"].get("frequency_hz")
    fig, axes = plt.subplots(len(names), 1, figsize=(7.5, 2.4 * len(names)), squeeze=False)
    for ax, name in zip(axes[:, 0], names):
        sp = run["spectra"][name]
        meta = s["spectra"]["series"][name]
        ok = sp["frequency_hz"] > 0
        ax.semilogy(sp["frequency_hz"][ok], sp["psd"][ok], "-", lw=0.8, label="PSD")
        ax.semilogy(sp["frequency_hz"][ok], sp["background"][ok], "-", color="0.4", lw=0.8,
                    label="background")
        ax.semilogy(sp["frequency_hz"][ok], sp["threshold"][ok], ":", color="r", lw=0.8,
                    label="threshold (FAP %g)" % s["spectra"]["false_alarm_probability"])
        for pk in meta.get("peaks", []):
            ax.plot(pk["frequency_hz"], pk["psd"], "v", color="r", ms=6)
            ax.annotate("%.3g Hz" % pk["frequency_hz"], (pk["frequency_hz"], pk["psd"]),
                        textcoords="offset points", xytext=(4, 4), fontsize=7)
        if f_r:
            k = 1
            while k * f_r < meta.get("nyquist_hz", 0):
                ax.axvline(k * f_r, color="g", lw=0.6, ls="--", alpha=0.6)
                k += 1
        ax.set_ylabel("PSD (%s)^2/Hz" % meta.get("units", ""), fontsize=8)
        ax.set_title("%s: %s" % (name, meta.get("description", "")), fontsize=8)
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("frequency (Hz); dashed green: reinsertion frequency and harmonics")
    fig.tight_layout()
    path = os.path.join(out, "spectra.png")
    save(fig, path)
    return path


def cmd_analyze(args):
    run = load_run(args.dir)
    out = args.dir
    plot_field(run, out)
    plot_profiles(run, out)
    plot_lmf(run, out)
    plot_spectra(run, out)


def cmd_compare(args):
    runs = [load_run(d) for d in args.dirs]
    labels = args.label if args.label else [default_label(r["summary"]) for r in runs]
    if len(labels) != len(runs):
        sys.exit("compare: %d labels for %d runs" % (len(labels), len(runs)))
    os.makedirs(args.out, exist_ok=True)
    cmap = plt.get_cmap("tab10")

    fig, ax = plt.subplots(figsize=(7, 5.5))
    for i, (r, lab) in enumerate(zip(runs, labels)):
        draw_profiles(ax, r, color=cmap(i % 10), label=lab, with_fits=True)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("rho (m from the cone vertex)")
    ax.set_ylabel(quantity_label(runs[0]["summary"]))
    ax.set_title("Centre (solid) and wall (dashed) velocity profiles", fontsize=10)
    ax.legend(fontsize=7)
    ax.grid(True, which="both", alpha=0.3)
    save(fig, os.path.join(args.out, "compare_profiles.png"))

    fig, ax = plt.subplots(figsize=(7, 4.8))
    for i, (r, lab) in enumerate(zip(runs, labels)):
        draw_lmf(ax, r, color=cmap(i % 10), label=lab)
    ax.axhline(1.0, color="0.5", lw=0.8)
    ax.axhline(0.3, color="r", lw=0.8, ls=":", label="funnel flow below 0.3")
    ax.set_xlabel("rho (m from the cone vertex)")
    ax.set_ylabel("I_LMF = v_w / v_c")
    ax.set_ylim(0, 1.2)
    ax.set_title("Local Mass Flow Index", fontsize=10)
    ax.legend(fontsize=7)
    ax.grid(True, alpha=0.3)
    save(fig, os.path.join(args.out, "compare_lmf.png"))

    # Fields side by side on one colour scale (the paper's Fig. 2 shows three orifices).
    allv = np.concatenate([field_arrays(r)[0].compressed() for r in runs])
    norm, levels = log_norm(allv)
    vcmap = plt.get_cmap("viridis").copy()
    vcmap.set_bad("0.85")
    fig, axes = plt.subplots(1, len(runs), figsize=(3.6 * len(runs) + 1, 4.6), squeeze=False)
    mesh = None
    for ax, r, lab in zip(axes[0], runs, labels):
        mesh = draw_field_section(ax, r, norm, levels, vcmap, lab)
    if mesh is not None:
        cb = fig.colorbar(mesh, ax=list(axes[0]), shrink=0.85)
        label_colorbar(cb, levels)
        cb.set_label(quantity_label(runs[0]["summary"]))
    save(fig, os.path.join(args.out, "compare_fields.png"))

    names = [n for n in SPECTRUM_SERIES if any(n in r["spectra"] for r in runs)]
    if names:
        fig, axes = plt.subplots(len(names), 1, figsize=(7.5, 2.4 * len(names)), squeeze=False)
        for ax, name in zip(axes[:, 0], names):
            for i, (r, lab) in enumerate(zip(runs, labels)):
                if name in r["spectra"]:
                    sp = r["spectra"][name]
                    ok = sp["frequency_hz"] > 0
                    ax.semilogy(sp["frequency_hz"][ok], sp["psd"][ok], lw=0.8, color=cmap(i % 10),
                                label=lab)
            ax.set_title(name, fontsize=8)
            ax.grid(True, alpha=0.3)
        axes[0, 0].legend(fontsize=7)
        axes[-1, 0].set_xlabel("frequency (Hz)")
        fig.tight_layout()
        save(fig, os.path.join(args.out, "compare_spectra.png"))


def main():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    a = sub.add_parser("analyze", help="figures of one analysis directory")
    a.add_argument("dir", help="analysis directory (RUN/analysis)")
    c = sub.add_parser("compare", help="overlay several analysis directories")
    c.add_argument("--out", required=True)
    c.add_argument("--label", action="append", default=[])
    c.add_argument("dirs", nargs="+")
    args = ap.parse_args()
    if args.cmd == "analyze":
        cmd_analyze(args)
    else:
        cmd_compare(args)


if __name__ == "__main__":
    main()
