//! Mutual TLS for a run: a run CA, one certificate and key per ship, the coordinator and
//! an observer, and one self-contained zenoh configuration per identity (TLS with client
//! certificates, access control from the adjacency, no scouting), written under a
//! directory only its owner can read.

pub mod acl;

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use base64::Engine;
use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose,
};
use serde_json::{json, Value};
use shared::control::graph::ShipId;
use shared::protocol::keys::Keys;
use shared::run::scenario::Scenario;

pub use acl::{ship_cn, COORDINATOR_CN, OBSERVER_CN};

/// One identity's files in the secrets directory.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Identity {
    pub cn: String,
    /// `<cn>.json5`: the zenoh configuration, certificates inline.
    pub config: PathBuf,
}

/// What [`write()`] made.
#[derive(Debug, Clone)]
pub struct Secrets {
    pub dir: PathBuf,
    pub coordinator: Identity,
    pub observer: Identity,
    /// Index id - 1.
    pub ships: Vec<Identity>,
}

impl Secrets {
    pub fn ship(&self, id: ShipId) -> &Identity {
        &self.ships[id as usize - 1]
    }

    /// The material `write` made in `dir` ahead of time (`coordinator secrets`), which
    /// must be for this run: its access control names this run's keys and ships.
    pub fn existing(dir: &Path, ships: usize, keys: &Keys) -> Result<Self> {
        let s = Self::layout(dir, ships);
        let manifest = dir.join(MANIFEST);
        let text = std::fs::read_to_string(&manifest).with_context(|| {
            format!(
                "cannot read {} (make the secrets with `coordinator secrets`)",
                manifest.display()
            )
        })?;
        let m: Manifest = serde_json::from_str(&text)
            .with_context(|| format!("{}: not a secrets manifest", manifest.display()))?;
        let want = keys.all();
        if m.keys != want || m.ships != ships {
            bail!(
                "{} were made for {} ships on {:?}, this run has {ships} ships on {want:?}: \
                 make them again with `coordinator secrets` (same scenario, --run and --prefix)",
                dir.display(),
                m.ships,
                m.keys
            );
        }
        // The coordinator needs its own identity only; the ships' files go to their hosts.
        if !s.coordinator.config.is_file() {
            bail!(
                "{}: no {} (make the secrets with `coordinator secrets` for this scenario)",
                dir.display(),
                s.coordinator.config.display()
            );
        }
        Ok(s)
    }

    /// Where the material of a fleet of `ships` is in `dir`, unchecked (for a compose
    /// file, whose containers see it there).
    pub fn at(dir: &Path, ships: usize) -> Self {
        Self::layout(dir, ships)
    }

    fn layout(dir: &Path, ships: usize) -> Self {
        let id = |cn: String| Identity {
            config: dir.join(format!("{cn}.json5")),
            cn,
        };
        Self {
            dir: dir.to_path_buf(),
            coordinator: id(COORDINATOR_CN.into()),
            observer: id(OBSERVER_CN.into()),
            ships: (1..=ships as ShipId).map(|i| id(ship_cn(i))).collect(),
        }
    }
}

/// What a secrets directory was made for.
const MANIFEST: &str = "manifest.json";

#[derive(Debug, serde::Serialize, serde::Deserialize)]
struct Manifest {
    /// The run's key space (`<prefix>/<run>/**`).
    keys: String,
    ships: usize,
    hosts: Vec<String>,
}

/// Where the material goes and what it says.
pub struct Request<'a> {
    pub s: &'a Scenario,
    pub keys: &'a Keys,
    /// Subject alternative names of every certificate: the names or addresses the
    /// coordinator and the ships are dialled at (127.0.0.1 and localhost are added).
    pub hosts: &'a [String],
    /// The coordinator's endpoints, which the ships' and the observer's files connect to.
    pub coordinator: &'a [String],
}

fn b64(text: &str) -> String {
    base64::engine::general_purpose::STANDARD.encode(text)
}

/// Write a file only its owner can read.
fn private(path: &Path, text: &str) -> Result<()> {
    use std::os::unix::fs::OpenOptionsExt;
    let _ = std::fs::remove_file(path);
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(path)
        .with_context(|| format!("cannot write {}", path.display()))?;
    f.write_all(text.as_bytes())
        .with_context(|| format!("cannot write {}", path.display()))
}

/// Make a fresh CA and every identity of the run in `dir` (created 0700, files 0600). The
/// CA's key is not kept: nobody can add an identity to the run afterwards.
pub fn write(dir: &Path, req: &Request) -> Result<Secrets> {
    use std::os::unix::fs::{DirBuilderExt, PermissionsExt};
    std::fs::DirBuilder::new()
        .recursive(true)
        .mode(0o700)
        .create(dir)
        .with_context(|| format!("cannot create {}", dir.display()))?;
    std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o700))
        .with_context(|| format!("cannot restrict {}", dir.display()))?;
    let mut names: Vec<String> = req.hosts.to_vec();
    for local in ["127.0.0.1", "localhost"] {
        if !names.iter().any(|n| n == local) {
            names.push(local.into());
        }
    }
    let ca_key = KeyPair::generate().context("cannot make the run CA's key")?;
    let mut ca = CertificateParams::new(Vec::<String>::new())?;
    ca.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    ca.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
    ca.distinguished_name.push(
        DnType::CommonName,
        format!("shoal run CA {}", req.keys.all()),
    );
    let ca_cert = ca.self_signed(&ca_key).context("cannot sign the run CA")?;
    let ca_pem = ca_cert.pem();
    let issuer = Issuer::new(ca, ca_key);
    private(&dir.join("ca.pem"), &ca_pem)?;
    let manifest = Manifest {
        keys: req.keys.all(),
        ships: req.s.ships(),
        hosts: names.clone(),
    };
    private(
        &dir.join(MANIFEST),
        &serde_json::to_string_pretty(&manifest)?,
    )?;

    let access = acl::access_control(req.keys, &req.s.formation.graph);
    let secrets = Secrets::layout(dir, req.s.ships());
    let all = std::iter::once(&secrets.coordinator)
        .chain(std::iter::once(&secrets.observer))
        .chain(&secrets.ships);
    for id in all {
        let key = KeyPair::generate().with_context(|| format!("cannot make {}'s key", id.cn))?;
        let mut p = CertificateParams::new(names.clone())
            .with_context(|| format!("a --host is not a valid name: {names:?}"))?;
        p.distinguished_name.push(DnType::CommonName, id.cn.clone());
        p.key_usages = vec![
            KeyUsagePurpose::DigitalSignature,
            KeyUsagePurpose::KeyEncipherment,
        ];
        p.extended_key_usages = vec![
            ExtendedKeyUsagePurpose::ServerAuth,
            ExtendedKeyUsagePurpose::ClientAuth,
        ];
        let cert = p
            .signed_by(&key, &issuer)
            .with_context(|| format!("cannot sign {}'s certificate", id.cn))?;
        let (cert_pem, key_pem) = (cert.pem(), key.serialize_pem());
        private(&dir.join(format!("{}.pem", id.cn)), &cert_pem)?;
        private(&dir.join(format!("{}.key", id.cn)), &key_pem)?;
        let connect = if id.cn == COORDINATOR_CN {
            Vec::new()
        } else {
            req.coordinator.to_vec()
        };
        let config = zenoh_config(&ca_pem, &cert_pem, &key_pem, &access, &connect);
        let text = format!(
            "// zenoh configuration of {cn} for run {run}: mutual TLS with the run CA, access\n\
             // control from the adjacency matrix. Secret: it holds {cn}'s private key.\n{}\n",
            serde_json::to_string_pretty(&config)?,
            cn = id.cn,
            run = req.keys.all().trim_end_matches("/**"),
        );
        private(&id.config, &text)?;
    }
    Ok(secrets)
}

/// One identity's zenoh configuration: a client of the coordinator's router by default
/// (the agent sets its own mode and endpoints over it), TLS both ways with client
/// certificates, the run's access control, no scouting.
fn zenoh_config(ca: &str, cert: &str, key: &str, access: &Value, connect: &[String]) -> Value {
    json!({
        "mode": "client",
        "connect": { "endpoints": connect },
        "listen": { "endpoints": [] },
        "scouting": {
            "multicast": { "enabled": false },
            "gossip": { "enabled": false },
        },
        "transport": { "link": { "tls": {
            "root_ca_certificate_base64": b64(ca),
            "listen_certificate_base64": b64(cert),
            "listen_private_key_base64": b64(key),
            "connect_certificate_base64": b64(cert),
            "connect_private_key_base64": b64(key),
            "enable_mtls": true,
            "verify_name_on_connect": true,
        } } },
        "access_control": access,
    })
}

/// `tcp/...` endpoints as `tls/...`; others as they are (a tls endpoint given already).
pub fn as_tls(endpoints: &[String]) -> Result<Vec<String>> {
    endpoints
        .iter()
        .map(|e| match e.split_once('/') {
            Some(("tcp" | "tls", rest)) => Ok(format!("tls/{rest}")),
            _ => bail!("endpoint {e}: a secure run speaks tls (tcp/ or tls/ endpoints)"),
        })
        .collect()
}

/// The host part of an endpoint (`tls/10.0.0.1:7447` -> `10.0.0.1`).
pub fn host_of(endpoint: &str) -> Option<String> {
    let rest = endpoint.split_once('/')?.1;
    let rest = rest.split('#').next()?;
    let (host, _port) = rest.rsplit_once(':')?;
    Some(
        host.trim_start_matches('[')
            .trim_end_matches(']')
            .to_string(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn endpoints_become_tls_and_hosts_are_read_off_them() {
        let e = as_tls(&["tcp/10.0.0.1:7447".into(), "tls/[::1]:1".into()]).unwrap();
        assert_eq!(e, ["tls/10.0.0.1:7447", "tls/[::1]:1"]);
        assert!(as_tls(&["udp/1.2.3.4:5".into()]).is_err());
        assert_eq!(host_of("tls/10.0.0.1:7447").as_deref(), Some("10.0.0.1"));
        assert_eq!(host_of("tls/[::1]:7447").as_deref(), Some("::1"));
        assert_eq!(host_of("tls/ship-3:7448").as_deref(), Some("ship-3"));
    }
}
