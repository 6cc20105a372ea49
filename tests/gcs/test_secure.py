"""gcs/stack/secure.py without processes: the session CA and the role certificates, the
access control it writes, and the command lines of a secured `gcs up`."""
import argparse
import json
import stat

from cryptography import x509
from cryptography.hazmat.primitives.asymmetric import ec

from gcs.stack.secure import ROLES, acl, make_pki, prepare
from gcs.stack.session import process_argvs


def test_every_role_certificate_is_signed_by_the_session_ca_and_keys_are_private(tmp_path):
    make_pki(tmp_path)
    ca = x509.load_pem_x509_certificate((tmp_path / "ca.pem").read_bytes())
    assert not (tmp_path / "ca.key").exists()        # nobody mints another certificate
    for role in ROLES:
        c = x509.load_pem_x509_certificate((tmp_path / f"{role}.pem").read_bytes())
        assert c.subject.rfc4514_string() == f"CN={role}"
        ca.public_key().verify(c.signature, c.tbs_certificate_bytes,
                               ec.ECDSA(c.signature_hash_algorithm))
        assert stat.S_IMODE((tmp_path / f"{role}.key").stat().st_mode) == 0o600


def allowed(a: dict, role: str, kind: str, key: str) -> bool:
    """Who may send ``kind`` on exactly ``key`` (the rules name plain keys or **)."""
    rules = {r["id"]: r for r in a["rules"]}
    for p in a["policies"]:
        if role not in p["subjects"]:
            continue
        for rid in p["rules"]:
            r = rules[rid]
            if "ingress" in r["flows"] and kind in r["messages"] and any(
                    k == key or (k.endswith("/**") and key.startswith(k[:-2]))
                    for k in r["key_exprs"]):
                return True
    return False


def test_the_access_control_grants_each_role_only_its_own_keys():
    a = acl("ns")
    assert a["default_permission"] == "deny"
    mocap = {r for r in ROLES if allowed(a, r, "put", "ns/mocap/drone/pose")}
    assert mocap == {"drone", "rover", "mocap"}
    assert {r for r in ROLES if allowed(a, r, "put", "ns/truth/drone/state")} == \
        {"drone", "rover"}
    assert {r for r in ROLES if allowed(a, r, "query", "ns/landing/request")} == {"gcs"}
    assert {r for r in ROLES if allowed(a, r, "reply", "ns/landing/request")} == {"bridge"}
    assert not any(allowed(a, r, "put", "other/mocap/drone/pose") for r in ROLES)
    assert all(allowed(a, r, "declare_subscriber", "ns/bridge/stats") for r in ROLES)


def test_a_secured_up_gives_every_process_tls_endpoints_and_its_role_config(tmp_path):
    sec = prepare(tmp_path, "sitl")
    assert len(sec.pop("signing_key")) == 64
    args = argparse.Namespace(speed=2.0, scenario=None, drone_config=None, rover_config=None,
                              rover_mode="AUTO", signing_key="ab" * 32, set_drone=None,
                              set_rover=None, set_bridge=None, realtime=False, seed=None,
                              lockstep_timeout=20.0)
    from gcs.protocol.ports import port_plan
    argvs = process_argvs(args, port_plan(0), tmp_path, (), sec)
    for name in ("vehicle", "rover", "bridge"):
        text = " ".join(argvs[name])
        assert "tcp/" not in text and "tls/127.0.0.1:" in text
        role = "drone" if name == "vehicle" else name
        assert f"zenoh.config={json.dumps(sec['configs'][role])}" in argvs[name]
        cfg = json.loads(open(sec["configs"][role]).read())
        assert cfg["transport"]["link"]["tls"]["enable_mtls"] is True
