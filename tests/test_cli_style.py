"""Every verb of the ``croprow`` command against the command-line style of CONTRIBUTING.md: an example in
its --help that parses, ``--out`` a folder, on/off flags, rates in Hz, times in seconds, counts by name.

argparse has no public way to list a parser's sub-commands and options, so the parser is walked through its
``_actions`` (the one private attribute read here)."""
import argparse
import re
import shlex

import pytest

from croprow_bringup.cli import build_parser

pytestmark = [pytest.mark.unit]

PARSER = build_parser()


def _subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def _leaves(parser=PARSER, path=()):
    """(verb words, parser) of every verb that runs something: ``detect``, ``bench graph``, …"""
    subs = _subcommands(parser)
    if not subs:
        yield path, parser
    for name, sub in subs.items():
        yield from _leaves(sub, path + (name,))


def _groups(parser=PARSER, path=()):
    """(verb words, parser) of every verb group: ``bag``, ``bench``, ``topic``…"""
    for name, sub in _subcommands(parser).items():
        if _subcommands(sub):
            yield path + (name,), sub
            yield from _groups(sub, path + (name,))


LEAVES = dict(_leaves())
IDS = [" ".join(path) for path in LEAVES]
GROUPS = dict(_groups())


def _parameter_flags(parser: argparse.ArgumentParser) -> set[argparse.Action]:
    """The ``--SECTION-NAME VALUE`` flags of croprow_msgs_py.config.add_flags (their own argument groups):
    named as the parameters, they take true/false like the nodes' parameters."""
    return {a for g in parser._action_groups if g.title not in ("positional arguments", "options")
            for a in g._group_actions}


def _options(parser: argparse.ArgumentParser) -> list[argparse.Action]:
    """The visible flags of a verb, but --help and the parameter flags."""
    params = _parameter_flags(parser)
    return [a for a in parser._actions if a.option_strings and a.help is not argparse.SUPPRESS
            and not isinstance(a, argparse._HelpAction) and a not in params]


def _examples(parser: argparse.ArgumentParser) -> list[str]:
    text = f"{parser.description or ''}\n{parser.epilog or ''}"
    return [line.strip() for line in text.splitlines() if line.strip().startswith("croprow ")]


def _parse(words: list[str]) -> argparse.Namespace:
    """What ``croprow WORDS`` parses to (as croprow_bringup.cli.main: --ros-args and after go to the nodes)."""
    if "--ros-args" in words:
        words = words[:words.index("--ros-args")]
    return PARSER.parse_args(words)


def test_the_walk_finds_every_package_s_verbs():
    for verb in ("launch", "view", "topic echo", "bag record", "bag detect", "detect", "train", "adapt",
                 "sim dataset", "bench sim", "bench perception", "bench graph", "experiment field", "demo"):
        assert verb in IDS


def test_the_command_s_own_help_has_examples_that_parse():
    assert _examples(PARSER)
    for line in _examples(PARSER):
        _parse(shlex.split(line)[1:])


@pytest.mark.parametrize("path", GROUPS, ids=[" ".join(p) for p in GROUPS])
def test_a_verb_group_s_help_shows_an_example_of_each_of_its_verbs(path):
    lines = _examples(GROUPS[path])
    for verb in _subcommands(GROUPS[path]):
        assert any(shlex.split(line)[1:len(path) + 2] == [*path, verb] for line in lines), \
            f"'croprow {' '.join(path)} --help' shows no example of {verb}"
    for line in lines:
        _parse(shlex.split(line)[1:])


@pytest.mark.parametrize("path", LEAVES, ids=IDS)
def test_help_has_an_example_that_parses(path, capsys):
    parser = LEAVES[path]
    parser.format_help()  # a stray % in a help text fails here, not in a user's terminal
    lines = _examples(parser)
    assert lines, f"'croprow {' '.join(path)} --help' shows no example (croprow_msgs_py.plugins.examples)"
    known = set(parser._option_string_actions)
    for line in lines:
        words = shlex.split(line)[1:]
        assert tuple(words[:len(path)]) == path, f"{line!r} is not an example of 'croprow {' '.join(path)}'"
        flags = words[:words.index("--ros-args")] if "--ros-args" in words else words
        for word in flags:
            if word.startswith("--"):
                assert word.split("=")[0] in known, f"{line!r}: {word} is not a whole flag of this verb"
        try:
            args = _parse(words)
        except SystemExit:
            pytest.fail(f"{line!r} does not parse: {capsys.readouterr().err.strip()}")
        assert args.func is parser.get_default("func")


@pytest.mark.parametrize("path", LEAVES, ids=IDS)
def test_out_is_a_folder(path):
    for a in _options(LEAVES[path]):
        if "--out" in a.option_strings:
            assert a.metavar == "DIR", f"{path}: --out is a folder (metavar DIR); a file is --out-file FILE"
        if "--out-file" in a.option_strings:
            assert a.metavar == "FILE"
        if a.metavar == "FILE":
            assert "--out" not in a.option_strings


@pytest.mark.parametrize("path", LEAVES, ids=IDS)
def test_on_off_flags(path):
    for a in _options(LEAVES[path]):
        if a.nargs != 0:
            continue
        name = a.option_strings[0]
        if isinstance(a, argparse.BooleanOptionalAction):
            continue  # --flag/--no-flag
        assert isinstance(a, argparse._StoreTrueAction), \
            f"{path} {name}: an on/off option is a plain --flag (off by default) or BooleanOptionalAction"
        assert a.default is False
        assert not name.startswith("--no-"), \
            f"{path} {name}: an option on by default is argparse.BooleanOptionalAction (--X/--no-X)"


TIME = re.compile(r"(^|-)(duration|wait|delay|skip|timeout)$")
SECONDS_IN_HELP = re.compile(r"\bs\b|\bseconds?\b")
COUNT = re.compile(r"^(-n|--n|--num|--number|--count)(-|$)")


@pytest.mark.parametrize("path", LEAVES, ids=IDS)
def test_units_and_counts(path):
    for a in _options(LEAVES[path]):
        for flag in a.option_strings:
            where = f"croprow {' '.join(path)} {flag}"
            assert not COUNT.match(flag), f"{where}: a count is named after what it counts (--frames, --trials …)"
            assert flag not in ("--seconds", "--minutes", "--hours"), f"{where}: a run's length is --duration (s)"
            if "rate" in flag:
                assert "Hz" in (a.help or ""), f"{where}: a rate is in Hz and its help says so"
            if TIME.search(flag):
                assert SECONDS_IN_HELP.search(a.help or ""), f"{where}: a time is in seconds and its help says s"


@pytest.mark.parametrize("argv, new", [
    (["detect", "x.png", "--out", "x.jsonl"], "--out-file"),
    (["launch", "replay", "bag", "--rate", "0.5"], "--speed"),
    (["sim", "dataset", "--n", "5", "--out", "d"], "--frames"),
    (["bench", "soak", "--minutes", "3"], "--duration"),
])
def test_an_old_spelling_is_refused_naming_the_new_one(argv, new, capsys):
    with pytest.raises(SystemExit) as exc:
        _parse(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("croprow: ") and new in err and err.count("\n") == 1
