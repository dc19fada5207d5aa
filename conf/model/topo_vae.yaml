# The LightningModule; encoder / latent / decoder / loss come from their own groups
# (conf/encoder, conf/latent, conf/decoder, conf/loss write into model.encoder etc.).
_target_: topomesh.lit.autoencoder_module.TopoVAE
optimizer:
  _target_: torch.optim.AdamW
  _partial_: true
  lr: 1.0e-4
  weight_decay: 0.0
  # torch's default: multi-tensor (foreach) kernels on CUDA. Not fused: Lightning refuses to clip the
  # gradients of a fused optimizer under mixed precision (trainer.precision=bf16-mixed)
scheduler: null
scheduler_interval: step
# training switches (callbacks of the curriculum change them during training)
teacher_forcing_ratio: 1.0
gt_pruning: true
gt_band: 0
metrics:
  points: 20000
  sharp_points: 4096
  tau: 0.02
  seed: 0
# validation and test score the decoder's own mesh (open where its pruning dropped a cell of a crossing
# edge); true: with those holes closed (watertight, as topomesh-reconstruct writes it)
close_holes: false
num_renders: 2
render_size: 256
export_glb: true
seed: ${seed}
# speed switches of the training step (issue 16); mixed precision is trainer.precision=bf16-mixed
sparse_conv_impl: gather_gemm   # or per_offset: one gather / matmul / scatter per kernel offset (the earlier path)
batched_extraction: true        # decode and score all grids of a batch at once, tiled into one grid
compile: false                  # torch.compile the dense MLPs (slow first steps; meant for GPUs)
frozen: []                      # network parts kept fixed, e.g. [encoder, latent]: a decoder-only fine-tune
lr_scale: {}                    # per-part lr multipliers, e.g. {decoder: 0.1}: a whole-model fine-tune that spares the decoder
