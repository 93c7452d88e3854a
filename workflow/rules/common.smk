# The study's config, checked and resolved into one record per case. A run is identified by
# "<case>__<preset>": its directory is results/runs/<case>__<preset>/.

import re
import shlex

# Debian's python (matplotlib, numpy) by default; a private python3 on PATH may lack them
PY = str(config.get("python", "/usr/bin/python3"))
SCRIPTS = Path(workflow.basedir) / "scripts"


def _repo_path(p):
    p = Path(str(p)).expanduser()
    return p if p.is_absolute() else REPO / p


def _study_error(msg):
    raise ValueError(f"study config: {msg}")


def _turnover_t_end(cfg):
    """Per-case t_end from the file that workflow/scripts/turnover.py writes (config key
    t_end_file, default config/turnover.yaml; absent = none): the time by which the hopper's
    grains have turned over once at the case's measured discharge rate."""
    import yaml

    p = _repo_path(cfg.get("t_end_file", "config/turnover.yaml"))
    if not p.is_file():
        return {}
    with open(p) as f:
        data = yaml.safe_load(f) or {}
    t = data.get("t_end") or {}
    if not isinstance(t, dict) or not all(isinstance(v, (int, float)) for v in t.values()):
        _study_error(f"{p}: 't_end' must map case names to times in s")
    return {str(k): float(v) for k, v in t.items()}


def _resolve_cases(cfg):
    known = {"name", "scene", "preset", "t_end", "t_start", "threads", "mem_mb", "runtime",
             "analyze_options", "label", "turnover"}  # turnover: read by turnover.py only
    cases = {}
    turnover = _turnover_t_end(cfg)
    if not isinstance(cfg.get("cases"), list) or not cfg["cases"]:
        _study_error("'cases' must be a non-empty list of {name, scene, ...}")
    for c in cfg["cases"]:
        if not isinstance(c, dict) or "name" not in c or "scene" not in c:
            _study_error(f"each case needs a name and a scene: {c!r}")
        unknown = set(c) - known
        if unknown:
            _study_error(f"case {c['name']}: unknown keys {sorted(unknown)} (known: {sorted(known)})")
        name = str(c["name"])
        if "__" in name or "/" in name or not name:
            _study_error(f"case name {name!r}: no '/' and no '__'")
        if name in cases:
            _study_error(f"case {name} is listed twice")
        scene = _repo_path(c["scene"])
        if not scene.is_file():
            _study_error(f"case {name}: scene {scene} does not exist")
        r = {
            "name": name,
            "scene": str(scene),
            "preset": str(c.get("preset", cfg.get("preset", "paper"))),
            "t_end": float(c.get("t_end", cfg.get("t_end", 5.5))),
            "t_start": float(c.get("t_start", cfg.get("t_start", 1.0))),
            "threads": int(c.get("threads", cfg.get("threads", 1))),
            "mem_mb": int(c.get("mem_mb", cfg.get("mem_mb", 2000))),
            "runtime": int(c.get("runtime", cfg.get("runtime", 1440))),
            "analyze_options": [str(o) for o in c.get("analyze_options", cfg.get("analyze_options", []) or [])],
        }
        # a longer t_end for one turnover of the hopper's grains wins (never a shorter one)
        r["t_end"] = max(r["t_end"], turnover.get(name, 0.0))
        if r["preset"] not in ("paper", "fast"):
            _study_error(f"case {name}: preset must be 'paper' or 'fast', not {r['preset']!r}")
        if not 0 <= r["t_start"] < r["t_end"]:
            _study_error(f"case {name}: need 0 <= t_start < t_end (t_start {r['t_start']}, t_end {r['t_end']})")
        if r["threads"] < 1:
            _study_error(f"case {name}: threads must be >= 1")
        r["run"] = f"{name}__{r['preset']}"
        r["label"] = str(c.get("label", f"{name} ({r['preset']})"))
        cases[name] = r
    return cases


CASES = _resolve_cases(config)
RUNS = {c["run"]: c for c in CASES.values()}
ENGINE = str(_repo_path(config.get("hopperflow", "build/hopperflow")))


def _resolve_groups(cfg):
    groups = cfg.get("groups") or {}
    if not isinstance(groups, dict):
        _study_error("'groups' must map a group name to a list of case names")
    for g, members in groups.items():
        if not isinstance(members, list) or not members:
            _study_error(f"group {g}: needs a non-empty list of case names")
        missing = [m for m in members if m not in CASES]
        if missing:
            _study_error(f"group {g}: no such cases {missing}")
    return {str(g): [CASES[m] for m in members] for g, members in groups.items()}


GROUPS = _resolve_groups(config)


wildcard_constraints:
    run="|".join(re.escape(r) for r in sorted(RUNS)),
    group="|".join(re.escape(g) for g in sorted(GROUPS)) if GROUPS else "NONE",


def run_dir(run):
    return f"results/runs/{run}"
