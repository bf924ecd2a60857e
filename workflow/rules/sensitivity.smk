# Global sensitivity study: `snakemake -j2 sensitivity` (icelattice.sensitivity).
#
#   snakemake -j2 sensitivity                                             # config/sensitivity.yaml
#   snakemake -j2 sensitivity --configfile config/sensitivity_smoke.yaml  # tiny (tests)
#   snakemake sensitivity --report sensitivity.html                       # plots with captions
#
# Physics: the main config; the `sensitivity` section: the config's own, else
# config/sensitivity.yaml's. Checked at parse time (schema, explored keys and ranges).
# Jobs ({stage}: morris | sobol; {first}-{last}: a chunk of sensitivity.points_per_job points):
#   sensitivity_config        results/sensitivity/config.yaml (resolved, read by every job)
#   sensitivity_design_morris results/sensitivity/design_morris.parquet (SALib Morris sample)
#   sensitivity_run           results/sensitivity/runs/{stage}/c{first}-{last}.parquet, run folders
#                             results/sensitivity/runs/{stage}/p<point>/v<vi>/r<sheet>/
#   sensitivity_analyse       results/sensitivity/stages/{stage}/{runs,outputs,indices}.parquet
#   sensitivity_design_sobol  (checkpoint) results/sensitivity/design_sobol.parquet: the top
#                             Morris-ranked parameters (or sensitivity.sobol.parameters)
#   sensitivity_collect       results/sensitivity/{runs,outputs,indices}.parquet
#   sensitivity_stability     results/sensitivity/ranking_stability.{parquet,md}: the Morris
#                             ranking of the first half of the trajectories against all
#   sensitivity_summary       results/sensitivity/summary.md: the indices as two tables
#   sensitivity_plots         results/sensitivity/plots/{morris,indices,response}.png


wildcard_constraints:
    stage=r"morris|sobol",
    first=r"\d+",
    last=r"\d+",


localrules:
    sensitivity,
    sensitivity_config,


rule sensitivity:
    """The sensitivity study: runs, indices and plots."""
    input:
        target_check(SENS_CHECKS),  # checks that depend on the main config, before any job
        f"{SENS_DIR}/indices.parquet",
        f"{SENS_DIR}/runs.parquet",
        expand(f"{SENS_DIR}/plots/{{name}}.png", name=["morris", "indices", "response"]),
        f"{SENS_DIR}/ranking_stability.parquet",
        f"{SENS_DIR}/summary.md",


rule sensitivity_config:
    """The resolved sensitivity configuration (physics plus the sensitivity section)."""
    output:
        SENS_CONFIG,
    params:
        config_json=json.dumps(SENS_PLAN.config, sort_keys=True),
    log:
        f"{RESULTS}/logs/sensitivity/config.log",
    run:
        write_study_config(params.config_json, output[0], log[0])


rule sensitivity_design_morris:
    """SALib Morris trajectories over every explored parameter."""
    input:
        cfg=SENS_CONFIG,
    output:
        f"{SENS_DIR}/design_morris.parquet",
    log:
        f"{RESULTS}/logs/sensitivity/design_morris.log",
    conda:
        "../envs/icelattice.yaml"
    shell:
        "icelattice sensitivity-design --config {input.cfg} --stage morris --out {output} > {log} 2>&1"


rule sensitivity_run:
    """Design points {first}..{last} of stage {stage}: common sheets at every velocity."""
    input:
        cfg=SENS_CONFIG,
        design=f"{SENS_DIR}/design_{{stage}}.parquet",
    output:
        f"{SENS_DIR}/runs/{{stage}}/c{{first}}-{{last}}.parquet",
    log:
        f"{RESULTS}/logs/sensitivity/run_{{stage}}_c{{first}}-{{last}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/sensitivity/run_{{stage}}_c{{first}}-{{last}}.tsv"
    threads: 1
    conda:
        "../envs/icelattice.yaml"
    resources:
        mem_mb=2000,
        runtime=sens_run_runtime,
    params:
        run_dir=lambda w, output: os.path.dirname(output[0]),
    shell:
        "export NUMBA_NUM_THREADS={threads} OMP_NUM_THREADS={threads} OPENBLAS_NUM_THREADS={threads}; "
        "icelattice design-run --config {input.cfg} --section sensitivity --design {input.design} "
        "--points {wildcards.first}-{wildcards.last} --run-dir {params.run_dir} "
        "--out {output} > {log} 2>&1"


rule sensitivity_analyse:
    """Per-point outputs and the stage's SALib indices."""
    input:
        cfg=SENS_CONFIG,
        design=f"{SENS_DIR}/design_{{stage}}.parquet",
        tables=sens_stage_tables,
    output:
        runs=f"{SENS_DIR}/stages/{{stage}}/runs.parquet",
        outputs=f"{SENS_DIR}/stages/{{stage}}/outputs.parquet",
        indices=f"{SENS_DIR}/stages/{{stage}}/indices.parquet",
    log:
        f"{RESULTS}/logs/sensitivity/analyse_{{stage}}.log",
    conda:
        "../envs/icelattice.yaml"
    shell:
        "icelattice sensitivity-analyse --config {input.cfg} --stage {wildcards.stage} "
        "--design {input.design} --out-dir $(dirname {output.runs}) {input.tables} > {log} 2>&1"


checkpoint sensitivity_design_sobol:
    """SALib Sobol (Saltelli) sample over the parameters that matter (Morris ranking or the list)."""
    input:
        cfg=SENS_CONFIG,
        morris=f"{SENS_DIR}/stages/morris/indices.parquet",
    output:
        f"{SENS_DIR}/design_sobol.parquet",
    log:
        f"{RESULTS}/logs/sensitivity/design_sobol.log",
    conda:
        "../envs/icelattice.yaml"
    shell:
        "icelattice sensitivity-design --config {input.cfg} --stage sobol "
        "--morris-indices {input.morris} --out {output} > {log} 2>&1"


rule sensitivity_collect:
    """results/sensitivity/{runs,outputs,indices}.parquet over the stages."""
    input:
        expand(f"{SENS_DIR}/stages/{{stage}}/indices.parquet", stage=SENS_STAGES),
    output:
        runs=f"{SENS_DIR}/runs.parquet",
        outputs=f"{SENS_DIR}/outputs.parquet",
        indices=f"{SENS_DIR}/indices.parquet",
    log:
        f"{RESULTS}/logs/sensitivity/collect.log",
    params:
        out_dir=lambda w, output: os.path.dirname(output.runs),
        dirs=expand(f"{SENS_DIR}/stages/{{stage}}", stage=SENS_STAGES),
    conda:
        "../envs/icelattice.yaml"
    shell:
        "icelattice sensitivity-collect --out-dir {params.out_dir} {params.dirs} > {log} 2>&1"


rule sensitivity_stability:
    """The Morris ranking of the first half of the trajectories against all of them."""
    input:
        cfg=SENS_CONFIG,
        design=f"{SENS_DIR}/design_morris.parquet",
        outputs=f"{SENS_DIR}/stages/morris/outputs.parquet",
    output:
        table=f"{SENS_DIR}/ranking_stability.parquet",
        md=report(f"{SENS_DIR}/ranking_stability.md", caption="../report/sensitivity_stability.rst",
                  category="Sensitivity", labels={"table": "ranking stability"}),
    log:
        f"{RESULTS}/logs/sensitivity/stability.log",
    conda:
        "../envs/icelattice.yaml"
    shell:
        "icelattice sensitivity-stability --config {input.cfg} --design {input.design} "
        "--outputs {input.outputs} --out {output.table} > {log} 2>&1"


rule sensitivity_summary:
    """The Morris and Sobol indices as two Markdown tables."""
    input:
        indices=f"{SENS_DIR}/indices.parquet",
        outputs=f"{SENS_DIR}/outputs.parquet",
    output:
        report(f"{SENS_DIR}/summary.md", caption="../report/sensitivity_summary.rst",
               category="Sensitivity", labels={"table": "indices"}),
    log:
        f"{RESULTS}/logs/sensitivity/summary.log",
    params:
        results=lambda w, input: os.path.dirname(input.indices),
    conda:
        "../envs/icelattice.yaml"
    shell:
        "icelattice sensitivity-summary --results {params.results} --out {output} > {log} 2>&1"


rule sensitivity_plots:
    """Morris mu*/sigma, indices with intervals, response curves."""
    input:
        cfg=SENS_CONFIG,
        indices=f"{SENS_DIR}/indices.parquet",
        runs=f"{SENS_DIR}/runs.parquet",
    output:
        morris=report(f"{SENS_DIR}/plots/morris.png", caption="../report/sensitivity_morris.rst",
                      category="Sensitivity", labels={"figure": "Morris mu*/sigma"}),
        indices=report(f"{SENS_DIR}/plots/indices.png", caption="../report/sensitivity_indices.rst",
                       category="Sensitivity", labels={"figure": "indices"}),
        response=report(f"{SENS_DIR}/plots/response.png", caption="../report/sensitivity_response.rst",
                        category="Sensitivity", labels={"figure": "response curves"}),
    log:
        f"{RESULTS}/logs/sensitivity/plots.log",
    params:
        results=lambda w, input: os.path.dirname(input.indices),
    conda:
        "../envs/icelattice.yaml"
    shell:
        "export MPLBACKEND=Agg; "
        "icelattice sensitivity-plots --config {input.cfg} --results {params.results} "
        "--out $(dirname {output.morris}) > {log} 2>&1"
