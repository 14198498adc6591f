run:
  dir: ${paths.root}/outputs/${task_name}/runs/${now:%Y-%m-%d_%H-%M-%S}_${data.name}_${oc.select:head.name,eval}
sweep:
  dir: ${paths.root}/outputs/${task_name}/multiruns/${now:%Y-%m-%d_%H-%M-%S}
  subdir: ${hydra.job.num}_${hydra.job.override_dirname}
job:
  chdir: false
  config:
    override_dirname:
      exclude_keys: [data.num_workers, trainer.enable_progress_bar, system.predictor_checkpoint]
