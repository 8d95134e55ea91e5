"""The chips' data-sheet facts (imuarm.chips): the device metadata → magnetometer part rule, and its agreement
with the device protocol's MagPart codes."""

import pytest

from imuarm import chips
from imuarm.protocol.messages import MagPart


def test_the_part_codes_are_the_device_protocols():
    assert chips.HMC_PART_CODES == {p.value: p.name for p in MagPart}


@pytest.mark.parametrize(
    "device, expected",
    [
        ({"mag_part": 1, "mag_gain": 3}, ("HMC5843", 3)),
        ({"mag_part": "2", "mag_gain": "5"}, ("HMC5883L", 5)),  # a recording's metadata holds text
        ({}, ("HMC5883L", 1)),  # the Sensor Stick's default
    ],
)
def test_the_metadata_names_the_part_and_gain(device, expected):
    assert chips.mag_part_and_gain(device) == expected


@pytest.mark.parametrize(
    "device, field", [({"mag_part": 3}, "mag_part"), ({"mag_part": "x"}, "mag_part"), ({"mag_gain": 8}, "gain")]
)
def test_metadata_that_names_no_part_is_refused_with_the_field(device, field):
    with pytest.raises(ValueError, match=field):
        chips.mag_part_and_gain(device)
