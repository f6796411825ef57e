#!/usr/bin/env python3
"""Write the small files of tests/data/real_shapes/ (synthetic signals in the shapes real apps write).

Run from the project root: ``python tests/data/real_shapes/make_shapes.py``. The output is
deterministic (seeded) and committed; tests/test_real_shapes.py holds the expected `init` draft
and `check` result of every file. Shapes: an event-style phone log (one sensor per row, rows
shorter than the header), phyphox exports (acceleration with g; linear acceleration walking and
standing), Android ns stamps without a header, an XSens text export whose 16-bit packet counter
wraps, a decimal-comma CSV, a UTF-8 file with BOM, a latin-1 file, a UTF-16 file, and two
manifests saved by Excel (a ;-separated CSV with BOM, empty rows and columns; an .xlsx).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

G0 = 9.80665
HERE = Path(__file__).resolve().parent
FILES = HERE / "files"


def walk(duration_s: float, fs: float, seed: int, standing_s: float = 2.0):
    """t (s), acc with gravity (n,3) m/s² (gravity on z), gyro (n,3) rad/s: stand, walk at 2 steps/s."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration_s, 1.0 / fs)
    moving = (t > standing_s).astype(float)
    az = G0 + moving * 2.5 * np.sin(2 * np.pi * 2.0 * t) + rng.normal(0, 0.05, t.size)
    ax = moving * 0.8 * np.sin(2 * np.pi * 1.0 * t) + rng.normal(0, 0.05, t.size)
    ay = 0.3 + rng.normal(0, 0.05, t.size)
    gyro = np.column_stack([rng.normal(0, 0.02, t.size), rng.normal(0, 0.02, t.size),
                            moving * 0.6 * np.sin(2 * np.pi * 1.0 * t) + rng.normal(0, 0.02, t.size)])
    return t, np.column_stack([ax, ay, az]), gyro


def event_style(path: Path) -> None:
    """One sensor a row, each row only as long as its fields (19–22 of the header's 27), ';'."""
    header = ("time;o_alpha;o_beta;o_gamma;m_acc_x;m_acc_y;m_acc_z;m_accG_x;m_accG_y;m_accG_z;"
              "m_rotTate_alpha;m_rotTate_beta;m_rotTate_gamma;m_mag_x;m_mag_y;m_mag_z;m_light;m_pressure;"
              "m_proximity;steps;distance;lat;lon;alt;gps_speed;gps_bearing;battery").split(";")
    assert len(header) == 27
    t, acc, gyro = walk(8.0, 50.0, seed=1)
    lin = acc - np.array([0.0, 0.3, G0])
    lines = [";".join(header)]
    steps = 0
    for i, ti in enumerate(t):
        ms = f"{1000 * ti + 3:.0f}"
        lines.append(";".join([ms, "", "", ""] + [f"{v:.3f}" for v in lin[i]] + [""] * 12))  # 19 fields
        lines.append(";".join([f"{1000 * ti + 7:.0f}"] + [""] * 6 + [f"{v:.3f}" for v in acc[i]] + [""] * 10))  # 20
        lines.append(";".join([f"{1000 * ti + 11:.0f}"] + [""] * 9 + [f"{v:.2f}" for v in np.degrees(gyro[i])]
                              + [""] * 8))  # 21 fields
        if i % 25 == 0 and ti > 2:
            steps += 1
            lines.append(";".join([f"{1000 * ti + 13:.0f}"] + [""] * 18 + [str(steps), f"{0.7 * steps:.2f}", ""]))  # 22
    path.write_text("\n".join(lines) + "\n")


def phyphox(path: Path, kind: str, seed: int, standing: bool = False) -> None:
    """phyphox "Export data" CSV: quoted header with units, values in %.9E."""
    t, acc, _ = walk(10.0, 50.0, seed=seed, standing_s=99.0 if standing else 2.0)
    if kind == "linear":
        acc = acc - np.array([0.0, 0.3, G0])
        name = "Linear Acceleration"
    else:
        name = "Acceleration"
    head = ['"Time (s)"'] + [f'"{name} {a} (m/s^2)"' for a in "xyz"]
    rows = [",".join(f"{v:.9E}" for v in (t[i], *acc[i])) for i in range(t.size)]
    path.write_text(",".join(head) + "\n" + "\n".join(rows) + "\n")


def android_ns(path: Path) -> None:
    """No header: t_ns since boot, accuracy, ax, ay, az (m/s²); irregular ~200 Hz (Oxford-style)."""
    rng = np.random.default_rng(3)
    t, acc, _ = walk(6.0, 200.0, seed=3)
    t_ns = (263239144953734 + (t + rng.uniform(-5e-4, 5e-4, t.size)) * 1e9).astype(np.int64)
    rows = [f"{t_ns[i]},3,{acc[i, 0]:.6f},{acc[i, 1]:.6f},{acc[i, 2]:.6f}" for i in range(t.size)]
    path.write_text("\n".join(rows) + "\n")


def xsens(path: Path) -> None:
    """XSens MT Manager text export: a preamble line, tab separated, a 16-bit PacketCounter that wraps."""
    t, acc, gyro = walk(8.0, 100.0, seed=4)
    counter = (65136 + np.arange(t.size)) % 65536  # wraps after 4 s
    keep = np.ones(t.size, bool)
    keep[300:305] = False  # five dropped packets
    lines = ["// Acquisition frequency: 100 Hz",
             "\t".join(["PacketCounter", "Acc_X", "Acc_Y", "Acc_Z", "Gyr_X", "Gyr_Y", "Gyr_Z", "Mag_X", "Mag_Y",
                        "Mag_Z"])]
    for i in np.flatnonzero(keep):
        vals = [f"{v:.6f}" for v in (*acc[i], *gyro[i], 0.4, -0.1, 0.8)]
        lines.append("\t".join([str(counter[i])] + vals))
    path.write_text("\n".join(lines) + "\n")


def decimal_comma(path: Path) -> None:
    """A European spreadsheet export: ';' separated, decimal comma, acceleration in g, gyro deg/s."""
    t, acc, gyro = walk(10.0, 50.0, seed=5)
    lines = ["Zeit;acc_x;acc_y;acc_z;gyro_x;gyro_y;gyro_z"]
    for i in range(t.size):
        vals = [f"{t[i]:.3f}"] + [f"{v:.5f}" for v in acc[i] / G0] + [f"{v:.3f}" for v in np.degrees(gyro[i])]
        lines.append(";".join(v.replace(".", ",") for v in vals))
    path.write_text("\n".join(lines) + "\n")


def plain_rows(t, acc, gyro, sep=",") -> list[str]:
    return [sep.join(f"{v:.6f}" for v in (t[i], *acc[i], *gyro[i])) for i in range(t.size)]


def bom(path: Path) -> None:
    t, acc, gyro = walk(10.0, 50.0, seed=6)
    text = "timestamp_s,ax,ay,az,gx,gy,gz\n" + "\n".join(plain_rows(t, acc, gyro)) + "\n"
    path.write_bytes(b"\xef\xbb\xbf" + text.encode("utf-8"))


def latin1(path: Path) -> None:
    """Names with ° and ² in latin-1 (a German logger); gyro in deg/s; names that say no 'acc'."""
    t, acc, gyro = walk(10.0, 50.0, seed=7)
    head = "Zeit (s);Beschleunigung x (m/s²);Beschleunigung y (m/s²);Beschleunigung z (m/s²);" \
           "Drehrate x (°/s);Drehrate y (°/s);Drehrate z (°/s)"
    text = head + "\n" + "\n".join(plain_rows(t, acc, np.degrees(gyro), sep=";")) + "\n"
    path.write_bytes(text.encode("latin-1"))


def utf16(path: Path) -> None:
    """Windows "Unicode text": UTF-16 with BOM, tab separated, CRLF."""
    t, acc, gyro = walk(10.0, 50.0, seed=8)
    text = "time_ms\tacc_x\tacc_y\tacc_z\tgyr_x\tgyr_y\tgyr_z\r\n" + "\r\n".join(
        "\t".join([f"{1000 * t[i]:.0f}"] + [f"{v:.6f}" for v in (*acc[i], *gyro[i])]) for i in range(t.size)) + "\r\n"
    path.write_bytes(text.encode("utf-16"))


MANIFEST_ROWS = [
    ["recording_id", "path", "time_column", "time_unit", "acc_columns", "acc_unit", "gyro_columns", "gyro_unit",
     "activity", "true_steps"],
    ["bom", "files/bom.csv", "timestamp_s", "s", "ax,ay,az", "m/s^2", "gx,gy,gz", "rad/s", "walking", "20"],
    ["utf16", "files/utf16.csv", "time_ms", "ms", "acc_x,acc_y,acc_z", "M/S^2 ", "gyr_x,gyr_y,gyr_z", "rad/s",
     "walking", ""],
]


def excel_csv(path: Path) -> None:
    """What Excel writes for a ;-locale "CSV UTF-8": BOM, ';', empty trailing columns and rows."""
    lines = [";".join(r + ["", ""]) for r in MANIFEST_ROWS]
    lines += [";" * (len(MANIFEST_ROWS[0]) + 1)] * 3
    path.write_bytes(b"\xef\xbb\xbf" + ("\r\n".join(lines) + "\r\n").encode("utf-8"))


def excel_xlsx(path: Path) -> None:
    import openpyxl

    book = openpyxl.Workbook()
    sheet = book.active
    for r in MANIFEST_ROWS:
        sheet.append([int(v) if v.isdigit() else v for v in r])
    sheet.append([None] * len(MANIFEST_ROWS[0]))
    book.create_sheet("notes").append(["a second sheet is ignored"])
    book.save(path)


def main() -> None:
    FILES.mkdir(parents=True, exist_ok=True)
    event_style(FILES / "event_style.csv")
    phyphox(FILES / "phyphox_acc.csv", "with_g", seed=2)
    phyphox(FILES / "phyphox_linear.csv", "linear", seed=2)
    phyphox(FILES / "phyphox_linear_standing.csv", "linear", seed=9, standing=True)
    android_ns(FILES / "android_ns.csv")
    xsens(FILES / "xsens_synthetic.txt")
    decimal_comma(FILES / "decimal_comma.csv")
    bom(FILES / "bom.csv")
    latin1(FILES / "latin1.csv")
    utf16(FILES / "utf16.csv")
    for name in ("excel_csv", "excel_xlsx"):
        (HERE / name).mkdir(exist_ok=True)
    excel_csv(HERE / "excel_csv" / "recordings.csv")
    excel_xlsx(HERE / "excel_xlsx" / "recordings.xlsx")


if __name__ == "__main__":
    main()
