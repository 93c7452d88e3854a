#!/usr/bin/python3
"""Reading a hopperflow run from Python (docs/python.md): snapshots with h5py, the analysis with
json and pandas. Run it on any analysed run directory:

  python3 docs/read_run.py RUN_DIR

It prints what it read and checks it against the run's own records (grain count, times, the
summary's exponents against the profiles' fitted curves), so the tests can run it.
"""
import glob
import json
import os
import sys

import h5py
import numpy as np
import pandas as pd

run = sys.argv[1] if len(sys.argv) > 1 else "runs/demo"

# 1. Snapshots: one HDF5 file per time; datasets with one row per grain, sorted by id. h5py opens
#    them directly (the 512-byte digest block in front is an HDF5 user block, which it skips).
files = sorted(glob.glob(os.path.join(run, "snapshots", "snap_*.h5")))
assert files, f"no snapshots in {run}"
with h5py.File(files[-1], "r") as f:
    t = float(f.attrs["time"])
    ids = f["id"][:]
    x = f["position"][:]          # (N, 3), m
    v = f["velocity"][:]          # (N, 3), m/s
    r = f["radius"][:]            # (N,), m
print(f"{len(files)} snapshots; the last at t = {t:.4f} s: {len(ids)} grains, "
      f"mean speed {np.linalg.norm(v, axis=1).mean():.4f} m/s, z from {x[:, 2].min():.4f} "
      f"to {x[:, 2].max():.4f} m, mean radius {r.mean() * 1e3:.3f} mm")
assert np.all(np.diff(ids.astype(np.int64)) > 0), "rows are sorted by id"

# Time series over all snapshots, e.g. the mean vertical velocity (fast: only one dataset read).
times, vz = [], []
for p in files:
    with h5py.File(p, "r") as f:
        times.append(float(f.attrs["time"]))
        vz.append(float(f["velocity"][:, 2].mean()))
assert np.all(np.diff(times) > 0)

# 2. The run's records: pandas reads the CSVs as they are.
diag = pd.read_csv(os.path.join(run, "diagnostics.csv"))
print(f"diagnostics.csv: {len(diag)} rows, kinetic energy at the end {diag['kinetic'].iloc[-1]:.4g} J")
if os.path.exists(os.path.join(run, "discharge.csv")):
    dis = pd.read_csv(os.path.join(run, "discharge.csv"))
    print(f"discharge.csv: {len(dis)} reinsertion events, {dis['reinserted'].sum()} grains reinserted")

# 3. The analysis (hopperflow analyze RUN_DIR): summary.json and the profiles.
an = os.path.join(run, "analysis")
if os.path.isdir(an):
    s = json.load(open(os.path.join(an, "summary.json")))
    fits = s["fits"]
    prof = pd.read_csv(os.path.join(an, "profiles.csv"))
    field = pd.read_csv(os.path.join(an, "field.csv"))
    print(f"analysis: n_c = {fits['center'].get('n')}, n_w = {fits['wall'].get('n')}, "
          f"I_MF = {s['mass_flow_index']['value']}, {len(prof)} profile bins, "
          f"{len(field)} field cells")
    # the fitted curve in profiles.csv is a rho^-n with the summary's n
    if fits["center"].get("ok"):
        p = prof.dropna(subset=["fit_c"])
        p = p[p["fit_c"] > 0]
        slope = np.polyfit(np.log(p["rho"]), np.log(p["fit_c"]), 1)[0]
        assert abs(-slope - fits["center"]["n"]) < 1e-6, (slope, fits["center"]["n"])
    # a field over (rho, phi) as a 2-D array, e.g. for matplotlib's pcolormesh
    grid = field.pivot(index="i_phi", columns="i_rho", values="v")
    print(f"field: {grid.shape[0]} x {grid.shape[1]} (phi x rho) cells")
print("ok")
