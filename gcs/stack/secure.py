"""``gcs up --secure``: a session CA and one certificate per process role, the zenoh
config of each role (TLS with mutual authentication, and zenoh's access control that
says which role may publish or query what), and a generated MAVLink signing key.

Roles (each certificate's common name is its role; zenoh's access control matches the
remote's certificate common name, so a role is what its certificate says):

* ``drone``, ``rover``: the vehicles; their world emulation is the motion-capture
  source of this SITL (the drone process publishes ``<ns>/mocap/drone/pose``, the
  rover's ``<ns>/mocap/rover/pose``) and they alone publish ``<ns>/truth/**`` and the
  lockstep's ticks;
* ``mocap``: an external motion-capture source (``sitl-bridge replay``, a Vicon
  feeder): ``<ns>/mocap/**`` only;
* ``bridge``: the relay and landing supervisor: serves ``<ns>/landing/request``,
  publishes its state and statistics;
* ``gcs``: the ground station: the only role that may query the supervisor;
* ``router``: a zenohd (or a zenoh session in router mode) between machines
  (``gcs secure init --router``).

The CA's private key is never written: once the session's certificates are signed
nobody can mint another one. Keys are written 0600."""
from __future__ import annotations

import datetime
import ipaddress
import json
import os
import secrets
from pathlib import Path

ROLES = ("drone", "rover", "bridge", "gcs", "mocap")
ALL_KINDS = ["put", "delete", "declare_subscriber", "query", "declare_queryable", "reply",
             "liveliness_token", "declare_liveliness_subscriber", "liveliness_query"]
VALID_DAYS = 30


def _cert(name, issuer, public_key, signing_key, ca: bool):
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID
    now = datetime.datetime.now(datetime.timezone.utc)
    b = (x509.CertificateBuilder()
         .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)]))
         .issuer_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, issuer)]))
         .public_key(public_key).serial_number(x509.random_serial_number())
         .not_valid_before(now - datetime.timedelta(minutes=5))
         .not_valid_after(now + datetime.timedelta(days=VALID_DAYS))
         .add_extension(x509.BasicConstraints(ca=ca, path_length=0 if ca else None),
                        critical=True))
    if ca:
        b = b.add_extension(x509.KeyUsage(False, False, False, False, False, True, True,
                                          False, False), critical=True)
    else:       # a role's certificate serves both ends of a link (listen and connect)
        b = b.add_extension(x509.ExtendedKeyUsage(
            [ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]), critical=False)
        b = b.add_extension(x509.SubjectAlternativeName(
            [x509.DNSName("localhost"), x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]),
            critical=False)
    return b.sign(signing_key, hashes.SHA256())


def _write(path: Path, data: bytes, private: bool = False) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600 if private else 0o644)
    with os.fdopen(fd, "wb") as f:
        f.write(data)


def make_pki(out: Path, roles=ROLES, ca_name: str = "ehgo-sitl session CA") -> dict:
    """A fresh CA (its key kept in memory only) and one certificate and key per role
    in ``out``: ``ca.pem``, ``<role>.pem``, ``<role>.key``. Returns {role: (cert, key)}."""
    from cryptography.hazmat.primitives import serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    out.mkdir(parents=True, exist_ok=True)
    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca = _cert(ca_name, ca_name, ca_key.public_key(), ca_key, ca=True)
    _write(out / "ca.pem", ca.public_bytes(serialization.Encoding.PEM))
    files = {}
    for role in roles:
        k = ec.generate_private_key(ec.SECP256R1())
        c = _cert(role, ca_name, k.public_key(), ca_key, ca=False)
        _write(out / f"{role}.pem", c.public_bytes(serialization.Encoding.PEM))
        _write(out / f"{role}.key", k.private_bytes(
            serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
            serialization.NoEncryption()), private=True)
        files[role] = (str(out / f"{role}.pem"), str(out / f"{role}.key"))
    return files


def _rule(rid: str, kinds, flow: str, keys) -> dict:
    return {"id": rid, "permission": "allow", "flows": [flow], "messages": list(kinds),
            "key_exprs": list(keys)}


def ros2_keys(ns: str) -> list[str]:
    """The keys of the session's ROS 2 motion capture (gcs up --mocap-format ros2):
    zenoh-bridge-ros2dds's (inside the namespace) and rmw_zenoh's (behind a domain id)."""
    return [f"{ns}/vrpn_mocap/**", f"*/{ns}/vrpn_mocap/**"]


def acl(ns: str, members=ROLES) -> dict:
    """zenoh's access control for namespace ``ns``: nothing is allowed but what a role
    needs. What comes in is judged by the sender's role (the common name of its
    certificate); every member may be sent anything of the namespace and may subscribe,
    so a wrong role can listen but never publish into another role's keys."""
    n = ns
    grants = [  # (rule, messages, keys, roles that may send them)
        ("mocap", ["put"], [f"{n}/mocap/**", *ros2_keys(n)], ["drone", "rover", "mocap"]),
        ("vehicle state", ["put"], [f"{n}/truth/**", f"{n}/lockstep/tick",
                                    f"{n}/lockstep/done/**"], ["drone", "rover"]),
        ("bridge state", ["put"], [f"{n}/landing/state", f"{n}/bridge/stats"], ["bridge"]),
        ("supervisor query", ["query"], [f"{n}/landing/request"], ["gcs"]),
        ("supervisor serve", ["declare_queryable", "reply"], [f"{n}/landing/request"],
         ["bridge"]),
        ("subscribe", ["declare_subscriber", "declare_liveliness_subscriber",
                       "liveliness_query"], [f"{n}/**", *ros2_keys(n)[1:]], list(members)),
    ] + [(f"alive {r}", ["liveliness_token", "reply"], [f"{n}/lockstep/alive/{r}"], [r])
         for r in ("drone", "rover", "bridge", "gcs")]
    rules = [_rule(rid, kinds, "ingress", keys) for rid, kinds, keys, _ in grants]
    rules.append(_rule("deliver", ALL_KINDS, "egress", [f"{n}/**", *ros2_keys(n)[1:]]))
    policies = [{"id": rid, "rules": [rid], "subjects": [r for r in who if r in members]}
                for rid, _, _, who in grants]
    policies.append({"id": "deliver", "rules": ["deliver"], "subjects": list(members)})
    policies = [p for p in policies if p["subjects"]]
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": [{"id": r, "cert_common_names": [r]} for r in members],
            "policies": policies}


def tls(pki: Path, role: str) -> dict:
    """transport/link/tls of a role: its certificate on both ends of every link, the
    session CA the only one trusted, and the peer's certificate required (mTLS). The
    host name is not checked: the identity is the role the session CA signed."""
    cert, key = str(pki / f"{role}.pem"), str(pki / f"{role}.key")
    return {"root_ca_certificate": str(pki / "ca.pem"), "enable_mtls": True,
            "listen_private_key": key, "listen_certificate": cert,
            "connect_private_key": key, "connect_certificate": cert,
            "verify_name_on_connect": False}


def write_config(path: Path, pki: Path, role: str, ns: str | None, extra: dict | None = None):
    """A zenoh config file (JSON, valid JSON5) for ``role``: TLS, and with ``ns`` the
    access control of that namespace."""
    cfg = {"transport": {"link": {"tls": tls(pki, role)}}}
    if ns is not None:
        cfg["access_control"] = acl(ns)
    cfg.update(extra or {})
    path.write_text(json.dumps(cfg, indent=1) + "\n")
    return str(path)


def prepare(run_dir: Path, ns: str, signing_key: str | None = None) -> dict:
    """``gcs up --secure``: the PKI and one zenoh config per role in RUN/secure, and the
    MAVLink signing key (a fresh one unless given). Returns the session's 'secure'."""
    d = (run_dir / "secure").resolve()
    make_pki(d)
    configs = {r: write_config(d / f"zenoh-{r}.json5", d, r, ns) for r in ROLES}
    key = signing_key or secrets.token_hex(32)
    _write(d / "signing.key", (key + "\n").encode(), private=True)
    return {"dir": str(d), "configs": configs, "signing_key": key}


def endpoint(session: dict, port: int) -> str:
    """tls/ in a secured session, tcp/ otherwise (loopback)."""
    return f"{'tls' if session.get('secure') else 'tcp'}/127.0.0.1:{port}"


def config_for(session: dict, role: str) -> str | None:
    sec = session.get("secure")
    return sec["configs"][role] if sec else None


def describe(session: dict, signed_seen: bool | None) -> str:
    """The line of ``gcs status``: how the session is secured, and what was seen."""
    if not session.get("secure"):
        return "open (no TLS, no access control" + \
            (", MAVLink signed)" if session.get("signing_key") else ", MAVLink unsigned)")
    seen = {True: "the vehicle's telemetry arrives signed", False: "UNSIGNED telemetry seen",
            None: "no telemetry yet"}[signed_seen]
    return (f"secured: zenoh over TLS with mutual authentication (session CA "
            f"{session['secure']['dir']}/ca.pem), access control by role, MAVLink signing "
            f"on every link ({seen})")


def init_router(out: Path, ns: str, router: str) -> dict:
    """Across machines (``gcs secure init DIR --router tls/HOST:PORT``): a CA, a
    certificate per role and one for the router; ``router.json5`` (mode router, listening
    on ``router``, the access control of ``ns``: the router is where roles are judged)
    and ``client-<role>.json5`` (TLS to the router, whose certificate the CA signed; no
    access control of their own: the router is their only link). Returns {name: path}."""
    out = out.resolve()
    make_pki(out, (*ROLES, "router"))
    files = {"router": write_config(out / "router.json5", out, "router", ns, {
        "mode": "router", "listen": {"endpoints": [router]},
        "scouting": {"multicast": {"enabled": False}}})}
    for role in ROLES:
        files[role] = write_config(out / f"client-{role}.json5", out, role, None, {
            "mode": "client", "connect": {"endpoints": [router]},
            "scouting": {"multicast": {"enabled": False}}})
    return files


def cmd_secure(args) -> int:
    """``gcs secure init DIR``: the files of a secured deployment across machines."""
    from gcs.common import EXIT_BAD_INPUT, EXIT_OK, say
    if not args.router.startswith("tls/") or ":" not in args.router:
        say(f"gcs secure init: --router {args.router!r}: expected a tls/HOST:PORT endpoint")
        return EXIT_BAD_INPUT
    files = init_router(Path(args.dir), args.namespace, args.router)
    for name, path in files.items():
        say(f"  {name:7s} {path}")
    say(f"the CA's key was not kept: {args.dir}/ca.pem and the certificates above are the "
        "whole PKI; copy each role's .pem, .key, ca.pem and config to its machine")
    return EXIT_OK
