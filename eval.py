"""Evaluate a checkpoint: python eval.py ckpt_path=<run>/checkpoints/last.ckpt (same as topomesh-evaluate)."""
from topomesh.cli.eval import main

# guarded: preparation workers are spawned processes, which import this file again
if __name__ == "__main__":
    main()
