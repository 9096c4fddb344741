"""Diagnostic: train a learned baseline on the trials of one movement type only (train and validation splits):

    python tools/train_one_movement.py random --out DIR [-d synth-ergowear] [-m lstm] [--epochs 20]
        [--set window=200 --set batch_size=32 --set seed=2 ...]

Whether a network can learn one kind of movement at all, apart from the others (docs/learned.md, "Where the error
is: the random trials"). The recipe is the ``cpu`` one with the ``--set`` changes; checkpoints are selected on the
validation trials of the same type; the test split is never read. Not a shipped recipe: the weights it writes
are for `imubench evaluate NAME -d D --split val --param weights=DIR/...` only.
"""

from __future__ import annotations

import argparse
from typing import Any

from imubench.data.catalog import open_dataset
from imubench.errors import ImubenchError
from imubench.training import train
from imubench.training.config import parse_assignment, recipe


class OneMovement:
    """A dataset whose train and validation splits hold only the trials of one sequence type."""

    def __init__(self, dataset: Any, sequence: str):
        self._dataset = dataset
        # Each trial's type is read once (the trial record carries it); the test split is left alone.
        self._kept = {name: [t for t in dataset.split(name) if dataset.trial(t).sequence == sequence]
                      for name in ("train", "val")}  # fmt: skip

    def __getattr__(self, name: str) -> Any:
        return getattr(self._dataset, name)

    def split(self, name: str) -> list[str]:
        return self._kept[name] if name in self._kept else self._dataset.split(name)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("sequence", help="movement type: task, circuit, sequence, random (the train split's types)")
    p.add_argument("--out", required=True, help="run folder (checkpoint every epoch, resumable)")
    p.add_argument("-d", "--dataset", default="synth-ergowear")
    p.add_argument("-m", "--model", default="lstm")
    p.add_argument("--epochs", type=int, default=20)
    p.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE", help="recipe field, as imubench train")
    args = p.parse_args()
    try:
        changes = dict(parse_assignment(item) for item in args.set)  # read by each field's type, as `imubench train`
    except ImubenchError as err:
        raise SystemExit(f"error: {err}") from None
    dataset = OneMovement(open_dataset(args.dataset), args.sequence)
    if not dataset.split("train") or not dataset.split("val"):  # before any training
        raise SystemExit(f"no {args.sequence!r} trials in the train or val split of {args.dataset}")
    train(args.model, dataset, recipe("cpu", epochs=args.epochs, **changes), out_dir=args.out, log=print)


if __name__ == "__main__":
    main()
