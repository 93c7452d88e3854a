# hopperflow compare over each group of the config (the paper's: alpha = 60 deg with every D,
# D = 8R with every alpha, and the two presets on one case). Labels name the preset.


rule compare:
    input:
        lambda wc: [f"results/runs/{c['run']}/analysis/summary.json" for c in GROUPS[wc.group]],
    output:
        json="results/compare/{group}/compare.json",
        csv="results/compare/{group}/compare.csv",
    params:
        dirs=lambda wc: " ".join(run_dir(c["run"]) for c in GROUPS[wc.group]),
        labels=lambda wc: " ".join("--label " + shlex.quote(c["label"]) for c in GROUPS[wc.group]),
        out=lambda wc: f"results/compare/{wc.group}",
    threads: 1
    resources:
        mem_mb=lambda wc: int(config.get("analyze_mem_mb", 4000)),
        runtime=lambda wc: int(config.get("analyze_runtime", 120)),
    log:
        "results/logs/compare/{group}.log",
    shell:
        "{ENGINE} compare {params.dirs} --out {params.out} {params.labels} > {log} 2>&1"
