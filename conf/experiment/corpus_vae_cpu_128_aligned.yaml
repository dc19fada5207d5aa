# @package _global_
# The 128^3 decoder stage again, from the shipped weights, with axis-aligned parts added to the corpus.
# Every procedural part of the corpus is turned by a random rotation of up to 30 degrees about each axis,
# so the model never saw a flat face on an axis plane, which is how most real CAD files lie. The shipped
# weights score the same parts at F1 0.95-0.98 turned and 0.60-0.67 axis-aligned at 128^3, and the shared
# plates and trays 0.3-0.45 as they lie against 0.95 turned (docs/results.md). Added: 400 procedural
# parts as built (rotation 0) and 200 squashed into thin plates (flat), each turned by random quarter turns
# so that they lie every way round, with their own seeds (no copy of a CAD test part trains). Encoder and
# latent head stay frozen, so the latent space (and the generators trained on it) is kept.
#   python scripts/prepare_corpus.py --res 128 64 32 --experiment corpus_vae_cpu_128_aligned   # optional
#   python train.py experiment=corpus_vae_cpu_128_aligned
# Measured (300 steps, 30 min on two threads), not shipped: parts as built F1 0.560 -> 0.634 at 128^3,
# shared meshes 0.701 -> 0.710; the decoder alone closes a fifth of the gap to the turned pose (0.92).
defaults:
  - corpus_vae_cpu_128

task_name: corpus_vae_cpu_128_aligned
init_weights: shipped

data:
  source:
    sources:
      cad_aligned:
        weight: 1.0
        source:
          _target_: topomesh.data.sources.ProceduralSource
          num_shapes: 400
          seed: 11
          kinds: null
          rotation: 0.0
          quarter_turns: true
      cad_flat_aligned:
        weight: 1.0
        source:
          _target_: topomesh.data.sources.ProceduralSource
          num_shapes: 200
          seed: 12
          kinds: null
          flat: [0.02, 0.15]
          rotation: 0.0
          quarter_turns: true

trainer:
  max_steps: 300
