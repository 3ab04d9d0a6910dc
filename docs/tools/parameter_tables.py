"""Write the parameter tables of docs/scenario.md from the parameter dataclasses' metadata
(fmu_track/parameters.py, fmu_vehicle/parameters.py): ``python docs/tools/parameter_tables.py``.
tests/test_docs.py checks that the file holds what this writes."""
from __future__ import annotations

import re
from pathlib import Path

SCENARIO_MD = Path(__file__).resolve().parents[1] / "scenario.md"


def _value(default) -> str:
    if isinstance(default, bool):
        return "true" if default else "false"
    if default is None:
        return "see description"
    return f"{default:g}"


def table(entries: dict) -> str:
    """A Markdown table of {name: {default, unit, basis, allowed, description}}."""
    rows = ["| parameter | default | unit | basis | allowed | what it is |", "|---|---|---|---|---|---|"]
    for name, e in entries.items():
        rows.append(f"| `{name}` | {_value(e['default'])} | {e['unit'] or '–'} | {e['basis'] or '–'} | "
                    f"{e['allowed']} | {e['description']} |")
    return "\n".join(rows)


def tables() -> dict[str, str]:
    """The generated tables by marker name."""
    from fmu_track.parameters import parameter_table as track
    from fmu_vehicle.parameters import parameter_table as vehicle

    motion = {"speed", "x_start"}  # set from [run], not as parameters
    return {
        "track": table(track()),
        "car": table({k: v for k, v in vehicle("car").items() if k not in motion}),
        "train": table({k: v for k, v in vehicle("train").items() if k == "car_length"}),
        "moving-loads": table({k: v for k, v in vehicle("moving-loads").items() if k not in motion}),
    }


def fill(text: str) -> str:
    """``text`` with each ``<!-- table:NAME -->`` … ``<!-- end -->`` block regenerated."""
    for name, body in tables().items():
        text = re.sub(rf"(<!-- table:{re.escape(name)} -->\n)(?:[^<]*?\n)?(<!-- end -->)",
                      lambda m: m.group(1) + body + "\n" + m.group(2), text)
    return text


if __name__ == "__main__":
    SCENARIO_MD.write_text(fill(SCENARIO_MD.read_text()))
    print(f"wrote {SCENARIO_MD}")
