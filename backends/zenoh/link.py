"""The Zenoh session of the backend (and of ``isoplan sim-robot``): configuration and opening.

Only the endpoints given are used (``connect``/``listen``); multicast and gossip scouting
are off, so nothing is discovered behind the lab's back. TLS and user/password settings
are passed through to the Zenoh configuration (``transport/link/tls/*``,
``transport/auth/usrpwd/*``); a full Zenoh JSON5 file may be given as ``zenoh_config`` and
the explicit settings override it. Reconnection is Zenoh's own: a lost link is retried
every 0.25 s to 1 s (``connect/retry``) for as long as the session lives.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from isoplan.spec.errors import BackendUnavailable, UsageError

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
MODES = ("client", "peer", "router")
TLS_KEYS = (
    "root_ca_certificate",
    "connect_certificate",
    "connect_private_key",
    "listen_certificate",
    "listen_private_key",
    "enable_mtls",
    "verify_name_on_connect",
)
"""Keys of the ``tls`` setting, copied to ``transport/link/tls/<key>`` of the Zenoh config."""


def _endpoints(value: Any, what: str) -> tuple[str, ...]:
    if value is None:
        return ()
    if isinstance(value, str):  # one endpoint, or several joined by commas (-o connect=A,B)
        value = [v.strip() for v in value.split(",") if v.strip()]
    items = list(value)
    for item in items:
        if not isinstance(item, str) or "/" not in item:
            raise UsageError(f"{what}: a Zenoh endpoint looks like tcp/HOST:PORT, got {item!r}")
    return tuple(items)


@dataclass(frozen=True)
class LinkSettings:
    """Where and how to connect (the ``options.settings`` keys are the field names)."""

    connect: tuple[str, ...] = (DEFAULT_ENDPOINT,)
    listen: tuple[str, ...] = ()
    mode: str = "client"
    tls: Mapping[str, Any] = field(default_factory=dict)
    user: str | None = None
    password: str | None = None
    zenoh_config: str | None = None
    open_timeout: float = 5.0

    @classmethod
    def from_settings(
        cls, settings: Mapping[str, Any], *, default_mode: str = "client"
    ) -> LinkSettings:
        """Read ``connect``, ``listen``, ``mode``, ``tls``, ``user``, ``password``,
        ``zenoh_config`` and ``open_timeout`` from backend settings; raise ``UsageError``."""
        connect = _endpoints(settings.get("connect"), "--connect")
        listen = _endpoints(settings.get("listen"), "--listen")
        mode = settings.get("mode") or default_mode
        if mode not in MODES:
            raise UsageError(f"--mode must be one of {', '.join(MODES)}, got {mode!r}")
        if not connect and not listen:
            connect = (DEFAULT_ENDPOINT,)
        tls = dict(settings.get("tls") or {})
        tls.update(
            {k.split(".", 1)[1]: v for k, v in settings.items() if k.startswith("tls.")}
        )  # -o tls.root_ca_certificate=ca.pem
        unknown = sorted(set(tls) - set(TLS_KEYS))
        if unknown:
            raise UsageError(f"unknown TLS setting(s) {unknown}; known: {', '.join(TLS_KEYS)}")
        user, password = settings.get("user"), settings.get("password")
        if (user is None) != (password is None):
            raise UsageError("Zenoh authentication needs both a user and a password")
        return cls(
            connect=connect,
            listen=listen,
            mode=mode,
            tls=tls,
            user=user,
            password=password,
            zenoh_config=settings.get("zenoh_config"),
            open_timeout=float(settings.get("open_timeout", 5.0)),
        )

    def config(self) -> Any:
        """The ``zenoh.Config`` of these settings."""
        import zenoh

        if self.zenoh_config:
            try:
                cfg = zenoh.Config.from_file(self.zenoh_config)
            except Exception as exc:
                raise UsageError(f"cannot read Zenoh config {self.zenoh_config}: {exc}") from exc
        else:
            cfg = zenoh.Config()
        values: list[tuple[str, Any]] = [
            ("mode", self.mode),
            ("connect/endpoints", list(self.connect)),
            ("listen/endpoints", list(self.listen)),
            ("scouting/multicast/enabled", False),
            ("scouting/gossip/enabled", False),
            ("timestamping/enabled", True),  # zenoh-ext advanced publishers (latched topics)
            ("connect/timeout_ms", int(self.open_timeout * 1000)),
            ("connect/exit_on_failure", self.mode == "client"),
            (
                "connect/retry",
                {"period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2},
            ),
        ]
        values += [(f"transport/link/tls/{k}", v) for k, v in self.tls.items()]
        if self.user is not None:
            values += [
                ("transport/auth/usrpwd/user", self.user),
                ("transport/auth/usrpwd/password", self.password),
            ]
        for key, value in values:
            try:
                cfg.insert_json5(key, json.dumps(value))
            except Exception as exc:
                raise UsageError(f"Zenoh configuration {key}={value!r} rejected: {exc}") from exc
        return cfg

    def describe(self) -> str:
        where = ", ".join(
            [*(f"connect {e}" for e in self.connect), *(f"listen {e}" for e in self.listen)]
        )
        return f"{self.mode} ({where})"


def open_session(link: LinkSettings) -> Any:
    """Open a Zenoh session; raise ``BackendUnavailable`` naming the endpoints on failure."""
    try:
        import zenoh
    except ImportError as exc:  # pragma: no cover - zenoh is a dependency
        raise BackendUnavailable(f"the zenoh backend needs eclipse-zenoh: {exc}") from exc
    try:
        return zenoh.open(link.config())
    except zenoh.ZError as exc:
        raise BackendUnavailable(
            f"cannot open Zenoh session {link.describe()}: {zenoh_reason(exc)}"
        ) from exc


def zenoh_reason(exc: BaseException) -> str:
    """A Zenoh error's text without the Rust source location zenoh appends (`` at /…``)."""
    return str(exc).split(" at /")[0]


ZENOH_TIMEOUT = "Timeout"
"""The error reply Zenoh gives a query that a matched queryable did not answer in time."""


def reply_error(reply: Any) -> str | None:
    """The text of a query's error reply, or None when it is Zenoh's timeout: nobody answered
    in time (a server that died before its declaration expired, or one too busy), which the
    caller treats as no answer at all."""
    why = reply.err.payload.to_bytes().decode(errors="replace")
    return None if why == ZENOH_TIMEOUT else why
