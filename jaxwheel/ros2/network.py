"""DDS network settings checked without cyclonedds (the configs validate with this at load).

A unicast discovery peer (cyclonedds' ``<Peer address=...>``) is an IPv4 or IPv6 address or a
host name, optionally with a port: ``192.168.1.20``, ``chair-pc.local``, ``10.0.0.5:7410``,
``[fe80::1]:7410``. Without a port cyclonedds tries the domain's discovery ports.
"""

import ipaddress
import re

_HOST_LABEL = re.compile(r"(?!-)[A-Za-z0-9-]{1,63}(?<!-)")
_PORT = re.compile(r"[0-9]{1,5}")


def peer_problem(address) -> str | None:
    """None if ``address`` is a usable discovery peer, else why not (one line)."""
    if not isinstance(address, str) or not address:
        return f"a peer must be a non-empty address string, got {address!r}"
    host, port = _split_port(address)
    if port is not None and not (_PORT.fullmatch(port) and 1 <= int(port) <= 65535):
        return f"peer {address!r}: the port must be 1..65535"
    if is_ip(host) or _is_host_name(host):
        return None
    return (f"peer {address!r}: expected an IP address or host name, optionally with :port "
            "(e.g. 192.168.1.20, chair-pc.local, [fe80::1]:7410)")


def _split_port(address: str) -> tuple[str, str | None]:
    if address.startswith("["):  # [IPv6]:port or [IPv6]
        host, _, rest = address[1:].partition("]")
        return host, (rest[1:] if rest.startswith(":") else (rest or None))
    if address.count(":") == 1:  # host:port (a bare IPv6 address has more colons)
        host, port = address.split(":")
        return host, port
    return address, None


def is_ip(text: str) -> bool:
    """An IPv4 or IPv6 address (not a host name)."""
    try:
        ipaddress.ip_address(text)
    except ValueError:
        return False
    return True


def _is_host_name(text: str) -> bool:
    labels = text.rstrip(".").split(".")
    return len(text) <= 253 and all(_HOST_LABEL.fullmatch(label) for label in labels) \
        and not labels[-1].isdigit()
