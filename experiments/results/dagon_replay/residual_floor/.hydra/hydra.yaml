hydra:
  run:
    dir: experiments/results/dagon_replay/residual_floor
  sweep:
    dir: multirun/${hydra.job.name}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}_${hydra.job.override_dirname}
  launcher:
    _target_: hydra._internal.core_plugins.basic_launcher.BasicLauncher
  sweeper:
    _target_: hydra._internal.core_plugins.basic_sweeper.BasicSweeper
    max_batch_size: null
    params: null
  help:
    app_name: ${hydra.job.name}
    header: '${auvjax.help_header:${hydra.help.app_name}}

      '
    footer: 'Powered by Hydra (https://hydra.cc): --hydra-help shows Hydra''s own
      options, -m runs a sweep.

      README.md has every command, config key and result.

      '
    template: '${hydra.help.header}

      == Configuration groups ==

      Compose your configuration from those groups (group=option)


      $APP_CONFIG_GROUPS


      == Config ==

      Override anything in the config (foo.bar=value)


      $CONFIG


      ${hydra.help.footer}

      '
  hydra_help:
    template: 'Hydra (${hydra.runtime.version})

      See https://hydra.cc for more info.


      == Flags ==

      $FLAGS_HELP


      == Configuration groups ==

      Compose your configuration from those groups (For example, append hydra/job_logging=disabled
      to command line)


      $HYDRA_CONFIG_GROUPS


      Use ''--cfg hydra'' to Show the Hydra config.

      '
    hydra_help: ???
  hydra_logging:
    version: 1
    formatters:
      simple:
        format: '[%(asctime)s][HYDRA] %(message)s'
    handlers:
      console:
        class: logging.StreamHandler
        formatter: simple
        stream: ext://sys.stdout
    root:
      level: INFO
      handlers:
      - console
    loggers:
      logging_example:
        level: DEBUG
    disable_existing_loggers: false
  job_logging:
    version: 1
    formatters:
      simple:
        format: '[%(asctime)s][%(name)s][%(levelname)s] - %(message)s'
    handlers:
      console:
        class: logging.StreamHandler
        formatter: simple
        stream: ext://sys.stdout
      file:
        class: logging.FileHandler
        formatter: simple
        filename: ${hydra.runtime.output_dir}/${hydra.job.name}.log
    root:
      level: INFO
      handlers:
      - console
      - file
    disable_existing_loggers: false
  env: {}
  mode: RUN
  searchpath: []
  callbacks: {}
  output_subdir: ${auvjax.hydra_subdir:${oc.select:distributed.enabled,false},${oc.select:distributed.process_id,null}}
  overrides:
    hydra:
    - hydra.run.dir=experiments/results/dagon_replay/residual_floor
    - hydra.mode=RUN
    task:
    - log=../shared/data/dagon/dagon_runs.csv
    - gate_training=[]
    - residual.sigma_floor=0.43
  job:
    name: monitor
    chdir: false
    override_dirname: gate_training=[],log=../shared/data/dagon/dagon_runs.csv,residual.sigma_floor=0.43
    id: ???
    num: ???
    config_name: monitor
    env_set: {}
    env_copy: []
    config:
      override_dirname:
        kv_sep: '='
        item_sep: ','
        exclude_keys:
        - data.path
        - data.cache_dir
        - sysid.data
        - sysid.eval_data
        - train.resume
        - distributed.enabled
        - distributed.coordinator_address
        - distributed.num_processes
        - distributed.process_id
        - distributed.heartbeat_timeout_s
  runtime:
    version: 1.3.8
    version_base: '1.3'
    cwd: /work/main
    config_sources:
    - path: hydra.conf
      schema: pkg
      provider: hydra
    - path: /work/main/conf
      schema: file
      provider: main
    - path: ''
      schema: structured
      provider: schema
    output_dir: /work/main/experiments/results/dagon_replay/residual_floor
    choices:
      hydra: default
      vehicle: dagon
      train: default
      data: default
      hydra/env: default
      hydra/callbacks: null
      hydra/job_logging: default
      hydra/hydra_logging: default
      hydra/hydra_help: default
      hydra/help: default
      hydra/sweeper: basic
      hydra/launcher: basic
      hydra/output: default
  verbose: false
