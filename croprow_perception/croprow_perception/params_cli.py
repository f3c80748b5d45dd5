"""argparse flags generated from TSMParams, so every hyperparameter is settable once, everywhere."""
from __future__ import annotations

import argparse
from dataclasses import fields

from .tsm import TSMParams


def _flag(name: str) -> str:
    return "--tsm-" + name.replace("_", "-")


def add_tsm_args(parser: argparse.ArgumentParser) -> None:
    """Add one --tsm-NAME flag per TSMParams field (defaults: the paper's, as fractions)."""
    group = parser.add_argument_group("Triangle Scan Method (positions are fractions of the image width)")
    docs = TSMParams.docs()
    for f in fields(TSMParams):
        default = f.default
        doc = docs[f.name]
        if isinstance(default, bool):
            group.add_argument(_flag(f.name), dest="tsm_" + f.name, default=None,
                               type=lambda v: v.lower() in ("1", "true", "yes", "on"),
                               metavar="BOOL", help=f"{doc} (default {default})")
        else:
            group.add_argument(_flag(f.name), dest="tsm_" + f.name, default=None, type=type(default),
                               help=f"{doc} (default {default:.4g})" if isinstance(default, float)
                               else f"{doc} (default {default})")


def tsm_from_args(args: argparse.Namespace) -> TSMParams:
    """TSMParams with the flags the user gave applied over the defaults."""
    changes = {f.name: getattr(args, "tsm_" + f.name) for f in fields(TSMParams)
               if getattr(args, "tsm_" + f.name, None) is not None}
    try:
        return TSMParams(**changes)
    except ValueError as exc:
        raise SystemExit(f"croprow: {exc}") from None
