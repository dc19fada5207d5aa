defaults:
  - default
accelerator: gpu
devices: 1
# bf16-mixed: autocast over the network only; the decoder's mesh extraction and the losses stay float32
# (scripts/bench/train.py --device cuda measures both)
precision: 32-true
