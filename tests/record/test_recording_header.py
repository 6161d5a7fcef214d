"""A recording's header (recording.json) refuses a rate no band has, naming the file."""

from __future__ import annotations

import json
import math

import pytest

from imureach.errors import InputError
from imureach.record.recording import RecordingHeader
from tests.record.sessions import CELLS, header_of, prompts_of


@pytest.mark.parametrize("rate, shown", [(0.0, "0.0"), (math.inf, "inf"), (-60.0, "-60.0"), (1e9, "1000000000.0")])
def test_an_implausible_rate_in_the_header_is_refused(rate: float, shown: str) -> None:
    data = json.loads(header_of(prompts_of(CELLS)).to_json())
    data["sample_rate_hz"] = rate
    with pytest.raises(InputError) as error:
        RecordingHeader.from_json(json.dumps(data), "rec/recording.json")
    assert str(error.value) == (f"rec/recording.json: missing or malformed field (sample_rate_hz is {shown} (expected "
                                "a finite rate in Hz from 1 to 10000, e.g. 60)); restore recording.json from a copy "
                                "(the samples and events beside it are intact)")


def test_a_rate_that_is_not_a_number_names_the_file() -> None:
    data = json.loads(header_of(prompts_of(CELLS)).to_json())
    data["sample_rate_hz"] = "sixty"
    with pytest.raises(InputError, match=r"^rec/recording.json: missing or malformed field \(could not convert"):
        RecordingHeader.from_json(json.dumps(data), "rec/recording.json")
