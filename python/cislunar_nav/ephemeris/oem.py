"""Trajectories as CCSDS Orbit Ephemeris Messages (OEM 2.0, keyword-value notation; CCSDS
502.0-B-3, 2023), the exchange format that GMAT, Orekit, FreeFlyer and SPICE's tools read.

`write_oem` writes one segment of states (km, km/s) with the header that makes it readable
elsewhere: ``REF_FRAME`` (``ICRF`` for the inertial frame of the ephemeris model), ``CENTER_NAME``
(``EARTH-MOON BARYCENTER``, ``EARTH`` or ``MOON``), ``TIME_SYSTEM`` (``TDB``), the span and the
states ``EPOCH X Y Z X_DOT Y_DOT Z_DOT``. `read_oem` reads such a file back (one or more
segments, comments skipped). States are written with 17 significant digits, which keeps float64
states exactly (the round-trip test checks it bit for bit), and epochs to the nanosecond.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from .._core import InputError
from .model import _J2000, tdb_seconds

#: Centre names of the CCSDS SANA registry for the views of the ephemeris model.
CENTERS = {"barycentre": "EARTH-MOON BARYCENTER", "earth": "EARTH", "moon": "MOON"}


@dataclass(frozen=True)
class OemData:
    """One OEM segment.

    Attributes
    ----------
    epochs_tdb : ndarray, shape (n,)
        Epochs, TDB seconds past J2000 (or the file's time system, see `time_system`).
    states_km : ndarray, shape (n, 6)
        Position (km) and velocity (km/s).
    object_name, object_id, center_name, ref_frame, time_system : str
        The segment's metadata.
    comments : list of str
        The file's COMMENT lines.
    """

    epochs_tdb: np.ndarray
    states_km: np.ndarray
    object_name: str = "SPACECRAFT"
    object_id: str = "SPACECRAFT"
    center_name: str = "EARTH-MOON BARYCENTER"
    ref_frame: str = "ICRF"
    time_system: str = "TDB"
    comments: list[str] = field(default_factory=list)


def _iso(et: float) -> str:
    ns = int(round(et * 1e9))
    t = _J2000 + np.timedelta64(ns, "ns")
    return str(t)


def write_oem(
    path: str | Path,
    epochs_tdb: ArrayLike,
    states_km: ArrayLike,
    *,
    center: str = "barycentre",
    object_name: str = "SPACECRAFT",
    object_id: str = "SPACECRAFT",
    originator: str = "cislunar_nav",
    comments: tuple[str, ...] = (),
) -> Path:
    """Write states as a CCSDS OEM (KVN), ICRF axes, TDB.

    Parameters
    ----------
    path : str or Path
        The file to write.
    epochs_tdb : array_like, shape (n,)
        Increasing epochs, TDB seconds past J2000 (`Ephemeris.et` gives them).
    states_km : array_like, shape (n, 6)
        Position (km) and velocity (km/s) about `center`, ICRF axes.
    center : {"barycentre", "earth", "moon"}
        The origin of the states.
    object_name, object_id, originator : str
        Metadata.
    comments : tuple of str
        COMMENT lines for the header.

    Returns
    -------
    Path
        The written file.
    """
    et = np.asarray(epochs_tdb, dtype=float).reshape(-1)
    x = np.asarray(states_km, dtype=float)
    if x.shape != (et.size, 6):
        raise InputError(f"states_km must have shape ({et.size}, 6), got {x.shape}")
    if et.size == 0 or not np.all(np.isfinite(et)) or not np.all(np.isfinite(x)):
        raise InputError("write_oem needs at least one finite epoch and finite states")
    if np.any(np.diff(et) <= 0):
        raise InputError("epochs_tdb must be increasing")
    if center not in CENTERS:
        raise InputError(f"center must be one of {sorted(CENTERS)}, got {center!r}")
    for name, v in (("object_name", object_name), ("object_id", object_id)):
        if not v or "\n" in v:
            raise InputError(f"{name} must be a non-empty single line, got {v!r}")
    lines = [
        "CCSDS_OEM_VERS = 2.0",
        f"CREATION_DATE = {str(np.datetime64('now', 's'))}",
        f"ORIGINATOR = {originator}",
        "",
        "META_START",
        f"OBJECT_NAME = {object_name}",
        f"OBJECT_ID = {object_id}",
        f"CENTER_NAME = {CENTERS[center]}",
        "REF_FRAME = ICRF",
        "TIME_SYSTEM = TDB",
        f"START_TIME = {_iso(et[0])}",
        f"STOP_TIME = {_iso(et[-1])}",
        "META_STOP",
        "",
    ]
    lines += [f"COMMENT {c}" for c in comments]
    for t, row in zip(et, x, strict=True):
        lines.append(_iso(t) + " " + " ".join(f"{v:.16e}" for v in row))
    p = Path(path)
    p.write_text("\n".join(lines) + "\n", encoding="ascii")
    return p


_KV = re.compile(r"^\s*([A-Z_]+)\s*=\s*(.*?)\s*$")


def read_oem(path: str | Path) -> list[OemData]:
    """Read the segments of a CCSDS OEM (KVN) file.

    Parameters
    ----------
    path : str or Path
        The file.

    Returns
    -------
    list of OemData
        One entry per segment, epochs in seconds past J2000 of the file's time system.
    """
    segments: list[OemData] = []
    meta: dict[str, str] = {}
    comments: list[str] = []
    epochs: list[float] = []
    rows: list[list[float]] = []
    in_meta = False

    def close() -> None:
        if meta:
            segments.append(
                OemData(
                    epochs_tdb=np.array(epochs, dtype=float),
                    states_km=np.array(rows, dtype=float).reshape(-1, 6),
                    object_name=meta.get("OBJECT_NAME", ""),
                    object_id=meta.get("OBJECT_ID", ""),
                    center_name=meta.get("CENTER_NAME", ""),
                    ref_frame=meta.get("REF_FRAME", ""),
                    time_system=meta.get("TIME_SYSTEM", ""),
                    comments=list(comments),
                )
            )

    for n, raw in enumerate(Path(path).read_text(encoding="ascii").splitlines(), 1):
        line = raw.strip()
        if not line:
            continue
        if line.startswith("COMMENT"):
            comments.append(line[7:].strip())
        elif line == "META_START":
            close()
            meta, epochs, rows, in_meta = {}, [], [], True
        elif line == "META_STOP":
            in_meta = False
        elif in_meta or _KV.match(line):
            m = _KV.match(line)
            if m is None:
                raise InputError(f"{path}:{n}: expected KEY = VALUE, got {line!r}")
            if in_meta:
                meta[m.group(1)] = m.group(2)
        elif meta:
            parts = line.split()
            if len(parts) not in (7, 10):
                raise InputError(f"{path}:{n}: a state line needs an epoch and 6 (or 9) numbers")
            epochs.append(tdb_seconds(parts[0]))
            rows.append([float(v) for v in parts[1:7]])
    close()
    if not segments:
        raise InputError(f"{path}: no OEM segment (META_START … META_STOP) found")
    return segments
