# One simulation per case. The declared output is only a small marker, results/runs/<run>.done,
# written after the engine exits 0 and the run has reached t_end. The run directory itself,
# results/runs/<run>/, is deliberately NOT a declared output: Snakemake deletes the outputs of a
# failed or interrupted job, and the directory (with checkpoint.h5) must survive so that the next
# invocation resumes it. workflow/scripts/run_case.py starts a run, resumes it (checkpoint.h5
# present, t_end not reached) or only writes the marker (already at t_end); it refuses to reuse
# a directory made from a different scene file.


rule run:
    input:
        scene=lambda wc: RUNS[wc.run]["scene"],
    output:
        "results/runs/{run}.done",
    params:
        # params (not threads) trigger a rerun when changed: a longer t_end extends the run
        preset=lambda wc: RUNS[wc.run]["preset"],
        t_end=lambda wc: RUNS[wc.run]["t_end"],
        dir=lambda wc: run_dir(wc.run),
    threads: lambda wc: RUNS[wc.run]["threads"]
    resources:
        mem_mb=lambda wc: RUNS[wc.run]["mem_mb"],
        runtime=lambda wc: RUNS[wc.run]["runtime"],
    log:
        "results/logs/run/{run}.log",
    shell:
        "{PY} {SCRIPTS}/run_case.py --engine {ENGINE} --scene {input.scene} --dir {params.dir}"
        " --preset {params.preset} --t-end {params.t_end} --threads {threads}"
        " --marker {output} >> {log} 2>&1"
