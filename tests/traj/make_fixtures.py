"""Regenerate the malformed-input fixtures (one file per case). Run from the repo root:
.venv/bin/python tests/traj/make_fixtures.py ; the files are committed."""

from pathlib import Path

HERE = Path(__file__).parent / "fixtures"

OEM_HEAD = """CCSDS_OEM_VERS = 2.0
COMMENT small relative OEM for tests
CREATION_DATE = 2026-01-01T00:00:00
ORIGINATOR = RPOEMU-TESTS
"""


def meta(frame="RTN", system="UTC", start="2026-01-01T00:00:00", stop="2026-01-01T00:00:07",
         extra=""):
    return f"""META_START
OBJECT_NAME = CHASER
OBJECT_ID = 2026-000A
CENTER_NAME = TARGET
REF_FRAME = {frame}
TIME_SYSTEM = {system}
START_TIME = {start}
STOP_TIME = {stop}
INTERPOLATION = LAGRANGE
INTERPOLATION_DEGREE = 3
{extra}META_STOP
"""


def rows(first=0, count=8, fmt="{:.6f}"):
    out = []
    for k in range(first, first + count):
        y = -0.020 + 0.0001 * k
        out.append(f"2026-01-01T00:00:{k:02d} 0.000000 {fmt.format(y)} 0.000000 0.0 0.0001 0.0")
    return "\n".join(out) + "\n"


AEM_HEAD = """CCSDS_AEM_VERS = 2.0
CREATION_DATE = 2026-01-01T00:00:00
ORIGINATOR = RPOEMU-TESTS
META_START
OBJECT_NAME = CHASER
OBJECT_ID = 2026-000A
REF_FRAME_A = RTN
REF_FRAME_B = SC_BODY_1
TIME_SYSTEM = UTC
START_TIME = 2026-01-01T00:00:00
STOP_TIME = 2026-01-01T00:00:07
ATTITUDE_TYPE = QUATERNION
{extra}META_STOP
DATA_START
"""


def aem_rows(bad=None):
    out = []
    for k in range(8):
        q = "0.0 0.0 0.0 1.0" if k != bad else "0.0 0.0 0.1 1.3"
        out.append(f"2026-01-01T00:00:{k:02d} {q}")
    return "\n".join(out) + "\nDATA_STOP\n"


CSV_HEAD = "t_s,x_m,y_m,z_m\n"


def csv_rows(values):
    return "".join(f"{t},{x},{y},0.0\n" for t, x, y in values)


OK = [(k, 0.0, -20 + 0.1 * k) for k in range(8)]

FIXTURES = {
    "good.oem": OEM_HEAD + meta() + rows(),
    "good.aem": AEM_HEAD.format(extra="") + aem_rows(),
    "good.csv": CSV_HEAD + csv_rows(OK),
    # one per bad-input case; (expected line, words of the reason) in tests/traj/test_bad_input.py
    "malformed_number.oem": OEM_HEAD + meta() + rows().replace("-0.019700", "-0.0197x0"),
    "nan.csv": CSV_HEAD + csv_rows(OK[:3]) + "3,nan,-19.7,0.0\n" + csv_rows(OK[4:]),
    "inf.oem": OEM_HEAD + meta() + rows().replace("0.0001 0.0\n2026-01-01T00:00:05",
                                                  "inf 0.0\n2026-01-01T00:00:05"),
    "time_not_increasing.csv": CSV_HEAD + csv_rows(OK[:4] + [(2.5, 0.0, -19.6)] + OK[5:]),
    "duplicate_epoch.oem": OEM_HEAD + meta() + rows(0, 4) + rows(3, 5),
    "missing_keyword.oem": OEM_HEAD + meta().replace("REF_FRAME = RTN\n", "") + rows(),
    "unknown_frame.oem": OEM_HEAD + meta(frame="ITRF") + rows(),
    "unknown_time_system.oem": OEM_HEAD + meta(system="MARS_LOCAL") + rows(),
    "quaternion_not_unit.aem": AEM_HEAD.format(extra="") + aem_rows(bad=5),
    "gap.oem": OEM_HEAD + meta(stop="2026-01-01T00:00:07") + rows(0, 8)
    + meta(start="2026-01-01T00:00:30", stop="2026-01-01T00:00:37")
    + rows(0, 8).replace("00:00:0", "00:00:3"),
    "keyword_in_data.oem": OEM_HEAD + meta() + rows(0, 4) + "INTERPOLATION = LINEAR\n"
    + rows(4, 4),
    "inconsistent_time_systems.oem": OEM_HEAD + meta(stop="2026-01-01T00:00:07") + rows(0, 8)
    + meta(system="TAI", start="2026-01-01T00:00:08", stop="2026-01-01T00:00:15")
    + rows(8, 8).replace("00:00:08", "00:00:08").replace("00:00:09", "00:00:09"),
    "aem2_quaternion_type.aem": AEM_HEAD.format(extra="QUATERNION_TYPE = LAST\n") + aem_rows(),
    "too_few_samples.oem": OEM_HEAD + meta() + rows(0, 3),
    "unknown_column.csv": "t_s,x_m,y_m,z_m,speed\n" + "".join(
        f"{t},{x},{y},0.0,1\n" for t, x, y in OK),
    "bad_epoch.oem": OEM_HEAD + meta() + rows().replace("2026-01-01T00:00:02",
                                                        "2026-13-01T00:00:02"),
    # epochs int64 nanoseconds cannot hold (past 2262, before 1677), or 292 years apart
    "epoch_past_2262.oem": OEM_HEAD + meta(start="2262-04-11T00:00:00",
                                           stop="2262-04-11T00:00:07") + rows().replace(
        "2026-01-01", "2262-04-11").replace("2262-04-11T00:00:05", "2263-04-11T00:00:05"),
    "stop_past_2262.oem": OEM_HEAD + meta(stop="2300-01-01T00:00:00") + rows(),
    "start_before_1677.aem": AEM_HEAD.replace("START_TIME = 2026-01-01T00:00:00",
                                              "START_TIME = 1600-001T00:00:00").format(
        extra="") + aem_rows(),
    "epochs_292_years_apart.oem": OEM_HEAD + meta(start="1678-01-01T00:00:00",
                                                  stop="2262-01-01T00:00:00",
                                                  extra="INTERPOLATION = LINEAR\n").replace(
        "INTERPOLATION = LAGRANGE\nINTERPOLATION_DEGREE = 3\n", "")
    + "1678-01-01T00:00:00 0.0 -0.02 0.0 0.0 0.0001 0.0\n"
    + "2262-01-01T00:00:00 0.0 -0.02 0.0 0.0 0.0001 0.0\n",
}

if __name__ == "__main__":
    HERE.mkdir(exist_ok=True)
    for name, text in FIXTURES.items():
        (HERE / name).write_text(text)
    print(f"wrote {len(FIXTURES)} fixtures to {HERE}")  # noqa: T201
