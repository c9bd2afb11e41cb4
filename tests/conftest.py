"""Shared test fixtures."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO_ROOT.parent / "shared" / "data"
FIXTURES = Path(__file__).resolve().parent / "data"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """Path of ``../shared/data``; the test is skipped when the folder is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip("../shared/data is absent")
    return SHARED_DATA


@pytest.fixture(scope="session")
def fixtures() -> Path:
    """Path of the repository's own small test fixtures (tests/data)."""
    return FIXTURES


_SPIRENT_SAT_TYPES = {
    "GPS": "G",
    "GLONASS": "R",
    "GALILEO": "E",
    "BeiDou": "C",
    "Quasi-Zenith": "J",
    "IRNSS": "I",
}


def read_spirent_sat_data(path: Path) -> dict:
    """Columns of a Spirent ``sat_data_V1A1.csv`` (5 preamble lines, then a header row).

    ``t_rx_gps_s`` is the receive time: the second preamble line's ``GPS Time`` (GPS seconds of
    ``Time_ms`` = 0, i.e. 09:59:00 for a scenario whose first output is 10:00:00) + Time_ms/1000.
    Satellite positions (``pos``) are at the transmit time in the ECEF frame of reception.
    """
    import csv

    import numpy as np

    from tightnav.constants import C_MPS

    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    t0 = float(rows[1][rows[0].index("GPS Time")])
    col = {h.strip(): i for i, h in enumerate(rows[4])}
    data = [r for r in rows[5:] if r]

    def f(name: str) -> np.ndarray:
        return np.array([float(r[col[name]]) for r in data])

    sat = np.array(
        [_SPIRENT_SAT_TYPES[r[col["Sat_type"]]] + f"{int(r[col['Sat_ID']]):02d}" for r in data]
    )
    return {
        "sat": sat,
        "t_rx_gps_s": t0 + f("Time_ms") / 1000.0,
        "pos": np.stack([f("Sat_Pos_X"), f("Sat_Pos_Y"), f("Sat_Pos_Z")], axis=1),
        "vel": np.stack([f("Sat_Vel_X"), f("Sat_Vel_Y"), f("Sat_Vel_Z")], axis=1),
        "az": f("Azimuth"),
        "el": f("Elevation"),
        "range": f("Range"),
        "range_rate": f("Range_rate"),
        "pr_a": f("P-Range Group A"),
        "prn": f("Sat_PRN"),
        "iono_a_m": f("Iono_delay Group A") * C_MPS,
        "tropo_m": f("Tropo_delay") * C_MPS,
    }


@pytest.fixture(scope="session")
def spirent_sat_data(shared_data: Path):
    """Loader of the Spirent static scenario's satellite truth: ``spirent_sat_data(folder)``
    with ``folder`` one of ``Iono-none_tropo-none`` / ``Iono-Klob_tropo-Saast`` (cached)."""
    cache: dict[str, dict] = {}

    def load(folder: str) -> dict:
        if folder not in cache:
            cache[folder] = read_spirent_sat_data(
                shared_data / "spirent-static-4h" / folder / "sat_data_V1A1.csv"
            )
        return cache[folder]

    return load
