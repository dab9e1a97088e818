# Outputs go under ${hydra:runtime.output_dir}; the job does not change directory.
# the processes after the first of a multi-process job share process 0's folder: only it writes .hydra
output_subdir: ${auvjax.hydra_subdir:${oc.select:distributed.enabled,false},${oc.select:distributed.process_id,null}}
run:
  dir: outputs/${hydra.job.name}/${now:%Y-%m-%d_%H-%M-%S}
sweep:
  dir: multirun/${hydra.job.name}/${now:%Y-%m-%d_%H-%M-%S}
  subdir: ${hydra.job.num}_${hydra.job.override_dirname}
job:
  chdir: false
  config:
    override_dirname:
      # one folder for all processes of a job; file paths (their slashes would nest the job's folder
      # in folders named after the path: the job number keeps the jobs apart)
      exclude_keys: [data.path, data.cache_dir, sysid.data, sysid.eval_data, train.resume, distributed.enabled,
                     distributed.coordinator_address, distributed.num_processes, distributed.process_id,
                     distributed.heartbeat_timeout_s]
help:   # --help: what the entry point does (its module docstring), then its config groups and config
  header: |
    ${auvjax.help_header:${hydra.help.app_name}}
  footer: |
    Powered by Hydra (https://hydra.cc): --hydra-help shows Hydra's own options, -m runs a sweep.
    README.md has every command, config key and result.
