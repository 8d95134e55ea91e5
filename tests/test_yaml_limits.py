"""imuarm's YAML reader refuses alias bombs and oversized texts before building anything, and its file readers quote
bad values cut short.

The bomb ("billion laughs": nine levels of nine aliases, a few hundred bytes that build 9⁹ items) sits in the
`device_id` of an otherwise valid calibration file, given to the real `imuarm attitude --calibration` in a child
process with a time and memory bound: before, the reader quoted the value with repr and ran for minutes.
"""

from __future__ import annotations

import resource
import subprocess
import sys

import pytest

from imuarm import yamlio
from imuarm.calibration import file as calfile
from imuarm.calibration import noise
from imuarm.calibration.model import Calibration, CalibrationFileError
from imuarm.device import DeviceLink
from imuarm.record import Recorder
from imuarm.sim.device_model import DeviceModel
from imuarm.sim.faults import load_faults
from imuarm.sim.handheld import make_handheld
from imuarm.sim.link import SimLink
from imuarm.teleop.config import TeleopConfig

CHILD_TIMEOUT_S = 60.0  # the refusal takes well under a second; the old reader ran for minutes
CHILD_MEMORY_BYTES = 2 * 2**30


def _bomb(levels: int = 9, width: int = 9) -> str:
    """A flow sequence whose items anchor lists of aliases to the item before: width**levels leaves."""
    items = ["&l0 [" + ", ".join(["lol"] * width) + "]"]
    for i in range(1, levels):
        items.append(f"&l{i} [" + ", ".join([f"*l{i - 1}"] * width) + "]")
    return "[" + ", ".join(items) + "]"


def _calibration_text(**replace_lines) -> str:
    """A valid calibration file's text with some top-level lines replaced (key → new value text)."""
    lines = calfile.dumps(Calibration.nominal(device_id=7)).splitlines()
    for key, value in replace_lines.items():
        lines = [f"{key}: {value}" if line.startswith(f"{key}:") else line for line in lines]
    return "\n".join(lines) + "\n"


def _limit_memory() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (CHILD_MEMORY_BYTES, CHILD_MEMORY_BYTES))


def test_an_alias_bomb_in_a_calibration_file_is_refused_at_once_by_imuarm_attitude(tmp_path):
    rec, bomb = tmp_path / "r.mcap", tmp_path / "bomb.yaml"
    link = DeviceLink(SimLink(make_handheld(seed=3)))
    with Recorder(rec, source="test") as r:
        r.attach(link)
        link.identify()
        link.start_stream()
        list(link.samples(duration_s=1.0))
        link.stop_stream()
    bomb.write_text(_calibration_text(device_id=_bomb()))
    done = subprocess.run(
        [sys.executable, "-m", "imuarm.cli", "attitude", "--input", str(rec), "--calibration", str(bomb)],
        capture_output=True,
        text=True,
        timeout=CHILD_TIMEOUT_S,
        preexec_fn=_limit_memory,
    )
    assert done.returncode == 2
    assert f"imuarm attitude: error: {bomb}: more than {yamlio.MAX_ALIASES} YAML aliases" in done.stderr
    assert "Traceback" not in done.stderr and len(done.stderr) < 500


def test_a_calibration_file_with_a_few_aliases_still_loads():
    text = _calibration_text(base_tilt_rad="&tilt [0.001, 0.002]", base_tilt_std_rad="*tilt")
    cal = calfile.loads(text)
    assert cal.base_tilt_rad == cal.base_tilt_std_rad == (0.001, 0.002)


def test_a_text_past_the_size_limit_is_refused_before_it_is_parsed():
    text = _calibration_text() + "# " + "x" * yamlio.MAX_TEXT_CHARS + "\n"
    with pytest.raises(CalibrationFileError, match=f"more than the {yamlio.MAX_TEXT_CHARS} an imuarm YAML file"):
        calfile.loads(text, "big.yaml")


def test_a_huge_bad_value_is_quoted_cut_short():
    long_name = "x" * 100_000
    with pytest.raises(CalibrationFileError) as raised:
        calfile.loads(_calibration_text(device_id=f'"{long_name}"'), "cal.yaml")
    message = str(raised.value)
    assert message.startswith("cal.yaml: device_id: expected an integer") and len(message) < 200
    with pytest.raises(CalibrationFileError) as raised:
        calfile.loads(_calibration_text(method=f'"{long_name}"'), "cal.yaml")
    assert str(raised.value).startswith("cal.yaml: method: must be one of") and len(str(raised.value)) < 200


def test_a_number_with_thousands_of_digits_is_refused_as_not_valid_yaml():
    with pytest.raises(CalibrationFileError, match="cal.yaml: not valid YAML"):
        calfile.loads(_calibration_text(device_id="1" * 5000), "cal.yaml")


@pytest.mark.parametrize(
    "load",
    [
        lambda p: calfile.load(p),
        lambda p: noise.load_noise(p),
        lambda p: TeleopConfig.from_yaml(p),
        lambda p: DeviceModel.from_yaml(p),
        lambda p: load_faults(p),
    ],
    ids=["calibration", "noise", "teleop", "device_model", "faults"],
)
def test_every_yaml_file_reader_refuses_an_alias_bomb_naming_the_file(tmp_path, load):
    path = tmp_path / "f.yaml"
    path.write_text("root: " + _bomb(3, 9) + "\n")  # 18 aliases, 729 leaves
    with pytest.raises(ValueError, match=f"{path}: more than {yamlio.MAX_ALIASES} YAML aliases"):
        load(path)
