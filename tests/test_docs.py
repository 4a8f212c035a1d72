"""Docs that cannot drift: every command in the fenced shell blocks of README.md, docs/*.md and
msg_docs/*.md is checked against the code it names, without running it.

- `walker-ros VERB ...` (also `ros2 run walker_ros walker-ros VERB ...`): parsed by the CLI's
  own argparse parsers (walker_ros.cli.TOOLS, each module's add_arguments; `bag`'s sub-verbs
  too), so a missing or misspelled verb, flag, choice or positional argument fails.
- Node executables (`walker-ros sim --ros-args ...`, `ros2 run walker_ros td3_policy ...`):
  every `-p NAME:=VALUE` names a parameter the node declares (each node built in-process),
  and every `--params-file` is a file of the repository.
- `ros2 launch walker_ros FILE ARG:=VALUE`: FILE is in launch/, ARG is declared there by
  DeclareLaunchArgument (and VALUE is one of its choices, where it has them).

The pytest examples (fenced python blocks that define tests) run for real, and every relative
link resolves, with its #anchor, from the file it is in. A failure names the file and line.
"""

from __future__ import annotations

import argparse
import ast
import importlib
import re
import shlex
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import pytest

from walker_ros.cli import TOOLS
from walker_ros.executables import EXECUTABLES

ROOT = Path(__file__).resolve().parents[1]
SHELL = {"sh", "bash", "console", "shell"}
SEPARATORS = {";", "&", "&&", "||", "|", "(", ")", ";;", "|&"}
REDIRECTS = {">", ">>", "<", ">&", "&>", "<<", "<<<", ">|"}
# Upper-case words stand for a value the reader picks: `--policy POLICY`, `--episodes N`.
PLACEHOLDER = re.compile(r"^[A-Z][A-Z0-9_]*$")
# rcl's own command-line arguments: those that take a value, and flags.
ROS_VALUE_ARGS = {"-p", "--param", "-r", "--remap", "--params-file", "--log-level", "-e"}
ROS_VALUE_ARGS |= {"--enclave", "--log-file-name"}
ROS_FLAGS = {"--ros-args", "--enable-rosout-logs", "--disable-rosout-logs"}
ROS_FLAGS |= {"--enable-stdout-logs", "--disable-stdout-logs", "--enable-external-lib-logs"}
ROS_FLAGS |= {"--disable-external-lib-logs"}
LAUNCH_OPTIONS = {"-s", "--show-args", "--show-arguments", "-d", "--debug", "-p", "--print"}
LAUNCH_OPTIONS |= {"--print-description", "-n", "--noninteractive", "-a"}
LAUNCH_OPTIONS |= {"--show-all-subprocesses-output"}


def doc_files() -> list[Path]:
    return [
        ROOT / "README.md",
        *sorted((ROOT / "docs").glob("*.md")),
        *sorted((ROOT / "msg_docs").glob("*.md")),
    ]


def where(path: Path, line: int) -> str:
    return f"{path.relative_to(ROOT)}:{line}"


@dataclass(frozen=True)
class Block:
    path: Path
    line: int  # of the first line inside the fence
    lang: str
    lines: tuple[str, ...]


def fenced_blocks(path: Path, text: str | None = None) -> Iterator[Block]:
    """Every fenced code block of a Markdown file, with the language of its fence."""
    lines = (path.read_text() if text is None else text).splitlines()
    fence = re.compile(r"^\s*(```+|~~~+)\s*([\w+-]*)")
    i = 0
    while i < len(lines):
        opened = fence.match(lines[i])
        if not opened:
            i += 1
            continue
        marker, lang = opened.group(1), opened.group(2).lower()
        start, i = i + 1, i + 1
        while i < len(lines) and not lines[i].strip().startswith(marker):
            i += 1
        yield Block(path, start + 1, lang, tuple(lines[start:i]))
        i += 1


@dataclass(frozen=True)
class Command:
    path: Path
    line: int
    argv: tuple[str, ...]

    def __str__(self) -> str:
        return f"{where(self.path, self.line)}: `{shlex.join(self.argv)}`"


def split_line(text: str) -> list[list[str]]:
    """A shell line as its simple commands: split at ; & && || | ( ), without redirections,
    comments, `VAR=value` prefixes and the `[--optional]` brackets of a usage line."""
    text = re.sub(r"(?<=\s)\d+(?=[<>])", "", text)  # 2>&1, 2>/dev/null: no argument "2"
    lexer = shlex.shlex(text, posix=True, punctuation_chars=True)
    lexer.whitespace_split = True
    try:
        tokens = list(lexer)
    except ValueError:  # an unclosed quote: not a shell line
        return []
    commands: list[list[str]] = [[]]
    skip = False
    for token in tokens:
        if skip:
            skip = False
        elif token in SEPARATORS:
            commands.append([])
        elif token in REDIRECTS:
            skip = True  # the file name
        elif not commands[-1] and re.match(r"^[A-Za-z_][A-Za-z0-9_]*=", token):
            pass  # VAR=value before a command
        elif token != "$":  # $( ... ): the inner command follows the "("
            commands[-1].append(token)
    return [unbracket(argv) for argv in commands if argv]


def unbracket(argv: list[str]) -> list[str]:
    """`[--through-ros]`, `[--model F]`: the optional part of a usage line, as given."""
    out, inside = [], False
    for token in argv:
        if token.startswith("[-"):
            token, inside = token[1:], True
        if inside and token.endswith("]"):
            token, inside = token[:-1], False
        out.append(token)
    return out


def shell_commands(block: Block) -> Iterator[Command]:
    """The commands of a shell block, continuation lines joined, console prompts removed
    (in a console block with prompts, only the prompted lines are commands)."""
    lines = list(block.lines)
    prompted = block.lang == "console" and any(line.startswith("$ ") for line in lines)
    i = 0
    while i < len(lines):
        first, text = i, lines[i]
        while text.endswith("\\") and i + 1 < len(lines):
            i += 1
            text = text[:-1] + " " + lines[i]
        i += 1
        if prompted:
            if not text.startswith("$ "):
                continue
            text = text[2:]
        for argv in split_line(text):
            yield Command(block.path, block.line + first, tuple(argv))


def commands_of(blocks: list[Block]) -> list[Command]:
    return [cmd for block in blocks if block.lang in SHELL for cmd in shell_commands(block)]


@cache
def doc_commands() -> tuple[Command, ...]:
    blocks = [block for path in doc_files() for block in fenced_blocks(path)]
    return tuple(commands_of(blocks))


PROSE_COMMAND = re.compile(r"^(\.venv/bin/)?walker-ros\b|^ros2 (run|launch) walker_ros\b")


def inline_commands(path: Path, text: str | None = None) -> list[Command]:
    """Commands quoted in the prose (`walker-ros trainer --ros-args -p seed:=0`), up to a
    `...`: often a fragment (`walker-ros bag export`), so only what they name is checked."""
    found = []
    outside = prose(path.read_text() if text is None else text, spans=False)
    for span in re.finditer(r"`([^`]+)`", outside):
        code = span.group(1).replace("\n", " ")
        if not PROSE_COMMAND.match(code):
            continue
        line = outside.count("\n", 0, span.start()) + 1
        for argv in split_line(code):
            if "..." in argv:
                argv = argv[: argv.index("...")]
            found.append(Command(path, line, tuple(argv)))
    return found


@cache
def doc_inline_commands() -> tuple[Command, ...]:
    return tuple(cmd for path in doc_files() for cmd in inline_commands(path))


def is_walker_ros(word: str) -> bool:
    return word == "walker-ros" or word.endswith("/walker-ros")


@dataclass(frozen=True)
class Ours:
    """A command of this project: what kind, and the arguments after the executable."""

    kind: str  # "verb" | "node" | "launch" | "unknown executable"
    name: str  # the node executable or launch file ("" for verbs)
    args: tuple[str, ...]


def classify(argv: tuple[str, ...]) -> Ours | None:
    if is_walker_ros(argv[0]):
        rest = argv[1:]
    elif argv[:3] == ("ros2", "run", "walker_ros"):
        if len(argv) < 4:
            return Ours("unknown executable", "", ())
        if not is_walker_ros(argv[3]):
            kind = "node" if argv[3] in EXECUTABLES else "unknown executable"
            return Ours(kind, argv[3], argv[4:])
        rest = argv[4:]
    elif argv[:3] == ("ros2", "launch", "walker_ros"):
        return Ours("launch", argv[3] if len(argv) > 3 else "", argv[4:])
    else:
        return None
    if rest and rest[0] in EXECUTABLES:
        return Ours("node", rest[0], rest[1:])
    return Ours("verb", "", rest)


def ours(commands, kind: str) -> list[tuple[Command, Ours]]:
    found = [(cmd, classify(cmd.argv)) for cmd in commands]
    return [(cmd, what) for cmd, what in found if what is not None and what.kind == kind]


# --- walker-ros verbs --------------------------------------------------------------------


class ParseError(Exception):
    pass


class StrictParser(argparse.ArgumentParser):
    """Raises instead of exiting, and takes no abbreviated flags (`--episode` for
    `--episodes`): the docs must spell each one as the parser does."""

    def __init__(self, *args, **kwargs):
        kwargs["allow_abbrev"] = False
        super().__init__(*args, **kwargs)

    def error(self, message: str):
        raise ParseError(f"{self.prog}: {message}")

    def exit(self, status: int = 0, message: str | None = None):
        raise ParseError(message or f"{self.prog} exited ({status})")


@cache
def cli_parser() -> StrictParser:
    """walker_ros.cli.main's parser, built the same way (the sub-parsers inherit the class)."""
    parser = StrictParser(prog="walker-ros")
    verbs = parser.add_subparsers(dest="verb", required=True, metavar="VERB")
    for name in EXECUTABLES:
        verbs.add_parser(name)
    for name, module in TOOLS.items():
        importlib.import_module(module).add_arguments(verbs.add_parser(name))
    return parser


def parse_verb(args: tuple[str, ...]) -> str | None:
    """None when the CLI takes `args`, else argparse's complaint. A placeholder value
    (`--policy POLICY`, `--episodes N`) stands for any valid one."""
    argv = list(args)
    for _ in range(len(argv) + 1):
        try:
            cli_parser().parse_args(argv)
            return None
        except ParseError as err:
            message = str(err)
        bad = re.search(r"invalid (?:choice|\w+ value): '([^']*)'", message)
        if not bad or not PLACEHOLDER.match(bad.group(1)) or bad.group(1) not in argv:
            return message
        choice = re.search(r"\(choose from '?([^',)]+)", message)
        argv[argv.index(bad.group(1))] = choice.group(1) if choice else "1"
    return message


def sub_parsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return action.choices
    return {}


def fragment_problem(args: tuple[str, ...]) -> str | None:
    """A command quoted in prose: the verbs it names exist and each --flag is one of theirs
    (required arguments may be left out: `walker-ros robustness --targets`)."""
    parser, named, rest = cli_parser(), "walker-ros", list(args)
    while rest and not rest[0].startswith("-") and (subs := sub_parsers(parser)):
        if rest[0] not in subs:
            return f"{named}: no verb {rest[0]!r} ({', '.join(subs)})"
        named = f"{named} {rest[0]}"
        parser = subs[rest.pop(0)]
    for token in rest:
        flag = token.partition("=")[0]
        if flag.startswith("--") and flag not in parser._option_string_actions:
            return f"{named}: no option {flag}"
    return None


def fragment_problems(commands) -> list[str]:
    problems = []
    for cmd, what in ours(commands, "verb"):
        if (message := fragment_problem(what.args)) is not None:
            problems.append(f"{cmd}: {message}")
    for cmd, what in ours(commands, "unknown executable"):
        if what.name:
            problems.append(f"{cmd}: no walker_ros executable {what.name!r}")
    return problems


def verb_problems(commands) -> list[str]:
    problems = []
    for cmd, what in ours(commands, "verb"):
        if (message := parse_verb(what.args)) is not None:
            problems.append(f"{cmd}: {message}")
    for cmd, what in ours(commands, "unknown executable"):
        problems.append(f"{cmd}: no walker_ros executable {what.name!r} ({', '.join(EXECUTABLES)})")
    return problems


# --- node executables and their parameters -------------------------------------------------


@dataclass(frozen=True)
class RosArgs:
    params: tuple[str, ...]
    params_files: tuple[str, ...]
    problems: tuple[str, ...]


def ros_args(args: tuple[str, ...]) -> RosArgs:
    """The parameters and parameter files of a node's command line (rcl's syntax)."""
    params, files, problems = [], [], []
    if args and args[0] != "--ros-args":
        problems.append(f"arguments before --ros-args: {' '.join(args)}")
        return RosArgs((), (), tuple(problems))
    i = 0
    while i < len(args):
        arg = args[i]
        if arg == "--":
            break
        if arg in ROS_FLAGS:
            i += 1
            continue
        if arg not in ROS_VALUE_ARGS:
            problems.append(f"{arg!r} is not a ROS argument")
            i += 1
            continue
        if i + 1 >= len(args):
            problems.append(f"{arg} without a value")
            break
        value = args[i + 1]
        if arg in ("-p", "--param"):
            name, assigned, _ = value.partition(":=")
            if not assigned:
                problems.append(f"{arg} {value}: not NAME:=VALUE")
            params.append(name.rpartition(":")[2])  # node:name:=value names the node first
        elif arg == "--params-file":
            files.append(value)
        i += 2
    return RosArgs(tuple(params), tuple(files), tuple(problems))


def make_node(ros, executable: str, tmp_path: Path):
    """The node of `executable`, built as the executable builds it (tests/test_parameters.py)."""
    from rclpy.parameter import Parameter

    from walker_ros.nodes.policy import policy_act, policy_node
    from walker_ros.nodes.recorder import RecorderNode
    from walker_ros.nodes.sim import SimNode
    from walker_ros.nodes.trainer import TrainerNode

    if executable == "sim":
        return ros.add(SimNode, parameter_overrides=[Parameter("mode", value="lockstep")])
    if executable == "recorder":
        output = Parameter("output", value=str(tmp_path / "bag"))
        return ros.add(RecorderNode, parameter_overrides=[output])
    if executable == "trainer":
        return ros.add(TrainerNode)
    policy = executable.removesuffix("_policy")
    return ros.add(policy_node, make_act=policy_act(policy), name=executable)


def node_problems(commands, declared: dict[str, set[str]]) -> list[str]:
    problems = []
    for cmd, what in ours(commands, "node"):
        parsed = ros_args(what.args)
        problems += [f"{cmd}: {problem}" for problem in parsed.problems]
        for name in parsed.params:
            if name not in declared[what.name]:
                problems.append(f"{cmd}: {what.name} declares no parameter {name!r}")
        for file in parsed.params_files:
            if not (ROOT / file).is_file():
                problems.append(f"{cmd}: --params-file {file}: no such file in the repository")
    return problems


# --- launch files ------------------------------------------------------------------------


@cache
def launch_arguments(name: str) -> dict[str, tuple[str, ...] | None] | None:
    """{argument: its choices or None} as the launch file declares them with
    DeclareLaunchArgument; None when there is no such file. Read from the file's text (launch
    itself is not installed here): a literal name, or a comprehension over a module-level
    dict's keys (`DeclareLaunchArgument(name, ...) for name, ... in OVERRIDES.items()`)."""
    path = ROOT / "launch" / name
    if not name.endswith(".py") or not path.is_file():
        return None
    tree = ast.parse(path.read_text())
    constants = {}
    for node in tree.body:
        if isinstance(node, ast.Assign) and len(node.targets) == 1:
            name = getattr(node.targets[0], "id", "")
            if isinstance(node.value, ast.Dict):  # its keys (the values may be code)
                keys = node.value.keys
                constants[name] = [k.value for k in keys if isinstance(k, ast.Constant)]
            elif isinstance(node.value, (ast.List, ast.Tuple)):
                constants[name] = ast.literal_eval(node.value)
    declared: dict[str, tuple[str, ...] | None] = {}
    loops = {}  # a comprehension's loop variable -> the names it runs over
    for node in ast.walk(tree):
        if isinstance(node, (ast.ListComp, ast.GeneratorExp)):
            for gen in node.generators:
                source = gen.iter
                if isinstance(source, ast.Call) and isinstance(source.func, ast.Attribute):
                    source = source.func.value  # X.items(), X.keys()
                names = constants.get(getattr(source, "id", ""), ())
                target = gen.target.elts[0] if isinstance(gen.target, ast.Tuple) else gen.target
                loops[getattr(target, "id", "")] = tuple(names)
    for node in ast.walk(tree):
        call = isinstance(node, ast.Call) and getattr(node.func, "id", "")
        if call != "DeclareLaunchArgument":
            continue
        first = node.args[0] if node.args else None
        choices = None
        for keyword in node.keywords:
            if keyword.arg == "choices":
                value = keyword.value
                choices = tuple(constants.get(getattr(value, "id", ""), ()))
                if isinstance(value, (ast.List, ast.Tuple)):
                    choices = tuple(ast.literal_eval(value))
        if isinstance(first, ast.Constant):
            declared[first.value] = choices
        elif isinstance(first, ast.Name):
            for name in loops.get(first.id, ()):
                declared[name] = choices
    return declared


def launch_problems(commands) -> list[str]:
    problems = []
    for cmd, what in ours(commands, "launch"):
        declared = launch_arguments(what.name)
        if declared is None:
            files = ", ".join(sorted(p.name for p in (ROOT / "launch").glob("*.launch.py")))
            problems.append(f"{cmd}: no launch file {what.name!r} in launch/ ({files})")
            continue
        for arg in what.args:
            name, assigned, value = arg.partition(":=")
            if not assigned:
                if arg not in LAUNCH_OPTIONS:
                    problems.append(f"{cmd}: {arg!r} is neither NAME:=VALUE nor a launch option")
            elif name not in declared:
                problems.append(
                    f"{cmd}: {what.name} declares no argument {name!r} ({', '.join(declared)})"
                )
            elif declared[name] and value not in declared[name]:
                problems.append(f"{cmd}: {name}:={value} is not one of {declared[name]}")
    return problems


# --- links -------------------------------------------------------------------------------


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading.strip().lower())
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


@cache
def anchors(path: Path) -> frozenset[str]:
    outside = prose(path.read_text(), spans=False)
    seen: dict[str, int] = {}
    found = set()
    for line in outside.splitlines():
        heading = re.match(r"^#{1,6}\s+(.*?)\s*#*\s*$", line)
        if heading:
            base = slug(heading.group(1))
            found.add(f"{base}-{seen[base]}" if base in seen else base)
            seen[base] = seen.get(base, 0) + 1
    return frozenset(found)


def prose(text: str, spans: bool = True) -> str:
    """The text outside fenced blocks and (`spans`) code spans, line numbers kept."""
    out, fenced = [], None
    for line in text.splitlines():
        marker = re.match(r"^\s*(```+|~~~+)", line)
        if fenced:
            if marker and marker.group(1).startswith(fenced):
                fenced = None
            out.append("")
        elif marker:
            fenced = marker.group(1)
            out.append("")
        else:
            out.append(line)
    text = "\n".join(out)
    return re.sub(r"`[^`\n]*`", lambda m: " " * len(m.group(0)), text) if spans else text


def link_problems(path: Path, text: str | None = None) -> list[str]:
    problems = []
    text = path.read_text() if text is None else text
    for number, line in enumerate(prose(text).splitlines(), start=1):
        for target in re.findall(r"\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)", line):
            if re.match(r"^[a-z][a-z0-9+.-]*:", target):  # https:, mailto:
                continue
            file, _, anchor = target.partition("#")
            resolved = (path.parent / file).resolve() if file else path
            if not resolved.exists():
                problems.append(f"{where(path, number)}: link {target}: no such file")
            elif anchor and resolved.suffix == ".md" and anchor not in anchors(resolved):
                problems.append(f"{where(path, number)}: link {target}: no heading #{anchor}")
    return problems


# --- the tests ---------------------------------------------------------------------------

BAD_DOC = """# A page with drifted commands

```sh
.venv/bin/walker-ros evaluate --policy td3 --episode 3      # a misspelled flag
walker-ros evalute --policy td3                              # a misspelled verb
walker-ros                                                   # no verb
walker-ros bag inf run1                                      # a misspelled sub-verb
walker-ros evaluate --policy td4                             # a wrong choice
ros2 run walker_ros td3_policy --ros-args -p modle:=robust   # a parameter nobody declares
walker-ros sim --ros-args --params-file config/nowhere.yaml
ros2 run walker_ros td4_policy
ros2 launch walker_ros walk.launch.py polciy:=random         # an undeclared argument
ros2 launch walker_ros walk.launch.py policy:=td4            # not one of its choices
ros2 launch walker_ros fly.launch.py
```

[a guide](docs/nowhere.md), [a section](#no-such-section)

In prose, `walker-ros robustness --polcy td3` and `walker-ros bag exprot` and
`walker-ros sim --ros-args -p sed:=1` and `ros2 launch walker_ros walk.launch.py polciy:=td3`.
"""


def bad_doc_commands() -> list[Command]:
    path = ROOT / "docs" / "bad.md"
    return commands_of(list(fenced_blocks(path, BAD_DOC)))


def test_the_docs_have_commands_of_every_kind():
    """The extraction finds the commands (a parser that found none would pass everything)."""
    commands = doc_commands()
    kinds = {what.kind for what in map(classify, (c.argv for c in commands)) if what}
    assert {"verb", "node", "launch"} <= kinds
    assert len(ours(commands, "verb")) >= 20 and len(ours(commands, "node")) >= 20
    verbs = {what.args[0] for _, what in ours(commands, "verb") if what.args}
    assert {"demo", "evaluate", "export", "robustness", "plot", "bag", "reproduce"} <= verbs


def test_a_drifted_command_fails_naming_its_file_and_line():
    commands = bad_doc_commands()
    problems = verb_problems(commands) + launch_problems(commands)
    lines = sorted({int(p.split(":")[1]) for p in problems})
    assert lines == [4, 5, 6, 7, 8, 11, 12, 13, 14], "\n".join(problems)
    assert all(p.startswith("docs/bad.md:") for p in problems)
    assert any("unrecognized arguments: --episode 3" in p for p in problems)
    links = link_problems(ROOT / "README.md", BAD_DOC)
    assert [p.split(": ", 1)[1] for p in links] == [
        "link docs/nowhere.md: no such file",
        "link #no-such-section: no heading #no-such-section",
    ]


def bad_inline_commands() -> list[Command]:
    return inline_commands(ROOT / "docs" / "bad.md", BAD_DOC)


def test_a_drifted_command_in_prose_fails():
    commands = bad_inline_commands()
    problems = fragment_problems(commands) + launch_problems(commands)
    assert [p.split(": ", 2)[2] for p in problems] == [
        "walker-ros robustness: no option --polcy",
        "walker-ros bag: no verb 'exprot' (info, episodes, export, plot, render, reindex)",
        "walk.launch.py declares no argument 'polciy' (policy, params_file, namespace, record,"
        " bag, rviz, real_time_factor, seed, hardcore, model, use_sim_time)",
    ]
    assert [p.split(":")[1] for p in problems] == ["19", "19", "20"]


def test_every_walker_ros_command_parses():
    problems = verb_problems(doc_commands()) + fragment_problems(doc_inline_commands())
    assert not problems, "commands the CLI does not take:\n" + "\n".join(problems)


def test_every_ros_parameter_in_the_docs_is_declared(ros, tmp_path):
    bad = bad_doc_commands()
    every = [*doc_commands(), *doc_inline_commands()]
    needed = {what.name for _, what in ours([*every, *bad], "node")}
    declared = {
        name: set(make_node(ros, name, tmp_path / name).list_parameters([], 0).names)
        for name in sorted(needed)
    }
    assert "perturb.command_delay" in declared["sim"]
    assert [p.split(":")[1] for p in node_problems(bad, declared)] == ["9", "10"]
    assert [p.split(":")[1] for p in node_problems(bad_inline_commands(), declared)] == ["20"]
    problems = node_problems(every, declared)
    assert not problems, "parameters no node declares:\n" + "\n".join(problems)


def test_every_launch_argument_in_the_docs_is_declared():
    walk = launch_arguments("walk.launch.py")
    assert {"policy", "model", "real_time_factor", "record", "rviz"} <= set(walk)
    assert walk["policy"] == ("td3", "lstm", "qlearning", "mc", "ga", "dqn", "random")
    problems = launch_problems([*doc_commands(), *doc_inline_commands()])
    assert not problems, "launch arguments not declared:\n" + "\n".join(problems)


POLICY_EXECUTABLES = [name for name in EXECUTABLES if name.endswith("_policy")]


def table_rows(path: Path, header: str) -> list[list[str]]:
    """The body rows of the Markdown table whose header row starts with `header`, as cells."""
    rows, inside = [], False
    for line in path.read_text().splitlines():
        if line.startswith(header):
            inside = True
        elif inside and line.startswith("|"):
            if not re.match(r"^\|[-| :]+\|$", line):
                rows.append([cell.strip() for cell in line.strip().strip("|").split("|")])
        elif inside:
            break
    assert rows, f"{path.relative_to(ROOT)}: no table headed {header!r}"
    return rows


def code_spans(text: str) -> list[str]:
    return re.findall(r"`([^`]*)`", text)


def walk_launch_rows() -> dict[str, list[str]]:
    """docs/running-on-ros.md's table of launch arguments: walk's rows by argument cell."""
    rows = table_rows(ROOT / "docs" / "running-on-ros.md", "| launch | argument |")
    return {row[1]: row for row in rows if row[0] == "walk"}


def test_every_or_list_of_policy_executables_names_them_all():
    """`ros2 run walker_ros td3_policy  # or lstm_policy, ...`: every policy executable."""
    found = []
    for path in doc_files():
        for block in fenced_blocks(path):
            for offset, line in enumerate(block.lines):
                listed = re.match(r"^ros2 run walker_ros (\w+_policy)\s+# or (.*)$", line)
                if listed:
                    others = [name.strip() for name in listed.group(2).split(",")]
                    found.append((where(path, block.line + offset), [listed.group(1), *others]))
    assert len(found) >= 2, "no `td3_policy  # or ...` line in README.md and docs/"
    for place, names in found:
        assert sorted(names) == sorted(POLICY_EXECUTABLES), f"{place}: {names}"


def test_the_walk_launch_table_lists_every_policy_the_launch_takes():
    listed = code_spans(walk_launch_rows()["`policy`"][3])
    assert tuple(listed) == launch_arguments("walk.launch.py")["policy"]


def test_the_shipped_model_names_are_listed_per_policy():
    """docs/parameters.md's table and walk.launch.py's `model` description name, per policy,
    the shipped models of walker_ros.deployment.models.SHIPPED, the default first."""
    from walker_ros.deployment.models import SHIPPED

    rows = table_rows(ROOT / "docs" / "parameters.md", "| policy node |")
    table = {code_spans(row[0])[0]: row for row in rows}
    assert list(table) == POLICY_EXECUTABLES
    for node, row in table.items():
        models = SHIPPED.get(node.removesuffix("_policy"), {})
        assert code_spans(row[1]) == list(models), f"docs/parameters.md: {node}'s names"
        assert code_spans(row[2]) == list(models.values()), f"docs/parameters.md: {node}'s files"
    tree = ast.parse((ROOT / "launch" / "walk.launch.py").read_text())
    (overrides,) = [
        node.value
        for node in tree.body
        if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", "") == "OVERRIDES"
    ]
    model = overrides.values[[key.value for key in overrides.keys].index("model")]
    described = ast.literal_eval(model.elts[2])
    names: dict[str, list[str]] = {}
    for group in described.rpartition("(")[2].rstrip(")").split("; "):
        policies, _, models = group.partition(": ")
        for policy in policies.split(", "):
            names[policy] = [] if models == "none" else models.split(", ")
    assert set(names) == set(launch_arguments("walk.launch.py")["policy"]), described
    assert names == {policy: list(SHIPPED.get(policy, {})) for policy in names}, described


def test_the_default_bag_name_is_the_recorders(tmp_path, monkeypatch):
    """`walker_ros_YYYYmmdd_HHMMSS` in the launch table, the recorder's parameters and the
    launch file is what the recorder names a bag when given none."""
    from walker_ros.nodes.recorder import default_output

    monkeypatch.chdir(tmp_path)
    name = default_output()
    fields = {"YYYY": r"\d{4}", "mm": r"\d{2}", "dd": r"\d{2}", "HH": r"\d{2}", "MM": r"\d{2}"}
    fields["SS"] = r"\d{2}"
    launch = (ROOT / "launch" / "walk.launch.py").read_text()
    parameters = (ROOT / "docs" / "parameters.md").read_text()
    places = {
        "docs/running-on-ros.md": walk_launch_rows()["`record`, `bag`"][2],
        "docs/parameters.md": re.search(r"^\| `output` \| (.*?) \|", parameters, re.M).group(1),
        "launch/walk.launch.py": re.search(r"empty: (walker_ros_\w+)", launch).group(1),
    }
    for place, text in places.items():
        (pattern,) = re.findall(r"walker_ros_\w+", text) or [text]
        regex = re.sub("|".join(fields), lambda m: fields[m.group(0)], pattern)
        assert re.fullmatch(regex, name), f"{place}: {pattern} is not how {name} is made"


def test_the_realtime_sim_line_says_how_often_it_publishes_before_a_command(ros, tmp_path):
    """A realtime sim waiting for its first command resends its state every resend_period:
    each `ros2 run walker_ros sim  # realtime ...` line says so, at that rate."""
    sim = make_node(ros, "sim", tmp_path)
    rate = 1.0 / sim.get_parameter("resend_period").value
    lines = [
        (where(path, block.line + offset), line)
        for path in doc_files()
        for block in fenced_blocks(path)
        for offset, line in enumerate(block.lines)
        if re.match(r"^ros2 run walker_ros sim\s+# realtime", line)
    ]
    assert len(lines) >= 2, "no `ros2 run walker_ros sim  # realtime` line"
    for place, line in lines:
        assert "50 Hz" in line and f"{rate:g} Hz" in line, f"{place}: {line}"


def test_the_readme_is_a_page_of_at_most_200_lines():
    lines = len((ROOT / "README.md").read_text().splitlines())
    assert lines <= 200, f"README.md has {lines} lines: move the detail into docs/"


def test_every_relative_link_resolves():
    problems = [problem for path in doc_files() for problem in link_problems(path)]
    assert not problems, "\n".join(problems)


def test_every_executables_help_names_a_heading_that_exists():
    """`NAME --help` points at the docs of its parameters: each place resolves."""
    from walker_ros.nodes.entry import usage

    links = {
        re.search(r"(docs/\S+#[\w-]+)", " ".join(usage(n).split())).group(1) for n in EXECUTABLES
    }
    problems = link_problems(ROOT / "README.md", "".join(f"[x]({link})\n" for link in links))
    assert len(links) >= 4 and not problems, problems


def pytest_examples() -> dict[str, list[str]]:
    """The python blocks that are test files (they define `test_` functions): text -> where."""
    examples: dict[str, list[str]] = {}
    for path in doc_files():
        for block in fenced_blocks(path):
            text = "\n".join(block.lines) + "\n"
            if block.lang == "python" and re.search(r"^def test_", text, re.M):
                examples.setdefault(text, []).append(where(path, block.line))
    return examples


@pytest.mark.slow
def test_the_pytest_examples_pass(tmp_path):
    examples = pytest_examples()
    assert examples, "no pytest example in the docs"
    for i, (text, places) in enumerate(examples.items()):
        test_file = tmp_path / f"test_example_{i}.py"
        test_file.write_text(text)
        out = subprocess.run(
            [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(test_file)],
            cwd=tmp_path,
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert out.returncode == 0, f"{', '.join(places)}: the example fails:\n{out.stdout}"


@pytest.mark.parametrize("name", ["README.md", "docs/writing-a-policy.md"])
def test_the_pytest_example_is_the_file_the_suite_runs(name):
    example = (ROOT / "tests" / "test_readme_example.py").read_text()
    assert f"```python\n{example}```" in (ROOT / name).read_text()
