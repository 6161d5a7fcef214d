"""A recording's header (recording.json) refuses a rate no band has, and its events (events.jsonl) an
event without what the build reads of it, each naming the file."""

from __future__ import annotations

import json
import math

import pytest

from imureach.errors import InputError
from imureach.record.recording import EVENTS_FILE, HEADER_FILE, RecordingHeader, read_recording
from tests.record.sessions import CELLS, header_of, prompts_of


@pytest.mark.hostile("damaged recording")
@pytest.mark.parametrize("rate, shown", [(0.0, "0.0"), (math.inf, "inf"), (-60.0, "-60.0"), (1e9, "1000000000.0")])
def test_an_implausible_rate_in_the_header_is_refused(rate: float, shown: str) -> None:
    data = json.loads(header_of(prompts_of(CELLS)).to_json())
    data["sample_rate_hz"] = rate
    with pytest.raises(InputError) as error:
        RecordingHeader.from_json(json.dumps(data), "rec/recording.json")
    assert str(error.value) == (f"rec/recording.json: missing or malformed field (sample_rate_hz is {shown} (expected "
                                "a finite rate in Hz from 1 to 10000, e.g. 60)); restore recording.json from a copy "
                                "(the samples and events beside it are intact)")


@pytest.mark.hostile("damaged recording")
def test_a_rate_that_is_not_a_number_names_the_file() -> None:
    data = json.loads(header_of(prompts_of(CELLS)).to_json())
    data["sample_rate_hz"] = "sixty"
    with pytest.raises(InputError, match=r"^rec/recording.json: missing or malformed field \(could not convert"):
        RecordingHeader.from_json(json.dumps(data), "rec/recording.json")


@pytest.mark.parametrize("line", ['{}', '[1, 2]', '{"event": "episode", "prompt": 0}',
                                  '{"event": "episode", "prompt": 0, "block": 0, "cell": 3, "segment": 0, '
                                  '"start_counter": 0, "onset_counter": 5}',
                                  '{"event": "donning", "block": "one", "segment": 0, "counter": 0}'])
@pytest.mark.hostile("damaged recording")
def test_an_event_line_without_what_the_build_reads_is_refused(tmp_path, line: str) -> None:
    folder = tmp_path / "rec"
    folder.mkdir()
    (folder / HEADER_FILE).write_text(header_of(prompts_of(CELLS)).to_json())
    (folder / EVENTS_FILE).write_text('{"event": "start", "unix_s": 1.0}\n' + line + "\n" + '{"event": "end"}\n')
    with pytest.raises(InputError, match=rf"^{folder / EVENTS_FILE}:2: not a JSON event line; the file was edited "
                                         r"or damaged \(remove or repair line 2\)$"):
        read_recording(folder)
