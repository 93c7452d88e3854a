# The study table (every case's numbers, the preset, the steady window and the wall time) and a
# study figure (discharge rate, exponents and I_MF against D for each alpha). Both are quick and
# run where snakemake runs, also under the Slurm executor.

localrules:
    all,
    table,
    figures,


rule table:
    input:
        markers=[f"results/runs/{r}.done" for r in RUNS],
        summaries=[f"results/runs/{r}/analysis/summary.json" for r in RUNS],
    output:
        md="results/study_table.md",
        json="results/study_table.json",
    params:
        runs=" ".join(run_dir(r) for r in RUNS),
    log:
        "results/logs/table.log",
    shell:
        "{PY} {SCRIPTS}/study_table.py --md {output.md} --json {output.json} {params.runs} > {log} 2>&1"


rule figures:
    input:
        "results/study_table.json",
    output:
        "results/figures/study.png",
    log:
        "results/logs/figures.log",
    shell:
        "{PY} {SCRIPTS}/study_figures.py {input} {output} > {log} 2>&1"
