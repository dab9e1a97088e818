# System identification (schema: auvjax.sysid.SysIdConfig). Times in s.
data: ../shared/data/dagon/dagon_runs.csv   # CSV or HDF5 log; relative paths: cwd, then the project root
eval_data: null          # evaluate on another log instead of eval_runs of data
fit_runs: [1, 2, 3, 4, 5]
eval_runs: [6]
val_runs: null           # early-stopping runs taken from fit_runs; null: the last fit run
sample_period_s: 0.25    # used when the log has no time column
columns: null            # the logs' own column names by auvjax's, e.g. {u: surge, t: time_s, th1: port}
prior: dagon_provisional # vehicle for M00 (scale), initial values and heave/roll/pitch terms
name: dagon
damping: coupled         # coupled (D_i = B_i B_i^T) | diagonal (d_i e_i e_i^T)
linear_damping: full     # full | diagonal | none
thruster_terms: both     # quad | lin | both
thrust_asymmetry: true   # own thrust coefficients for negative commands (reverse curve)
fit_directions: true     # fit each thruster's direction angle as well as its lever arm
command_lead: auto       # samples the logged commands lead the motion (auto: chosen on val)
max_command_lead: 8
window_s: 20.0           # multiple-shooting window
window_stride_s: 5.0
substeps: 1              # RK steps per log sample
steps: 1500              # Adam steps
eq_weight: 0.0           # weight of the equation-error loss added to the simulation-error loss
learning_rate: 0.02
refine: lm               # after Adam: lm | lbfgs | none; kept only if the held-out loss improves
refine_steps: 20
eval_every: 10
patience: 30             # evaluations without validation improvement before stopping
eq_steps: 100            # Levenberg-Marquardt iterations of the equation-error fit
seed: 0
progress: true
