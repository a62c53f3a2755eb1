//! A node's TLS identity: the fleet CA it trusts, its certificate (whose common name is
//! who it is on the mesh) and the key, checked before zenoh sees them so a bad file is
//! named in the error. `docs/security.md` says how to issue them.

use std::path::{Path, PathBuf};

/// The scheme of a TLS endpoint.
pub const TLS_PREFIX: &str = "tls/";

/// This node's TLS identity, three PEM files: the fleet CA it trusts, its certificate
/// (whose common name is its identity on the mesh: a robot's id, an operator's name)
/// and the certificate's private key. Mutual TLS is always on: both ends of every link
/// present a certificate the other end checks against its CA.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TlsIdentity {
    /// The fleet CA's certificate (a file of several certificates trusts each).
    pub ca_file: PathBuf,
    /// This node's certificate, issued by the fleet CA (intermediates may follow it).
    pub cert_file: PathBuf,
    /// This node's private key (PKCS#8, SEC1 or PKCS#1 PEM).
    pub key_file: PathBuf,
}

/// The `--tls-ca`, `--tls-cert` and `--tls-key` flags every mesh command takes: all
/// three or none.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct TlsArgs {
    /// The fleet CA's certificate (PEM): mutual TLS with --tls-cert and --tls-key;
    /// endpoints are then tls/HOST:PORT.
    #[arg(long, value_name = "FILE", requires_all = ["tls_cert", "tls_key"])]
    pub tls_ca: Option<PathBuf>,
    /// This peer's certificate (PEM), issued by the fleet CA; its common name is who it
    /// is to the robots' access control (a robot's id, an operator's or observer's name).
    #[arg(long, value_name = "FILE", requires_all = ["tls_ca", "tls_key"])]
    pub tls_cert: Option<PathBuf>,
    /// The certificate's private key (PEM).
    #[arg(long, value_name = "FILE", requires_all = ["tls_ca", "tls_cert"])]
    pub tls_key: Option<PathBuf>,
}

impl TlsArgs {
    /// The identity the flags name, if they were given.
    pub fn identity(&self) -> Option<TlsIdentity> {
        match (&self.tls_ca, &self.tls_cert, &self.tls_key) {
            (Some(ca), Some(cert), Some(key)) => Some(TlsIdentity {
                ca_file: ca.clone(),
                cert_file: cert.clone(),
                key_file: key.clone(),
            }),
            _ => None,
        }
    }

    /// [`TlsArgs::identity`] with its files checked ([`TlsIdentity::check`]), so that a
    /// bad one is named by its flag before zenoh starts.
    pub fn checked_identity(&self) -> Result<Option<TlsIdentity>, TlsFlagError> {
        let tls = self.identity();
        if let Some(tls) = &tls {
            tls.check().map_err(|error| TlsFlagError { error })?;
        }
        Ok(tls)
    }
}

/// A file a `--tls-*` flag names that cannot be used: the flag, then what is wrong.
#[derive(Debug, Clone, thiserror::Error)]
#[error("{flag}: {error}", flag = error.file.flag())]
pub struct TlsFlagError {
    /// The file and what is wrong with it.
    pub error: TlsError,
}

/// Which file of a [`TlsIdentity`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TlsFile {
    /// [`TlsIdentity::ca_file`].
    Ca,
    /// [`TlsIdentity::cert_file`].
    Cert,
    /// [`TlsIdentity::key_file`].
    Key,
}

impl TlsFile {
    /// Its field in `robot.toml`, e.g. `mesh.tls.ca_file`.
    pub fn field(self) -> &'static str {
        match self {
            Self::Ca => "mesh.tls.ca_file",
            Self::Cert => "mesh.tls.cert_file",
            Self::Key => "mesh.tls.key_file",
        }
    }

    /// Its command-line flag, e.g. `--tls-ca`.
    pub fn flag(self) -> &'static str {
        match self {
            Self::Ca => "--tls-ca",
            Self::Cert => "--tls-cert",
            Self::Key => "--tls-key",
        }
    }
}

/// A TLS file that cannot be used, and why.
#[derive(Debug, Clone, thiserror::Error)]
#[error("{}: {reason}", path.display())]
pub struct TlsError {
    /// Which file.
    pub file: TlsFile,
    /// Its path.
    pub path: PathBuf,
    /// What is wrong.
    pub reason: String,
}

/// What a node's own certificate says.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CertificateInfo {
    /// The subject's common name: the node's identity on the mesh.
    pub common_name: String,
    /// When it expires (RFC 2822); links are closed then.
    pub not_after: String,
}

impl TlsIdentity {
    /// `name`'s identity in a folder laid out as `scripts/fleet-certs.sh` writes it:
    /// `dir/ca.crt`, `dir/<name>.crt`, `dir/<name>.key` (not read here; see
    /// [`TlsIdentity::check`]).
    pub fn in_dir(dir: &Path, name: &str) -> Self {
        Self {
            ca_file: dir.join("ca.crt"),
            cert_file: dir.join(format!("{name}.crt")),
            key_file: dir.join(format!("{name}.key")),
        }
    }

    /// Reads the three files and checks what zenoh would otherwise find out only at a
    /// handshake, or never: each is PEM; the CA file holds CA certificates; the
    /// certificate has a common name, is valid now and was issued by a CA of the CA
    /// file (directly or through the intermediates that follow it); the key file holds
    /// a private key. Does not check that the key belongs to the certificate (zenoh
    /// refuses to open then).
    pub fn check(&self) -> Result<CertificateInfo, TlsError> {
        use x509_parser::prelude::*;
        let fail = |file: TlsFile, reason: String| {
            let path = match file {
                TlsFile::Ca => &self.ca_file,
                TlsFile::Cert => &self.cert_file,
                TlsFile::Key => &self.key_file,
            };
            TlsError {
                file,
                path: path.clone(),
                reason,
            }
        };
        let read =
            |file: TlsFile, path: &Path| std::fs::read(path).map_err(|e| fail(file, format!("cannot read: {e}")));
        let pems = |file: TlsFile, bytes: &[u8]| -> Result<Vec<Pem>, TlsError> {
            let pems = Pem::iter_from_buffer(bytes)
                .collect::<Result<Vec<_>, _>>()
                .map_err(|e| fail(file, format!("not PEM: {e}")))?;
            if pems.is_empty() {
                return Err(fail(file, "not PEM: no -----BEGIN block".into()));
            }
            Ok(pems)
        };
        let ca_pems = pems(TlsFile::Ca, &read(TlsFile::Ca, &self.ca_file)?)?;
        let mut cas = Vec::new();
        for pem in ca_pems.iter().filter(|p| p.label == "CERTIFICATE") {
            let ca = pem
                .parse_x509()
                .map_err(|e| fail(TlsFile::Ca, format!("not an X.509 certificate: {e}")))?;
            if !ca.is_ca() {
                return Err(fail(
                    TlsFile::Ca,
                    format!("{} is not a CA certificate (no basicConstraints CA:TRUE)", ca.subject()),
                ));
            }
            cas.push(ca);
        }
        if cas.is_empty() {
            return Err(fail(TlsFile::Ca, "holds no CERTIFICATE".into()));
        }
        let cert_pems = pems(TlsFile::Cert, &read(TlsFile::Cert, &self.cert_file)?)?;
        let mut chain = Vec::new();
        for pem in cert_pems.iter().filter(|p| p.label == "CERTIFICATE") {
            chain.push(
                pem.parse_x509()
                    .map_err(|e| fail(TlsFile::Cert, format!("not an X.509 certificate: {e}")))?,
            );
        }
        let Some(leaf) = chain.first() else {
            return Err(fail(TlsFile::Cert, "holds no CERTIFICATE".into()));
        };
        let common_name = leaf
            .subject()
            .iter_common_name()
            .next()
            .and_then(|cn| cn.as_str().ok())
            .map(str::to_owned)
            .ok_or_else(|| {
                fail(
                    TlsFile::Cert,
                    format!("the subject {} has no common name", leaf.subject()),
                )
            })?;
        let when = |t: ASN1Time| t.to_rfc2822().unwrap_or_else(|_| t.timestamp().to_string());
        let validity = leaf.validity();
        let now = ASN1Time::now();
        if now < validity.not_before {
            return Err(fail(
                TlsFile::Cert,
                format!("not valid before {}", when(validity.not_before)),
            ));
        }
        if now > validity.not_after {
            return Err(fail(TlsFile::Cert, format!("expired on {}", when(validity.not_after))));
        }
        // Walk up: each certificate must be signed by the next of its chain or by a CA.
        let mut current = leaf;
        let mut rest = chain.iter().skip(1);
        loop {
            if cas
                .iter()
                .any(|ca| current.verify_signature(Some(ca.public_key())).is_ok())
            {
                break;
            }
            match rest.next() {
                Some(next) if current.verify_signature(Some(next.public_key())).is_ok() => current = next,
                _ => {
                    let same_name = cas.iter().any(|ca| ca.subject() == current.issuer());
                    return Err(fail(
                        TlsFile::Cert,
                        format!(
                            "{} was not issued by the CA of {} (issuer: {}{})",
                            current.subject(),
                            self.ca_file.display(),
                            current.issuer(),
                            if same_name {
                                ", which is that CA's name but not its key: another CA of the same name"
                            } else {
                                ""
                            }
                        ),
                    ));
                }
            }
        }
        let key_pems = pems(TlsFile::Key, &read(TlsFile::Key, &self.key_file)?)?;
        if !key_pems.iter().any(|p| p.label.ends_with("PRIVATE KEY")) {
            return Err(fail(TlsFile::Key, "holds no PRIVATE KEY".into()));
        }
        Ok(CertificateInfo {
            common_name,
            not_after: when(validity.not_after),
        })
    }
}
