"""Can a participant's tablet reach the questionnaire links? Warnings for the two usual
mistakes on a lab network: links pointing at this computer's loopback address, and a server
listening on loopback only."""

from __future__ import annotations

import ipaddress
import socket
from urllib.parse import urlsplit

LOOPBACK_NAMES = frozenset({"localhost", "localhost.localdomain", "ip6-localhost"})


def is_loopback(host: str | None) -> bool:
    """True for 127.x.x.x, ::1 and localhost (names a tablet cannot use to reach us)."""
    if not host:
        return False
    host = host.strip("[]").lower()
    if host in LOOPBACK_NAMES or host.endswith(".localhost"):
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def lan_address() -> str | None:
    """This computer's address on the lab network, as the routing table sees it (no packet is
    sent: connecting a UDP socket only picks the outgoing interface)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        try:
            probe.connect(("10.254.254.254", 9))
            address = str(probe.getsockname()[0])
        except OSError:
            return None
    return None if is_loopback(address) or address == "0.0.0.0" else address


def suggested_base_url(port: int) -> str:
    address = lan_address() or "<this computer's address>"
    return f"http://{address}:{port}"


def link_warning(*, base_url: str, bound_host: str, port: int) -> str | None:
    """Why a tablet would not open the questionnaire links made with ``base_url``, or None."""
    link_host = urlsplit(base_url).hostname
    fix = (
        f"Serve with `study-app serve --host 0.0.0.0` and set "
        f"STUDY_APP_PUBLIC_BASE_URL={suggested_base_url(port)} (see docs/dashboard.md, "
        '"A tablet on the lab network").'
    )
    if is_loopback(link_host):
        return (
            f"The questionnaire links point at {link_host}, which is this computer itself: a "
            f"tablet cannot open them. {fix}"
        )
    if is_loopback(bound_host):
        return (
            f"The server listens on {bound_host} only, so a tablet cannot connect to "
            f"{link_host}. {fix}"
        )
    return None
