"""``redact_url``: no secret of a store URL reaches a log line, the banner or /health."""

from __future__ import annotations

import pytest
from modgait.server.store import redact_url


@pytest.mark.parametrize(("url", "shown"), [
    ("sqlite:///./modgait-data/modgait.db", "sqlite:///./modgait-data/modgait.db"),
    ("mongodb://admin:pw@db:27017/modgait", "mongodb://admin:***@db:27017/modgait"),
    ("mongodb://admin:p@ss@db1,db2/modgait?replicaSet=rs0", "mongodb://admin:***@db1,db2/modgait?replicaSet=rs0"),
    ("mongodb://db/modgait?tls=true&tlsCertificateKeyFile=/k.pem&tlsCertificateKeyFilePassword=hunter2",
     "mongodb://db/modgait?tls=true&tlsCertificateKeyFile=/k.pem&tlsCertificateKeyFilePassword=***"),
    ("mongodb+srv://u:pw@c.example.net/db?authMechanism=MONGODB-AWS&authMechanismProperties=AWS_SESSION_TOKEN:tok",
     "mongodb+srv://u:***@c.example.net/db?authMechanism=MONGODB-AWS&authMechanismProperties=***"),
    ("mongodb://db/x?sslPEMKeyPassword=s3&appname=m", "mongodb://db/x?sslPEMKeyPassword=***&appname=m"),
])  # fmt: skip
def test_every_secret_of_a_url_is_redacted(url, shown):
    assert redact_url(url) == shown
