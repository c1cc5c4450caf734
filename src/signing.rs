//! MAVLink 2 signing: the key file and the connection's signing setup.
//!
//! The key is 32 bytes, in a file of its own, either raw or as 64 hex
//! digits. The file must not be readable by group or others (like an ssh
//! key); a key anyone can read authenticates nobody.

use std::path::Path;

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

/// Check the signing settings (`[link] signing_key_file`,
/// `require_signing`) before connecting. Takes the two settings, not the
/// config, so the config's own check can call it without the two modules
/// importing each other.
pub fn check(signing_key_file: Option<&Path>, require_signing: bool) -> Result<(), String> {
    match signing_key_file {
        Some(p) => load_key(p).map(|_| ()),
        None if require_signing => Err("require_signing needs signing_key_file".into()),
        None => Ok(()),
    }
}

/// Units of the MAVLink signing timestamp: 10 us since 2015-01-01 00:00 UTC.
fn clock_timestamp() -> u64 {
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_micros());
    (now.saturating_sub(1_420_070_400u128 * 1_000_000) / 10) as u64
}

/// Persist at least this often (10 s in timestamp units)...
const SAVE_EVERY: u64 = 1_000_000;
/// ...and start this far past the stored value (15 s), which covers the
/// unsaved stretch before a crash.
const RESTART_MARGIN: u64 = 1_500_000;

/// Signs outgoing MAVLink 2 frames with a timestamp that never goes back,
/// across restarts too: the last one is kept in a file.
pub struct Signer {
    key: [u8; 32],
    link_id: u8,
    last: u64,
    saved: u64,
    store: Option<std::path::PathBuf>,
}

impl Signer {
    /// A signer for `key`, continuing from the timestamp kept in `store`.
    pub fn new(key: [u8; 32], link_id: u8, store: Option<std::path::PathBuf>) -> Signer {
        let stored = store
            .as_deref()
            .and_then(|p| std::fs::read_to_string(p).ok())
            .and_then(|t| t.trim().parse::<u64>().ok())
            .map_or(0, |t| t.saturating_add(RESTART_MARGIN));
        Signer {
            key,
            link_id,
            last: stored,
            saved: 0,
            store,
        }
    }

    /// The next timestamp: the clock's, or one past the last, whichever is later.
    pub fn next_timestamp(&mut self) -> u64 {
        let ts = clock_timestamp().max(self.last + 1);
        self.last = ts;
        if ts.saturating_sub(self.saved) >= SAVE_EVERY {
            self.persist();
        }
        ts
    }

    /// Write the last timestamp to the store (atomically: temp file + rename).
    pub fn persist(&mut self) {
        let Some(path) = &self.store else { return };
        let tmp = path.with_extension("tmp");
        let ok = std::fs::write(&tmp, format!("{}\n", self.last)).and_then(|()| std::fs::rename(&tmp, path));
        match ok {
            Ok(()) => self.saved = self.last,
            Err(e) => tracing::warn!("signing timestamp {}: {e}", path.display()),
        }
    }

    /// A signed MAVLink 2 frame of `msg`.
    pub fn sign<M: mavlink::Message>(
        &mut self,
        header: mavlink::MavHeader,
        msg: &M,
    ) -> mavlink::MAVLinkV2MessageRaw {
        let mut raw = mavlink::MAVLinkV2MessageRaw::new();
        raw.serialize_message_for_signing(header, msg);
        let ts = self.next_timestamp().to_le_bytes();
        raw.signature_timestamp_bytes_mut().copy_from_slice(&ts[..6]);
        *raw.signature_link_id_mut() = self.link_id;
        let mut sig = [0u8; 6];
        raw.calculate_signature(&self.key, &mut sig);
        raw.signature_value_mut().copy_from_slice(&sig);
        raw
    }
}

impl Drop for Signer {
    fn drop(&mut self) {
        self.persist();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timestamps_never_go_back_across_restarts() {
        let dir = std::env::temp_dir().join(format!("windhover-sign-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let store = dir.join("ts");
        // A Pi that ran with its clock years ahead, then booted without it.
        let future = clock_timestamp() + 3_000_000_000;
        std::fs::write(&store, format!("{future}\n")).unwrap();
        let mut s = Signer::new([7; 32], 0, Some(store.clone()));
        let a = s.next_timestamp();
        let b = s.next_timestamp();
        assert!(a > future && b > a);
        drop(s);
        let saved: u64 = std::fs::read_to_string(&store).unwrap().trim().parse().unwrap();
        assert_eq!(saved, b);
        let mut again = Signer::new([7; 32], 0, Some(store));
        assert!(again.next_timestamp() > b);
    }

    #[test]
    fn loose_key_files_are_refused() {
        use std::os::unix::fs::PermissionsExt;
        let dir = std::env::temp_dir().join(format!("windhover-key-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("key");
        std::fs::write(&p, "ab".repeat(32)).unwrap();
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o644)).unwrap();
        assert!(load_key(&p).unwrap_err().contains("chmod 600"));
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o600)).unwrap();
        assert_eq!(load_key(&p).unwrap(), [0xab; 32]);
        std::fs::write(&p, "short").unwrap();
        assert!(load_key(&p).is_err());
    }
}
