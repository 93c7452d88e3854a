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
        script=SCRIPTS / "study_table.py",  # a changed script remakes the table
    output:
        md="results/study_table.md",
        json="results/study_table.json",
    params:
        runs=" ".join(run_dir(r) for r in RUNS),
    log:
        "results/logs/table.log",
    shell:
        "{PY} {input.script} --md {output.md} --json {output.json} {params.runs} > {log} 2>&1"


rule figures:
    input:
        table="results/study_table.json",
        script=SCRIPTS / "study_figures.py",
    output:
        "results/figures/study.png",
    log:
        "results/logs/figures.log",
    shell:
        "{PY} {input.script} {input.table} {output} > {log} 2>&1"
