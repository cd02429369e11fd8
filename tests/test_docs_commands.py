"""Every command the README and the docs pages show still parses: its subcommand and options
exist (``warehouse-bench``), its module exists (``python -m``), its links resolve.

Running them all would take hours (the tables sweeps); parsing them catches what a refactor
breaks: a renamed option, a moved module, a page that moved.
"""

from __future__ import annotations

import importlib.util
import re
import shlex
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def shell_commands(text: str) -> list[str]:
    """The commands of the ``bash`` blocks of a Markdown text: continuation lines joined,
    comments dropped, ``&&`` chains split, environment assignments in front removed."""
    commands = []
    for block in re.findall(r"```bash\n(.*?)```", text, flags=re.S):
        for line in block.replace("\\\n", " ").splitlines():
            words = shlex.split(line, comments=True)
            chain: list[list[str]] = [[]]
            for word in words:
                if word in ("&&", "||", ";", "|"):
                    chain.append([])
                else:
                    chain[-1].append(word)
            for part in chain:
                while part and re.fullmatch(r"[A-Z_]+=\S*", part[0]):
                    part = part[1:]
                if part:
                    commands.append(shlex.join(part))
    return commands


def documented_commands() -> list[tuple[str, str]]:
    return [
        (str(page.relative_to(ROOT)), command)
        for page in PAGES
        for command in shell_commands(page.read_text())
    ]


def test_shell_commands__joins_splits_and_strips() -> None:
    text = "```bash\nA=1 warehouse-bench x --y 2  # note\npython -m m \\\n  --z && echo hi\n```\n"
    assert shell_commands(text) == ["warehouse-bench x --y 2", "python -m m --z", "echo hi"]


COMMANDS = documented_commands()


def test_docs_commands__there_are_commands_to_check() -> None:
    bench = [c for _, c in COMMANDS if c.split()[0].endswith("warehouse-bench")]
    modules = [c for _, c in COMMANDS if " -m benchmarks." in f" {c}"]
    assert len(bench) >= 20 and len(modules) >= 10


@pytest.mark.parametrize(
    ("page", "command"),
    [pc for pc in COMMANDS if pc[1].split()[0].endswith("warehouse-bench")],
)
def test_docs_commands__warehouse_bench_lines_parse(page: str, command: str) -> None:
    from benchmarks.cli import build_parser

    words = shlex.split(command)[1:]
    if words in (["--help"], []):
        return
    parser = build_parser(with_predict=True)
    try:
        parser.parse_args(words)
    except SystemExit as stop:
        if stop.code != 0:  # --help exits 0
            pytest.fail(f"{page}: `{command}` no longer parses")


@pytest.mark.parametrize(
    ("page", "command"), [pc for pc in COMMANDS if re.search(r"(^|\s)-m\s+\S", pc[1])]
)
def test_docs_commands__python_modules_exist(page: str, command: str) -> None:
    words = shlex.split(command)
    module = words[words.index("-m") + 1]
    if module in ("venv", "pytest", "pip"):
        return
    assert importlib.util.find_spec(module) is not None, f"{page}: `{command}`: no {module}"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_docs_commands__relative_links_resolve(page: Path) -> None:
    text = re.sub(r"```.*?```", "", page.read_text(), flags=re.S)
    missing = []
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if re.match(r"[a-z]+:", target) or target.startswith("#"):
            continue
        path = (page.parent / target.split("#", 1)[0]).resolve()
        if not path.exists():
            missing.append(target)
    assert missing == []
