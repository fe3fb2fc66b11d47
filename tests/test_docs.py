"""The README's commands and examples work as written; the generated documents match the committed results."""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path, PurePosixPath

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()


def _blocks(text: str, lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", text, flags=re.S)


def _commands(text: str) -> list[list[str]]:
    """Every shell command of the text's ```bash blocks, in order: lines split at '&&', comments dropped."""
    out = []
    for block in _blocks(text, "bash"):
        for line in block.splitlines():
            words = shlex.split(line, comments=True)
            cmd: list[str] = []
            for w in [*words, "&&"]:
                if w == "&&":
                    if cmd:
                        out.append(cmd)
                    cmd = []
                else:
                    cmd.append(w)
    return out


def _ci_test_command() -> str:
    """The line of .ci/run that sets up the venv and runs the default test suite."""
    (line,) = [ln for ln in (ROOT / ".ci" / "run").read_text().splitlines() if "pytest" in ln and "not slow" in ln]
    return line.strip()


def _section(path: Path, name: str) -> str:
    """The body of one [section] of a TOML file (enough for the flat tables of pyproject.toml)."""
    text = path.read_text()
    start = text.index(f"[{name}]\n") + len(name) + 3
    end = text.find("\n[", start)
    return text[start : end if end >= 0 else None]


def _folder(path: str) -> PurePosixPath:
    return PurePosixPath(path.rstrip("/") or ".")


def check_commands(text: str) -> list[str]:
    """Problems with the shell commands of a README, run in order on a fresh clone; [] if none.

    Each ``swarm-env`` command must parse with the real parser (so every flag exists and every value
    is accepted); the folders the commands write (``--out``, or the parser's default) must be
    distinct and not nested, so no command resumes or refuses another's output; a folder a command
    reads (``plot DIR``, ``--policy NAME=DIR``) must have been written by an earlier command;
    ``pip install`` names only extras that exist; the test command is .ci/run's, verbatim.
    """
    from swarm_env.cli import build_parser

    extras = set(re.findall(r"^(\w+) = \[", _section(ROOT / "pyproject.toml", "project.optional-dependencies"), flags=re.M))
    ci_tests = _commands(f"```bash\n{_ci_test_command()}\n```")[-1]
    problems: list[str] = []
    written: dict[PurePosixPath, str] = {}
    seeded: set[PurePosixPath] = set()  # folders of train --seeds: their seedN/ sub-folders are runs
    for cmd in _commands(text):
        shown = shlex.join(cmd)
        if cmd[0] == "swarm-env":
            try:
                args = build_parser().parse_args(cmd[1:])
            except SystemExit:
                problems.append(f"{shown}: the parser refuses it")
                continue
            reads = [*getattr(args, "results", [])] if args.command == "plot" else []
            for spec in getattr(args, "policy", None) or []:
                value = spec.partition("=")[2]
                if value and not value.endswith(".zip"):
                    reads.append(value)
            for folder in map(_folder, reads):  # a run folder, or one of the seed folders a train --seeds wrote
                if folder not in written and folder.parent not in seeded:
                    problems.append(f"{shown}: reads {folder}, which no earlier command writes")
            if args.command == "plot":
                continue
            out = args.out if args.out is not None else f"runs/{args.task}-{args.algo}{'' if args.residual else '-plain'}"
            folder = _folder(out)
            for other, by in written.items():
                if folder == other or folder in other.parents or other in folder.parents:
                    problems.append(f"{shown}: writes {folder}, and so does (or holds it) `{by}`")
            written[folder] = shown
            if args.command == "train" and args.seeds:
                seeded.add(folder)
        elif cmd[:2] == ["pip", "install"]:
            if "-c" in cmd and not (ROOT / cmd[cmd.index("-c") + 1]).exists():
                problems.append(f"{shown}: no constraints file")
            for word in cmd:
                m = re.fullmatch(r"\.\[(.*)\]", word)
                if m and not set(m.group(1).split(",")) <= extras:
                    problems.append(f"{shown}: unknown extra(s) {set(m.group(1).split(',')) - extras}")
        elif cmd[:3] == ["python", "-m", "pytest"]:
            if cmd != ci_tests:
                problems.append(f"{shown}: not the test command of .ci/run")
        elif cmd[:3] == ["python3", "-m", "venv"] or cmd == [".", ".venv/bin/activate"]:
            pass
        else:
            problems.append(f"{shown}: tests/test_docs.py has no check for this command")
    return problems


def test_readme_shell_commands_run_in_order_on_a_fresh_clone():
    assert len(_commands(README)) >= 10
    assert check_commands(README) == []


def test_the_command_check_catches_the_mistakes_it_is_for():
    bad = """```bash
swarm-env sweep --quick --out results/
swarm-env sweep --set m=0.5
swarm-env reproduce --quick --out reproduction/
swarm-env reproduce --out reproduction/
swarm-env sweep --quick --no-such-flag
swarm-env plot results/paper
swarm-env evaluate --policy ppo=runs/missing base
pip install -c constraints.txt -e ".[fast,nope]"
python -m pytest -q
make all
```
"""
    problems = "\n".join(check_commands(bad))
    assert "swarm-env sweep --set m=0.5: writes results" in problems  # the default --out results/ again
    assert "swarm-env reproduce --out reproduction/: writes reproduction" in problems
    assert "--no-such-flag: the parser refuses it" in problems
    assert "reads results/paper" in problems
    assert "reads runs/missing" in problems
    assert "unknown extra(s) {'nope'}" in problems
    assert "not the test command of .ci/run" in problems
    assert "no check for this command" in problems


def test_readme_test_command_is_the_one_ci_runs():
    lines = [ln.strip() for b in _blocks(README, "bash") for ln in b.splitlines() if "pytest" in ln]
    assert lines == [_ci_test_command()]


def test_readme_is_a_short_page_whose_links_exist():
    assert len(README.splitlines()) <= 220
    for target in re.findall(r"\]\(([^)#]+)\)", README):
        if not target.startswith("http"):
            assert (ROOT / target).exists(), f"README links to {target}, which does not exist"


def test_readme_python_examples_run(tmp_path):
    """Every ```python block of the README runs as written (the RL one with a tiny budget)."""
    blocks = _blocks(README, "python")
    assert len(blocks) >= 4
    assert any("TrainConfig" in b for b in blocks)
    train = 'timesteps=200_000, out="runs/readme"'
    assert sum(train in b for b in blocks) == 1  # else the block below would train for real, into the clone
    for i, block in enumerate(blocks):
        code = block.replace(train, 'timesteps=2000, num_swarms=1, max_episode_steps=30, out=str(tmp / "run"), progress=False')
        code = code.replace("episodes=4)", "episodes=1, max_episode_steps=30)")
        namespace = {"tmp": tmp_path / str(i)}
        exec(compile(code, "README.md", "exec"), namespace)


def test_safety_doc_python_example_runs_and_prints_the_law(capsys):
    """docs/safety.md's example prints what its comment says: r_s + 2 v / gamma = 1.6 m for v = 0.4, gamma = 1."""
    (block,) = _blocks((ROOT / "docs" / "safety.md").read_text(), "python")
    exec(compile(block, "docs/safety.md", "exec"), {})
    assert capsys.readouterr().out.strip() == "1.6"


def test_module_map_names_every_module():
    text = (ROOT / "docs" / "development.md").read_text()
    pkg = ROOT / "swarm_env"
    names = [p for p in pkg.iterdir() if (p.suffix == ".py" and p.name != "__init__.py") or (p / "__init__.py").exists()]
    missing = [p.name for p in names if f"`swarm_env/{p.name}{'/' if p.is_dir() else ''}`" not in text]
    assert not missing, f"docs/development.md's module map lacks {missing}"


def test_make_picture_draws_the_gap_task(tmp_path):
    sys.path.insert(0, str(ROOT / "docs"))
    try:
        import make_picture
    finally:
        sys.path.pop(0)
    summary = make_picture.main(["--max-steps", "20", "--frames", "2", "--out", str(tmp_path / "gap.png")])
    assert summary["frames"] == 3  # the reset, step 10 and step 20
    assert summary["min_distance"] >= 0.8 - 1e-6
    from PIL import Image

    width, height = Image.open(tmp_path / "gap.png").size
    assert width == 2 * height


def test_sampled_cbf_doc_is_generated_from_the_committed_results():
    r = subprocess.run([sys.executable, str(ROOT / "docs" / "make_sampled_cbf.py"), "--check"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_rl_doc_is_generated_from_the_committed_results():
    if not (ROOT / "docs" / "results" / "rl" / "evaluation" / "summary.csv").exists():
        pytest.fail("docs/results/rl is missing its results")
    r = subprocess.run([sys.executable, str(ROOT / "docs" / "make_rl.py"), "--check"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
