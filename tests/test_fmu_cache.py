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


def test_a_cached_fmu_that_differs_from_its_recorded_hash_is_rebuilt(tmp_path, monkeypatch, build):
    """A truncated binary in a cached FMU (which would crash the loader with a bus error) is
    found by the content hash recorded at build, and the FMU is built again."""
    import shutil

    from orchestrator.fmus import build as fmu_build

    good = build("car")
    monkeypatch.setenv("VTIM_CACHE", str(tmp_path))
    folder = tmp_path / f"car-{fmu_build.source_digest('car', fmu_build._check_options('car', {}))}"
    folder.mkdir()
    shutil.copyfile(good, folder / "car.fmu")
    (folder / "car.fmu.sha256").write_text(fmu_build.content_digest(good))
    assert fmu_build._verified(folder / "car.fmu")  # a faithful copy is taken as it is
    with zipfile.ZipFile(good) as src, zipfile.ZipFile(folder / "car.fmu", "w") as out:
        for name in src.namelist():
            data = src.read(name)
            out.writestr(name, data[:len(data) // 2] if name.startswith("binaries/") else data)  # binary cut in half
    assert not fmu_build._verified(folder / "car.fmu")
    rebuilt = fmu_build.ensure_built("car")
    assert fmu_build._verified(rebuilt)
    with zipfile.ZipFile(rebuilt) as z, zipfile.ZipFile(good) as g:
        binaries = [n for n in g.namelist() if n.startswith("binaries/")]
        assert binaries and all(z.read(n) == g.read(n) for n in binaries)  # the whole binary again


def test_build_options_beyond_their_limits_are_refused_naming_the_limit():
    import pytest

    from orchestrator.errors import BuildError
    from orchestrator.fmus.build import LIMITS, _check_options

    for name, key in (("track", "n_contacts"), ("train", "n_cars"), ("moving-loads", "n_loads"),
                      ("track", "compliance_reach"), ("train", "compliance_reach")):
        least, most = LIMITS[key]
        assert _check_options(name, {key: least})[key] == least and _check_options(name, {key: most})[key] == most
        for bad in (least - 1, most + 1):
            with pytest.raises(BuildError, match=rf"build option {key} = {bad} of FMU '{name}' is not allowed: "
                                                 rf"must be a whole number from {least} to {most}"):
                _check_options(name, {key: bad})


def test_an_unusable_cache_is_one_line_naming_it(tmp_path, monkeypatch):
    import pytest

    from orchestrator.errors import HostEnvironmentError
    from orchestrator.fmus import build as fmu_build

    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("VTIM_CACHE", str(blocker))
    with pytest.raises(HostEnvironmentError, match=f"the FMU cache {blocker} cannot be used .*set VTIM_CACHE"):
        fmu_build.ensure_built("car")
