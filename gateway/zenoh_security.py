"""Zenoh transport security of the cell: mutual TLS and the access-control list from its key layout.

The cell's Zenoh traffic meets at one router (the simulated side's session in the simulated cell,
the plant's router, or `gateway zenoh router`). With ``[zenoh.tls]`` every session authenticates
with a certificate signed by the cell's CA, and the router's ``access_control`` (Zenoh 1.x)
lets each role, recognized by its certificate's common name ([zenoh.acl]), do only its part:

=============  ==========================================  ======================================
role           publishes                                   subscribes / queries
=============  ==========================================  ======================================
tracker        {tracker}/pdo/in (88-byte frames)           {tracker}/pdo/out
gateway        {tracker}/pdo/out (commands), plant runs;   {tracker}/pdo/in
               answers plant status queries
plant readers  nothing                                     plant runs, status and latest run
=============  ==========================================  ======================================

Everything else is denied (``default_permission: deny``): a session without a certificate of the
CA cannot connect, and one with another common name can neither forge tracker frames nor command
the tracker, nor read the tracker's frames. (The robot is not on Zenoh: it speaks EthernetKRL over
TCP to the gateway, docs/robot-and-world.md.) See docs/zenoh-security.md.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gateway.cell_config import CellConfig, ZenohConfig
from gateway.tracker.config import TrackerLinkConfig
from runtime.errors import ConfigError
from runtime.zenoh_session import ZenohEndpoints


@dataclass(frozen=True)
class CellKeys:
    """The key expressions of one cell on the bus."""

    tracker_in: str
    tracker_out: str
    plant_runs: str
    plant_status: str
    plant_latest: str

    @classmethod
    def of(cls, config: CellConfig) -> CellKeys:
        """The keys a cell configuration uses."""
        pdo = TrackerLinkConfig.from_mapping(config.tracker.link).keys
        base = f"{config.cycles.plant_prefix}/cell/{config.cycles.cell_id}"
        return cls(pdo.pdo_in, pdo.pdo_out, f"{base}/runs/**", f"{base}/status", f"{base}/runs/latest")


def _rule(rule_id: str, flow: str, messages: list[str], keys: list[str]) -> dict[str, Any]:
    return {"id": rule_id, "permission": "allow", "flows": [flow], "messages": messages, "key_exprs": keys}


def _role_rules(role: str, publishes: list[str], subscribes: list[str], serves: list[str],
                queries: list[str]) -> list[dict[str, Any]]:
    """The allow rules of one role (each flow as the router sees it on that role's link)."""
    rules = []
    if publishes:  # its samples come in; it learns who subscribes (its matching status)
        rules.append(_rule(f"{role} publishes", "ingress", ["put"], publishes))
        rules.append(_rule(f"{role} sees subscribers", "egress", ["declare_subscriber"], publishes))
    if subscribes:  # it declares its subscriber; the samples go out to it
        rules.append(_rule(f"{role} subscribes", "ingress", ["declare_subscriber"], subscribes))
        rules.append(_rule(f"{role} receives", "egress", ["put"], subscribes))
    if serves:  # it declares a queryable; queries go out to it, its replies come in
        rules.append(_rule(f"{role} serves", "ingress", ["declare_queryable", "reply"], serves))
        rules.append(_rule(f"{role} is queried", "egress", ["query"], serves))
    if queries:  # its queries come in, the replies go out to it
        rules.append(_rule(f"{role} queries", "ingress", ["query"], queries))
        rules.append(_rule(f"{role} gets replies", "egress", ["reply", "declare_queryable"], queries))
    return rules


def access_control(config: CellConfig) -> dict[str, Any]:
    """The router's ``access_control`` section for this cell (Zenoh 1.x; JSON is valid JSON5)."""
    k = CellKeys.of(config)
    acl = config.zenoh.acl
    plant_reads = [k.plant_runs, k.plant_status, k.plant_latest]
    roles = {
        "tracker": (acl.tracker, _role_rules("tracker", [k.tracker_in], [k.tracker_out], [], [])),
        "gateway": (acl.gateway, _role_rules("gateway", [k.tracker_out, k.plant_runs], [k.tracker_in],
                                             [k.plant_status, k.plant_latest], [])),
        "plant_readers": (acl.plant_readers, _role_rules("plant reader", [], [k.plant_runs], [], plant_reads)),
    }
    rules: list[dict[str, Any]] = []
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    for role, (names, role_rules) in roles.items():
        if not names:
            continue
        rules += role_rules
        subjects.append({"id": role, "cert_common_names": list(names)})
        policies.append({"id": f"{role} policy", "rules": [r["id"] for r in role_rules], "subjects": [role]})
    return {"enabled": bool(acl.enabled), "default_permission": "deny" if acl.enabled else "allow",
            "rules": rules, "subjects": subjects, "policies": policies}


def _tls(zenoh: ZenohConfig, *, listen: bool, identity: tuple[str, str] | None = None) -> dict[str, Any]:
    tls = zenoh.tls
    assert tls is not None
    out: dict[str, Any] = {"root_ca_certificate": tls.root_ca_certificate, "enable_mtls": True,
                           "verify_name_on_connect": tls.verify_name_on_connect}
    if listen:
        if not tls.router_certificate:
            raise ConfigError("[zenoh.tls]: the router (simulated side, `gateway zenoh router`) needs "
                              "router_certificate and router_private_key")
        out |= {"listen_certificate": tls.router_certificate, "listen_private_key": tls.router_private_key}
    else:
        certificate, key = identity or (tls.certificate, tls.private_key)
        out |= {"connect_certificate": certificate, "connect_private_key": key}
    for key, path in out.items():
        if isinstance(path, str) and not Path(path).is_file():
            raise ConfigError(f"[zenoh.tls]: {key} {path!r} is not a file (create the certificates with "
                              "`gateway zenoh certs --out DIR`, see docs/zenoh-security.md)")
    return out


def _extra(config: CellConfig, *, router: bool, identity: tuple[str, str] | None = None) -> dict[str, str]:
    zenoh = config.zenoh
    extra = {"transport/link/rx/max_message_size": json.dumps(zenoh.limits.max_message_bytes)}
    if zenoh.tls is not None:
        extra["transport/link/tls"] = json.dumps(_tls(zenoh, listen=router, identity=identity))
        extra["transport/link/protocols"] = json.dumps(["tls"])
        if router and zenoh.acl.enabled:
            extra["access_control"] = json.dumps(access_control(config))
    return extra


def router_endpoints(config: CellConfig, listen: tuple[str, ...] | None = None) -> ZenohEndpoints:
    """The router's session: listens on the cell endpoint; with TLS, mutual TLS and the ACL."""
    return ZenohEndpoints(mode="router", listen=listen or (config.tracker.endpoint,),
                          extra=_extra(config, router=True))


def client_endpoints(config: CellConfig, identity: tuple[str, str] | None = None) -> ZenohEndpoints:
    """A client of the cell's router (the gateway, or a tool such as `gateway tracker`): under TLS it
    presents `identity` (certificate, private key), by default the gateway's own ([zenoh.tls] certificate)."""
    return ZenohEndpoints(mode="client", connect=(config.tracker.endpoint,),
                          extra=_extra(config, router=False, identity=identity))


def gateway_endpoints(config: CellConfig) -> ZenohEndpoints:
    """The gateway's session: a client of the router, with its own certificate under TLS."""
    return client_endpoints(config)


#: The [zenoh.tls] certificate and key of each role a tool of the cell may connect as.
ROLE_CERTIFICATES = {"gateway": ("certificate", "private_key"),
                     "tracker": ("tracker_certificate", "tracker_private_key")}


def role_identity(config: CellConfig, role: str) -> tuple[str, str]:
    """The (certificate, private key) files [zenoh.tls] names for a role; ConfigError when it names none."""
    tls = config.zenoh.tls
    if tls is None:
        raise ConfigError("the cell has no [zenoh.tls]: its Zenoh sessions are plain TCP, without certificates")
    cert_key, key_key = ROLE_CERTIFICATES[role]
    certificate, key = getattr(tls, cert_key), getattr(tls, key_key)
    if not certificate:
        raise ConfigError(f"[zenoh.tls] names no {role} certificate: set {cert_key} and {key_key} (the "
                          f"certificate's common name must be in [zenoh.acl] {role}), or give --cert and --key")
    return certificate, key


def certificate_common_name(path: str) -> str:
    """The subject common name of a PEM certificate file; ConfigError when it is unreadable."""
    from cryptography import x509
    from cryptography.x509.oid import NameOID

    try:
        cert = x509.load_pem_x509_certificate(Path(path).read_bytes())
    except (OSError, ValueError) as exc:
        raise ConfigError(f"cannot read the certificate {path!r}: {exc}") from None
    names = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)
    return str(names[0].value) if names else ""


def check_role(config: CellConfig, role: str, certificate: str) -> str:
    """The certificate's common name, after checking that [zenoh.acl] grants it `role` (ConfigError if not)."""
    cn = certificate_common_name(certificate)
    acl = config.zenoh.acl
    names: tuple[str, ...] = {"gateway": acl.gateway, "tracker": acl.tracker}[role]
    if acl.enabled and cn not in names:
        raise ConfigError(f"the certificate {certificate!r} has common name {cn!r}, which [zenoh.acl] does not grant "
                          f"the {role} role ({role} = {list(names)}): the router would deny its traffic; use a "
                          f"{role} certificate or add {cn!r} to [zenoh.acl] {role} (and restart the router)")
    return cn


def router_config_json5(config: CellConfig, listen: tuple[str, ...] | None = None) -> dict[str, Any]:
    """A whole router configuration (for ``zenohd -c`` or another router): mode, listen, TLS, ACL."""
    endpoints = router_endpoints(config, listen)
    doc: dict[str, Any] = {"mode": "router", "listen": {"endpoints": list(endpoints.listen)},
                           "scouting": {"multicast": {"enabled": False}}}
    for path, value in endpoints.extra.items():
        node = doc
        *parents, leaf = path.split("/")
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = json.loads(value)
    return doc


__all__ = ["ROLE_CERTIFICATES", "CellKeys", "access_control", "certificate_common_name", "check_role",
           "client_endpoints", "gateway_endpoints", "role_identity", "router_config_json5", "router_endpoints"]
