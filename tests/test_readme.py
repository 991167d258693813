"""Every command block of README.md and docs/*.md is tested as written, so the docs cannot drift from the code.

Each fenced block is preceded by a marker: `<!-- test: run -->` (run as written; the slow tools are
shortened by arguments appended to each call, through shell functions, never by rewriting the command),
`<!-- test: parse -->` (every command parsed by its tool's own parser, connecting nothing: the commands that
need hardware) or `<!-- test: skip: why -->`. Python blocks are compiled, YAML blocks loaded and every camera
mapping in them decoded into the typed config, whatever their marker. A run block of plain commands (words
only: no expansion, pipe or redirection) runs command by command, the console scripts of IN_PROCESS through
their entry point in this process with the same argv, the others (spectrobot-find) as processes; any other
block runs in bash.
"""

from __future__ import annotations

import ast
import importlib
import os
import re
import shlex
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest
import readme_parse
import yaml

from spectrobot_lerobot.config import camera_config

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
# docs/results.md and docs/simulation.md are written by the runs they report; their blocks are not marked yet
DOCS = sorted(p for p in (ROOT / "docs").glob("*.md") if p.name not in ("results.md", "simulation.md"))
MARKER = re.compile(r"<!-- test: (run|parse|skip)(?::\s*(.*?))? -->")
FENCE = re.compile(r"^```(\w*)\s*$")

# Appended to every call of these tools in run mode (draccus: a later --x wins over an earlier one).
SHORTEN = {
    "lerobot-record": "--dataset.num_episodes=1 --dataset.episode_time_s=2 --dataset.reset_time_s=0",
    "lerobot-train": "--steps=2 --batch_size=2 --num_workers=0 --save_freq=2 --log_freq=1 --policy.chunk_size=10 "
    "--policy.n_action_steps=10 --policy.dim_model=64 --policy.dim_feedforward=128 --policy.n_encoder_layers=1 "
    "--policy.n_vae_encoder_layers=1",
    "lerobot-rollout": "--dataset.num_episodes=1 --dataset.episode_time_s=2",
    "lerobot-eval": "--eval.n_episodes=1 --env.episode_length=20",
    "spectrobot-sim-dataset": "--episodes=1 --jobs=1 --episode_time_s=2",
    "spectrobot-view": "--window=false --seconds=1",  # an mp4 of 30 frames, not 90: its rendering is the cost
    "spectrobot-calibrate": "--seconds=2",
}


@dataclass(frozen=True)
class Block:
    file: str  # relative to the repository root
    line: int  # 1-based line of the opening fence
    lang: str
    mode: str | None  # run, parse, skip; None: no marker
    reason: str
    text: str

    @property
    def id(self) -> str:
        return f"{self.file}:L{self.line}-{self.lang or 'text'}-{self.mode}"


def blocks(path: Path = README) -> list[Block]:
    lines = path.read_text().splitlines()
    found, i = [], 0
    while i < len(lines):
        fence = FENCE.match(lines[i])
        if fence is None:
            i += 1
            continue
        start, marker = i, MARKER.fullmatch(lines[i - 1].strip()) if i else None
        i += 1
        while not lines[i].startswith("```"):
            i += 1
        found.append(Block(str(path.relative_to(ROOT)), start + 1, fence.group(1), marker and marker.group(1),
                           (marker and marker.group(2)) or "",
                           "\n".join(lines[start + 1:i]) + "\n"))
        i += 1
    return found


def commands(script: str) -> list[list[str]]:
    """A bash block's commands, each as argv (continuation lines joined, comments dropped)."""
    out = []
    for line in script.replace("\\\n", " ").splitlines():
        argv = shlex.split(line, comments=True)
        if argv:
            out.append(argv)
    return out


ALL = [b for path in (README, *DOCS) for b in blocks(path)]


def test_every_block_has_a_marker_and_every_skip_a_reason():
    assert ALL, "README.md has no fenced blocks?"
    unmarked = [f"{b.file}:{b.line}" for b in ALL if b.mode is None]
    assert not unmarked, f"blocks without a <!-- test: ... --> marker: {unmarked}"
    assert all(b.reason for b in ALL if b.mode == "skip"), "every skipped block says why"
    assert not [b.id for b in ALL if b.mode in ("run", "parse") and b.lang not in ("bash", "python")]


def test_the_readme_starts_with_the_two_setup_commands_and_ci_calls_the_test_command():
    first = ALL[0]
    assert first.file == "README.md" and first.line < 10
    assert commands(first.text) == [["scripts/demo.sh"], ["scripts/test.sh"], ["scripts/test.sh", "--quick"]]
    assert "scripts/test.sh" in (ROOT / ".ci" / "run").read_text()
    assert "--quick" in (ROOT / "scripts" / "test.sh").read_text()  # the quick tier the README names exists


def test_the_readme_stays_short_and_links_only_pages_that_exist():
    text = README.read_text()
    assert len(text.splitlines()) <= 350, "README.md is read in ten minutes: move detail into docs/"
    for target in re.findall(r"\]\(([^)#]+)", text):
        assert target.startswith("http") or (ROOT / target).exists(), target
    for page in DOCS:
        for target in re.findall(r"\]\(([^)#]+)", page.read_text()):
            assert target.startswith("http") or (page.parent / target).exists(), f"{page.name}: {target}"


@pytest.mark.parametrize("block", [b for b in ALL if b.lang == "python"], ids=lambda b: b.id)
def test_python_blocks_compile_and_every_name_they_import_exists(block: Block):
    # the blocks that are not run (they need a device) still cannot name a module or function that is gone
    tree = ast.parse(block.text, f"{block.file}:{block.line}")
    imported = [(alias.name, None) for node in ast.walk(tree) if isinstance(node, ast.Import) for alias in node.names]
    imported += [(node.module, alias.name) for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)
                 for alias in node.names]
    assert imported, f"{block.file}:{block.line}: a Python block that imports nothing shows no API"
    for module, name in imported:
        found = importlib.import_module(module)
        assert name is None or hasattr(found, name), f"{block.file}:{block.line}: {module} has no {name}"


def _cameras(value: object) -> list[dict]:
    if isinstance(value, dict):
        found = [value] if value.get("type") == "spectrobot" else []
        return found + [c for v in value.values() for c in _cameras(v)]
    return []


@pytest.mark.parametrize("block", [b for b in ALL if b.lang == "yaml"], ids=lambda b: b.id)
def test_yaml_blocks_load_and_their_cameras_decode(block: Block):
    cameras = _cameras(yaml.safe_load(block.text))
    assert cameras, "a YAML block of this README shows a camera mapping"
    for mapping in cameras:
        camera_config({k: v for k, v in mapping.items() if k != "type"})


PARSE = [b for b in ALL if b.mode == "parse"]


@pytest.mark.parametrize("block", PARSE, ids=lambda b: b.id)
def test_parse_blocks_parse_with_each_tools_own_parser(block: Block):
    if block.lang == "python":
        return  # compiled above
    for argv in commands(block.text):
        assert argv[0] in readme_parse.TOOLS or readme_parse.lerobot_config(argv[0]) is not None, (
            f"{block.file}:{block.line}: {argv[0]} has no parser here; mark the block run or skip")
        readme_parse.parse(argv[0], argv[1:])


SIM_WORKFLOW = ROOT / "examples" / "sim_workflow.sh"
STOCK = ("lerobot-record", "lerobot-train", "lerobot-rollout", "lerobot-eval")
#: what examples/sim_workflow.sh adds to the README's commands, as the README says: sizes and tracking for a CPU
#: ($TRACKING_OFF: --wandb.enable=false or --trackio.enable=false, by the LeRobot version, which the script reads)
SCRIPT_ONLY = {"lerobot-train": {"--batch_size", "--save_freq", "--num_workers", "$TRACKING_OFF"}}


def script_commands(path: Path) -> list[list[str]]:
    """The stock commands of a bash script, each as argv with its variables at their defaults (`X="${X:-v}"`,
    plain `X="..."`, arrays `X=(...)` spliced where `"${X[@]}"` stands; one a command sets stays `$X`), `$1`
    absent (the default)."""
    text = path.read_text().replace("\\\n", " ")
    values: dict[str, list[str]] = {}
    for name, default in re.findall(r'(\w+)="\$\{(?:\1|1):-([^}]*)\}"', text):
        values[name] = [default]
    for name, value in re.findall(r'^(\w+)="([^"$]*(?:\$\w+[^"$]*)*)"\s*$', text, re.M):
        values.setdefault(name, [value])
    for name, items in re.findall(r"^(\w+)=\(([^)]*)\)", text, re.M):
        values[name] = shlex.split(items)

    def expand(word: str) -> list[str]:
        if re.fullmatch(r"\$\{\w+\[@\]\}", word):
            return values[word[2:-4]]
        if re.fullmatch(r"\$\w+", word) and word[1:] not in values:
            return [word]  # set by a command the script runs: kept as its name
        return [re.sub(r"\$\{?(\w+)\}?", lambda m: " ".join(expand(values[m[1]][0])), word)]

    found = []
    for line in text.splitlines():
        if line.split(" ", 1)[0] in STOCK:
            found.append([w for word in shlex.split(line, comments=True) for w in expand(word)])
    return found


def options(argv: list[str]) -> dict[str, str]:
    """--name=value options of a command, with a --config_path file's settings written out as options."""
    found: dict[str, str] = {}
    for arg in argv[1:]:
        name, _, value = arg.partition("=")
        if name == "--config_path":
            def flat(prefix: str, tree: object) -> None:
                if isinstance(tree, dict):
                    for key, sub in tree.items():
                        flat(f"{prefix}.{key}" if prefix else key, sub)
                else:
                    found[f"--{prefix}"] = str(tree)
            flat("", yaml.safe_load((ROOT / value).read_text()))
        else:
            found[name] = value
    return found


def test_the_readmes_stock_loop_is_what_examples_sim_workflow_runs():
    # the README's loop is parsed by each tool's parser (a parse block), and run through the script, on both
    # LeRobot versions (tests/e2e/test_stock_loop.py): the two hold the same commands with the same values
    block = next(b for b in ALL if b.file == "README.md" and "sim_workflow.sh runs these" in b.reason)
    readme = [argv for argv in commands(block.text) if argv[0] in STOCK]
    script = script_commands(SIM_WORKFLOW)
    assert [a[0] for a in readme] == [a[0] for a in script] == list(STOCK)
    for ours, theirs in zip(readme, script, strict=True):
        extra = SCRIPT_ONLY.get(ours[0], set())
        assert options(ours) == {k: v for k, v in options(theirs).items() if k not in extra}, ours[0]


RUN = [b for b in ALL if b.mode == "run"]


def _wrappers() -> str:
    return "".join(f'{tool}() {{ command {tool} "$@" {args}; }}\n' for tool, args in SHORTEN.items())


# slow: the blocks that run stock LeRobot scripts or generate a simulated dataset
SLOW_TOOLS = ("lerobot-", "spectrobot-sim-dataset")

# The console scripts a run block calls in this process, through their entry point (module, whether it reads
# sys.argv): a process of its own would import torch and LeRobot again (about 8 CPU seconds) for the same
# work. Each of them runs as an installed script in its own tests too (tests/cli, tests/e2e, the `recipe`).
# spectrobot-find is not here: it probes the machine's devices (openDAQ discovery, PortAudio, serial ports),
# which a test process should not hold; like any other command it runs as a process.
IN_PROCESS = {
    "spectrobot-view": ("spectrobot_lerobot.cli.view", False),
    "spectrobot-calibrate": ("spectrobot_lerobot.cli.calibrate", False),
    "spectrobot-render": ("spectrobot_lerobot.cli.render", False),
    "spectrobot-report": ("spectrobot_lerobot.cli.report", False),
    "spectrobot-sim-dataset": ("spectrobot_lerobot.cli.sim_dataset", False),
    "lerobot-record": ("lerobot.scripts.lerobot_record", True),
    "lerobot-train": ("lerobot.scripts.lerobot_train", True),
    "lerobot-rollout": ("lerobot.scripts.lerobot_rollout", True),
    "lerobot-eval": ("lerobot.scripts.lerobot_eval", True),
}


def simple(line: str) -> bool:
    """A command line that is only words: no expansion, glob, redirection, pipe or list outside quotes, so
    shlex splits it into exactly the argv bash would give."""
    quote, previous = None, " "
    for ch in line:
        if quote is None and ch == "#" and previous.isspace():
            return True  # a comment to the end of the line
        previous = ch
        if quote == "'":
            quote = None if ch == "'" else quote
        elif ch in "$`\\":
            return False
        elif quote == '"':
            quote = None if ch == '"' else quote
        elif ch in "'\"":
            quote = ch
        elif ch in "|&;<>()*?[~{}#":
            return False
    return quote is None


def _run_argv(argv: list[str], env: dict[str, str], cwd: Path) -> str:
    """Run one command of a run block, shortened as SHORTEN says; returns what went wrong ('' if nothing)."""
    tool, args = argv[0], [*argv[1:], *shlex.split(SHORTEN.get(argv[0], ""))]
    if tool in IN_PROCESS:
        from cli.conftest import run_in_process

        module, reads_argv = IN_PROCESS[tool]
        main = importlib.import_module(module).main
        done = run_in_process(main, *args, argv0=tool if reads_argv else None)
    elif tool == "python" and args[:1] == ["-c"] and len(args) == 2:
        exec(compile(args[1], f"<{tool} -c>", "exec"), {"__name__": "__main__"})  # noqa: S102 (the doc's code)
        return ""
    else:
        done = subprocess.run([tool, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=840)
    if done.returncode == 0:
        return ""
    return f"{shlex.join(argv)} failed ({done.returncode}):\n{done.stdout[-4000:]}\n{done.stderr[-6000:]}"


@pytest.mark.timeout(900)
@pytest.mark.parametrize("block", [pytest.param(b, marks=[pytest.mark.slow] * any(t in b.text for t in SLOW_TOOLS))
                                   for b in RUN], ids=lambda b: b.id)
def test_run_blocks_run_as_written(block: Block, tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setenv("PATH", f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.delenv("DISPLAY", raising=False)  # spectrobot-view writes its file instead of opening a window
    monkeypatch.chdir(tmp_path)
    (tmp_path / "configs").symlink_to(ROOT / "configs")  # the commands name the shipped configs
    env = dict(os.environ)
    lines = [line for line in block.text.replace("\\\n", " ").splitlines() if line.strip()]
    if block.lang == "bash" and all(simple(line) for line in lines):
        # word-only commands: each one's argv, the tools in this process (IN_PROCESS), the others as processes
        for argv in commands(block.text):
            failure = _run_argv(argv, env, tmp_path)
            assert not failure, f"{block.file}:{block.line}: {failure}"
        return
    if block.lang == "python":  # in this process too, in the block's folder
        exec(compile(block.text, f"{block.file}:{block.line}", "exec"), {"__name__": "__main__"})  # noqa: S102
        return
    argv = ["bash", "-c", "set -euo pipefail\n" + _wrappers() + block.text]
    done = subprocess.run(argv, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=840)
    assert done.returncode == 0, (
        f"{block.file}:{block.line} failed ({done.returncode}):\n{done.stdout[-4000:]}\n{done.stderr[-6000:]}")
