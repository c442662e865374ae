"""Session-wide set-up shared by every test folder: the credentials (tests/auth_fixtures.py)."""

import tests.auth_fixtures  # noqa: F401 - sets REOI_API_KEYS_FILE / REOI_SERVICE_TOKEN_FILE before any Settings()
