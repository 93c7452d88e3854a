#!/usr/bin/python3
"""Do two runs of the same scene agree in their hopper observables within statistical errors?

  python3 scripts/compare_observables.py RUN_A RUN_B [--z-orifice 0.0346410162]
          [--t-start 0.02] [--blocks 6] [--bin 0.02] [--out FILE.md]

For a change that must not alter the physics but does alter round-off (a new kernel: chaotic
trajectories part within milliseconds, so only statistics can agree). Reads each run's
snapshots through `hopperflow export RUN --csv` (build/hopperflow, or $HOPPERFLOW), and compares
  - the discharge rate W (grains/s): slope of the number of grains below the orifice plane
    against time, over [t_start, end]; its error from the spread of the rates of `blocks` equal
    time blocks (standard error of their mean);
  - the mean speed profile: mean |v| of the grains in horizontal slices of height `bin` above
    the orifice (all grains, and the centre column within 2R of the axis), averaged over the
    snapshots in [t_start, end]; errors from the same block averaging.
Prints each pair with its combined error and z = (A - B) / sqrt(err_A^2 + err_B^2); the runs
agree when |z| stays within what chance gives (chi^2 / dof near 1, no |z| far beyond 2-3).
"""
import argparse
import io
import math
import os
import subprocess
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))


def load(run):
    exe = os.environ.get("HOPPERFLOW", os.path.join(os.path.dirname(HERE), "build", "hopperflow"))
    out = subprocess.run([exe, "export", run, "--csv", "--output", "-"], check=True,
                         stdout=subprocess.PIPE).stdout
    a = np.loadtxt(io.BytesIO(out), delimiter=",", skiprows=1)
    return a  # t,id,x,y,z,vx,vy,vz,wx,wy,wz,r


def blocks_of(times, t0, nb):
    ts = np.unique(times)
    ts = ts[ts >= t0 - 1e-12]
    return np.array_split(ts, nb)


def observables(a, zo, t0, nb, edges, rcen):
    t, z = a[:, 0], a[:, 4]
    speed = np.sqrt(a[:, 5] ** 2 + a[:, 6] ** 2 + a[:, 7] ** 2)
    rho = np.hypot(a[:, 2], a[:, 3])
    rates, prof_all, prof_cen = [], [], []
    for blk in blocks_of(t, t0, nb):
        nout = np.array([np.sum((t == s) & (z < zo)) for s in blk])
        rates.append(np.polyfit(blk, nout, 1)[0] if len(blk) > 1 else np.nan)
        m = np.isin(t, blk) & (z >= zo)
        h = z[m] - zo
        sp = speed[m]
        cnt, _ = np.histogram(h, edges)
        tot, _ = np.histogram(h, edges, weights=sp)
        prof_all.append(tot / np.maximum(cnt, 1))
        mc = m & (rho < rcen)
        hc = z[mc] - zo
        cnt, _ = np.histogram(hc, edges)
        tot, _ = np.histogram(hc, edges, weights=speed[mc])
        prof_cen.append(np.where(cnt > 0, tot / np.maximum(cnt, 1), np.nan))
    # The rate over the whole window, and the block spread for its error.
    ts = np.unique(t)
    ts = ts[ts >= t0 - 1e-12]
    nout = np.array([np.sum((t == s) & (z < zo)) for s in ts])
    W = np.polyfit(ts, nout, 1)[0]
    rates = np.array(rates)
    eW = np.std(rates, ddof=1) / math.sqrt(len(rates))

    def mean_err(p):
        p = np.array(p)
        return np.nanmean(p, axis=0), np.nanstd(p, axis=0, ddof=1) / np.sqrt(
            np.sum(~np.isnan(p), axis=0))

    return (W, eW), mean_err(prof_all), mean_err(prof_cen), len(ts), (
        rates, np.array(prof_all), np.array(prof_cen))


def paired(xa, xb):
    """Mean and standard error of the block-by-block differences (the runs start from one state,
    so their blocks are correlated; this error is the one the difference has)."""
    d = np.asarray(xa) - np.asarray(xb)
    ok = ~np.isnan(d)
    n = np.sum(ok, axis=0)
    return np.nanmean(d, axis=0), np.nanstd(d, axis=0, ddof=1) / np.sqrt(n)


def main():
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_a")
    p.add_argument("run_b")
    p.add_argument("--z-orifice", type=float, default=0.0346410162)
    p.add_argument("--t-start", type=float, default=0.02)
    p.add_argument("--blocks", type=int, default=6)
    p.add_argument("--bin", type=float, default=0.02)
    p.add_argument("--radius", type=float, default=0.005)
    p.add_argument("--out")
    a = p.parse_args()
    A, B = load(a.run_a), load(a.run_b)
    ztop = min(A[:, 4].max(), B[:, 4].max()) - a.z_orifice
    edges = np.arange(0.0, ztop - a.bin, a.bin)
    oa = observables(A, a.z_orifice, a.t_start, a.blocks, edges, 2 * a.radius)
    ob = observables(B, a.z_orifice, a.t_start, a.blocks, edges, 2 * a.radius)
    lines = [f"A = {a.run_a}", f"B = {a.run_b}",
             f"window t >= {a.t_start} s ({oa[3]} and {ob[3]} snapshots), {a.blocks} blocks", ""]
    (wa, ea), (wb, eb) = oa[0], ob[0]
    zw = (wa - wb) / math.hypot(ea, eb)
    dw, edw = paired(oa[4][0], ob[4][0])
    zpw = dw / edw if edw > 0 else 0.0
    lines += ["z: (A - B) / combined error of A and B; z paired: the mean block-by-block difference "
              "over its standard error", "",
              "| observable | A | B | z | z paired |", "|---|---|---|---|---|",
              f"| discharge rate (grains/s) | {wa:.1f} +- {ea:.1f} | {wb:.1f} +- {eb:.1f} | {zw:+.2f} "
              f"| {zpw:+.2f} |"]
    chi2, dof, zmax = zw * zw, 1, abs(zw)
    chi2p, zmaxp = zpw * zpw, abs(zpw)
    for name, k in (("mean speed, all grains", 1), ("mean speed, centre column", 2)):
        (ma, sa), (mb, sb) = oa[k], ob[k]
        dq_all, edq_all = paired(oa[4][k], ob[4][k])
        for q in range(len(edges) - 1):
            if not (np.isfinite(ma[q]) and np.isfinite(mb[q]) and sa[q] > 0 and sb[q] > 0):
                continue
            zq = (ma[q] - mb[q]) / math.hypot(sa[q], sb[q])
            zp = dq_all[q] / edq_all[q] if edq_all[q] > 0 else 0.0
            chi2 += zq * zq
            chi2p += zp * zp
            dof += 1
            zmax = max(zmax, abs(zq))
            zmaxp = max(zmaxp, abs(zp))
            lines.append(f"| {name}, h = {edges[q]:.2f}-{edges[q + 1]:.2f} m (m/s) | "
                         f"{ma[q]:.4f} +- {sa[q]:.4f} | {mb[q]:.4f} +- {sb[q]:.4f} | {zq:+.2f} "
                         f"| {zp:+.2f} |")
    lines += ["", f"z: chi^2 / dof = {chi2:.1f} / {dof} = {chi2 / dof:.2f}; max |z| = {zmax:.2f}",
              f"z paired: chi^2 / dof = {chi2p:.1f} / {dof} = {chi2p / dof:.2f}; "
              f"max |z| = {zmaxp:.2f}"]
    text = "\n".join(lines)
    print(text)
    if a.out:
        with open(a.out, "w") as f:
            f.write(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
