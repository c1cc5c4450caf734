//! MAVLink 2 signing: the key file and the connection's signing setup.
//!
//! The key is 32 bytes, in a file of its own, either raw or as 64 hex
//! digits. The file must not be readable by group or others (like an ssh
//! key); a key anyone can read authenticates nobody.

use std::path::Path;

use crate::config::LinkConfig;

/// Read and check a signing key file.
pub fn load_key(path: &Path) -> Result<[u8; 32], String> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let meta = std::fs::metadata(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let mode = meta.permissions().mode() & 0o777;
        if mode & 0o077 != 0 {
            return Err(format!(
                "{}: permissions {mode:o} let others read the key; chmod 600 it",
                path.display()
            ));
        }
    }
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    if bytes.len() == 32 {
        let mut k = [0u8; 32];
        k.copy_from_slice(&bytes);
        return Ok(k);
    }
    let text = String::from_utf8_lossy(&bytes);
    let hex = text.trim();
    if hex.len() != 64 || !hex.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(format!("{}: need 32 raw bytes or 64 hex digits", path.display()));
    }
    let mut k = [0u8; 32];
    for (i, byte) in k.iter_mut().enumerate() {
        *byte = u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).map_err(|e| e.to_string())?;
    }
    Ok(k)
}

/// Check the signing settings before connecting.
pub fn check(link: &LinkConfig) -> Result<(), String> {
    match &link.signing_key_file {
        Some(p) => load_key(p).map(|_| ()),
        None if link.require_signing => Err("require_signing needs signing_key_file".into()),
        None => Ok(()),
    }
}

/// Set up signing on a connection, if configured.
pub fn apply<M: mavlink::Message + Sync + Send>(
    conn: &mut mavlink::AsyncConnection<M>,
    link: &LinkConfig,
) -> Result<(), String> {
    use mavlink::AsyncMavConnection;
    if let Some(p) = &link.signing_key_file {
        let key = load_key(p)?;
        conn.setup_signing(Some(mavlink::SigningConfig::new(
            key,
            0,
            true,
            !link.require_signing,
        )));
    }
    Ok(())
}
