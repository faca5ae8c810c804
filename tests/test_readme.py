"""The README's commands paste: every ``.venv/bin/uwcalib`` line of its shell blocks names a
command and options that exist, with values of the right kind, and inputs that exist (the shared
data, or a file an earlier command of the README writes); the Quickstart prints what the README
shows, line for line."""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

import click
import pytest

from conftest import DATA, REPO, data_set

README = REPO / "README.md"
UWCALIB = ".venv/bin/uwcalib"


def shell_blocks(text: str) -> list[list[str]]:
    """The ```sh blocks' commands: continuation lines joined, comments dropped."""
    blocks = []
    for block in re.findall(r"```sh\n(.*?)```", text, flags=re.S):
        joined = block.replace("\\\n", " ")
        blocks.append([line.split("  #")[0].strip() for line in joined.splitlines() if line.strip()])
    return blocks


def commands() -> list[list[str]]:
    """Every uwcalib command of the README as its argument list, shell variables of its block expanded."""
    found = []
    for block in shell_blocks(README.read_text()):
        variables = {}
        for part in (p.strip() for line in block for p in line.split("&&")):
            assignment = re.fullmatch(r"([A-Z]+)=(\S+)", part)
            if assignment:
                variables[assignment[1]] = assignment[2]
                continue
            if part.startswith(UWCALIB):
                expanded = re.sub(r"\$([A-Z]+)", lambda m: variables[m[1]], part)
                found.append(shlex.split(expanded)[1:])
    return found


#: options whose value is a file or folder a command writes
WRITES = {"--output", "--out", "--json", "--ros", "--report", "--plot", "--save-frames", "--video"}


def test_every_readme_command_parses_with_existing_inputs(tmp_path, monkeypatch):
    from uwcalib.cli import _expand_multi_value, cli

    listed = commands()
    assert len(listed) >= 12  # the README's examples, not an empty match
    (tmp_path / "shared").symlink_to(DATA.resolve().parent)  # ../shared/data as the README has it
    checkout = tmp_path / "checkout"
    checkout.mkdir()
    monkeypatch.chdir(checkout)
    for args in listed:
        for token in args:
            if token.startswith("../shared/"):
                assert (checkout / token).exists() or re.search(r"[{*]", token), f"{token}: not in the shared data"
        given = _expand_multi_value(list(args))  # --distance 500 1000 inf, as uwcalib's main reads it
        context = cli.make_context("uwcalib", list(given))
        name, command, rest = cli.resolve_command(context, given)
        try:
            command.make_context(name, list(rest), parent=context)  # options, types, existing inputs
        except click.UsageError as exc:
            pytest.fail(f"uwcalib {' '.join(args)}: {exc.format_message()}")
        for option, value in zip(args, args[1:]):  # what it writes exists for the commands after it
            if args[0] == "synth" and option == "--out":
                (checkout / value).mkdir(parents=True, exist_ok=True)
            elif option in WRITES and not value.startswith("-"):
                path = checkout / value
                path.parent.mkdir(parents=True, exist_ok=True)
                if not path.exists() and option != "--save-frames":
                    path.write_text("")
        if args[0] == "synth" and "--out" in args:
            out = checkout / args[args.index("--out") + 1]
            (out / "board.yaml").write_text("")
        if args[0] == "synth" and "--video" in args:
            (checkout / args[args.index("--video") + 1]).parent.joinpath("board.yaml").write_text("")


def test_the_quickstart_prints_what_the_readme_shows(tmp_path):
    text = README.read_text()
    quickstart = text[text.index("## Quickstart"):]
    command = shell_blocks(quickstart)[0][0]
    after_command = quickstart[quickstart.index("```", quickstart.index("```sh") + 5) + 3:]
    shown = re.search(r"```\n(.*?)```", after_command, flags=re.S)[1].splitlines()
    args = [a.replace("../shared/data", str(data_set("opencv-samples-chessboard-9x6").parent))
            for a in shlex.split(command)[1:]]
    done = subprocess.run([sys.executable, "-m", "uwcalib.cli", *args], capture_output=True, text=True,
                          cwd=tmp_path, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines() == shown
