"""A locked-down Zenoh bus: authenticated processes and access control derived from the graph.

Every process of a launched graph is a *principal* (its node name). Rules:

- a topic may be put (or deleted) only by the nodes the graph declares as its producers: in
  particular only the central unit puts ``vehicle/actuator_command`` and only the simulator or the
  drivers put ``sensors/*``; every other principal is denied, on ingress, at every receiving process;
- a node's liveliness token (``forkpilot/<vehicle>/alive/<node>``) may be declared only by that
  node, so a rogue process cannot keep a dead node looking alive;
- extra principals (``extra``: a recorder, a monitor) may subscribe to everything and put nothing
  that the graph owns.

Identity comes from one of two authenticated mechanisms (an unauthenticated peer cannot open a link
at all, so "everyone else" in a rule is the complete list of the other principals):

- ``usrpwd``: Zenoh's user/password authentication; each principal gets a random password
  (:mod:`secrets`) and every process reads the same dictionary file (mode 0600). ACL subjects match
  ``usernames``. Only the side that *opens* a link presents credentials, so the ACL can judge a
  remote only on links the remote dialled: ``forkpilot launch`` therefore runs user/password as a
  star, every process a client of the launcher's router (tested: a receiver that dials a rogue
  peer itself does receive its forged puts).
- ``tls``: mutual TLS with a private CA (made with the ``openssl`` command line when it is
  installed); each principal gets a certificate whose common name is its node name; ACL subjects
  match ``cert_common_names``. Links are encrypted as well as authenticated.

Interpretation: the issue asks that "only the central unit may publish actuator commands and only
the simulator / drivers may publish raw sensor topics". We enforce the general rule of which those
are cases — a topic's only publishers are its producers in the graph — because a forged odometry or
safety demand is as dangerous as a forged actuator command. Enforcement is on *ingress* at every
receiver: a process that runs a config without the ACL can still send, but nobody accepts.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

from forkpilot.bus.registry import TOPICS
from forkpilot.errors import ConfigError, InputError

PREFIX = "forkpilot"


def topic_key(vehicle: str, topic: str) -> str:
    return f"{PREFIX}/{vehicle}/{topic}"


def alive_key(vehicle: str, node: str) -> str:
    return f"{PREFIX}/{vehicle}/alive/{node}"


def _rule_id(kind: str, name: str) -> str:
    return f"{kind}:{name}"


def acl_block(vehicle: str, producers: dict[str, list[str]], principals: list[str], subject_field: str = "usernames") -> dict:
    """The ``access_control`` block: for each produced topic, deny put/delete on ingress from every
    principal that is not one of its producers; for each node, deny its liveliness token to others.

    ``producers`` maps topic -> producing node names (from the graph); ``principals`` lists every
    process name that may connect (nodes and extras)."""
    if subject_field not in ("usernames", "cert_common_names"):
        raise ConfigError(f"subject_field must be 'usernames' or 'cert_common_names', got {subject_field!r}")
    principals = sorted(set(principals))
    unknown = sorted({p for ps in producers.values() for p in ps} - set(principals))
    if unknown:
        raise ConfigError(f"producers {', '.join(unknown)} are not among the principals")
    rules, policies = [], []
    subjects = [{"id": p, subject_field: [p]} for p in principals]
    for topic in sorted(producers):
        if topic not in TOPICS:
            raise ConfigError(f"unknown topic {topic!r} in the producers")
        others = [p for p in principals if p not in producers[topic]]
        if not others:
            continue
        rid = _rule_id("put", topic)
        rules.append({"id": rid, "permission": "deny", "flows": ["ingress"], "messages": ["put", "delete"], "key_exprs": [topic_key(vehicle, topic)]})
        policies.append({"id": f"only-producers:{topic}", "rules": [rid], "subjects": others})
    nodes = sorted({p for ps in producers.values() for p in ps})
    for node in nodes:
        others = [p for p in principals if p != node]
        if not others:
            continue
        rid = _rule_id("alive", node)
        rules.append({"id": rid, "permission": "deny", "flows": ["ingress"], "messages": ["liveliness_token"], "key_exprs": [alive_key(vehicle, node)]})
        policies.append({"id": f"own-token:{node}", "rules": [rid], "subjects": others})
    return {"enabled": True, "default_permission": "allow", "rules": rules, "subjects": subjects, "policies": policies}


@dataclass
class SecurityBundle:
    """What a launcher needs to give each process its locked-down config."""

    mode: str  # "usrpwd" | "tls"
    directory: Path
    vehicle: str
    acl: dict
    passwords: dict[str, str] = field(default_factory=dict, repr=False)

    @property
    def scheme(self) -> str:
        return "tls" if self.mode == "tls" else "tcp"

    def endpoint(self, port: int) -> str:
        return f"{self.scheme}/127.0.0.1:{port}"

    def session_config(self, principal: str, listen: list[str], connect: list[str]) -> dict:
        """The full Zenoh config (as a dict) of one process."""
        conf: dict = {
            "mode": "peer",
            "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
            "listen": {"endpoints": list(listen)},
            "connect": {"endpoints": list(connect)},
            "access_control": self.acl,
        }
        if self.mode == "usrpwd":
            if principal not in self.passwords:
                raise ConfigError(f"{principal!r} is not a principal of this bundle")
            conf["transport"] = {"auth": {"usrpwd": {"user": principal, "password": self.passwords[principal], "dictionary_file": str(self.directory / "users.txt")}}}
        else:
            key, cert = self.directory / f"{principal}.key", self.directory / f"{principal}.pem"
            if not cert.is_file():
                raise ConfigError(f"{principal!r} has no certificate in {self.directory}")
            conf["transport"] = {
                "link": {
                    "tls": {
                        "root_ca_certificate": str(self.directory / "ca.pem"),
                        "listen_private_key": str(key),
                        "listen_certificate": str(cert),
                        "connect_private_key": str(key),
                        "connect_certificate": str(cert),
                        "enable_mtls": True,
                        "verify_name_on_connect": True,
                    }
                }
            }
        return conf

    def zenoh_config(self, principal: str, listen: list[str], connect: list[str]):
        import zenoh

        return zenoh.Config.from_json5(json.dumps(self.session_config(principal, listen, connect)))

    def write_configs(self, principals: list[str], listen: dict[str, list[str]], connect: dict[str, list[str]]) -> list[Path]:
        out = []
        for p in principals:
            path = self.directory / f"{p}.json5"
            path.write_text(json.dumps(self.session_config(p, listen.get(p, []), connect.get(p, [])), indent=2))
            os.chmod(path, 0o600)
            out.append(path)
        return out


def openssl_available() -> bool:
    return shutil.which("openssl") is not None


def _openssl(args: list[str], cwd: Path) -> None:
    try:
        subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True, timeout=60)
    except FileNotFoundError:
        raise InputError("TLS needs the openssl command line tool, which is not installed") from None
    except subprocess.CalledProcessError as exc:
        raise InputError(f"openssl {args[0]} failed: {exc.stderr.decode(errors='replace').strip().splitlines()[-1:]}") from None


def make_certificates(directory: Path, principals: list[str], days: int = 30) -> None:
    """A private CA and one certificate per principal (CN = name, SAN = localhost and 127.0.0.1)."""
    directory.mkdir(parents=True, exist_ok=True)
    _openssl(["req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", "ca.key", "-out", "ca.pem", "-days", str(days), "-subj", "/CN=forkpilot-ca"], directory)
    ext = directory / "san.cnf"
    ext.write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\nbasicConstraints=CA:FALSE\n")
    for p in principals:
        _openssl(["req", "-newkey", "rsa:2048", "-nodes", "-keyout", f"{p}.key", "-out", f"{p}.csr", "-subj", f"/CN={p}"], directory)
        _openssl(["x509", "-req", "-in", f"{p}.csr", "-CA", "ca.pem", "-CAkey", "ca.key", "-CAcreateserial", "-out", f"{p}.pem", "-days", str(days), "-extfile", "san.cnf"], directory)
        (directory / f"{p}.csr").unlink()
        os.chmod(directory / f"{p}.key", 0o600)
    # the CA key signs nothing more: a process with it could mint any identity
    (directory / "ca.key").unlink()


def make_bundle(directory: str | Path, vehicle: str, producers: dict[str, list[str]], extra: list[str] = (), mode: str = "usrpwd") -> SecurityBundle:
    """Create the credentials and ACL of a graph in ``directory``."""
    if mode not in ("usrpwd", "tls"):
        raise ConfigError(f"security mode must be 'usrpwd' or 'tls', got {mode!r}")
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    os.chmod(d, 0o700)
    principals = sorted({p for ps in producers.values() for p in ps} | set(extra))
    for p in principals:
        if not p.replace("_", "").replace("-", "").isalnum():
            raise ConfigError(f"principal name {p!r} may only hold letters, digits, '_' and '-'")
    acl = acl_block(vehicle, producers, principals, "usernames" if mode == "usrpwd" else "cert_common_names")
    bundle = SecurityBundle(mode, d, vehicle, acl)
    if mode == "usrpwd":
        bundle.passwords = {p: secrets.token_urlsafe(18) for p in principals}
        users = d / "users.txt"
        users.write_text("".join(f"{p}:{pw}\n" for p, pw in bundle.passwords.items()))
        os.chmod(users, 0o600)
    else:
        make_certificates(d, principals)
    return bundle


def producers_of(graph) -> dict[str, list[str]]:
    """topic -> producing node names of a :class:`forkpilot.bus.graph.Graph`, plus ``external`` topics
    (published by drivers outside the graph) attributed to the principal ``drivers``."""
    out: dict[str, list[str]] = {}
    for n in graph.nodes:
        for t in n.outputs:
            out.setdefault(t, []).append(n.name)
    for t in getattr(graph.spec, "external", None) or []:
        out.setdefault(t, []).append("drivers")
    return out


# ---------------------------------------------------------------------- a user's own session config

#: what a locked-down session config must hold, as (key, why) for the report
_TLS_KEYS = ("root_ca_certificate", "listen_certificate", "listen_private_key", "connect_certificate", "connect_private_key")


def check_session_config(path: str | Path) -> dict:
    """Read a full Zenoh session config (JSON5 or YAML, as ``zenoh.Config.from_file`` takes it: a
    per-board file from ``forkpilot security generate`` or one of the user's own) and say whether
    it keeps the bus locked down. Returns a report whose ``problems`` each name the config key;
    an unreadable file raises :class:`ConfigError`.

    Locked down means: multicast and gossip scouting off (no peer found but the configured ones);
    the access control enabled with deny rules; an authenticated identity for the ACL's subjects:
    user/password (a dictionary file readable by its owner only) or mutual TLS on every endpoint
    (CA, certificates and private keys present, keys readable by their owner only)."""
    import zenoh

    p = Path(path)
    if not p.is_file():
        raise InputError(f"zenoh config {p} not found")
    try:
        conf = zenoh.Config.from_file(str(p))
    except zenoh.ZError as exc:
        raise ConfigError(f"{p}: not a valid zenoh config: {exc}") from None

    def get(key: str):
        try:
            return json.loads(conf.get_json(key))
        except (zenoh.ZError, ValueError):
            return None

    problems: list[str] = []
    endpoints = list(get("listen/endpoints") or []) + list(get("connect/endpoints") or [])
    for key in ("scouting/multicast/enabled", "scouting/gossip/enabled"):
        if get(key) is not False:
            problems.append(f"{key}: must be false on a locked-down bus (an unconfigured peer could join), got {get(key)!r}")
    acl = get("access_control") or {}
    rules = acl.get("rules") or []
    if acl.get("enabled") is not True:
        problems.append("access_control/enabled: must be true (without it any authenticated process may put any topic)")
    elif not any(r.get("permission") == "deny" for r in rules):
        problems.append("access_control/rules: no deny rule (nothing is refused)")
    subject_kinds = {k for s in acl.get("subjects") or [] for k in s if k != "id"}
    user = get("transport/auth/usrpwd/user")
    dictionary = get("transport/auth/usrpwd/dictionary_file")
    tls = get("transport/link/tls") or {}
    schemes = {e.split("/", 1)[0] for e in endpoints}
    auth = "none"
    if "tls" in schemes:
        auth = "mtls" if tls.get("enable_mtls") else "tls"
        if schemes != {"tls"}:
            problems.append(f"listen/connect endpoints: mix {sorted(schemes)}; every link must be tls/ for the certificates to identify it")
        if not tls.get("enable_mtls"):
            problems.append("transport/link/tls/enable_mtls: must be true (without it a peer's certificate is not asked for, its identity unknown)")
        for k in _TLS_KEYS:
            f = tls.get(k)
            if not f or not Path(f).is_file():
                problems.append(f"transport/link/tls/{k}: file {f!r} not found")
            elif k.endswith("private_key") and Path(f).stat().st_mode & 0o077:
                problems.append(f"transport/link/tls/{k}: {f} is readable by others (mode {Path(f).stat().st_mode & 0o777:o}, want 600)")
        if subject_kinds and "cert_common_names" not in subject_kinds:
            problems.append("access_control/subjects: TLS identities are matched by cert_common_names, none given")
    elif user:
        auth = "usrpwd"
        if not dictionary or not Path(dictionary).is_file():
            problems.append(f"transport/auth/usrpwd/dictionary_file: file {dictionary!r} not found")
        elif Path(dictionary).stat().st_mode & 0o077:
            problems.append(f"transport/auth/usrpwd/dictionary_file: {dictionary} is readable by others (mode {Path(dictionary).stat().st_mode & 0o777:o}, want 600)")
        if subject_kinds and "usernames" not in subject_kinds:
            problems.append("access_control/subjects: user/password identities are matched by usernames, none given")
    else:
        problems.append("transport: no authentication (transport/auth/usrpwd or tls/ endpoints with transport/link/tls/enable_mtls): the ACL cannot tell processes apart")
    return {
        "config": str(p),
        "mode": get("mode"),
        "auth": auth,
        "user": user,
        "endpoints": endpoints,
        "acl_rules": len(rules),
        "locked_down": not problems,
        "problems": problems,
    }


def load_session_config(path: str | Path, require_locked: bool = True):
    """A ``zenoh.Config`` from a file, refused (:class:`ConfigError`, naming the key) when it would
    not keep the bus locked down and ``require_locked``."""
    import zenoh

    report = check_session_config(path)
    if require_locked and report["problems"]:
        raise ConfigError(f"{path}: not a locked-down zenoh config: {report['problems'][0]}" + (f" (and {len(report['problems']) - 1} more: forkpilot security check)" if len(report["problems"]) > 1 else ""))
    return zenoh.Config.from_file(str(path))
