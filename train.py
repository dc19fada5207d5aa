"""Train a Topo-VAE: python train.py [experiment=demo] [key=value ...] (same as topomesh-train)."""
from topomesh.cli.train import main

# guarded: preparation workers are spawned processes, which import this file again
if __name__ == "__main__":
    main()
