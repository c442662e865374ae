"""`reoi keys init` / `reoi keys add`, the keys file format, and request ids that cannot forge log text."""

from __future__ import annotations

import logging
import stat

import pytest
from typer.testing import CliRunner

from shared.auth import Authenticator, parse_keys, sha256_hex
from shared.logs import accept_request_id, configure_logging, loggable, reset_request_id, set_request_id


@pytest.fixture
def files(tmp_path, monkeypatch):
    keys, token = tmp_path / "secrets" / "api_keys", tmp_path / "secrets" / "service_token"
    monkeypatch.setenv("REOI_API_KEYS_FILE", str(keys))
    monkeypatch.setenv("REOI_SERVICE_TOKEN_FILE", str(token))
    from shared.settings import get_settings

    get_settings.cache_clear()
    yield keys, token
    get_settings.cache_clear()


def _reoi(*args):
    from reoi.cli import app

    return CliRunner().invoke(app, list(args))


def _mode(path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_keys_init_creates_private_files_once(files):
    keys, token = files
    assert _reoi("keys", "init").exit_code == 0
    assert _mode(keys) == _mode(token) == 0o600
    first = token.read_text()
    assert len(first.strip()) >= 32 and parse_keys(keys.read_text()) == []
    result = _reoi("keys", "init")
    assert result.exit_code == 0 and "exists" in result.output
    assert token.read_text() == first, "idempotent: the token is not replaced"


def test_keys_add_prints_the_key_once_and_stores_only_its_hash(files):
    keys, token = files
    _reoi("keys", "init")
    result = _reoi("keys", "add", "robot-1")
    assert result.exit_code == 0, result.output
    key = result.stdout.strip().splitlines()[-1]
    assert key not in keys.read_text() and parse_keys(keys.read_text()) == [("robot-1", sha256_hex(key))]
    assert Authenticator(keys, token).robot(key) == "robot-1" and _mode(keys) == 0o600
    again = _reoi("keys", "add", "robot-2").stdout.strip().splitlines()[-1]
    assert again != key and Authenticator(keys, token).robot(again) == "robot-2"


@pytest.mark.parametrize("name", ["robot-1", "bad name", "a:b", ""])
def test_keys_add_refuses_bad_and_duplicate_names(files, name):
    _reoi("keys", "add", "robot-1")
    result = _reoi("keys", "add", name)
    assert result.exit_code != 0


def test_malformed_key_lines_are_ignored_without_echoing_them():
    good = sha256_hex("k")
    assert parse_keys(f"# comment\n\na:{good}\nb:nothex\nreoi_cleartext_key\nc:{good.upper()}\n") == [
        ("a", good), ("c", good)]


def test_request_ids_are_validated_and_escaped(caplog):
    assert accept_request_id("robot-7:run.1_a") == "robot-7:run.1_a"
    for bad in ("inj1] forged [x", "a" * 129, "", None, "tab\there"):
        assert accept_request_id(bad) != bad
    assert loggable("inj1] reoi.gateway.flow: operator override\n") == "inj1??reoi.gateway.flow:?operator?override?"
    configure_logging("test")
    token = set_request_id("x] forged\nline")
    try:
        record = logging.LogRecord("t", logging.INFO, __file__, 1, "msg", None, None)
        for handler in logging.getLogger().handlers:
            for f in handler.filters:
                f.filter(record)
    finally:
        reset_request_id(token)
    assert record.request_id == "x??forged?line"
