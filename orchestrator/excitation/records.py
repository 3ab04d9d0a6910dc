"""Measured records: profile files of two columns x, r with their units (:func:`read_profile`,
:func:`write_profile`)."""
from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from ..errors import IrregularityError, ProfileFormatError
from .profiles import IrregularityProfile

_X_UNITS = {"m": 1.0, "km": 1e3, "mm": 1e-3}
_R_UNITS = {"mm": 1e-3, "m": 1.0}
_HEADER_TAG = "vtim irregularity profile"
_SPLIT = re.compile(r"\s*,\s*|\s+")


def _unit(kind: str, given: str | None, from_header: str | None, table: dict, default: str,
          path: Path) -> float:
    if given is not None and given not in table:
        raise IrregularityError(f"`{kind}` must be one of {', '.join(table)}, got {given!r}")
    if given is not None and from_header is not None and given != from_header:
        raise ProfileFormatError(
            f"{path}: `{kind}`={given!r} contradicts the file header, which says {from_header!r}")
    return table[given or from_header or default]


def read_profile(path, *, x_unit: str | None = None, r_unit: str | None = None) -> IrregularityProfile:
    """Read a measured (or written) profile: two columns x, r per line.

    Columns are separated by whitespace or a comma; '#' starts a comment; blank lines are
    skipped. Units: x in ``x_unit`` (m, km, mm; default m), r in ``r_unit`` (mm or m; default
    mm), unless the file has a header written by :func:`write_profile`, whose units and
    metadata are used (an explicit unit that contradicts it is an error). Errors
    (:class:`ProfileFormatError`) name the file and line: a non-numeric field, NaN/inf, a
    wrong number of columns, x not strictly increasing, fewer than two points.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ProfileFormatError(f"{path}: cannot read the profile file ({exc.strerror})") from None
    header: dict[str, tuple[str, int]] = {}
    is_vtim = False
    xs, rs = [], []
    last_x, last_line = -math.inf, 0
    for lineno, raw in enumerate(text.splitlines(), start=1):
        body, _, comment = raw.partition("#")
        if comment and not xs:
            c = comment.strip()
            if c == _HEADER_TAG:
                is_vtim = True
            elif is_vtim and ":" in c:
                key, _, value = c.partition(":")
                header[key.strip()] = (value.strip(), lineno)
        body = body.strip()
        if not body:
            continue
        fields = _SPLIT.split(body)
        if len(fields) != 2 or any(f == "" for f in fields):
            raise ProfileFormatError(
                f"{path}, line {lineno}: expected 2 columns (x, r), found {len(fields)}: {raw.strip()!r}")
        try:
            x, r = float(fields[0]), float(fields[1])
        except ValueError:
            raise ProfileFormatError(
                f"{path}, line {lineno}: non-numeric value in {raw.strip()!r}") from None
        if not (math.isfinite(x) and math.isfinite(r)):
            raise ProfileFormatError(f"{path}, line {lineno}: NaN or inf in {raw.strip()!r}")
        if x <= last_x:
            raise ProfileFormatError(
                f"{path}, line {lineno}: x={x!r} is not greater than x={last_x!r} on line "
                f"{last_line}; x must be strictly increasing")
        last_x, last_line = x, lineno
        xs.append(x)
        rs.append(r)
    if len(xs) < 2:
        raise ProfileFormatError(f"{path}: need at least 2 data lines, found {len(xs)}")

    def meta(key, convert):
        if key not in header or header[key][0] in ("", "None"):
            return None
        value, lineno = header[key]
        try:
            return convert(value)
        except ValueError:
            raise ProfileFormatError(f"{path}, line {lineno}: bad header value {key}: {value!r}") from None

    fx = _unit("x_unit", x_unit, meta("x_unit", str), _X_UNITS, "m", path)
    fr = _unit("r_unit", r_unit, meta("r_unit", str), _R_UNITS, "mm", path)
    band = meta("band_m", lambda v: tuple(float(b) for b in v.split()))
    if band is not None and len(band) != 2:
        raise ProfileFormatError(f"{path}, line {header['band_m'][1]}: band_m needs 2 values")
    return IrregularityProfile(
        x=np.array(xs) * fx, r=np.array(rs) * fr, psd=meta("psd", str), seed=meta("seed", int),
        band=band, source=meta("source", str) or str(path))


def write_profile(profile: IrregularityProfile, path, *, r_unit: str = "mm") -> Path:
    """Write ``profile`` as text that :func:`read_profile` reads back (x in m, r in ``r_unit``).

    The header comment states the units (r in mm by default), the sign convention and the
    metadata; values are written with 17 significant digits, so a round trip is exact up to the
    unit conversion.
    """
    if r_unit not in _R_UNITS:
        raise IrregularityError(f"`r_unit` must be one of {', '.join(_R_UNITS)}, got {r_unit!r}")
    path = Path(path)
    band = "None" if profile.band is None else f"{profile.band[0]!r} {profile.band[1]!r}"
    header = "\n".join([
        _HEADER_TAG,
        f"columns: x [m], r [{r_unit}] (r positive downward, a dip)",
        "x_unit: m",
        f"r_unit: {r_unit}",
        f"psd: {profile.psd}",
        f"seed: {profile.seed}",
        f"band_m: {band}",
        f"source: {profile.source}".replace("\n", " "),
    ])
    data = np.column_stack([profile.x, profile.r / _R_UNITS[r_unit]])
    np.savetxt(path, data, fmt="%.17g", header=header, comments="# ")
    return path


NATIVE_RECORD_MAGIC = b"VTIMREC1"


def native_record_bytes(x, r) -> bytes:
    """A record r(x) (both in m) in the binary format a native track-with-contact FMU reads from
    its resources (fmu_track/native/README, read by fmu_track/native/record.c): the magic
    ``VTIMREC1``, int64 n, then n float64 x and n float64 r, little-endian. Exact: the doubles as
    they are."""
    x = np.asarray(x, dtype=float)
    r = np.asarray(r, dtype=float)
    if x.ndim != 1 or x.shape != r.shape or x.size < 2:
        raise IrregularityError(f"a native record needs x and r of one length >= 2, got shapes {x.shape} and {r.shape}")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(r)) and np.all(np.diff(x) > 0)):
        raise IrregularityError("a native record needs finite r and strictly increasing finite x")
    return NATIVE_RECORD_MAGIC + np.array([x.size], dtype="<i8").tobytes() + x.astype("<f8").tobytes() + r.astype("<f8").tobytes()


def write_native_record(x, r, path) -> Path:
    """:func:`native_record_bytes` written to ``path``, through a temporary file moved into place,
    so a failed write leaves nothing."""
    data = native_record_bytes(x, r)
    path = Path(path)
    partial = path.with_name(f".{path.name}.partial")
    try:
        partial.write_bytes(data)
        partial.replace(path)
    finally:
        partial.unlink(missing_ok=True)
    return path
