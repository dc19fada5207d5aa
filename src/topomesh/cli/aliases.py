"""The old names of renamed console scripts, kept for one release: each prints a deprecation line to
stderr, then runs the new command with the same arguments.

    topomesh-eval        -> topomesh-report     (folder report: predicted vs ground-truth meshes)
    topomesh-eval-model  -> topomesh-evaluate   (test a trained checkpoint)
"""

from __future__ import annotations

import sys


def warn_renamed(old: str, new: str) -> None:
    """The deprecation line an old name prints to stderr before it runs."""
    print(f"{old}: deprecated: this command is now {new}; the name {old} goes away in the next release",
          file=sys.stderr)


def eval_report(argv: list[str] | None = None) -> int:
    """``topomesh-eval``: the old name of ``topomesh-report``."""
    from topomesh.cli.report import main

    warn_renamed("topomesh-eval", "topomesh-report")
    return main(argv)


def eval_model() -> None:
    """``topomesh-eval-model``: the old name of ``topomesh-evaluate`` (Hydra reads ``sys.argv``)."""
    from topomesh.cli.eval import main

    warn_renamed("topomesh-eval-model", "topomesh-evaluate")
    main()
