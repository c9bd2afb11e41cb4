from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from tightnav.frames import geodetic_to_ecef
from tightnav.io.export import write_geojson, write_kml
from tightnav.io.solution import Solution


def _sol() -> Solution:
    lat = np.radians(48.78 + 1e-4 * np.arange(5))
    r = geodetic_to_ecef(lat, np.radians(9.18), 320.0)
    r[2] = np.nan
    return Solution.from_t_gps_s(
        1357639200.0 + np.arange(5.0), r, num_sats=8, mode=["tc", "tc", "tc", "ins", "ins"]
    )


def test_kml(tmp_path: Path) -> None:
    p = tmp_path / "t.kml"
    write_kml(p, _sol())
    root = ET.parse(p).getroot()
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    coords = root.find(".//k:LineString/k:coordinates", ns).text.split()
    assert len(coords) == 4  # the epoch without a position is left out
    lon, lat, h = map(float, coords[0].split(","))
    assert abs(lat - 48.78) < 1e-9 and abs(lon - 9.18) < 1e-9 and abs(h - 320.0) < 1e-3
    names = [e.text for e in root.findall(".//k:Placemark/k:name", ns)]
    assert any(n.startswith("ins from") for n in names)


def test_geojson(tmp_path: Path) -> None:
    p = tmp_path / "t.geojson"
    write_geojson(p, _sol())
    d = json.loads(p.read_text())
    assert d["type"] == "FeatureCollection"
    assert len(d["features"][0]["geometry"]["coordinates"]) == 4
    pts = d["features"][1:]
    assert [f["properties"]["mode"] for f in pts] == ["tc", "tc", "ins", "ins"]
    assert pts[0]["properties"]["num_sats"] == 8
