"""TLS and user/password settings really reach Zenoh: a router with a certificate and a
password dictionary on 127.0.0.1, and the backend's link settings connecting to it."""

from __future__ import annotations

import json
import shutil
import subprocess
import time
from pathlib import Path

import pytest
from fakes import free_endpoint
from isoplan.backends.zenoh.link import LinkSettings, open_session
from isoplan.spec.errors import BackendUnavailable

pytestmark = pytest.mark.zenoh


def _certificates(tmp: Path) -> None:
    def ssl(*args: str) -> None:
        subprocess.run(["openssl", *args], cwd=tmp, check=True, capture_output=True)

    ssl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", "ca.key", "-out", "ca.pem",
        "-days", "2", "-subj", "/CN=isoplan-test-ca")  # fmt: skip
    ssl("req", "-newkey", "rsa:2048", "-nodes", "-keyout", "srv.key", "-out", "srv.csr",
        "-subj", "/CN=localhost")  # fmt: skip
    (tmp / "ext.cnf").write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\n")
    ssl("x509", "-req", "-in", "srv.csr", "-CA", "ca.pem", "-CAkey", "ca.key", "-CAcreateserial",
        "-out", "srv.pem", "-days", "2", "-extfile", "ext.cnf")  # fmt: skip


@pytest.mark.skipif(shutil.which("openssl") is None, reason="needs openssl to make certificates")
def test_tls_and_password_reach_the_zenoh_configuration(tmp_path: Path) -> None:
    _certificates(tmp_path)
    (tmp_path / "users.txt").write_text("isoplan:secret\n")
    endpoint = free_endpoint("tls", "localhost")
    router_link = LinkSettings.from_settings(
        {
            "listen": endpoint,
            "connect": [],
            "mode": "router",
            "tls.listen_certificate": str(tmp_path / "srv.pem"),
            "tls.listen_private_key": str(tmp_path / "srv.key"),
        }
    )
    cfg = router_link.config()
    cfg.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(str(tmp_path / "users.txt")))  # fmt: skip
    import zenoh

    router = zenoh.open(cfg)
    got: list[bytes] = []
    sub = router.declare_subscriber("isoplan/test", lambda s: got.append(s.payload.to_bytes()))
    ca = {"tls.root_ca_certificate": str(tmp_path / "ca.pem"), "open_timeout": 1}
    try:
        client = open_session(
            LinkSettings.from_settings({"connect": endpoint, "user": "isoplan", "password": "secret", **ca})
        )  # fmt: skip
        time.sleep(0.2)
        client.put("isoplan/test", b"over tls")
        deadline = time.monotonic() + 2
        while not got and time.monotonic() < deadline:
            time.sleep(0.02)
        client.close()
        assert got == [b"over tls"]
        with pytest.raises(BackendUnavailable, match=endpoint):
            open_session(
                LinkSettings.from_settings({"connect": endpoint, "user": "isoplan", "password": "wrong", **ca})
            )  # fmt: skip
        with pytest.raises(BackendUnavailable):  # no CA: the server certificate is not trusted
            open_session(LinkSettings.from_settings({"connect": endpoint, "user": "isoplan", "password": "secret", "open_timeout": 1}))  # fmt: skip
    finally:
        sub.undeclare()
        router.close()


def test_nobody_at_the_endpoint_is_backend_unavailable() -> None:
    endpoint = free_endpoint()
    with pytest.raises(BackendUnavailable, match=f"cannot open Zenoh session client \\(connect {endpoint}\\)"):  # fmt: skip
        open_session(LinkSettings.from_settings({"connect": endpoint, "open_timeout": 0.3}))
