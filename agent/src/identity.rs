//! The ship's own identity in a secure run: the common name of the client certificate in
//! its zenoh configuration must be `ship-<id>`, so that an agent handed another ship's
//! file says so at once instead of being silently refused by the fleet's access control.

use std::path::Path;

use anyhow::{anyhow, bail, Context, Result};
use base64::Engine;
use shared::control::graph::ShipId;

/// Check the certificate a zenoh configuration file gives this ship, if it gives one
/// (inline as `connect_certificate_base64`, or as a `connect_certificate` file). A file
/// that is not plain JSON (a hand-written JSON5 one) is left to zenoh.
pub fn check(file: &Path, ship: ShipId) -> Result<()> {
    let text = std::fs::read_to_string(file)
        .with_context(|| format!("cannot read zenoh config {}", file.display()))?;
    // The files `coordinator secrets` writes are JSON after a few comment lines.
    let json: String = (text.lines())
        .filter(|l| !l.trim_start().starts_with("//"))
        .collect::<Vec<_>>()
        .join("\n");
    let Ok(v) = serde_json::from_str::<serde_json::Value>(&json) else {
        return Ok(());
    };
    let tls = &v["transport"]["link"]["tls"];
    let pem = if let Some(b64) = tls["connect_certificate_base64"].as_str() {
        let bytes = base64::engine::general_purpose::STANDARD
            .decode(b64)
            .map_err(|e| anyhow!("{}: connect_certificate_base64: {e}", file.display()))?;
        bytes
    } else if let Some(path) = tls["connect_certificate"].as_str() {
        std::fs::read(path).with_context(|| format!("cannot read certificate {path}"))?
    } else {
        return Ok(());
    };
    let cn =
        common_name(&pem).with_context(|| format!("{}: the client certificate", file.display()))?;
    let expected = format!("ship-{ship}");
    if cn != expected {
        bail!(
            "{}: this is the identity of {cn:?}, not of ship {ship} ({expected:?}): give each \
             agent its own ship's configuration",
            file.display()
        );
    }
    Ok(())
}

/// The subject common name of the first certificate in a PEM text.
fn common_name(pem: &[u8]) -> Result<String> {
    let (_, pem) =
        x509_parser::pem::parse_x509_pem(pem).map_err(|e| anyhow!("not a PEM certificate: {e}"))?;
    let cert = pem
        .parse_x509()
        .map_err(|e| anyhow!("not an X.509 certificate: {e}"))?;
    let cn = cert
        .subject()
        .iter_common_name()
        .next()
        .ok_or_else(|| anyhow!("the certificate has no common name"))?;
    Ok(cn
        .as_str()
        .map_err(|e| anyhow!("its common name is not text: {e}"))?
        .to_string())
}
