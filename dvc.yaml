# The pendulum reproduction: collect -> cluster -> fit -> derive / evaluate -> report,
# plus a 10-seed Hydra multirun whose spread the report summarises.
# Every stage depends on the whole code (pipeline/, stages/: the stages share factories that import
# nearly all of it, so a narrower list would let dvc.lock call stale outputs current;
# tests/test_dvc_deps.py checks that each stage's import closure is covered), on the config keys it
# reads and on its input data. `make reproduce` runs `dvc repro`.
stages:
  pendulum_collect:
    cmd: python -m pipeline stage=collect system=pendulum
    deps:
      - pipeline
      - stages
    params:
      - conf/config.yaml:
          - seed
      - conf/system/pendulum.yaml:
          - name
          - model
          - plant
          - physics_dt
          - params
          - datasets.phase.n
          - datasets.phase.period
          - datasets.phase.state_low
          - datasets.phase.state_high
          - datasets.phase.input_low
          - datasets.phase.input_high
          - datasets.swingup.n
          - datasets.swingup.period
          - datasets.swingup.design
          - datasets.swingup.state_low
          - datasets.swingup.state_high
          - datasets.swingup.input_low
          - datasets.swingup.input_high
    outs:
      - data/pendulum/collect

  pendulum_cluster:
    cmd: python -m pipeline stage=cluster system=pendulum
    deps:
      - pipeline
      - stages
      - data/pendulum/collect
    params:
      - conf/system/pendulum.yaml:
          - datasets.phase.cluster
          - datasets.phase.n_clusters
          - datasets.swingup.cluster
          - datasets.swingup.n_clusters
    outs:
      - data/pendulum/cluster

  pendulum_fit:
    cmd: python -m pipeline stage=fit system=pendulum
    deps:
      - pipeline
      - stages
      - data/pendulum/cluster
      - data/pendulum/collect          # gp_select scores on the rows the clustering left out
    params:
      - conf/config.yaml:
          - seed
      - conf/model/gp.yaml:
      - conf/system/pendulum.yaml:
          - datasets.phase.gp_inputs
          - datasets.swingup.gp_inputs
    outs:
      - data/pendulum/fit

  pendulum_derive:
    cmd: python -m pipeline stage=derive system=pendulum
    deps:
      - pipeline
      - stages
      - data/pendulum/fit
    params:
      - conf/system/pendulum.yaml:
          - phase
    outs:
      - data/pendulum/derive

  pendulum_evaluate:
    cmd: python -m pipeline stage=evaluate system=pendulum
    deps:
      - pipeline
      - stages
      - data/pendulum/fit
    params:
      - conf/system/pendulum.yaml:
          - closed_loop
      - conf/mpc/pendulum.yaml:
    outs:
      - data/pendulum/evaluate         # repeatable bytes (step times: evaluate_timing/, .dvcignore)

  pendulum_seeds:
    cmd: python -m pipeline +experiment=pendulum_seeds
    deps:
      - pipeline
      - stages
      - conf/config.yaml
      - conf/stage/all.yaml
      - conf/system/pendulum.yaml
      - conf/model/gp.yaml
      - conf/mpc/pendulum.yaml
      - conf/hydra/launcher/local.yaml
      - conf/experiment/pendulum_seeds.yaml
    outs:
      - data/pendulum_seeds

  pendulum_report:
    cmd: python -m pipeline stage=report system=pendulum report.sweep=data/pendulum_seeds
    deps:
      - pipeline
      - stages
      - data/pendulum/cluster
      - data/pendulum/derive
      - data/pendulum/evaluate
      - data/pendulum_seeds
    params:
      - conf/model/gp.yaml:
      - conf/config.yaml:
          - report
    outs:
      - reports/pendulum/fig2a_dataset.png:
          cache: false
      - reports/pendulum/fig2b_phase_portrait.png:
          cache: false
      - reports/pendulum/fig2c_error_map.png:
          cache: false
      - reports/pendulum/fig3a_swingup.png:
          cache: false
      - reports/pendulum/fig3b_one_step_error.png:
          cache: false
      - reports/pendulum/seeds.png:
          cache: false
      - reports/pendulum/report.md:
          cache: false
      - reports/pendulum/config.yaml:
          cache: false
      - reports/pendulum/metrics.json:
          cache: false
      - reports/pendulum/one_step_error.csv:
          cache: false
    metrics:
      - reports/pendulum/headline.json:
          cache: false

  # --- segway simulation (issue: Fig. 4) ----------------------------------------------------
  segway_collect:
    cmd: python -m pipeline stage=collect system=segway_sim
    deps:
      - pipeline
      - stages
    params:
      - conf/config.yaml:
          - seed
      - conf/segway/ninebot.yaml:
      - conf/system/segway_sim.yaml:
          - name
          - model
          - plant
          - physics_dt
          - datasets.goals.n
          - datasets.goals.period
          - datasets.goals.method
          - datasets.goals.exploration_std
          - closed_loop
      - conf/mpc/segway_sim.yaml:
    outs:
      - data/segway_sim/collect

  segway_cluster:
    cmd: python -m pipeline stage=cluster system=segway_sim
    deps:
      - pipeline
      - stages
      - data/segway_sim/collect
    params:
      - conf/system/segway_sim.yaml:
          - datasets.goals.cluster
          - datasets.goals.n_clusters
    outs:
      - data/segway_sim/cluster

  segway_fit:
    cmd: python -m pipeline stage=fit system=segway_sim
    deps:
      - pipeline
      - stages
      - data/segway_sim/cluster
      - data/segway_sim/collect          # gp_select scores on the rows the clustering left out
    params:
      - conf/config.yaml:
          - seed
      - conf/model/gp.yaml:
      - conf/system/segway_sim.yaml:
          - datasets.goals.gp_inputs
          - datasets.goals.gp_outputs
    outs:
      - data/segway_sim/fit

  segway_evaluate:
    cmd: python -m pipeline stage=evaluate system=segway_sim
    deps:
      - pipeline
      - stages
      - data/segway_sim/fit
    params:
      - conf/system/segway_sim.yaml:
          - closed_loop
      - conf/mpc/segway_sim.yaml:
    outs:
      - data/segway_sim/evaluate

  segway_goal_curve:
    cmd: python -m pipeline +experiment=segway_goal_data && python -m pipeline +experiment=segway_goal_curve
    deps:
      - pipeline
      - stages
      - conf/config.yaml
      - conf/stage/all.yaml
      - conf/system/segway_sim.yaml
      - conf/segway/ninebot.yaml
      - conf/model/gp.yaml
      - conf/mpc/segway_sim.yaml
      - conf/hydra/launcher/local.yaml
      - conf/experiment/segway_goal_data.yaml
      - conf/experiment/segway_goal_curve.yaml
    outs:
      - data/segway_curve

  segway_excitation_curve:
    cmd: python -m pipeline +experiment=segway_excitation_data && python -m pipeline +experiment=segway_excitation_curve
    deps:
      - pipeline
      - stages
      - conf/config.yaml
      - conf/stage/all.yaml
      - conf/system/segway_sim.yaml
      - conf/segway/ninebot.yaml
      - conf/model/gp.yaml
      - conf/mpc/segway_sim.yaml
      - conf/hydra/launcher/local.yaml
      - conf/experiment/segway_goal_data.yaml
      - conf/experiment/segway_goal_curve.yaml
      - conf/experiment/segway_excitation_data.yaml
      - conf/experiment/segway_excitation_curve.yaml
    outs:
      - data/segway_excitation

  segway_selection_curve:
    cmd: python -m pipeline +experiment=segway_selection_curve
    deps:
      - pipeline
      - stages
      - conf/config.yaml
      - conf/stage/all.yaml
      - conf/system/segway_sim.yaml
      - conf/segway/ninebot.yaml
      - conf/model/gp.yaml
      - conf/mpc/segway_sim.yaml
      - conf/hydra/launcher/local.yaml
      - conf/experiment/segway_goal_curve.yaml
      - conf/experiment/segway_selection_curve.yaml
      - data/segway_curve
    outs:
      - data/segway_selection

  segway_report:
    cmd: python -m pipeline stage=report system=segway_sim report.sweep=data/segway_curve
    deps:
      - pipeline
      - stages
      - data/segway_sim/collect
      - data/segway_sim/cluster
      - data/segway_sim/fit
      - data/segway_sim/evaluate
      - data/segway_curve
    params:
      - conf/model/gp.yaml:
      - conf/config.yaml:
          - report
    outs:
      - reports/segway_sim/fig4a_path.png:
          cache: false
      - reports/segway_sim/fig4b_pitch.png:
          cache: false
      - reports/segway_sim/fig4c_one_step_error.png:
          cache: false
      - reports/segway_sim/fig4d_points.png:
          cache: false
      - reports/segway_sim/report.md:
          cache: false
      - reports/segway_sim/config.yaml:
          cache: false
      - reports/segway_sim/metrics.json:
          cache: false
      - reports/segway_sim/one_step_error.csv:
          cache: false
      - reports/segway_sim/points.csv:
          cache: false
    metrics:
      - reports/segway_sim/headline.json:
          cache: false

  # --- segway hardware path: robot logs (here from the simulated twin) ----------------------
  segway_hw_twin_logs:
    # The logs are the user's data: committed to git, never rewritten by `dvc repro`
    # (frozen). `dvc repro -f segway_hw_twin_logs` records them again from the twin.
    cmd: python -m pipeline stage=twin_logs system=segway_hw
    frozen: true
    deps:
      - pipeline
      - stages
    params:
      - conf/system/segway_hw.yaml:
          - plant
          - plant_args
          - sensor_noise_std
          - twin
    outs:
      - data/segway_hw/logs/twin.csv:
          cache: false
      - data/segway_hw/logs/twin.meta.json:
          cache: false
      - data/segway_hw/logs/twin_bag:
          cache: false

  segway_hw_ingest:
    cmd: python -m pipeline stage=ingest system=segway_hw
    deps:
      - pipeline
      - stages
      - data/segway_hw/logs/twin_bag
    params:
      - conf/system/segway_hw.yaml:
          - logs
          - datasets.move_forward.n
          - datasets.move_forward.period
          - datasets.robustness.n
          - datasets.robustness.period
    outs:
      - data/segway_hw/collect

  segway_hw_cluster:
    cmd: python -m pipeline stage=cluster system=segway_hw
    deps:
      - pipeline
      - stages
      - data/segway_hw/collect
    params:
      - conf/system/segway_hw.yaml:
          - datasets.move_forward.cluster
          - datasets.move_forward.n_clusters
          - datasets.robustness.cluster
          - datasets.robustness.n_clusters
    outs:
      - data/segway_hw/cluster

  segway_hw_fit:
    cmd: python -m pipeline stage=fit system=segway_hw
    deps:
      - pipeline
      - stages
      - data/segway_hw/cluster
      - data/segway_hw/collect          # gp_select scores on the rows the clustering left out
    params:
      - conf/config.yaml:
          - seed
      - conf/model/gp.yaml:
      - conf/segway/ninebot.yaml:
      - conf/system/segway_hw.yaml:
          - datasets.move_forward.gp_inputs
          - datasets.move_forward.gp_outputs
          - datasets.robustness.gp_inputs
          - datasets.robustness.gp_outputs
          - residual_gp                      # the nominal model's residual GP: model, params and substeps below
          - model
          - closed_loop.true_model_substeps
    outs:
      - data/segway_hw/fit

  segway_hw_evaluate:
    cmd: python -m pipeline stage=evaluate system=segway_hw
    deps:
      - pipeline
      - stages
      - data/segway_hw/fit
    params:
      - conf/segway/ninebot.yaml:
      - conf/system/segway_hw.yaml:
          - closed_loop
          - plant
          - plant_args
          - sensor_noise_std
      - conf/mpc/segway_sim.yaml:
      - conf/mpc/segway_hw.yaml:
    outs:
      - data/segway_hw/evaluate

  segway_hw_robustness:
    cmd: python -m pipeline stage=robustness system=segway_hw
    deps:
      - pipeline
      - stages
      - data/segway_hw/fit
    params:
      - conf/segway/ninebot.yaml:
      - conf/system/segway_hw.yaml:
          - robustness
          - closed_loop
          - plant
          - plant_args
          - sensor_noise_std
      - conf/mpc/segway_sim.yaml:
      - conf/mpc/segway_hw.yaml:
    outs:
      - data/segway_hw/robustness

  segway_hw_offline:
    cmd: python -m pipeline stage=offline system=segway_hw
    deps:
      - pipeline
      - stages
      - conf/segway/ninebot.yaml
      - data/segway_hw/logs/heldout.csv
      - data/segway_hw/fit
    params:
      - conf/system/segway_hw.yaml:
          - offline
          - logs
          - model
          - datasets.move_forward.period
          - datasets.robustness.period
          - closed_loop.true_model_substeps
    outs:
      - data/segway_hw/offline

  segway_hw_report:
    cmd: python -m pipeline stage=report system=segway_hw
    deps:
      - pipeline
      - stages
      - data/segway_hw/robustness
      - data/segway_hw/offline
      - data/segway_hw/collect
      - data/segway_hw/cluster
      - data/segway_hw/fit
      - data/segway_hw/evaluate
    params:
      - conf/model/gp.yaml:
      - conf/config.yaml:
          - report
      - conf/system/segway_hw.yaml:
          - plant_args
          - sensor_noise_std
          - twin
          - robustness
    outs:
      - reports/segway_hw/fig5a_path.png:
          cache: false
      - reports/segway_hw/fig5b_pitch.png:
          cache: false
      - reports/segway_hw/fig5c_one_step_error.png:
          cache: false
      - reports/segway_hw/fig6_7_pushes.png:
          cache: false
      - reports/segway_hw/fig7b_impulse_sweep.png:
          cache: false
      - reports/segway_hw/offline_move_forward.png:
          cache: false
      - reports/segway_hw/offline_robustness.png:
          cache: false
      - reports/segway_hw/report.md:
          cache: false
      - reports/segway_hw/config.yaml:
          cache: false
      - reports/segway_hw/metrics.json:
          cache: false
      - reports/segway_hw/one_step_error.csv:
          cache: false
      - reports/segway_hw/impulse_sweep.csv:
          cache: false
    metrics:
      - reports/segway_hw/headline.json:
          cache: false

  # --- cart-pole: the third system, added through its own files (conf/system/cartpole.yaml) ---
  # Code deps are whole packages: a new system's block need not know which modules a stage reads.
  cartpole_collect:
    cmd: python -m pipeline stage=collect system=cartpole
    deps: [pipeline, stages, conf/config.yaml, conf/system/cartpole.yaml, conf/mpc/cartpole.yaml]
    outs:
      - data/cartpole/collect

  cartpole_cluster:
    cmd: python -m pipeline stage=cluster system=cartpole
    deps: [pipeline, stages, conf/system/cartpole.yaml, data/cartpole/collect]
    outs:
      - data/cartpole/cluster

  cartpole_fit:
    cmd: python -m pipeline stage=fit system=cartpole
    deps: [pipeline, stages, conf/config.yaml, conf/model/gp.yaml, conf/system/cartpole.yaml, data/cartpole/collect,
           data/cartpole/cluster]
    outs:
      - data/cartpole/fit

  cartpole_evaluate:
    cmd: python -m pipeline stage=evaluate system=cartpole
    deps: [pipeline, stages, conf/system/cartpole.yaml, conf/mpc/cartpole.yaml, data/cartpole/fit]
    outs:
      - data/cartpole/evaluate

  cartpole_report:
    cmd: python -m pipeline stage=report system=cartpole
    deps: [pipeline, stages, conf/config.yaml, conf/model/gp.yaml, conf/system/cartpole.yaml, conf/mpc/cartpole.yaml,
           data/cartpole/collect, data/cartpole/cluster, data/cartpole/fit, data/cartpole/evaluate]
    outs:
      - reports/cartpole/closed_loop.png:
          cache: false
      - reports/cartpole/one_step_error.png:
          cache: false
      - reports/cartpole/report.md:
          cache: false
      - reports/cartpole/config.yaml:
          cache: false
      - reports/cartpole/metrics.json:
          cache: false
      - reports/cartpole/one_step_error.csv:
          cache: false
    metrics:
      - reports/cartpole/headline.json:
          cache: false

  # --- segway simulation with 5x the data through a sparse GP (conf/system/segway_sparse.yaml) ---
  # The system config builds on segway_sim.yaml (and the ninebot parameters): both are deps.
  segway_sparse_collect:
    cmd: python -m pipeline stage=collect system=segway_sparse
    deps: [pipeline, stages, conf/config.yaml, conf/system/segway_sparse.yaml, conf/system/segway_sim.yaml,
           conf/segway/ninebot.yaml, conf/mpc/segway_sim.yaml]
    outs:
      - data/segway_sparse/collect

  segway_sparse_cluster:
    cmd: python -m pipeline stage=cluster system=segway_sparse
    deps: [pipeline, stages, conf/system/segway_sparse.yaml, conf/system/segway_sim.yaml, data/segway_sparse/collect]
    outs:
      - data/segway_sparse/cluster

  segway_sparse_fit:
    cmd: python -m pipeline stage=fit system=segway_sparse
    deps: [pipeline, stages, conf/config.yaml, conf/model/gp.yaml, conf/system/segway_sparse.yaml,
           conf/system/segway_sim.yaml, data/segway_sparse/collect, data/segway_sparse/cluster]
    outs:
      - data/segway_sparse/fit

  segway_sparse_evaluate:
    cmd: python -m pipeline stage=evaluate system=segway_sparse
    deps: [pipeline, stages, conf/system/segway_sparse.yaml, conf/system/segway_sim.yaml, conf/segway/ninebot.yaml,
           conf/mpc/segway_sim.yaml, data/segway_sparse/fit]
    outs:
      - data/segway_sparse/evaluate

  segway_sparse_report:
    cmd: python -m pipeline stage=report system=segway_sparse
    deps: [pipeline, stages, conf/config.yaml, conf/model/gp.yaml, conf/system/segway_sparse.yaml,
           conf/system/segway_sim.yaml, conf/segway/ninebot.yaml, conf/mpc/segway_sim.yaml,
           data/segway_sparse/collect, data/segway_sparse/cluster, data/segway_sparse/fit,
           data/segway_sparse/evaluate]
    outs:
      - reports/segway_sparse/fig4a_path.png:
          cache: false
      - reports/segway_sparse/fig4b_pitch.png:
          cache: false
      - reports/segway_sparse/fig4c_one_step_error.png:
          cache: false
      - reports/segway_sparse/report.md:
          cache: false
      - reports/segway_sparse/config.yaml:
          cache: false
      - reports/segway_sparse/metrics.json:
          cache: false
      - reports/segway_sparse/one_step_error.csv:
          cache: false
    metrics:
      - reports/segway_sparse/headline.json:
          cache: false

  # --- results over seeds (issue: curves over seeds) ------------------------------------------
  pendulum_curve:
    cmd: python -m pipeline +experiment=pendulum_data_curve '~system.datasets.phase'
    deps:
      - pipeline
      - stages
      - conf/config.yaml
      - conf/stage/all.yaml
      - conf/system/pendulum.yaml
      - conf/model/gp.yaml
      - conf/mpc/pendulum.yaml
      - conf/hydra/launcher/local.yaml
      - conf/experiment/pendulum_data_curve.yaml
    outs:
      - data/pendulum_curve

  pendulum_design_curve:
    cmd: python -m pipeline +experiment=pendulum_design_curve '~system.datasets.phase'
    deps:
      - pipeline
      - stages
      - conf/config.yaml
      - conf/stage/all.yaml
      - conf/system/pendulum.yaml
      - conf/model/gp.yaml
      - conf/mpc/pendulum.yaml
      - conf/hydra/launcher/local.yaml
      - conf/experiment/pendulum_data_curve.yaml
      - conf/experiment/pendulum_design_curve.yaml
    outs:
      - data/pendulum_designs

  segway_hw_push_seeds:
    cmd: python -m pipeline +experiment=segway_hw_push_seeds '~system.datasets.move_forward'
    deps:
      - pipeline
      - stages
      - conf/config.yaml
      - conf/stage/all.yaml
      - conf/system/segway_hw.yaml
      - conf/segway/ninebot.yaml
      - conf/model/gp.yaml
      - conf/mpc/segway_hw.yaml
      - conf/hydra/launcher/local.yaml
      - conf/experiment/segway_hw_push_seeds.yaml
      - data/segway_hw/collect
    outs:
      - data/segway_hw_pushes

  ablations_report:
    cmd: python -m pipeline stage=ablations system=pendulum
    deps:
      - pipeline
      - stages
      - data/pendulum_curve
      - data/pendulum_designs
      - data/segway_hw_pushes
      - data/segway_curve
      - data/segway_excitation
      - data/segway_selection
    params:
      - conf/config.yaml:
          - ablations
          - report
    outs:
      - reports/ablations/pendulum_data_curve.png:
          cache: false
      - reports/ablations/report.md:
          cache: false
      - reports/ablations/config.yaml:
          cache: false
      - reports/ablations/metrics.json:
          cache: false
      - reports/ablations/pendulum_data_curve.csv:
          cache: false
      - reports/ablations/pendulum_designs.png:
          cache: false
      - reports/ablations/pendulum_designs.csv:
          cache: false
      - reports/ablations/segway_hw_push_margin.png:
          cache: false
      - reports/ablations/segway_hw_push_margin.csv:
          cache: false
      - reports/ablations/segway_goal_curve.png:
          cache: false
      - reports/ablations/segway_goal_curve.csv:
          cache: false
      - reports/ablations/segway_excitation.png:
          cache: false
      - reports/ablations/segway_excitation.csv:
          cache: false
      - reports/ablations/segway_selection.png:
          cache: false
      - reports/ablations/segway_selection.csv:
          cache: false
    metrics:
      - reports/ablations/headline.json:
          cache: false

  # --- the browsable report: every system's report in one self-contained page ------------------
  site:
    cmd: python -m pipeline stage=site
    deps:
      - pipeline
      - stages
      - reports/bench/bench.json
      - reports/ablations/report.md
      - reports/ablations/metrics.json
      - reports/ablations/config.yaml
      - reports/pendulum/report.md
      - reports/pendulum/metrics.json
      - reports/pendulum/config.yaml
      - reports/segway_sim/report.md
      - reports/segway_sim/metrics.json
      - reports/segway_sim/config.yaml
      - reports/segway_hw/report.md
      - reports/segway_hw/metrics.json
      - reports/segway_hw/config.yaml
      - reports/cartpole/report.md
      - reports/cartpole/metrics.json
      - reports/cartpole/config.yaml
      - reports/segway_sparse/report.md
      - reports/segway_sparse/metrics.json
      - reports/segway_sparse/config.yaml
    outs:
      - reports/index.html:
          cache: false
      - reports/index.md:
          cache: false

# `dvc plots show` / `dvc plots diff`: the curves the reports draw, from the CSVs the report stages write.
plots:
  - reports/ablations/segway_hw_push_margin.csv:
      x: impulse_Ns
      y: [gp, gp_affine, affine, gp_residual, gp_tight, nominal]
      title: "Segway twin: fraction of seeds surviving every push against push impulse"
      x_label: push impulse [N·s]
      y_label: fraction of seeds
  - reports/ablations/segway_goal_curve.csv:
      x: K
      y: [gp, gp_affine, affine]
      title: "Segway sim: success rate over seeds on the five goals against training points K"
      x_label: training points K
      y_label: success rate
  - reports/ablations/pendulum_data_curve.csv:
      x: n
      y: [gp, gp_affine, affine]
      title: "Pendulum swing-up: success rate over seeds against random actuated samples n"
      x_label: samples n
      y_label: success rate
  - reports/ablations/pendulum_designs.csv:
      x: n
      y: [gp_uniform, gp_sobol, gp_affine_uniform, gp_affine_sobol]
      title: "Pendulum swing-up: success rate over seeds against samples n, by sampling design"
      x_label: samples n
      y_label: success rate
  - reports/segway_sim/points.csv:
      x: n_train
      y: [gp, gp_affine, affine]
      title: "Segway sim: goals reached against training points K (one run per K)"
      x_label: training points K
      y_label: goals reached
  - reports/segway_hw/impulse_sweep.csv:
      x: impulse_Ns
      y: [gp, gp_affine, affine, gp_residual, nominal]
      title: "Segway twin: fraction of pushes survived against push impulse (one run per impulse)"
      x_label: push impulse [N·s]
      y_label: fraction survived
  - one-step prediction error:
      template: linear
      x: t_s
      y:
        reports/pendulum/one_step_error.csv: [gp, gp_affine, affine, "true"]
        reports/segway_sim/one_step_error.csv: [gp, gp_affine, affine, nominal]
        reports/segway_hw/one_step_error.csv: [gp, gp_affine, affine, gp_residual, nominal]
        reports/cartpole/one_step_error.csv: [gp, gp_affine, affine, "true"]
      x_label: t [s]
      y_label: one-step error
