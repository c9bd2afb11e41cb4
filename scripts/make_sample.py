"""Build the shipped sample (src/tightnav/data/sample/spirent_rose) from
../shared/data/spirent-rose.

Keeps only the L1/E1 signals the package uses (GPS C1C L1C D1C S1C, Galileo C1C L1C D1C S1C) of
the RINEX 3.04 observation file; copies the navigation files, the 10 Hz PVA truth and the licence.
Run from the repository root: ``python scripts/make_sample.py``.
"""

from __future__ import annotations

import shutil
from pathlib import Path

SRC = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "spirent-rose"
DST = Path(__file__).resolve().parents[1] / "src" / "tightnav" / "data" / "sample" / "spirent_rose"
KEEP = {"G": ["C1C", "L1C", "D1C", "S1C"], "E": ["C1C", "L1C", "D1C", "S1C"]}


def trim_obs(src: Path, dst: Path) -> None:
    lines = src.read_text().splitlines()
    out: list[str] = []
    types: dict[str, list[str]] = {}
    i = 0
    cur = None
    while True:
        line = lines[i]
        label = line[60:].strip()
        if label == "SYS / # / OBS TYPES":
            if line[0] != " ":
                cur = line[0]
                types[cur] = []
            types[cur] += line[7:58].split()
        else:
            if label == "END OF HEADER":
                for sys, keep in KEEP.items():
                    codes = " ".join(keep)
                    out.append(
                        f"{sys}  {len(keep):3d} {codes:<52s}"[:60].ljust(60) + "SYS / # / OBS TYPES"
                    )
                out.append(line)
                break
            if label == "SYS / PHASE SHIFT" and line[2:5] not in KEEP.get(line[0], []):
                i += 1
                continue
            out.append(line)
        i += 1
    cols = {s: [types[s].index(c) for c in KEEP[s]] for s in KEEP}
    for line in lines[i + 1 :]:
        if line.startswith(">"):
            out.append(line)
            continue
        sys = line[0]
        if sys not in cols:
            continue
        body = line[3:]
        fields = [body[16 * k : 16 * k + 16] for k in cols[sys]]
        out.append((line[:3] + "".join(f.ljust(16) for f in fields)).rstrip())
    dst.write_text("\n".join(out) + "\n")


def main() -> None:
    DST.mkdir(parents=True, exist_ok=True)
    trim_obs(SRC / "iono-none_tropo-none" / "Rover-dynamic_MO_Spirent.obs", DST / "rover.obs")
    for name in [
        "RINEX_GN_Spirent.23N",
        "RINEX_EN_Spirent.23L",
        "Rover-dynamic_PVA_Spirent.csv",
        "LICENSE",
    ]:
        shutil.copyfile(SRC / name, DST / name)
    print(f"sample written to {DST}")


if __name__ == "__main__":
    main()
