"""Peak memory and time of reading a day-long 1 Hz RINEX 3 file and of `tightnav spp` on it,
against RTKLIB's rnx2rtkp on the same file in the same run.

Run: ``PYTHONPATH=src .venv/bin/python benchmarks/bench_rinex_stream.py [--obs OBS --nav NAV]
[--hours 24] [--keep DIR]``. Prints figures only (no assertions).

The file: the observation file (default ``../shared/data/matrtklib-static/rover.obs``, 5 min
of 1 Hz GPS + GLONASS + Galileo + BeiDou + QZSS from a Septentrio receiver, 3.5 MB) tiled with
shifted epoch times into ``--hours`` hours (about 1 GB for 24 h). Its navigation file covers
the original 5 minutes only, so SPP solves those epochs and finds no valid ephemeris for the
others (both programs read and process every epoch all the same). Each measurement is a fresh
process; its peak resident set (``ru_maxrss`` of :func:`os.wait4`) and wall time are printed:
``read_obs`` of the whole file (all codes, and the codes SPP needs), ``tightnav spp`` with
its defaults, and ``rnx2rtkp -p 0 -sys G,E,C,J`` (single point, the same systems); rnx2rtkp
is skipped when it is not installed. The chunked reader is used for plain and gzip RINEX
files above twice ``tightnav.gnss.rinex.obs.STREAM_CHUNK_BYTES`` of text, Hatanaka files
above half of it. ``--gzip``: also ``read_obs`` (SPP's codes) of a gzip copy (``gzip -1``,
not timed). ``--crx``: also ``read_obs`` (SPP's codes) and ``tightnav spp`` of a Hatanaka
copy (the ``hatanaka`` package's ``rnx2crx`` program; read through its ``crx2rnx``, piped).
The measured processes are started from this one while it is small (a child's peak resident
set includes its parent's at the fork).
"""

from __future__ import annotations

import argparse
import contextlib
import datetime as dt
import gzip
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data"


def tile(src: Path, dst: Path, hours: float) -> int:
    """Write ``src`` repeated with shifted epoch times into ``dst``; returns the epochs."""
    text = src.read_bytes()
    eol = text.find(b"\n", text.find(b"END OF HEADER")) + 1
    head, body = text[:eol], text[eol:]
    parts = body.split(b"\n>")
    blocks = [parts[0]] + [b">" + b for b in parts[1:]]
    blocks = [b if b.endswith(b"\n") else b + b"\n" for b in blocks]

    def t_of(b: bytes) -> dt.datetime:
        y, mo, d, h, mi = (int(x) for x in b[2:18].split())
        return dt.datetime(y, mo, d, h, mi) + dt.timedelta(seconds=float(b[18:29]))

    t0 = t_of(blocks[0])
    span = (t_of(blocks[-1]) - t0).total_seconds() + 1.0
    n_tiles = max(1, int(hours * 3600 // span))
    with dst.open("wb") as f:
        f.write(head)
        for k in range(n_tiles):
            for b in blocks:
                t = t_of(b) + dt.timedelta(seconds=k * span)
                sec = t.second + t.microsecond / 1e6
                line = f"> {t:%Y %m %d %H %M} {sec:10.7f}".encode()
                f.write(line + b[len(line) :])
    return n_tiles * len(blocks)


def measure(cmd: list[str], cwd: Path) -> tuple[float, float, int]:
    """Wall time (s), peak RSS (MB) and exit code of ``cmd`` run alone."""
    import tightnav  # the package this script imported, also in the measured processes

    src = str(Path(tightnav.__file__).resolve().parents[1])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([src, os.environ.get("PYTHONPATH", "")])}
    t0 = time.perf_counter()
    p = subprocess.Popen(
        cmd, cwd=cwd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    _, status, usage = os.wait4(p.pid, 0)
    return time.perf_counter() - t0, usage.ru_maxrss / 1024.0, os.waitstatus_to_exitcode(status)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--obs", type=Path, default=SHARED / "matrtklib-static" / "rover.obs")
    ap.add_argument("--nav", type=Path, default=SHARED / "matrtklib-static" / "base.nav")
    ap.add_argument("--hours", type=float, default=24.0)
    ap.add_argument("--keep", help="work in this folder (kept) instead of a temporary one")
    ap.add_argument("--gzip", action="store_true", help="also read a gzip copy")
    ap.add_argument("--crx", action="store_true", help="also a Hatanaka copy (read, spp)")
    args = ap.parse_args()
    if not args.obs.is_file() or not args.nav.is_file():
        raise SystemExit(f"{args.obs} or {args.nav} is absent (give --obs and --nav)")
    with contextlib.ExitStack() as stack:
        work = (
            Path(args.keep)
            if args.keep
            else Path(stack.enter_context(tempfile.TemporaryDirectory()))
        )
        work.mkdir(parents=True, exist_ok=True)
        big = work / "tiled.obs"
        n = tile(args.obs, big, args.hours)
        print(f"{big.name}: {n} epochs, {big.stat().st_size / 1e6:.0f} MB (from {args.obs.name})")
        py = [sys.executable, "-c"]
        read = (
            "import sys; from tightnav.gnss.rinex.obs import read_obs; "
            "from tightnav.gnss.observables import needed_codes, ObservableOptions; "
            "read_obs(sys.argv[1], keep_codes={})"
        )
        spp_codes = "needed_codes(ObservableOptions())"
        runs = {
            "read_obs, all codes": [*py, read.format("None"), str(big)],
            "read_obs, SPP's codes": [*py, read.format(spp_codes), str(big)],
            "tightnav spp": [sys.executable, "-m", "tightnav.cli", "spp", str(big), str(args.nav),
                             "--out", str(work / "spp.csv")],
        }  # fmt: skip
        if args.gzip:
            gz = work / "tiled.obs.gz"
            with big.open("rb") as f_in, gzip.open(gz, "wb", compresslevel=1) as f_out:
                shutil.copyfileobj(f_in, f_out, 1 << 24)
            runs["read_obs gzip, SPP's"] = [*py, read.format(spp_codes), str(gz)]
        if args.crx:  # by the package's rnx2crx program, file to file (this process stays small)
            from importlib.resources import files

            crx = work / "tiled.crx"
            t0 = time.perf_counter()
            with big.open("rb") as f_in, crx.open("wb") as f_out:
                exe = str(files("hatanaka.bin") / "rnx2crx")
                subprocess.run([exe, "-"], stdin=f_in, stdout=f_out, check=True)
            print(f"{crx.name}: {crx.stat().st_size / 1e6:.0f} MB (rnx2crx "
                  f"{time.perf_counter() - t0:.0f} s)")  # fmt: skip
            runs["read_obs crx, SPP's"] = [*py, read.format(spp_codes), str(crx)]
            out_crx = str(work / "spp_crx.csv")
            runs["tightnav spp crx"] = [sys.executable, "-m", "tightnav.cli", "spp", str(crx),
                                        str(args.nav), "--out", out_crx]  # fmt: skip
        if shutil.which("rnx2rtkp"):
            runs["rnx2rtkp -p 0"] = ["rnx2rtkp", "-p", "0", "-sys", "G,E,C,J", "-o",
                                     str(work / "rtk.pos"), str(big), str(args.nav)]  # fmt: skip
        else:
            print("rnx2rtkp: not installed, skipped")
        for name, cmd in runs.items():
            wall, rss, code = measure(cmd, work)
            note = "" if code == 0 else f" (exit code {code})"
            print(f"{name:<24} {wall:7.1f} s wall  {rss:7.0f} MB peak RSS{note}")


if __name__ == "__main__":
    main()
