# The analysed numbers of each run, copied into the repository (config "archive", default
# docs/paper/data/<run>/): summary.json, profiles.csv, field.csv and the run's workflow.json (wall
# times). They are small (about 0.1 MB a run) and are what paper_figures.py needs, so the paper's
# figures can be redrawn from a checkout that lacks results/ (the snapshots stay in results/).

ARCHIVE = str(config.get("archive", "docs/paper/data"))

localrules:
    archive,


rule archive:
    input:
        summary="results/runs/{run}/analysis/summary.json",
    output:
        f"{ARCHIVE}/{{run}}/summary.json",
    params:
        src=lambda wc: run_dir(wc.run),
        dst=lambda wc: f"{ARCHIVE}/{wc.run}",
    shell:
        "mkdir -p {params.dst} && "
        "cp {params.src}/analysis/profiles.csv {params.src}/analysis/field.csv {params.dst}/ && "
        "cp {params.src}/workflow.json {params.dst}/ && "
        "cp {input.summary} {params.dst}/summary.json.tmp && mv {params.dst}/summary.json.tmp {output}"
