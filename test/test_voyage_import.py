"""``gyrocompass-sim import``: the four real logs (slices always, full logs from ../shared/realdata when
there), and hand-made broken logs (checksums, truncation, garbage, void fixes, jumps, dates, duplicates,
order)."""

from __future__ import annotations

import functools
import math
import operator
import os
import subprocess
import sys
from datetime import date
from pathlib import Path

import pytest

pytest.importorskip("pynmea2", reason="the NMEA importer needs pynmea2 (requirements-ros.txt)")
pytest.importorskip("gpxpy", reason="the GPX importer needs gpxpy (requirements-ros.txt)")

from gyrocompass_sim.voyage import NothingUsable, build_voyage, load_voyage, read_log  # noqa: E402
from gyrocompass_sim.voyage.records import NS  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SLICES = ROOT / "test" / "data" / "realdata"
FULL = ROOT.parent / "shared" / "realdata"
LAKE, AVNAV = "anemomind_Irene_2014-06-25_NMEA0006.TXT", "avnav_20160815.nmea"
GYR, S330 = "openrvdas_NBP1406_gyr1-2014-08-01.txt", "openrvdas_NBP1406_s330-2014-08-01.txt"


def full(name: str) -> Path:
    path = FULL / name
    if not path.is_file():
        pytest.skip(f"{path} not there (the shared real-data folder is not beside this checkout)")
    return path


def nmea(body: str) -> str:
    """'$' + body + '*HH' with the right checksum."""
    return f"${body}*{functools.reduce(operator.xor, map(ord, body), 0):02X}"


def rmc(hhmmss: str, lat: str = "4630.000,N", lon: str = "00641.000,E", sog: str = "5.0", cog: str = "90.0",
        day: str = "250614", status: str = "A") -> str:  # fmt: skip
    return nmea(f"GPRMC,{hhmmss},{status},{lat},{lon},{sog},{cog},{day},1.0,E,A")


def gga(hhmmss: str, lat: str = "4630.000,N", lon: str = "00641.000,E", quality: str = "1") -> str:
    return nmea(f"GPGGA,{hhmmss},{lat},{lon},{quality},08,1.0,10.0,M,47.0,M,,")


def run_cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run(
        [sys.executable, "-m", "gyrocompass_sim.cli", *args],
        capture_output=True,
        text=True,
        env=env,
        cwd=cwd,
        timeout=300,
    )


def write(tmp_path: Path, name: str, lines: list[str] | bytes) -> Path:
    path = tmp_path / name
    if isinstance(lines, bytes):
        path.write_bytes(lines)
    else:
        path.write_text("\n".join(lines) + "\n", encoding="ascii")
    return path


# ------------------------------------------------------------------------------------ real logs, slices


def test_lake_geneva_slice_magnetic_heading_true_by_variation():
    records, summary = read_log(SLICES / "anemomind_Irene_slice.TXT")
    voyage = build_voyage([(records, summary)])
    assert summary.rejected["checksum mismatch"] == 0
    assert voyage.vel_source == "SOG/COG of IIRMC"
    assert voyage.heading_source == "IIHDG" and voyage.headings[0].magnetic
    # $IIHDG,205,,,01,E: magnetic 205°, variation 1° E -> true 206°
    text = (SLICES / "anemomind_Irene_slice.TXT").read_text().split("$IIRMC", 1)[1]
    magnetic = [float(line.split(",")[1]) for line in text.splitlines() if line.startswith("$IIHDG")]
    assert [h.heading_deg for h in voyage.headings] == [(m + 1.0) % 360 for m in magnetic]
    assert all(46.48 < f.lat_deg < 46.51 and 6.66 < f.lon_deg < 6.69 for f in voyage.fixes)
    assert "timed by the preceding fix" in summary.line()


def test_nbp_slices_merged_by_time_gyro_is_the_reference():
    voyage = load_voyage([SLICES / "openrvdas_gyr1_slice.txt", SLICES / "openrvdas_s330_slice.txt"])
    gyr, s330 = voyage.inputs
    assert gyr.used == gyr.read == 400 and gyr.fixes == 0
    assert voyage.heading_source == "HEHDT" and not voyage.headings[0].magnetic
    assert set(voyage.other_headings) == {"INHDT"}
    assert all(-22.03 < f.lat_deg < -22.0 and -17.96 < f.lon_deg < -17.93 for f in voyage.fixes)
    assert voyage.fixes[0].t_ns == (date(2014, 8, 1) - date(1970, 1, 1)).days * 86400 * NS + 160_000_000
    # HEHDT has no time of its own: the logger stamp before the '$' times it
    assert voyage.headings[0].t_ns % NS == 183_000_000
    assert "HEHDT timed by the logger stamp" in gyr.line()


def test_avnav_slice_ten_hz_heading_spread_between_fixes():
    voyage = load_voyage([SLICES / "avnav_slice.nmea"])
    times = [h.t_ns for h in voyage.headings]
    assert len(times) == len(set(times)) > 5 * len(voyage.fixes)
    assert voyage.inputs[0].ignored["AIS"] > 0


# ------------------------------------------------------------------------------------ real logs, full


def test_full_lake_geneva():
    voyage = load_voyage([full(LAKE)])
    s = voyage.inputs[0]
    assert s.rejected["checksum mismatch"] == 0
    assert s.rejected["no time (before the first timed sentence)"] == 45  # HDG before the first RMC
    assert 82.5 < s.span_s / 60 < 82.7
    assert s.longest_gap_s == pytest.approx(6.0)
    assert len(voyage.headings) == 4365 - 1  # one of them is a duplicate
    assert len(voyage.velocities) == 4332  # every RMC but the 34 repeated ones


def test_full_markermeer():
    voyage = load_voyage([full(AVNAV)])
    s = voyage.inputs[0]
    assert 33.6 < s.span_s / 60 < 33.8 and s.longest_gap_s <= 2.0
    assert len(voyage.velocities) == 2022 and len(voyage.headings) > 19_900
    assert 52.49 < voyage.fixes[0].lat_deg < 52.51


def test_full_nbp_merged():
    voyage = load_voyage([full(GYR), full(S330)])
    assert len(voyage.headings) == 5000 and len(voyage.fixes) == 625
    assert len(voyage.other_headings["INHDT"]) == 625


@pytest.mark.parametrize("names", [[LAKE], [GYR, S330]], ids=["lake_geneva", "nbp"])
def test_cli_import_full_logs_readable_by_replay_inputs(tmp_path, names):
    paths = [str(full(n)) for n in names]
    bag = tmp_path / "bag"
    result = run_cli("import", *paths, "--output", str(bag))
    assert result.returncode == 0, result.stderr
    lines = result.stdout.strip().splitlines()
    assert len(lines) == len(names) + 1 and lines[-1].startswith(f"wrote {bag}")
    from mcap.reader import make_reader

    with (bag / "bag.mcap").open("rb") as stream:
        summary = make_reader(stream).get_summary()
    topics = {c.topic for c in summary.channels.values()}
    assert {"/fix", "/vel", "/heading/reference"} <= topics


# ------------------------------------------------------------------------------------ hand-made logs


def test_broken_lines_counted_by_reason(tmp_path):
    good = [rmc(f"1200{s:02d}") for s in range(10)]
    bad_checksum = good[3][:-2] + ("00" if not good[3].endswith("00") else "11")
    lines = [
        *good[:3],
        bad_checksum,
        good[4][:30],  # truncated: no checksum
        "\x00\x01garbage\x02",
        rmc("120005", status="V"),
        "hello world",
        *good[5:],
        good[9],  # duplicate
    ]
    log = write(tmp_path, "broken.nmea", lines)
    voyage = load_voyage([log])
    s = voyage.inputs[0]
    assert s.rejected["checksum mismatch"] == 1
    assert s.rejected["truncated (no checksum)"] == 1
    assert s.rejected["binary garbage"] == 1
    assert s.rejected["void fix"] == 1
    assert s.rejected["not NMEA"] == 1
    assert s.rejected["duplicate"] == 1
    assert len(voyage.fixes) == 8 and s.read == len(lines)
    assert "checksum mismatch 1" in s.line()


def test_binary_bytes_and_impossible_jump_and_speed(tmp_path):
    lines = [rmc(f"1200{s:02d}", sog="5.0") for s in range(20)]
    lines[7] = rmc("120007", lat="4130.000,N")  # 550 km south for one fix
    lines[12] = rmc("120012", sog="300.0")  # 300 kn
    raw = ("\n".join(lines) + "\n").encode() + bytes(range(128, 256)) + b"\n"
    voyage = load_voyage([write(tmp_path, "jumps.nmea", raw)])
    s = voyage.inputs[0]
    assert s.rejected["impossible jump"] == 1 and s.rejected["impossible speed"] == 1
    assert s.rejected["binary garbage"] == 1
    assert len(voyage.fixes) == 19 and len(voyage.velocities) == 18  # the jump's own SOG/COG goes too
    assert s.used == 19  # the 300-kn line gives its fix (and counts under 'impossible speed' too)


def test_first_fix_far_away_is_the_outlier(tmp_path):
    lines = [rmc("115959", lat="0100.000,S")] + [rmc(f"1200{s:02d}") for s in range(5)]
    voyage = load_voyage([write(tmp_path, "first.nmea", lines)])
    assert len(voyage.fixes) == 5 and voyage.inputs[0].rejected["impossible jump"] == 1


def test_midnight_rollover_without_a_new_date(tmp_path):
    # RMC gives 2014-06-25 at 23:59:58; the GGA after midnight belong to the 26th
    lines = [rmc("235958"), gga("235959"), gga("000000"), gga("000001"), rmc("000002", day="260614")]
    voyage = load_voyage([write(tmp_path, "midnight.nmea", lines)])
    t = [f.t_ns for f in voyage.fixes]
    assert [b - a for a, b in zip(t, t[1:], strict=False)] == [NS] * 4
    assert voyage.inputs[0].gaps == 0


def test_out_of_order_sorted_and_gaps_kept(tmp_path):
    seconds = [0, 1, 2, 4, 3, 5, 6, 7, 20, 21, 22, 23]
    lines = [rmc(f"1200{s:02d}") for s in seconds]
    voyage = load_voyage([write(tmp_path, "order.nmea", lines)])
    s = voyage.inputs[0]
    assert [f.t_ns for f in voyage.fixes] == sorted(f.t_ns for f in voyage.fixes)
    assert s.out_of_order == 1
    assert s.gaps == 1 and s.longest_gap_s == pytest.approx(13.0)
    assert len(voyage.fixes) == len(seconds)  # nothing interpolated into the gap


def test_no_date_rejected_unless_given(tmp_path):
    log = write(tmp_path, "gga.nmea", [gga(f"1200{s:02d}") for s in range(5)])
    with pytest.raises(NothingUsable):
        load_voyage([log])
    voyage = load_voyage([log], date_hint=date(2020, 5, 1))
    assert len(voyage.fixes) == 5
    assert voyage.vel_source.startswith("positions")  # GGA has no SOG/COG
    assert all(v.sog_mps == pytest.approx(0.0) for v in voyage.velocities)


def test_velocity_from_positions_when_no_sog(tmp_path):
    # due east at 0.001' of longitude per second at 46.5 N: 1.852 * cos(46.5°) m/s
    lines = [nmea("GPZDA,120000,25,06,2014,00,00")]
    lines += [gga(f"1200{s:02d}", lon=f"00641.{s:03d},E") for s in range(10)]
    voyage = load_voyage([write(tmp_path, "east.nmea", lines)])
    expected = 1.852 * math.cos(math.radians(46.5))
    assert all(v.sog_mps == pytest.approx(expected, rel=1e-3) for v in voyage.velocities)
    assert all(v.cog_deg == pytest.approx(90.0, abs=0.1) for v in voyage.velocities)


def test_hdg_before_first_fix_has_no_time_and_hdt_preferred(tmp_path):
    lines = [nmea("IIHDG,100,,,2,W"), rmc("120000"), nmea("IIHDG,101,,,2,W"), nmea("HEHDT,98.5,T")]
    lines += [rmc("120001"), nmea("HEHDT,98.6,T")]
    voyage = load_voyage([write(tmp_path, "hdg.nmea", lines)])
    s = voyage.inputs[0]
    assert s.rejected["no time (before the first timed sentence)"] == 1  # the HDG before any time
    assert voyage.heading_source == "HEHDT"
    assert voyage.other_headings["IIHDG"][0].heading_deg == pytest.approx(99.0)  # 101 - 2 W
    # timed by the preceding fix, spread up to the next one: 12:00:00 + 1/3 s and + 2/3 s
    offsets = [
        (h.t_ns - voyage.fixes[0].t_ns) / NS for h in (*voyage.other_headings["IIHDG"], *voyage.headings)
    ]
    assert offsets[0] == pytest.approx(1 / 3) and offsets[1] == pytest.approx(2 / 3)


def test_files_merged_by_time(tmp_path):
    a = write(tmp_path, "a.nmea", [rmc(f"1200{s:02d}") for s in range(0, 10, 2)])
    b = write(tmp_path, "b.nmea", [rmc(f"1200{s:02d}") for s in range(1, 10, 2)])
    voyage = load_voyage([b, a])
    assert [(f.t_ns - voyage.start_ns) // NS for f in voyage.fixes] == list(range(10))
    assert [s.fixes for s in voyage.inputs] == [5, 5]


def test_gpx_and_csv(tmp_path):
    gpx = write(
        tmp_path,
        "track.gpx",
        [
            '<?xml version="1.0"?>',
            '<gpx version="1.0" creator="test" xmlns="http://www.topografix.com/GPX/1/0"><trk><trkseg>',
            *(
                f'<trkpt lat="46.5" lon="{6.6 + s * 1e-5:.5f}"><time>2014-06-25T12:00:{s:02d}Z</time>'
                "<speed>0.77</speed><course>90</course></trkpt>"
                for s in range(5)
            ),
            '<trkpt lat="46.5" lon="6.7"></trkpt>',
            "</trkseg></trk></gpx>",
        ],
    )
    voyage = load_voyage([gpx])
    assert len(voyage.fixes) == 5 and voyage.inputs[0].rejected["no time"] == 1
    assert voyage.vel_source == "SOG/COG of the gpx file"
    csv = write(
        tmp_path,
        "log.csv",
        ["time,lat,lon,sog_kn,cog,heading"]
        + [f"2014-06-25T12:00:{s:02d}Z,46.5,6.6,5.0,90,{91 + s}" for s in range(5)]
        + ["2014-06-25T12:00:09Z,abc,6.6,,,"],
    )
    voyage = load_voyage([csv])
    assert len(voyage.fixes) == 5 and voyage.inputs[0].rejected["bad field"] == 1
    assert voyage.velocities[0].sog_mps == pytest.approx(5.0 * 1852 / 3600)
    assert voyage.heading_source == "csv" and voyage.headings[-1].heading_deg == 95.0


def test_cli_nothing_usable_exits_2_with_one_line(tmp_path):
    empty = write(tmp_path, "empty.nmea", b"")
    garbage = write(tmp_path, "garbage.nmea", b"\xff\xfe\x00\x01\n\x80\x81\n")
    result = run_cli("import", str(empty), str(garbage), "--output", str(tmp_path / "out"))
    assert result.returncode == 2
    assert len(result.stderr.strip().splitlines()) == 1 and "nothing usable" in result.stderr
    assert not (tmp_path / "out").exists()


def test_cli_output_checked_before_reading_and_overwrite(tmp_path):
    log = write(tmp_path, "ok.nmea", [rmc(f"1200{s:02d}") for s in range(5)])
    existing = tmp_path / "bag"
    existing.mkdir()
    (existing / "notes.txt").write_text("mine")
    result = run_cli("import", str(tmp_path / "missing.nmea"), "--output", str(existing))
    assert result.returncode == 2 and "exists already" in result.stderr  # before the missing log
    assert run_cli("import", str(log), "--output", str(existing), "--overwrite").returncode == 2  # not a bag
    assert (existing / "notes.txt").exists()
    bag = tmp_path / "new"
    first = run_cli("import", str(log), "--output", str(bag), "--compression", "lz4")
    assert first.returncode == 0, first.stderr
    assert run_cli("import", str(log), "--output", str(bag)).returncode == 2
    again = run_cli("import", str(log), "--output", str(bag), "--overwrite")
    assert again.returncode == 0, again.stderr
    assert sorted(p.name for p in bag.iterdir()) == ["metadata.yaml", "new.mcap"]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".new")]  # no temporary left


def test_cli_unknown_heading_source_and_size_option(tmp_path):
    log = write(tmp_path, "ok.nmea", [rmc(f"1200{s:02d}") for s in range(5)] + [nmea("HEHDT,98.5,T")])
    result = run_cli("import", str(log), "--output", str(tmp_path / "b"), "--heading-source", "INHDT")
    assert result.returncode == 2 and "no heading from INHDT (the logs have: HEHDT)" in result.stderr
    ok = run_cli("import", str(log), "--output", str(tmp_path / "b"), "--heading-source", "hehdt")
    assert ok.returncode == 0, ok.stderr
    assert "1 heading/reference (HEHDT, true)" in ok.stdout
    from gyrocompass_sim.bag.commands import _size

    assert [_size(x) for x in ("4096", "64K", "1.5M", "2G", "500MB")] == [
        4096, 65536, 1572864, 2 * 1024**3, 500 * 1024**2,
    ]  # fmt: skip


def test_cr_only_and_crlf_line_ends(tmp_path):
    lines = [rmc(f"1200{s:02d}") for s in range(4)]
    cr = write(tmp_path, "cr.nmea", "\r".join(lines).encode())
    crlf = write(tmp_path, "crlf.nmea", ("\r\n".join(lines) + "\r\n").encode())
    assert len(load_voyage([cr]).fixes) == len(load_voyage([crlf]).fixes) == 4


def test_imported_slice_replays_and_compares(tmp_path):
    pytest.importorskip("rclpy", reason="replay needs the ROS message packages")
    bag, out = tmp_path / "in", tmp_path / "out"
    assert run_cli("import", str(SLICES / "avnav_slice.nmea"), "--output", str(bag)).returncode == 0
    replayed = run_cli("replay", str(bag), "--output", str(out))
    assert replayed.returncode == 0, replayed.stderr
    from gyrocompass_sim.bag import bag_info

    topics = {t.name: t.message_count for t in bag_info(out).topics}
    assert topics["/heading"] > 0 and topics["/fix"] == bag_info(bag).topic("fix").message_count
    compared = run_cli("compare", str(out), "--report", str(tmp_path / "report"), "--reference", str(bag))
    assert compared.returncode == 0, compared.stdout + compared.stderr  # no check fails on a real voyage
    import json

    summary = json.loads((tmp_path / "report" / "summary.json").read_text())
    assert summary["kind"] == "voyage (measured inputs)" and summary["verdict"] == "PASSED"
    # the log's own heading beside the simulated one: Markermeer's SDHDG (true) − COG is about −8° (leeway)
    assert -12.0 < math.degrees(summary["figures"]["heading_reference_minus_cog_median_rad"]) < -4.0
