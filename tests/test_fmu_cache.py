"""The FMU cache survives what a killed build or a careless clean-up leaves behind."""
from __future__ import annotations

import zipfile


def test_a_cached_fmu_without_its_binary_is_rebuilt(tmp_path, monkeypatch, build):
    from orchestrator.fmus import build as fmu_build

    good = build("car")
    monkeypatch.setenv("VTIM_CACHE", str(tmp_path))
    folder = tmp_path / f"car-{fmu_build.source_digest('car', fmu_build._check_options('car', {}))}"
    folder.mkdir()
    with zipfile.ZipFile(good) as src, zipfile.ZipFile(folder / "car.fmu", "w") as out:
        for name in src.namelist():
            if not name.startswith("binaries/"):  # the binary gone, the rest intact
                out.writestr(name, src.read(name))
    rebuilt = fmu_build.ensure_built("car")
    assert rebuilt == folder / "car.fmu"
    with zipfile.ZipFile(rebuilt) as z:
        assert any(n.startswith("binaries/") for n in z.namelist())
