"""What the other croprow packages add to the command and the launcher, found through entry points.

The contract package imports nothing from the packages built on it: each package announces its
``croprow`` verbs (group ``croprow.verbs``: a ``register(verbs)`` function) and its nodes (group
``croprow.nodes``: a module runnable with ``python -m``) in its packaging, and these are read here.
"""
from __future__ import annotations

import argparse
import textwrap
from importlib.metadata import entry_points

from .errors import GraphError

VERB_GROUP = "croprow.verbs"
NODE_GROUP = "croprow.nodes"


class Verbs:
    """The ``croprow`` sub-commands; a verb group (``bag``, ``bench``, ``topic``…) may be shared by packages."""

    def __init__(self, sub: argparse._SubParsersAction) -> None:
        self._sub = sub
        self._groups: dict[str, argparse._SubParsersAction] = {}
        self._group_parsers: dict[str, argparse.ArgumentParser] = {}

    def verb(self, name: str, **kwargs) -> argparse.ArgumentParser:
        return self._sub.add_parser(name, **kwargs)

    def group(self, name: str, help: str = "") -> argparse._SubParsersAction:
        """The sub-commands of verb ``name`` (created by the first package that asks)."""
        if name not in self._groups:
            parser = self._sub.add_parser(name, help=help)
            self._group_parsers[name] = parser
            self._groups[name] = parser.add_subparsers(dest=f"{name}_verb", required=True, metavar="WHAT")
        return self._groups[name]

    def gather_examples(self) -> None:
        """Each verb group's --help shows the first example of each of its verbs (the packages add them)."""
        for name, parser in self._group_parsers.items():
            first = [_example_lines(sub)[:1] for sub in self._groups[name].choices.values()]
            parser.epilog = examples(*(line for lines in first for line in lines))


def _example_lines(parser: argparse.ArgumentParser) -> list[str]:
    return [line.strip() for line in (parser.epilog or "").splitlines() if line.strip().startswith("croprow ")]


def examples(*commands: str) -> str:
    """A verb's epilog: ``examples:`` and one ``croprow …`` command a line (``tests/test_cli_style.py`` parses them)."""
    return "examples:\n" + "\n".join(f"  {c}" for c in commands)


class HelpFormatter(argparse.HelpFormatter):
    """argparse's formatter, but indented lines of a description or epilog (examples) are kept as written."""

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        out = []
        for line in text.splitlines() or [""]:
            out.append(indent + line if line.startswith("  ") else
                       textwrap.fill(" ".join(line.split()), width, initial_indent=indent,
                                     subsequent_indent=indent))
        return "\n".join(out)


class _Renamed(argparse.Action):
    def __init__(self, option_strings, dest, new: str = "", **kwargs) -> None:
        super().__init__(option_strings, dest, nargs="?", **kwargs)
        self.new = new

    def __call__(self, parser, namespace, values, option_string=None):
        parser.error(f"{option_string} is now {self.new}")


def renamed(parser: argparse.ArgumentParser, old: str, new: str) -> None:
    """Refuse a flag's old spelling with a message naming the new one (hidden from --help).

    Defining it also keeps argparse from taking ``--out`` as an abbreviation of ``--out-file``.
    """
    parser.add_argument(old, action=_Renamed, new=new, dest=f"renamed_{old.lstrip('-').replace('-', '_')}",
                        default=argparse.SUPPRESS, help=argparse.SUPPRESS)


def register_verbs(verbs: Verbs) -> list[str]:
    """Let every installed croprow package add its verbs; returns the packages' names."""
    found = sorted(entry_points(group=VERB_GROUP), key=lambda ep: ep.name)
    for ep in found:
        ep.load()(verbs)
    verbs.gather_examples()
    return [ep.name for ep in found]


def node_modules() -> dict[str, str]:
    """Installed croprow nodes: short name (perception, controller, sim, replay) → module."""
    return {ep.name: ep.module for ep in entry_points(group=NODE_GROUP)}


def node_module(name: str) -> str:
    modules = node_modules()
    if name not in modules:
        have = ", ".join(sorted(modules)) or "none"
        raise GraphError(f"the croprow node '{name}' is not installed (installed: {have})")
    return modules[name]
