//! Content hashes of a batch: SHA-256 as lowercase hex.
//!
//! Takes: bytes (a frame file, a scene file, a frame's canonical settings). Produces: the
//! 64-character hex digest. SHA-256 rather than a faster non-cryptographic hash because the
//! manifest's hashes are meant to be checked by anyone (`sha256sum DIR/job/00000.png`) and
//! compared across machines; hashing a frame costs far less than encoding it.

use sha2::{Digest, Sha256};

/// SHA-256 of `bytes`, lowercase hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    let digest = Sha256::digest(bytes);
    let mut s = String::with_capacity(64);
    for b in digest.iter() {
        s.push_str(&format!("{b:02x}"));
    }
    s
}

#[cfg(test)]
mod tests {
    #[test]
    fn known_digest() {
        assert_eq!(
            super::sha256_hex(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }
}
