"""The server's checks before it listens: the loopback rule, the token file, the gate's rules
(in-process: no server needed)."""

from __future__ import annotations

import logging

import pytest

from gxprob.errors import FileFormatError, ValidationError
from gxprob.service import check_host, read_token
from gxprob.service.app import for_http
from gxprob.service.gate import RequestGate, token_matches


@pytest.mark.parametrize("host", ["127.0.0.1", "127.0.0.2", "localhost", "::1", "[::1]"])
def test_loopback_hosts_are_served(host, caplog):
    with caplog.at_level(logging.WARNING):
        check_host(host, allow_remote=False)
    assert caplog.records == []


@pytest.mark.parametrize("host", ["0.0.0.0", "::", "192.168.1.20", "robot.local"])
def test_other_hosts_need_allow_remote_and_then_warn(host, caplog):
    with pytest.raises(ValidationError, match="--allow-remote"):
        check_host(host, allow_remote=False)
    with caplog.at_level(logging.WARNING, logger="gxprob.service.server"):
        check_host(host, allow_remote=True)
    assert "clear text" in caplog.text


def test_the_token_file_is_checked(tmp_path, caplog):
    path = tmp_path / "token"
    with pytest.raises(FileFormatError, match="no such file"):
        read_token(path)
    for weak in ("", "short", "sixteen chars ok", "tøken-with-ünicode-0123456789"):
        path.write_text(weak + "\n")
        path.chmod(0o600)
        with pytest.raises(ValidationError, match="token"):
            read_token(path)
    path.write_text("  a-good-token-0123456789  \nsecond line ignored\n")
    path.chmod(0o600)
    with caplog.at_level(logging.WARNING, logger="gxprob.service.server"):
        assert read_token(path) == "a-good-token-0123456789"
    assert caplog.records == []
    path.chmod(0o644)
    with caplog.at_level(logging.WARNING, logger="gxprob.service.server"):
        read_token(path)
    assert "chmod 600" in caplog.text


def test_the_gate_compares_the_whole_header():
    token = "a-good-token-0123456789"
    assert token_matches(b"Bearer a-good-token-0123456789", token)
    for wrong in (b"", b"Bearer", b"a-good-token-0123456789", b"Bearer a-good-token-012345678",
                  b"Basic a-good-token-0123456789", b"Bearer a-good-token-0123456789x"):  # fmt: skip
        assert not token_matches(wrong, token), wrong
    assert RequestGate.is_public("/health") and RequestGate.is_public("/static-offline-docs/x.js")
    assert not RequestGate.is_public("/teach") and not RequestGate.is_public("/healthz")


def test_the_knowledge_bases_advice_is_rephrased_for_http():
    text = for_http(
        "unknown object 'cup'; observe it first with kb.observe(cloud, name) (known objects: [])"
    )
    assert text == "unknown object 'cup'; observe it first (POST /observe) (known objects: [])"
    text = for_http(
        "task 'x' has not been taught; teach a gxprob.Demonstration(task='x', ...) first"
    )
    assert text.endswith("teach it first (POST /teach with task 'x')")
