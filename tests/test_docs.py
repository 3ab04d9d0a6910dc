"""The README and docs/ cannot rot (issue 26): every relative link points to a file the
repository has (but the two documents being written elsewhere), the parameter tables are what
the parameter metadata writes, every scenario key is documented, every `vtim` command in a
shell snippet parses and its scenario or study file checks, and every Python snippet runs."""
from __future__ import annotations

import re
import runpy
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
PENDING: set[str] = set()  # documents linked before they exist (none now)
NOT_RUN = "not run by the docs test"  # a snippet's first line says so when it needs what a test lacks


def snippets(languages: tuple[str, ...]):
    """(document, first line number, code) of every fenced block in one of ``languages``."""
    for doc in DOCS:
        text = doc.read_text()
        for m in re.finditer(r"^```(\w+)\n(.*?)^```$", text, flags=re.S | re.M):
            if m.group(1) in languages:
                yield doc.relative_to(ROOT).as_posix(), text[:m.start()].count("\n") + 1, m.group(2)


def test_every_link_points_to_a_file_the_repository_has():
    missing = []
    for doc in DOCS:
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", doc.read_text()):
            if re.match(r"\w+://", target):
                continue
            path = (doc.parent / target).resolve()
            if not path.exists() and path.relative_to(ROOT).as_posix() not in PENDING:
                missing.append(f"{doc.name}: {target}")
    assert missing == []
    assert not any("MODEL.md" in doc.read_text() or "shared/INTERFACE" in doc.read_text() for doc in DOCS)


def test_the_readme_leads_and_stays_short():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 300
    assert "docs/figures/model/model.png" in text and "docs/figures/paper-fig8/" in text
    quick = text.split("## Quick start", 1)[1].split("```bash\n", 1)[1].split("```", 1)[0]
    assert [line.split()[-1] for line in quick.splitlines() if "&&" in line][:1] and len(quick.splitlines()) == 2


def test_the_parameter_tables_are_the_metadata():
    tool = runpy.run_path(str(ROOT / "docs" / "tools" / "parameter_tables.py"))
    text = tool["SCENARIO_MD"].read_text()
    assert tool["fill"](text) == text, "run: python docs/tools/parameter_tables.py"
    for body in tool["tables"]().values():
        assert body in text


def test_every_scenario_key_is_documented():
    from orchestrator.scenario import _IRREGULARITY_KEYS, _SECTIONS

    text = (ROOT / "docs" / "scenario.md").read_text()
    for section, keys in _SECTIONS.items():
        for key in keys or ():
            assert f"`{section}.{key}`" in text or f"{section}.{key}" in text, f"{section}.{key}"
    for kind, keys in _IRREGULARITY_KEYS.items():
        for key in keys:
            assert key in text, f"irregularity.{key} ({kind})"


def _vtim_lines():
    for doc, line, code in snippets(("bash", "sh")):
        for offset, raw in enumerate(code.splitlines()):
            command = raw.split(" #")[0].strip()
            if command.startswith("vtim "):
                yield pytest.param(command, id=f"{doc}:{line + 1 + offset}")


@pytest.mark.parametrize("command", list(_vtim_lines()))
def test_a_vtim_command_of_the_docs_parses_and_its_input_checks(command, monkeypatch):
    """Parsed by vtim's own parser; a run's scenario (file and --set) and a study's file are
    checked as before a run; nothing is run (the runs are what the other tests check)."""
    from orchestrator.cli import _parser, _scenario

    monkeypatch.chdir(ROOT)
    argv = shlex.split(command)[1:]
    if argv == ["--version"] or "--help" in argv:
        return
    args = _parser(argv[0]).parse_args(argv)
    if args.command == "run" and not args.resume:
        if args.scenario is None or Path(args.scenario).exists():
            _scenario(args.scenario, args.settings)
    if args.command == "study" and Path(args.study).exists():
        from orchestrator.study.spec import load

        assert load(args.study, check_cases=False).cases


@pytest.mark.parametrize("doc, line, code", [pytest.param(*s, id=f"{s[0]}:{s[1]}") for s in snippets(("python",))])
def test_a_python_snippet_of_the_docs_runs(doc, line, code):
    if NOT_RUN in code.splitlines()[0]:
        pytest.skip(code.splitlines()[0])
    done = subprocess.run([sys.executable, "-c", code + "\nimport os, sys; sys.stdout.flush(); os._exit(0)\n"],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr


def test_the_python_lines_of_the_readmes_shell_snippets_run():
    for doc, _, code in snippets(("bash",)):
        for raw in code.splitlines():
            if raw.startswith("python -c "):
                done = subprocess.run(shlex.split(raw), cwd=ROOT, capture_output=True, text=True, timeout=300)
                assert done.returncode == 0, (doc, raw, done.stderr)
