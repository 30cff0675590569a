"""The site broker's own security: TLS, an account per vehicle, and an ACL that lets each
vehicle write only its own topics (Mosquitto's password file and ACL file).

With ``BrokerAccess.broker_acl`` the server takes the broker's word for who sent a
message: a vehicle logs in to the broker as its own name, the ACL lets it publish only
under ``vibrack/<its name>/``, so the topic names the sender and no token travels in a
payload (``terminal.transport.MqttSender`` leaves it out). The server still refuses a
vehicle that is unknown or revoked in its store. Without it, each message carries its
vehicle's token, checked by the server (a broker on a closed network only).

``acl_text`` writes the ACL for Mosquitto's ``acl_file``; passwords are set with
``mosquitto_passwd`` (docs/monitoring.md, "Securing the broker").
"""

from __future__ import annotations

import ssl
from dataclasses import dataclass
from pathlib import Path

from vibrack.errors import VibrackError

#: the server's broker account (``vibrack serve --mqtt-user``)
SERVER_USER = "vibrack-server"


@dataclass(frozen=True)
class BrokerAccess:
    """How a client reaches the broker: TLS (the CA that signed the broker's certificate),
    an account, and whether the broker's ACL vouches for each vehicle's topics."""

    tls_ca: str | None = None
    username: str | None = None
    password: str | None = None
    broker_acl: bool = False

    @classmethod
    def from_options(
        cls,
        tls_ca: Path | None,
        user: str | None,
        password_file: Path | None,
        broker_acl: bool = False,
    ) -> BrokerAccess:
        """From the command line's ``--mqtt-tls-ca``, ``--mqtt-user``,
        ``--mqtt-password-file`` (its first line; never a password on the command line).

        Raises:
            VibrackError: ``invalid_input`` naming the missing file or option."""
        if tls_ca is not None and not Path(tls_ca).is_file():
            raise VibrackError("invalid_input", f"--mqtt-tls-ca {tls_ca}: no such file")
        password = None
        if password_file is not None:
            if user is None:
                raise VibrackError("invalid_input", "--mqtt-password-file needs --mqtt-user")
            try:
                password = Path(password_file).read_text().splitlines()[0]
            except (OSError, IndexError):
                raise VibrackError(
                    "invalid_input", f"--mqtt-password-file {password_file}: unreadable or empty"
                ) from None
        if broker_acl and user is None:
            raise VibrackError(
                "invalid_input", "--mqtt-broker-acl: the broker can vouch only for clients "
                "with accounts: give --mqtt-user and --mqtt-password-file",
            )  # fmt: skip
        return cls(None if tls_ca is None else str(tls_ca), user, password, broker_acl)

    def apply(self, client) -> None:
        """Set TLS and the account on a paho client before it connects."""
        if self.tls_ca is not None:
            client.tls_set(ca_certs=self.tls_ca, tls_version=ssl.PROTOCOL_TLS_CLIENT)
        if self.username is not None:
            client.username_pw_set(self.username, self.password)


def acl_text(server_user: str = SERVER_USER) -> str:
    """Mosquitto's ACL: every account may write only its own machine's topics and read its
    own acks (``%u``: the account name = the machine's name); the server's account reads
    every machine's messages and writes their acks."""
    return "\n".join(
        [
            "# vibrack: each vehicle's account writes only vibrack/<its name>/...",
            "pattern write vibrack/%u/insertions",
            "pattern write vibrack/%u/telemetry",
            "pattern write vibrack/%u/status",
            "pattern read vibrack/%u/acks",
            "",
            f"user {server_user}",
            "topic read vibrack/+/insertions",
            "topic read vibrack/+/telemetry",
            "topic read vibrack/+/status",
            "topic write vibrack/+/acks",
            "",
        ]
    )
