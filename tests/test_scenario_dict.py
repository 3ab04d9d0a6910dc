"""``Scenario.to_dict`` is the inverse of ``scenario.from_dict``, also through a TOML file."""
from __future__ import annotations

from dataclasses import fields

import pytest
import tomli_w

from orchestrator.scenario import Scenario, from_dict, from_toml


def varied(tmp_path) -> list[Scenario]:
    """Scenarios that between them set every field to something other than its default."""
    record = tmp_path / "rail.txt"
    record.write_text("".join(f"{x} 0.0\n" for x in range(-60, 400)))
    fmu = tmp_path / "my-vehicle.fmu"
    fmu.write_bytes(b"")  # from_dict only takes the path; the run opens it
    return [
        Scenario(vehicle="train", vehicle_build={"n_cars": 2}, vehicle_parameters={"M_c": 40000.0},
                 track_parameters={"pad_stiffness": 6e7, "continuous_slab": False}, speed_m_s=80.0,
                 distance_m=250.5, dt_s=2e-4, x_start_m=12.5, coupling="jacobi", extrapolate=True,
                 irregularity={"type": "harmonic", "amplitude_m": 1e-3, "wavelength_m": 20.0, "phase": 0.5},
                 output_every=10, statistics_from_m=30.0, plots=False, wheel_radius_m=0.45,
                 contact_law="paper-eq14", rail_head_radius_m=0.25, max_steps=20_000, fmus="native", fmi=3),
        Scenario(vehicle=str(fmu), track="track-contact", speed_m_s=0.0, duration_s=0.5, mode="fixed-point",
                 irregularity={"type": "dip", "depth_m": 2e-3, "length_m": 5.0, "position_m": 10.0},
                 statistics_from_m=0.0),
        Scenario(irregularity={"type": "file", "path": str(record), "x_unit": "m", "r_unit": "mm"}, distance_m=100.0),
        Scenario(irregularity={"type": "psd", "psd": ["china-ballastless"], "seed": 7, "band_m": [[2.0, 50.0]]}),
        Scenario(irregularity={"type": "none"}, coupling="monolithic"),
    ]


def test_every_field_is_varied_by_some_scenario(tmp_path):
    default = Scenario()
    unvaried = [f.name for f in fields(Scenario)
                if all(getattr(s, f.name) == getattr(default, f.name) for s in varied(tmp_path))]
    assert unvaried == []  # else the round trip below would not cover that field


@pytest.mark.parametrize("index", [None, 0, 1, 2, 3, 4])
def test_to_dict_is_the_inverse_of_from_dict(tmp_path, index):
    scenario = Scenario() if index is None else varied(tmp_path)[index]
    sections = scenario.to_dict()
    assert from_dict(sections) == scenario
    path = tmp_path / "scenario.toml"
    path.write_text(tomli_w.dumps(sections))  # and through a file, as a study's case or vtim tipm writes it
    assert from_toml(path) == scenario


def test_to_dict_writes_the_keys_a_hand_writer_dropped():
    sections = Scenario(contact_law="paper-eq14", statistics_from_m=120.0).to_dict()
    assert sections["contact"]["law"] == "paper-eq14" and sections["output"]["statistics_from_m"] == 120.0
    assert "duration_s" not in sections["run"] and "speed_kmh" not in sections["run"]
