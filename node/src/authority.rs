//! Commands that keep their operator's authority across hops.
//!
//! Under access control a robot may pass a stop on and answer formation queries, so the
//! ACL alone proves only which robot passed a command on, not that an operator issued
//! it. An operator with a TLS identity therefore signs each formation and stop with its
//! certificate's key ([`Signer`]); robots with an access policy accept a command only
//! with a valid signature ([`Authority`]), and pass it on as the exact bytes that
//! arrived, signature included. A robot can then relay a command but not make one, nor
//! change its revision or epoch.
//!
//! The signature (ECDSA P-256 with SHA-256, the algorithm of the fleet's keys) covers a
//! domain tag, the fleet name, the kind of command and the command's own bytes, so a
//! signed stop is not a formation, and a command for one fleet is not one for another.
//! The certificate travels with it; a robot checks that the fleet CA issued it, that it
//! is within its validity, and that its common name is one of the policy's operators.
//! `docs/security.md` has the threat model; `docs/wire.md` the envelope.

use crate::RobotId;
use crate::keys::Fleet;
use crate::tls::TlsIdentity;
use crate::wire::Signature;
use ring::rand::SystemRandom;
use ring::signature::{ECDSA_P256_SHA256_ASN1, ECDSA_P256_SHA256_ASN1_SIGNING, EcdsaKeyPair, UnparsedPublicKey};
use std::path::Path;
use std::sync::Arc;
use x509_parser::pem::Pem;
use x509_parser::prelude::{FromDer, X509Certificate};

/// What a signature is over, besides the command: its kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommandKind {
    /// A formation (`mesh/<fleet>/formation` and its query replies).
    Formation,
    /// A stop or resume (`mesh/<fleet>/stop` and `relay/stop/<id>`).
    Stop,
}

impl CommandKind {
    fn as_str(self) -> &'static str {
        match self {
            CommandKind::Formation => "formation",
            CommandKind::Stop => "stop",
        }
    }
}

/// The domain tag every signed message starts with.
const DOMAIN: &[u8] = b"robot-mesh command v1\0";

/// The bytes a signature covers.
fn signed_message(fleet: Fleet, kind: CommandKind, command: &[u8]) -> Vec<u8> {
    let mut m = Vec::with_capacity(DOMAIN.len() + 48 + command.len());
    m.extend_from_slice(DOMAIN);
    m.extend_from_slice(fleet.as_str().as_bytes());
    m.push(0);
    m.extend_from_slice(kind.as_str().as_bytes());
    m.push(0);
    m.extend_from_slice(command);
    m
}

/// Why a key, a certificate or a signature is not accepted.
#[derive(Debug, thiserror::Error)]
pub enum AuthorityError {
    /// A file could not be read or holds no usable PEM block.
    #[error("{path}: {detail}")]
    File {
        /// The file.
        path: String,
        /// What is wrong with it.
        detail: String,
    },
    /// The command carries no signature where one is required.
    #[error("not signed by an operator (the fleet's access policy requires it)")]
    Unsigned,
    /// The certificate does not parse, is not from the fleet CA, or is out of date.
    #[error("signer's certificate: {0}")]
    Certificate(String),
    /// The certificate's name is not an operator's.
    #[error("signed by {0:?}, who is not one of the policy's operators")]
    NotOperator(String),
    /// The signature does not match the command.
    #[error("the signature does not match the command")]
    BadSignature,
}

fn pem_blocks(path: &Path, label_ends: &str) -> Result<Vec<Vec<u8>>, AuthorityError> {
    let file = |detail: String| AuthorityError::File {
        path: path.display().to_string(),
        detail,
    };
    let bytes = std::fs::read(path).map_err(|e| file(e.to_string()))?;
    let blocks: Vec<Vec<u8>> = Pem::iter_from_buffer(&bytes)
        .filter_map(Result::ok)
        .filter(|p| p.label.ends_with(label_ends))
        .map(|p| p.contents)
        .collect();
    if blocks.is_empty() {
        return Err(file(format!("no {label_ends} in PEM")));
    }
    Ok(blocks)
}

/// An operator's signing key and certificate.
pub struct Signer {
    key: EcdsaKeyPair,
    cert_der: Vec<u8>,
    rng: SystemRandom,
}

impl std::fmt::Debug for Signer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Signer").finish_non_exhaustive()
    }
}

impl Signer {
    /// The signer of a TLS identity: its certificate, and its key, which must be a P-256
    /// key in PKCS#8 PEM (`scripts/fleet-certs.sh` writes them so).
    pub fn from_identity(tls: &TlsIdentity) -> Result<Self, AuthorityError> {
        let cert_der = pem_blocks(&tls.cert_file, "CERTIFICATE")?.swap_remove(0);
        let key_der = pem_blocks(&tls.key_file, "PRIVATE KEY")?.swap_remove(0);
        let rng = SystemRandom::new();
        let key = EcdsaKeyPair::from_pkcs8(&ECDSA_P256_SHA256_ASN1_SIGNING, &key_der, &rng).map_err(|e| {
            AuthorityError::File {
                path: tls.key_file.display().to_string(),
                detail: format!("signing commands needs a P-256 key in PKCS#8 PEM ({e})"),
            }
        })?;
        Ok(Self { key, cert_der, rng })
    }

    /// Signs `command` (the encoded formation or stop) for `fleet`.
    pub fn sign(&self, fleet: Fleet, kind: CommandKind, command: &[u8]) -> Signature {
        let sig_der = self
            .key
            .sign(&self.rng, &signed_message(fleet, kind, command))
            .map(|s| s.as_ref().to_vec())
            // ring fails here only if the system's random source does; an empty
            // signature is then refused by every robot, as it should be.
            .unwrap_or_default();
        Signature {
            cert_der: self.cert_der.clone(),
            sig_der,
        }
    }
}

/// What a robot checks a command's signature against: the fleet CA and the operators.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Authority {
    fleet: Fleet,
    ca_ders: Arc<Vec<Vec<u8>>>,
    operators: Vec<RobotId>,
}

impl Authority {
    /// Trusts the CA certificates in `ca_file` (PEM) and the `operators` by name.
    pub fn new(fleet: Fleet, ca_file: &Path, operators: Vec<RobotId>) -> Result<Self, AuthorityError> {
        let ca_ders = pem_blocks(ca_file, "CERTIFICATE")?;
        for der in &ca_ders {
            X509Certificate::from_der(der).map_err(|e| AuthorityError::File {
                path: ca_file.display().to_string(),
                detail: format!("a CA certificate does not parse: {e}"),
            })?;
        }
        Ok(Self {
            fleet,
            ca_ders: Arc::new(ca_ders),
            operators,
        })
    }

    /// What a robot with `settings` checks commands against: with TLS and an access
    /// policy, its CA and the policy's operators; otherwise nothing (`None`).
    pub fn for_settings(fleet: Fleet, settings: &crate::mesh::MeshSettings) -> Result<Option<Self>, AuthorityError> {
        match (&settings.tls, &settings.access) {
            (Some(tls), Some(policy)) => Self::new(fleet, &tls.ca_file, policy.operators.clone()).map(Some),
            _ => Ok(None),
        }
    }

    /// Checks that `signature` is an operator's over `command`; returns the operator.
    pub fn verify(
        &self,
        kind: CommandKind,
        command: &[u8],
        signature: Option<&Signature>,
    ) -> Result<RobotId, AuthorityError> {
        let signature = signature.ok_or(AuthorityError::Unsigned)?;
        let (_, cert) = X509Certificate::from_der(&signature.cert_der)
            .map_err(|e| AuthorityError::Certificate(format!("does not parse: {e}")))?;
        let issued = self.ca_ders.iter().any(|der| {
            X509Certificate::from_der(der)
                .map(|(_, ca)| cert.verify_signature(Some(ca.public_key())).is_ok())
                .unwrap_or(false)
        });
        if !issued {
            return Err(AuthorityError::Certificate("not issued by the fleet CA".into()));
        }
        if !cert.validity().is_valid() {
            return Err(AuthorityError::Certificate("expired or not yet valid".into()));
        }
        let name = cert
            .subject()
            .iter_common_name()
            .next()
            .and_then(|cn| cn.as_str().ok())
            .unwrap_or_default();
        let operator = RobotId::new(name)
            .ok()
            .filter(|id| self.operators.contains(id))
            .ok_or_else(|| AuthorityError::NotOperator(name.to_owned()))?;
        UnparsedPublicKey::new(&ECDSA_P256_SHA256_ASN1, &cert.public_key().subject_public_key.data)
            .verify(&signed_message(self.fleet, kind, command), &signature.sig_der)
            .map_err(|_| AuthorityError::BadSignature)?;
        Ok(operator)
    }
}
