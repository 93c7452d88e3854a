# hopperflow analyze on a finished run: writes results/runs/<run>/analysis/ (docs/analysis.md),
# steady window from the config's t_start (per case or study-wide) to t_end.


rule analyze:
    input:
        "results/runs/{run}.done",
    output:
        "results/runs/{run}/analysis/summary.json",
    params:
        dir=lambda wc: run_dir(wc.run),
        t_start=lambda wc: RUNS[wc.run]["t_start"],
        t_end=lambda wc: RUNS[wc.run]["t_end"],
        options=lambda wc: " ".join(shlex.quote(o) for o in RUNS[wc.run]["analyze_options"]),
    threads: 1
    resources:
        mem_mb=lambda wc: int(config.get("analyze_mem_mb", 4000)),
        runtime=lambda wc: int(config.get("analyze_runtime", 120)),
    log:
        "results/logs/analyze/{run}.log",
    shell:
        "{ENGINE} analyze {params.dir} --t-start {params.t_start} --t-end {params.t_end}"
        " {params.options} > {log} 2>&1"
