# @package _global_
# The 128^3 decoder stage again, from the shipped weights, with thin parts added to the corpus: 300 of the
# procedural families squashed along their shortest side to an aspect ratio (shortest / longest side) of
# 0.02-0.15 (data.source.flat, topomesh.data.procedural.flatten). The corpus' parts are at least a third
# as thick as they are long for 95 % of them, while 6 of the 17 shared meshes are under a tenth, and the
# shipped model thickens such plates by 1-2.5 voxels at 128^3 (docs/results.md). The flat parts have
# their own seed, so no squashed copy of a CAD test part trains. Encoder and latent head stay frozen, so
# the latent space (and the generators trained on it) is kept.
#   python scripts/prepare_corpus.py --res 128 64 32 --experiment corpus_vae_cpu_128_flat   # optional
#   python train.py experiment=corpus_vae_cpu_128_flat
# Measured (300 steps, 28 min on two threads): no gain on those plates (5 hard shared meshes F1 0.458 ->
# 0.439). Thinness was not the cause; the pose was (corpus_vae_cpu_128_aligned, docs/results.md).
defaults:
  - corpus_vae_cpu_128

task_name: corpus_vae_cpu_128_flat
init_weights: shipped

data:
  source:
    sources:
      cad_flat:
        weight: 1.5
        source:
          _target_: topomesh.data.sources.ProceduralSource
          num_shapes: 300
          seed: 7
          kinds: null
          flat: [0.02, 0.15]

trainer:
  max_steps: 300
