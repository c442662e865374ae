"""The test session's credentials, in ONE place: a robot key and the service token, written once per
test process to a private temp folder that REOI_API_KEYS_FILE / REOI_SERVICE_TOKEN_FILE point at.

The root conftest imports this module first, so every `Settings()` of the session (and every app it
builds) already sees these files. Tests send `ROBOT_HEADERS` to the gateway's /v1/* and
`SERVICE_HEADERS` to a stage: `TestClient(app, headers=SERVICE_HEADERS)`.
"""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
from pathlib import Path

from shared.auth import new_secret, sha256_hex

ROBOT_NAME = "test-robot"
ROBOT_KEY = new_secret()
SERVICE_TOKEN = new_secret()
ROBOT_HEADERS = {"Authorization": f"Bearer {ROBOT_KEY}"}
SERVICE_HEADERS = {"Authorization": f"Bearer {SERVICE_TOKEN}"}

SECRETS_DIR = Path(tempfile.mkdtemp(prefix="reoi-test-secrets-"))
API_KEYS_FILE = SECRETS_DIR / "api_keys"
SERVICE_TOKEN_FILE = SECRETS_DIR / "service_token"
API_KEYS_FILE.write_text(f"{ROBOT_NAME}:{sha256_hex(ROBOT_KEY)}\n")
SERVICE_TOKEN_FILE.write_text(SERVICE_TOKEN + "\n")
for _path in (API_KEYS_FILE, SERVICE_TOKEN_FILE):
    _path.chmod(0o600)
os.environ["REOI_API_KEYS_FILE"] = str(API_KEYS_FILE)
os.environ["REOI_SERVICE_TOKEN_FILE"] = str(SERVICE_TOKEN_FILE)
atexit.register(shutil.rmtree, SECRETS_DIR, ignore_errors=True)
