# The generator's LightningModule (both stages): the networks come from conf/generator, the
# data-derived arguments (classes, latent statistics and resolutions, the VAE) from the latent data
# module when the run is built (LatentDataModule.model_kwargs).
_target_: topomesh.generation.latent_flow_module.LatentFlowModule
_convert_: all          # plain dicts and lists: checkpoints load with weights_only=True
optimizer:
  _target_: torch.optim.AdamW
  _partial_: true
  lr: 1.0e-4
  weight_decay: 0.0
scheduler: null
scheduler_interval: step
label_dropout: 0.1      # classifier-free guidance: a step's item trains unconditionally with this probability
t_sampling: logit_normal  # or uniform
structure_weight: 1.0
latent_weight: 1.0
trained_stages: [structure, latent]  # a stage left out is frozen (e.g. a new structure stage beside a trained DiT)
threshold: 0.0          # of the sampled occupancy signal (-1 empty, +1 occupied)
min_component: 0        # sampled structures drop 26-connected components smaller than this (0: none)
structure_target: shell # stage 1 models the latent voxels (shell) or their filled solid (solid: closed walls)
image: null             # image conditioning: {size, dim, channels} of its encoder (generation.image_cond); null: none
image_dropout: null     # probability of an item's image being dropped (null: label_dropout)
# test: sampling and evaluation (per class against the test split; generation.evaluate)
sample_steps: 25
sample_cfg: 3.0
sample_shift: 1.0
test_samples: null      # per class; null: as many as the class has test shapes
test_points: 2048
test_baseline: true     # also score training shapes decoded by the VAE (the reference level)
test_stage2: false      # also score stage 2 alone: features sampled on those training shapes' voxel sets
render_size: 128
decode_batch_size: 16
seed: ${seed}
export: true            # <run>/generator.pt and GENERATOR_CARD.md at the end of fitting
