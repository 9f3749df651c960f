//! Certificates of a TLS session (`[bus] tls = true`), made by the launcher at session start
//! with `rcgen`: a fresh CA (ECDSA P-256, self-signed) and, signed by it, the embedded
//! router's certificate for `127.0.0.1`, `::1` and `localhost`. The nodes verify the router
//! against the CA (its file path is handed to them in `ASCENT_BUS_TLS_ROOT_CA`); the CA's
//! private key is not kept — no further certificate can be signed for the session.

use anyhow::Context;
use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose,
};
use std::path::{Path, PathBuf};

/// The PEM files of one session, in `<run>/tls/`.
#[derive(Debug, Clone)]
pub struct TlsFiles {
    pub ca_certificate: PathBuf,
    pub router_certificate: PathBuf,
    pub router_key: PathBuf,
}

/// Make the CA and the router's certificate into `dir` (created if needed).
pub fn generate(dir: &Path, session: &str) -> anyhow::Result<TlsFiles> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let ca_key = KeyPair::generate().context("TLS: cannot generate the CA key")?;
    let mut ca = CertificateParams::new(Vec::<String>::new())?;
    ca.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    ca.distinguished_name
        .push(DnType::CommonName, format!("ascent session {session} CA"));
    ca.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
    let ca_cert = ca
        .self_signed(&ca_key)
        .context("TLS: cannot sign the CA certificate")?;
    let issuer = Issuer::new(ca, ca_key);

    let key = KeyPair::generate().context("TLS: cannot generate the router key")?;
    let mut router = CertificateParams::new(vec![
        "127.0.0.1".to_string(),
        "::1".to_string(),
        "localhost".to_string(),
    ])?;
    router.distinguished_name.push(
        DnType::CommonName,
        format!("ascent session {session} router"),
    );
    router.key_usages = vec![KeyUsagePurpose::DigitalSignature];
    router.extended_key_usages = vec![ExtendedKeyUsagePurpose::ServerAuth];
    let router_cert = router
        .signed_by(&key, &issuer)
        .context("TLS: cannot sign the router certificate")?;

    let files = TlsFiles {
        ca_certificate: dir.join("ca.pem"),
        router_certificate: dir.join("router.pem"),
        router_key: dir.join("router.key"),
    };
    let write = |p: &Path, text: String| {
        std::fs::write(p, text).with_context(|| format!("cannot write {}", p.display()))
    };
    write(&files.ca_certificate, ca_cert.pem())?;
    write(&files.router_certificate, router_cert.pem())?;
    write(&files.router_key, key.serialize_pem())?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&files.router_key, std::fs::Permissions::from_mode(0o600))?;
    }
    Ok(files)
}

#[cfg(test)]
mod tests {
    #[test]
    fn writes_a_ca_and_a_router_certificate() {
        let dir = std::env::temp_dir().join(format!("ascent-tls-{}", std::process::id()));
        let f = super::generate(&dir, "t").unwrap();
        for p in [&f.ca_certificate, &f.router_certificate] {
            let t = std::fs::read_to_string(p).unwrap();
            assert!(t.starts_with("-----BEGIN CERTIFICATE-----"), "{t}");
        }
        let k = std::fs::read_to_string(&f.router_key).unwrap();
        assert!(k.contains("PRIVATE KEY"));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
