"""Every command in README.md and docs/*.md is checked, so that none goes stale.

Which lines are commands (read from the files at test time, so a new section is checked too):
- Only fenced code blocks (``` or ~~~) are read. A block whose language tag names a language
  other than the shell's (python, sql, toml, json, text, ...) holds no commands; an untagged
  block or one tagged sh, bash, shell, console or shell-session is read as shell, line by line.
- A line is a command if, after a `$ ` prompt (in a block with prompts, a line without one is
  output), `nice -n N` and `NAME=value` assignments, it starts with `ringlake` (or
  .venv/bin/ringlake), `python -m <a module of this project>` (any python: python3,
  .venv/bin/python; `python -m ringlake X` is `ringlake X`), `python examples/<script>.py`,
  `make <target>` or `tensorboard`. Anything else (`git`, `cp`, `ray
  start`, `python -c`, `rerun`, a tree listing, a TOML table or a program's output in an
  untagged block) is not one: its words start no command.
- A trailing backslash joins the next line, as does a quote left open (a multi-line SQL
  string); an indented line that starts with `[` or `--` continues the command above it (a
  usage synopsis wrapped over lines); `#` outside quotes starts a comment; `&&`, `;` and a
  spaced `|` (a pipe) separate commands; `> FILE` redirections are dropped.
- A synopsis (`ringlake summary --run R [--json | --markdown]`, `--profile demo|smoke|FILE.toml`)
  stands for each of its forms: without its optional parts, then with each part or alternative
  in turn. A placeholder (`L`, `R`, `N`, `FILE.toml`, `HOST:PORT`, `<run>`, `...`) is filled
  with a value its option accepts; a profile given as a placeholder, or as a file outside the
  repository (`/shared/paper_k8.toml`, which the reader makes), is not loaded.

What is checked, in two tiers:
- every command, each of its forms: its arguments parse with the command's own parser (one line
  and exit 2 is a failure); a `--profile` loads (with its `--set` keys, and `collect run`'s
  scenarios, phases and run name checked as the command checks them); a file of the repository
  it names (examples/*.py, docs/experiments/*.toml) exists; a `make` target exists (`make -n`)
  and every command of this project that its recipe runs is checked in turn; `tensorboard
  --logdir` names the event files the smoke run wrote.
- the commands in RUN_ON_SMOKE_LAKE, in their first form, run for real on the session's smoke
  lake (a copy where they write into it): `--lake` is the smoke lake, a run or scenario the
  smoke lake lacks is `smoke` or its first scenario, outputs go to tmp_path; they must exit 0.
  A documented query of a relation or column that does not exist fails here.
- NOT_RUN says why each other kind of command is only checked. A command of a kind in neither
  fails: add it to one, with its reason.
"""

from __future__ import annotations

import argparse
import ast
import contextlib
import importlib
import importlib.util
import io
import re
import shlex
import shutil
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import pytest

import ringlake.__main__ as ringlake_cli
from collect.profile import check_name, load_profile, parse_scenario
from lake.schema import PHASES

ROOT = Path(__file__).resolve().parent.parent
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
SHELL_TAGS = {"", "sh", "bash", "shell", "console", "shell-session", "zsh"}

# the kinds of command that run for real on the smoke lake: cheap reads of it (seconds each)
RUN_ON_SMOKE_LAKE = {
    "sql", "shell", "check", "catalog", "summary", "compare", "report", "replay", "columns",
    "game",
}  # fmt: skip
# the kinds of command that are only checked (arguments, profile, files), with the reason
NOT_RUN = {
    "collect": "simulates with SUMO: minutes at smoke size, about an hour for `make collect "
    "PROFILE=repro`; tests/conftest.py collects the smoke profile once",
    "run": "`python -m collect run`: as collect",
    "audit": "the physics audit simulates minutes per scenario (tests/test_audit.py runs it small)",
    "verify": "re-simulates a committed episode with SUMO (tests/test_training.py runs it)",
    "examples/sb3_ring.py": "trains Stable-Baselines3 for minutes (tests/test_agents.py runs it "
    "with 200 steps)",
    "examples/ppo_ring.py": "trains PPO for minutes (tests/test_env.py runs it with 2 episodes)",
    "tensorboard": "a server until Ctrl-C; its --logdir is checked against the smoke run's",
    "bench": "`make bench`: benchmarks of minutes each, on their own lake",
}
# options with which a command of RUN_ON_SMOKE_LAKE is only checked, with the reason (as is one
# whose argument the shell computes: `ringlake sql "$(cat FILE)"`)
NOT_RUN_WITH = {"--serve": "serves the replay's web viewer until Ctrl-C"}
SMOKE_RUN = "smoke"
# the smoke profile's scenarios, which a documented run is mapped onto (collect/profiles/smoke.toml)
SMOKE_SCENARIOS = load_profile("smoke").scenarios
WRITES_INTO_THE_LAKE = {"catalog"}  # these run on a copy of the smoke lake
OUTPUT_OPTIONS = {"--out", "--output"}
PLACEHOLDER = re.compile(r"\.\.\.|<[^>]+>|[A-Z][A-Z0-9_]*(:[A-Z0-9_]+)?(\.[a-z]+)?")
SCENARIO = re.compile(r"d\d+_av\d+")
PROMPT = re.compile(r"^\s*\$ ")


# --- reading the commands out of the markdown ------------------------------------------------


def code_blocks(text: str) -> list[tuple[str, int, list[str]]]:
    """The fenced code blocks of a markdown text: (language tag, number of the block's first
    line, its lines)."""
    blocks, fence, tag, start, lines = [], None, "", 0, []
    for number, line in enumerate(text.splitlines(), 1):
        opening = re.match(r"\s*(`{3,}|~{3,})\s*([\w+-]*)", line)
        if fence is None and opening:
            fence, tag, start, lines = opening.group(1), opening.group(2).lower(), number + 1, []
        elif (
            fence is not None
            and line.strip().startswith(fence)
            and not line.strip().strip(fence[0])
        ):
            blocks.append((tag, start, lines))
            fence = None
        elif fence is not None:
            lines.append(line)
    return blocks


class Word(str):
    """A shell word; `quoted` if any part of it was quoted (its `|` and `[` are then literal)."""

    quoted: bool = False


@dataclass(frozen=True)
class Op:
    """A shell operator outside quotes: `[`, `]`, a spaced `|`, `&&`, `;`, a redirection."""

    text: str


def scan(text: str) -> tuple[list[Word | Op], bool, int]:
    """The words and operators of a shell text, True if it ends inside a quote, and where its
    comment starts (len(text) if none). An unspaced `|` stays in its word (alternatives)."""
    out: list[Word | Op] = []
    word, quote, quoted, i = "", None, False, 0

    def flush() -> None:
        nonlocal word, quoted
        if word or quoted:
            out.append(Word(word))
            out[-1].quoted = quoted
        word, quoted = "", False

    while i < len(text):
        ch, after = text[i], text[i + 1 : i + 2]
        if quote:
            if ch == quote:
                quote = None
            elif ch == "\\" and quote == '"' and after in ('"', "\\", "$", "`"):
                word, i = word + after, i + 1
            else:
                word += ch
        elif ch in "'\"":
            quote, quoted = ch, True
        elif ch == "\\" and after:
            word, i = word + (after if after != "\n" else ""), i + 1
        elif ch.isspace():
            flush()
        elif ch == "#" and not word and not quoted:
            flush()
            return out, False, i
        elif ch in "[]":
            flush()
            out.append(Op(ch))
        elif ch == "|" and (word or quoted) and after and not after.isspace() and after != "|":
            word += ch  # `a|b`: the alternatives of one word
        elif ch in "|&;":
            flush()
            op = ch
            while text[i + 1 : i + 2] in ("|", "&") and ch != ";":
                op, i = op + text[i + 1], i + 1
            out.append(Op(op))
        elif ch == ">" and word in ("", "1", "2", "&"):  # `> FILE`, `2>&1`; not `<run>`
            word = ""
            while text[i + 1 : i + 2] in (">", "&"):
                i += 1
            out.append(Op("redirect"))
        elif ch == "<" and not word and (not after or after.isspace()):
            out.append(Op("redirect"))
        else:
            word += ch
        i += 1
    flush()
    return out, quote is not None, len(text)


def logical_lines(lines: list[str], first: int) -> list[tuple[int, str]]:
    """A block's lines joined where a shell (or a usage synopsis wrapped over lines) reads one
    command: (line number of its start, text without comments)."""
    out: list[tuple[int, str]] = []
    pending: str | None = None
    start = first
    prompted = any(PROMPT.match(line) for line in lines)  # the other lines are output
    for number, line in enumerate(lines, first):
        stripped = line.lstrip()
        if pending is not None:  # a backslash or an open quote continues the line
            pending += ("\n" if scan(pending)[1] else " ") + line
        elif out and line[:1].isspace() and (stripped[:1] == "[" or stripped[:2] == "--"):
            start, pending = out.pop()  # a wrapped synopsis
            pending += " " + stripped
        elif out and line[:1].isspace() and stripped.startswith("#"):
            continue  # a comment under a command, which may go on below it
        elif prompted and not PROMPT.match(line):
            continue
        else:
            start, pending = number, PROMPT.sub("", line)
        _, open_quote, comment = scan(pending)
        if open_quote:
            continue
        pending = pending[:comment].rstrip()
        if pending.endswith("\\"):
            pending = pending[:-1]
            continue
        out.append((start, pending))
        pending = None
    if pending is not None:
        out.append((start, pending))
    return out


def segments(words: list[Word | Op]) -> list[list[Word | Op]]:
    """The commands of a shell line: split at `&&`, `||`, `;`, `&` and pipes outside a
    synopsis's brackets (where a spaced `|` separates alternatives), redirections dropped."""
    out: list[list[Word | Op]] = [[]]
    depth, skip = 0, False
    for w in words:
        if skip:
            skip = False
        elif isinstance(w, Op) and w.text == "redirect":
            skip = True  # and its target
        elif isinstance(w, Op) and w.text in "[]":
            depth += 1 if w.text == "[" else -1
            out[-1].append(w)
        elif isinstance(w, Op) and (w.text != "|" or depth == 0):
            out.append([])
        else:
            out[-1].append(w)
    return [s for s in out if s]


def forms(words: list[Word | Op]) -> list[tuple[str, ...]]:
    """A synopsis's forms: without its optional parts and first alternatives, then with each
    optional part, and each alternative, in turn; a plain command has one form."""

    def sequence(i: int) -> tuple[list, int]:  # nodes up to a `]` or a spaced `|`
        nodes: list = []
        while i < len(words) and words[i] not in (Op("]"), Op("|")):
            w = words[i]
            if w == Op("["):
                choices, i = [], i + 1
                while True:
                    seq, i = sequence(i)
                    choices.append(seq)
                    if i >= len(words) or words[i] == Op("]"):
                        break
                    i += 1  # past the `|`
                nodes.append(("optional", choices))
            elif isinstance(w, Word) and not w.quoted and re.fullmatch(r"[^|]+(\|[^|]+)+", w):
                nodes.append(("one of", w.split("|")))
            else:
                nodes.append(("word", str(w)))
            i += 1
        return nodes, i

    def variants(node: tuple) -> list[list[str]]:
        what, value = node
        if what == "word":
            return [[value]]
        if what == "one of":
            return [[v] for v in value]
        return [[], *(f for seq in value for f in expand(seq))]

    def expand(nodes: list) -> list[list[str]]:
        options = [variants(n) for n in nodes]
        base = [o[0] for o in options]
        out = [base]
        for k, choices in enumerate(options):
            out += [[*base[:k], choice, *base[k + 1 :]] for choice in choices[1:]]
        return [[w for part in form for w in part] for form in out]

    nodes, _ = sequence(0)
    return list(dict.fromkeys(tuple(f) for f in expand(nodes)))


@dataclass(frozen=True)
class DocCommand:
    """One command of a document: where it is, its text, and its forms (argument lists)."""

    file: str
    line: int
    text: str
    forms: tuple[tuple[str, ...], ...]

    @property
    def id(self) -> str:
        return f"{self.file}:{self.line}: {' '.join(self.text.split())[:80]}"


@dataclass(frozen=True)
class Invocation:
    """One command line of this project: `how` is ringlake, module, example, make or
    tensorboard; `target` the module or script; `argv` its arguments."""

    how: str
    target: str
    argv: tuple[str, ...]


def _project_module(name: str) -> bool:
    top = ROOT / name.split(".")[0]
    return (top / "__init__.py").exists() or top.with_suffix(".py").exists()


def invocation(words: tuple[str, ...]) -> Invocation | None:
    """What a command line runs, if it is a command of this project (the module docstring)."""
    words = list(words)
    while words and (re.fullmatch(r"[A-Za-z_]\w*=.*", words[0]) or words[0] == "time"):
        words.pop(0)
    if words[:1] == ["nice"]:
        words.pop(0)
        if words[:1] == ["-n"]:
            words = words[2:]
        elif words and re.fullmatch(r"-\d+", words[0]):
            words.pop(0)
    if not words:
        return None
    head, rest = Path(words[0]).name, tuple(words[1:])
    if head == "ringlake":
        return Invocation("ringlake", "ringlake", rest)
    if re.fullmatch(r"python(\d+(\.\d+)?)?", head) and rest:
        if rest[0] == "-m" and len(rest) > 1:
            if rest[1] == "ringlake":
                return Invocation("ringlake", "ringlake", rest[2:])
            if _project_module(rest[1]):
                return Invocation("module", rest[1], rest[2:])
        if rest[0].startswith("examples/"):
            return Invocation("example", rest[0], rest[1:])
        return None
    if head == "make":
        return Invocation("make", "make", rest)
    if head == "tensorboard":
        return Invocation("tensorboard", "tensorboard", rest)
    return None


def commands_in(text: str, name: str) -> list[DocCommand]:
    """The commands of a markdown text (the module docstring says which lines are)."""
    found = []
    for tag, first, lines in code_blocks(text):
        if tag not in SHELL_TAGS:
            continue
        for number, line in logical_lines(lines, first):
            for segment in segments(scan(line)[0]):
                shapes = forms(segment)
                if shapes and invocation(shapes[0]) is not None:
                    shown = " ".join(
                        w.text if isinstance(w, Op) else shlex.quote(w) for w in segment
                    )
                    shown = shown.replace("[ ", "[").replace(" ]", "]")
                    found.append(DocCommand(name, number, shown, tuple(shapes)))
    return found


def doc_commands() -> list[DocCommand]:
    """Every command of README.md and docs/*.md."""
    return [
        c
        for path in DOCS
        for c in commands_in(path.read_text(encoding="utf-8"), str(path.relative_to(ROOT)))
    ]


# --- checking one command without running it ---------------------------------------------------


def _example_parser(path: Path) -> Callable[[], argparse.ArgumentParser]:
    """An example script's `parser()`, defined from its source alone: importing the script would
    import what it trains with (Stable-Baselines3: a minute on a loaded machine), and its parser
    needs only argparse, Path and the script's docstring."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    (function,) = [n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == "parser"]
    scope = {"argparse": argparse, "Path": Path, "__doc__": ast.get_docstring(tree)}
    exec(compile(ast.Module([function], []), str(path), "exec"), scope)
    return scope["parser"]


def _load(inv: Invocation) -> ModuleType:
    """The module whose `parser()` reads the invocation's arguments (and whose `main` runs it)."""
    module = importlib.import_module(inv.target)
    if hasattr(module, "__path__"):  # a package: its __main__
        module = importlib.import_module(f"{inv.target}.__main__")
    return module


def parser_and_argv(inv: Invocation) -> tuple[argparse.ArgumentParser | None, list[str]]:
    """The parser that reads the invocation's arguments (None: the module takes none) and the
    arguments it is given (`ringlake collect ...` is `collect run ...`)."""
    if inv.how == "ringlake":
        if not inv.argv or inv.argv[0] in ("-h", "--help"):
            return None, []
        if inv.argv[0] not in ("collect", "catalog", *ringlake_cli.PASS_THROUGH):
            raise AssertionError(f"ringlake {inv.argv[0]}: no such command")
        parser, prefix = ringlake_cli.parser_of(inv.argv[0])
        return parser, [*prefix, *inv.argv[1:]]
    if inv.how == "example":
        if not (ROOT / inv.target).is_file():
            raise AssertionError(f"{inv.target}: no such file in the repository")
        return _example_parser(ROOT / inv.target)(), list(inv.argv)
    parser = getattr(_load(inv), "parser", None)
    if parser is None and inv.argv:
        raise AssertionError(f"{inv.target} has no parser() to check {shlex.join(inv.argv)}")
    return (parser() if parser else None), list(inv.argv)


def _subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    return {
        name: sub
        for action in parser._actions
        if isinstance(action, argparse._SubParsersAction)
        for name, sub in action.choices.items()
    }


def walk(parser: argparse.ArgumentParser, argv: list[str]):
    """(index, option string or None, its action or None, the subcommand so far or None) of
    each argument, the way the parser reads them; an option's value comes with its option."""
    current, command, i = parser, None, 0
    while i < len(argv):
        word = argv[i]
        action = current._option_string_actions.get(word) if word.startswith("-") else None
        if action is not None and action.nargs != 0 and i + 1 < len(argv):
            yield i + 1, word, action, command
            i += 2
            continue
        if word in _subcommands(current):
            current, command = _subcommands(current)[word], word
        yield i, None, None, command
        i += 1


def fill(parser: argparse.ArgumentParser | None, argv: list[str]) -> tuple[list[str], set[str]]:
    """The arguments with each placeholder replaced by a value its option accepts, and the
    options whose value was one; a `...` that is no option's value stands for nothing."""
    if parser is None:
        return argv, set()
    out, placeholders = list(argv), set()
    for i, option, action, _ in walk(parser, argv):
        word = argv[i]
        if option is None:
            if word == "...":
                out[i] = None
            continue
        if not PLACEHOLDER.fullmatch(word):
            continue
        placeholders.add(option)
        if action.choices:
            out[i] = str(next(iter(action.choices)))
        elif action.type is not None and action.type is not str:
            try:
                action.type("1")
                out[i] = "1"
            except (ValueError, TypeError, argparse.ArgumentTypeError):
                pass
        elif option in ("--run", "--idm-run", "--compare-with"):
            out[i] = SMOKE_RUN
        elif option in ("--scenario", "--scenarios"):
            out[i] = SMOKE_SCENARIOS[0]
    return [w for w in out if w is not None], placeholders


def parse(parser: argparse.ArgumentParser, argv: list[str]) -> argparse.Namespace | None:
    """The parsed arguments (None for --help); a refusal fails with the parser's own line."""
    stderr = io.StringIO()
    try:
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(stderr):
            return parser.parse_args(argv)
    except SystemExit as e:
        if e.code == 0:
            return None
        raise AssertionError(f"does not parse: {stderr.getvalue().strip()}") from None


REPO_FOLDERS = {p.name for p in ROOT.iterdir() if (p / "__init__.py").exists()} | {
    "docs", "examples", "tests",
}  # fmt: skip


def check_arguments(
    inv: Invocation, args: argparse.Namespace, argv: list[str], placeholders: set[str]
) -> None:
    """What the command would check before it runs: its profile (with --set) loads, a collection's
    scenarios, phases and run name are allowed, the repository's files it names exist."""
    profile = getattr(args, "profile", None)
    outside = Path(profile).is_absolute() if isinstance(profile, str) else False
    if isinstance(profile, str) and "--profile" not in placeholders and not outside:
        settings = getattr(args, "settings", None)
        load_profile(profile, settings if isinstance(settings, list) else ())
    if getattr(args, "command", None) == "run" and inv.target in ("ringlake", "collect"):
        for s in (args.scenarios or "").split(",") if "--scenarios" not in placeholders else ():
            if s:
                parse_scenario(s)
        for p in (args.phases or "").split(",") if args.phases else ():
            assert p in PHASES, f"--phases: {p!r} is not a phase; allowed: {', '.join(PHASES)}"
        if args.run is not None and "--run" not in placeholders:
            check_name(args.run, "--run")
    outputs = {i + 1 for i, w in enumerate(argv) if w in OUTPUT_OPTIONS}
    for i, word in enumerate(argv):
        if i not in outputs and word.split("/")[0] in REPO_FOLDERS and "/" in word:
            assert (ROOT / word).exists(), f"{word}: no such file in the repository"


MAKEFILE = (ROOT / "Makefile").read_text(encoding="utf-8")


def make_recipe(argv: tuple[str, ...]) -> list[Invocation]:
    """The commands of this project that `make ARGV` runs (`make -n`: printed, not run); its
    targets must exist and its variables be the Makefile's."""
    given = [w for w in argv if not re.fullmatch(r"\w+=\.\.\.", w)]  # `[LAKE=...]`: the default
    for w in given:
        if "=" in w:
            name = w.split("=")[0]
            assert re.search(rf"\$\({name}\)", MAKEFILE), f"make {w}: the Makefile has no {name}"
    done = subprocess.run(
        ["make", "-n", *given], cwd=ROOT, capture_output=True, text=True, check=False
    )
    assert done.returncode == 0, f"make -n {' '.join(given)}: {done.stderr.strip()}"
    found = []
    for _, line in logical_lines(done.stdout.splitlines(), 1):
        for segment in segments(scan(line)[0]):
            inv = invocation(tuple(str(w) for w in segment))
            if inv is not None and inv.how != "make":
                found.append(inv)
    return found


def kind(inv: Invocation) -> str:
    """What RUN_ON_SMOKE_LAKE and NOT_RUN name a command by: ringlake's or the package's
    subcommand (`sql`, `collect`, `run`), else the module's package or the script."""
    if inv.how == "ringlake":
        return inv.argv[0] if inv.argv else "--help"
    if inv.how == "module":
        parser = getattr(_load(inv), "parser", None)
        commands = [c for *_, c in walk(parser(), list(inv.argv))] if parser else []
        return commands[-1] if commands and commands[-1] else inv.target.split(".")[0]
    return inv.target


def check(inv: Invocation) -> list[Invocation]:
    """Check one invocation without running it (the module docstring's first tier); the make
    recipe's commands, which are checked in turn."""
    if inv.how == "make":
        return make_recipe(inv.argv)
    if inv.how == "tensorboard":
        assert importlib.util.find_spec("tensorboard"), "tensorboard is not installed"
        assert "--logdir" in inv.argv, "tensorboard without --logdir"
        return []
    parser, argv = parser_and_argv(inv)
    name = kind(inv)
    assert name in RUN_ON_SMOKE_LAKE or name in NOT_RUN or "--help" in inv.argv, (
        f"{name}: a kind of command neither run nor excused; add it to RUN_ON_SMOKE_LAKE or, "
        "with the reason, to NOT_RUN"
    )
    argv, placeholders = fill(parser, argv)
    if parser is not None:
        args = parse(parser, argv)
        if args is not None:
            check_arguments(inv, args, argv, placeholders)
    return []


def check_command(command: DocCommand) -> None:
    """Check every form of a documented command, and the commands its make recipes run; fail
    with where it is and why."""
    for form in command.forms:
        todo = [invocation(form)]
        while todo:
            inv = todo.pop()
            try:
                todo += check(inv)
            except Exception as e:
                raise AssertionError(
                    f"{command.file}:{command.line}: {shlex.join(form)}\n"
                    f"  ({inv.how} {inv.target} {shlex.join(inv.argv)}): {e}"
                ) from None


COMMANDS = doc_commands()


@pytest.mark.parametrize("command", COMMANDS, ids=lambda c: c.id)
def test_documented_command_is_current(
    command: DocCommand, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every form of the command parses, its profile loads, its files and make targets exist."""
    monkeypatch.chdir(ROOT)  # the documents' paths are the repository's
    check_command(command)


# --- running the cheap ones on the smoke lake --------------------------------------------------


def _first_invocations(command: DocCommand) -> list[Invocation]:
    """The invocations of the command's first form: itself, or a make recipe's commands."""
    inv = invocation(command.forms[0])
    if inv.how != "make":
        return [inv]
    try:
        return make_recipe(inv.argv)
    except AssertionError:  # test_documented_command_is_current says why
        return []


def _runs(inv: Invocation) -> bool:
    if inv.how == "tensorboard":
        return True
    try:
        return "--help" not in inv.argv and kind(inv) in RUN_ON_SMOKE_LAKE
    except ImportError:  # a module that is not there: test_documented_command_is_current fails
        return False


def _not_run_because(form: tuple[str, ...]) -> str | None:
    """Why a command of RUN_ON_SMOKE_LAKE is only checked, if it is (NOT_RUN_WITH)."""
    for option, why in NOT_RUN_WITH.items():
        if option in form:
            return f"{option}: {why}"
    if any("$(" in w or "`" in w for w in form):
        return "the shell computes an argument (`$(cat FILE)`)"
    return None


RUNNABLE = [
    c
    for c in COMMANDS
    if not _not_run_because(c.forms[0]) and any(_runs(inv) for inv in _first_invocations(c))
]


def on_smoke_lake(
    parser: argparse.ArgumentParser, argv: list[str], lake: Path, out: Path
) -> list[str]:
    """The arguments pointed at the smoke lake: its path, its run and scenarios where the
    document names others, outputs into `out`."""
    done = list(argv)
    for i, option, _, _ in walk(parser, argv):
        value = argv[i]
        if option == "--lake":
            done[i] = str(lake)
        elif option in ("--run", "--idm-run", "--compare-with") and value != SMOKE_RUN:
            done[i] = SMOKE_RUN
        elif option in ("--scenario", "--episode") and SCENARIO.match(value):
            scenario = SCENARIO.match(value).group(0)
            if scenario not in SMOKE_SCENARIOS:
                done[i] = value.replace(scenario, SMOKE_SCENARIOS[0], 1)
        elif option in OUTPUT_OPTIONS:
            done[i] = str(out / Path(value).name)
    return done


PASSED: set[tuple] = set()  # what the commands that ran did (_what_it_does)


def _what_it_does(
    inv: Invocation, parser: argparse.ArgumentParser, argv: list[str], lake: Path, out: Path
) -> tuple:
    """The command's parsed arguments, with the defaults it resolves on the smoke lake (no
    --lake: $RINGLAKE_LAKE; no --run: the lake's only run) and outputs relative to `out`: two
    documented commands that do the same run once."""
    args = vars(parser.parse_args(argv))
    for name, default in (("lake", lake), ("run", SMOKE_RUN)):
        if args.get(name) is None:
            args[name] = str(default)
    shown = {k: str(v).replace(f"{out}/", "") for k, v in args.items()}
    return (inv.how, inv.target, *sorted(shown.items()))


def _main(inv: Invocation) -> Callable[[list[str]], int | None]:
    return ringlake_cli.main if inv.how == "ringlake" else _load(inv).main


@pytest.mark.parametrize("command", RUNNABLE, ids=lambda c: c.id)
def test_documented_command_runs_on_the_smoke_lake(
    command: DocCommand,
    smoke_lake: Path,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture,
) -> None:
    """The command's first form exits 0 on the smoke lake (the module docstring's second tier)."""
    form = command.forms[0]
    lake = smoke_lake
    monkeypatch.setattr(sys, "stdin", io.StringIO(""))  # `ringlake shell`: at once end of input
    for inv in _first_invocations(command):
        if not _runs(inv):
            continue
        if inv.how == "tensorboard":
            logdir = inv.argv[inv.argv.index("--logdir") + 1]
            smoke = re.sub(r"^.*?/runs/run=[^/]+", f"{lake}/runs/run={SMOKE_RUN}", logdir)
            assert any(Path(smoke).rglob("events.out.tfevents*")), (
                f"{command.file}:{command.line}: {logdir}: the smoke run wrote no events there"
            )
            continue
        if kind(inv) in WRITES_INTO_THE_LAKE and lake == smoke_lake:
            lake = tmp_path / "lake"
            shutil.copytree(smoke_lake, lake)
        parser, given = parser_and_argv(inv)
        argv = on_smoke_lake(parser, fill(parser, given)[0], lake, tmp_path)
        same = _what_it_does(inv, parser, argv, lake, tmp_path)
        if inv.how == "ringlake":  # `ringlake COMMAND ...` again, without the parser's prefix
            argv = [inv.argv[0], *argv[len(given) - len(inv.argv) + 1 :]]
        if same in PASSED:  # the same command, documented twice: it ran once
            continue
        monkeypatch.chdir(tmp_path)  # default outputs (reports/) land here
        monkeypatch.setenv("RINGLAKE_LAKE", str(lake))
        try:
            code = _main(inv)(argv)
        except SystemExit as e:
            code = e.code
        out, err = capsys.readouterr()
        if code in (0, None):
            PASSED.add(same)
        assert code in (0, None), (
            f"{command.file}:{command.line}: {shlex.join(form)}\n  ran as {shlex.join(argv)}: "
            f"exit {code}\n{err.strip()[-1500:]}\n{out.strip()[-500:]}"
        )


# --- the reading and the checks themselves, on a document with known answers ------------------

EXAMPLE_DOC = """\
```sql
select * from pareto()
```
```python
import ringlake
```
```console
$ ringlake check
ringlake check: 26 episodes, 527460 rows: ok   # output, not a command
```
```
ringlake sql "select 1" | head -3   # a pipe: only ringlake's side is a command
git pull && .venv/bin/python -m queries game --rho-hv 30 \\
    --rho-av 60 > game.txt
ringlake summary --lake L --run R [--json | --markdown] [--window equilibrium|loaded]
        [--idm-run idm]
ringlake sql --lake L "select run,
  count(*) from episodes group by run"
nice -n 10 ringlake collect --profile demo|FILE.toml
cp collect/profiles/paper.toml /tmp/p.toml
python -c 'import ringlake'
```
   ```
   make report [LAKE=...]
   ```
"""


def test_the_commands_of_a_document_are_read_as_a_shell_would() -> None:
    commands = commands_in(EXAMPLE_DOC, "example.md")
    assert [(c.line, c.forms) for c in commands] == [
        (8, (("ringlake", "check"),)),
        (12, (("ringlake", "sql", "select 1"),)),
        (13, ((".venv/bin/python", "-m", "queries", "game", "--rho-hv", "30", "--rho-av", "60"),)),
        (15, (
            ("ringlake", "summary", "--lake", "L", "--run", "R"),
            ("ringlake", "summary", "--lake", "L", "--run", "R", "--json"),
            ("ringlake", "summary", "--lake", "L", "--run", "R", "--markdown"),
            ("ringlake", "summary", "--lake", "L", "--run", "R", "--window", "equilibrium"),
            ("ringlake", "summary", "--lake", "L", "--run", "R", "--window", "loaded"),
            ("ringlake", "summary", "--lake", "L", "--run", "R", "--idm-run", "idm"),
        )),
        (17, (("ringlake", "sql", "--lake", "L",
               "select run,\n  count(*) from episodes group by run"),)),
        (19, (("nice", "-n", "10", "ringlake", "collect", "--profile", "demo"),
              ("nice", "-n", "10", "ringlake", "collect", "--profile", "FILE.toml"))),
        (24, (("make", "report"), ("make", "report", "LAKE=..."))),
    ]  # fmt: skip


@pytest.mark.parametrize(
    ("line", "says"),
    [
        ('ringlake sql --fromat csv "select 1"', "unrecognized arguments: --fromat"),
        ("ringlake summary --window steady", "invalid choice: 'steady'"),
        ("ringlake colect --profile smoke", "ringlake colect: no such command"),
        ("ringlake collect --profile smokey", "profile 'smokey': no such profile"),
        ("ringlake collect --profile smoke --set dqn.gama=0.9", "gama"),
        ("ringlake collect --profile smoke --phases baseline,test", "'test' is not a phase"),
        ("python -m collect run --profile docs/experiments/nothing.toml", "file not found"),
        ("python examples/nothing.py --run x", "examples/nothing.py: no such file"),
        ("python examples/sb3_ring.py --steps 10", "unrecognized arguments: --steps"),
        ("make colect", "No rule to make target 'colect'"),
        ("make collect PROFLE=repro", "the Makefile has no PROFLE"),
        ("make collect PROFILE=nosuch", "profile 'nosuch': no such profile"),
    ],
)
def test_a_stale_command_fails_the_check_naming_why(
    line: str, says: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    (command,) = commands_in(f"```\n{line}\n```\n", "stale.md")
    monkeypatch.chdir(ROOT)
    with pytest.raises(AssertionError, match=re.escape(says)):
        check_command(command)


def test_a_query_of_a_relation_or_column_that_does_not_exist_fails_on_the_smoke_lake(
    smoke_lake: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    for query in ("select * from no_such_relation()", "select no_such_column from steps"):
        (command,) = commands_in(f'```\nringlake sql "{query}"\n```\n', "stale.md")
        with pytest.raises(AssertionError, match="exit 2"):
            test_documented_command_runs_on_the_smoke_lake(
                command, smoke_lake, tmp_path, monkeypatch, capsys
            )
