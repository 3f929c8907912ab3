# Composed for every stage: `python -m pipeline stage=<name> system=<name>`.
defaults:
  - diffgp_schema
  - stage: collect
  - system: pendulum
  - model: gp
  - _self_
  - override hydra/job_logging: diffgp
  - override hydra/hydra_logging: disabled
  - override hydra/sweeper: diffgp   # hydra_plugins/diffgp_sweeper/: the basic sweeper, validating once per kind of job

seed: 0
workers: 2   # forked processes for a stage's independent closed loops (one per model / impulse); same result for any count

hydra:
  run:
    dir: .
  sweep:
    dir: multirun
    subdir: ${hydra.job.num}
  output_subdir: null
  job:
    chdir: false
  help:
    app_name: diffgp
    header: |
      diffgp: learn dynamics from one minute of data with GPs, differentiate the GP, control with LTV-MPC.

      Run one stage:     python -m pipeline stage=<stage> system=<system>
      Show the config:   python -m pipeline stage=fit system=pendulum --cfg job
      Ablation sweep:    python -m pipeline -m stage=all system=pendulum seed=0,1,2 paths.data=runs/seeds hydra/launcher=local
      Elsewhere:         ... hydra/launcher=ray_cluster (Ray) | hydra/launcher=slurm (SLURM); resume=true skips finished jobs

      Stages (stage=...):
        collect   simulate the plant and record (x, u, x_next) transitions
        twin_logs record robot-style logs (CSV, MCAP, ROS 2 bag) from a simulated twin
        ingest    robot logs (CSV, Parquet, MCAP, ROS 2 bag) -> the same transitions as collect
        cluster   reduce the transitions (passthrough, or agglomerative with the nearest real row)
        fit       one exact GP per output (GPyTorch kernels; L-BFGS restarts, standardised targets, float64)
        derive    GP Jacobians -> discrete (A, B, C) and continuous (A_c, B_c, C_c) models; phase plot
        evaluate  closed loop: LTV-MPC (Algorithm 1) with the GP and with the true model
        robustness pushes under an unmodelled swinging weight: GP-MPC against the nominal MPC
        offline   open-loop prediction errors on held-out logs (system.offline): GP vs affine vs nominal
        report    figures, report.md and metrics.json under reports/<system>/
        ablations results over seeds (the multiruns of conf/experiment/) -> reports/ablations/
        site      every system's report in one page: reports/index.html and index.md
        all       the stages of stage.chain, in one process (for multirun ablations)
        bench     time the controller step: fast path against the paper's formulation (make bench)
    footer: |
      Unknown or misspelled keys are errors. Powered by Hydra (https://hydra.cc).

report:
  dpi: 120
  rerun: true
  sweep: null
  site_order: [pendulum, segway_sim, segway_hw]   # stage=site: the paper's systems first, then any other alphabetically

bench:
  M: [100, 180, 300, 1000]
  N: [10, 20, 40]
  steps: 400            # controller steps timed per (M, N) and form: the whole replayed GP closed loop
  paper_steps: 40       # ~0.1-0.5 s each; the ratio uses the fast path on these same states
  fit_M: [180, 300]
  fit_restarts: 3
  threads: 1
  fast_form: condensed   # the fast path's QP form; the sparse form is timed beside it
  output: ${paths.reports}/bench/bench.json
  max_input_diff: 1.0e-6   # the fast path's first input against the Clarabel reference: fail beyond

ablations:
  pendulum_curve: data/pendulum_curve   # the multirun of +experiment=pendulum_data_curve
  pendulum_designs: data/pendulum_designs  # <design>/ multiruns of +experiment=pendulum_design_curve (null: left out)
  segway_curve: data/segway_curve       # k_<K>/seed_<seed>/ of +experiment=segway_goal_curve (null: left out)
  segway_curve_system: segway_sim       # the system that goal curve ran
  segway_excitation: data/segway_excitation  # k_<K>/seed_<seed>/ of +experiment=segway_excitation_curve (null: left out)
  segway_selection: data/segway_selection  # k_<K>/seed_<seed>/ of +experiment=segway_selection_curve (null: left out)
  push_sweep: data/segway_hw_pushes     # the multirun of +experiment=segway_hw_push_seeds (null: left out)
  push_system: segway_hw                # the system that push sweep ran
  success_target: 0.9                   # the rate the "smallest reliable n" (and the reliable impulse) must reach
