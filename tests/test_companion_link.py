"""Connection URLs and the companion CLI's bad-input handling."""

from __future__ import annotations

import pytest

from companion import cli
from companion.config import ConfigError
from companion.link import parse_url


@pytest.mark.parametrize("url, expected", [
    ("udpin://0.0.0.0:14540", ("udpin", "0.0.0.0", 14540)),
    ("udpin:127.0.0.1:14550", ("udpin", "127.0.0.1", 14550)),  # pymavlink's spelling
    ("udpout://192.0.2.1:14550", ("udpout", "192.0.2.1", 14550)),
    ("udpin://:14540", ("udpin", "0.0.0.0", 14540)),
])
def test_urls_in_both_spellings(url, expected):
    assert parse_url(url) == expected


@pytest.mark.parametrize("url", ["tcp://1.2.3.4:5760", "udpin://host", "udp://x:1",
                                 "udpin://h:70000", ""])
def test_bad_urls_are_one_line_config_errors(url):
    with pytest.raises(ConfigError) as info:
        parse_url(url)
    assert "\n" not in str(info.value) and "--connect" in str(info.value)


def test_run_with_a_bad_config_exits_2(tmp_path, capsys):
    bad = tmp_path / "flight.yaml"
    bad.write_text("airframe: seed000-quad\ncontroller: {type: icl}\n"
                   "trajectory: {type: hover, position: [0, 0, -2]}\n")
    assert cli.main(["run", "--connect", "udpin://127.0.0.1:14599", "--config", str(bad)]) == 2
    assert "duration_s: missing" in capsys.readouterr().err
    assert cli.main(["run", "--connect", "tcp://x:1", "--config", str(bad)]) == 2
