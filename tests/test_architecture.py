"""The layout's contracts (pyproject.toml [tool.importlinter], docs/architecture.md): they hold
on the source tree, and they fail on a planted upward import, an FMU package that reaches into
the orchestrator, and a circle, so the check can fail."""
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LINT = shutil.which("lint-imports") or str(Path(sys.executable).with_name("lint-imports"))
pytestmark = pytest.mark.skipif(not Path(LINT).exists(), reason="import-linter is not installed")


def lint(tree: Path) -> subprocess.CompletedProcess:
    return subprocess.run([LINT, str(tree / "pyproject.toml"), "--no-cache"], cwd=tree,
                          env={"PYTHONPATH": str(tree), "PATH": "/usr/bin:/bin"}, capture_output=True, text=True,
                          timeout=300)


@pytest.fixture
def tree(tmp_path):
    """A copy of the three packages' Python sources and the contracts."""
    for package in ("fmu_track", "fmu_vehicle", "orchestrator"):
        for source in (ROOT / package).rglob("*.py"):
            target = tmp_path / source.relative_to(ROOT)
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(source, target)
    shutil.copyfile(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    return tmp_path


def plant(tree: Path, module: str, line: str) -> None:
    path = tree / module
    path.write_text(path.read_text() + f"\n{line}\n")


def test_the_contracts_hold_on_the_source_tree(tree):
    done = lint(tree)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "3 kept, 0 broken" in done.stdout


@pytest.mark.parametrize("module, line, broken", [
    ("orchestrator/results/writer.py", "from orchestrator.run import run", "orchestrator.results is not allowed to import orchestrator.run"),
    ("orchestrator/coupling/schemes.py", "from orchestrator.scenario import Scenario", "orchestrator.coupling is not allowed to import orchestrator.scenario"),
    ("fmu_track/model.py", "import orchestrator.errors", "fmu_track is not allowed to import orchestrator"),
    ("fmu_vehicle/model.py", "import fmu_track.parameters", "fmu_vehicle is not allowed to import fmu_track"),
    ("orchestrator/excitation/spectra.py", "from orchestrator.excitation.blocks import BlockProfile", "- .spectra -> .blocks"),
])
def test_a_planted_import_breaks_a_contract_and_is_named(tree, module, line, broken):
    plant(tree, module, line)
    done = lint(tree)
    assert done.returncode == 1, done.stdout
    assert broken in " ".join(done.stdout.split()), done.stdout
