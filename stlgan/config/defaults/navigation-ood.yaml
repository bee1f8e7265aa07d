# The navigation-ood system's defaults (navigation with the regions moved): the base layer of every
# command's config on this system (docs/training.md, "Per-system defaults").
finetune:
  steps: 400      # `stlgan finetune RUN --env navigation-ood`: the OOD study's fine-tune (docs/benchmarks.md)
