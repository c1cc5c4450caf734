//! `[link]`: the MAVLink link to the autopilot, our ids on it and its
//! signing. This file owns the table's defaults, the check of its address
//! (which `--link` shares) and the `LinkConfig` the link is opened with.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::{rel, Check};

/// Our component id unless `component_id` says otherwise:
/// MAV_COMP_ID_ONBOARD_COMPUTER.
const COMPONENT_ID: u8 = 191;

fn component_id() -> u8 {
    COMPONENT_ID
}

/// `[link]` as written. `address` is required (serde's requirement, so it
/// says so in serde's words); `require_signing` is off unless given.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct LinkToml {
    address: String,
    system_id: Option<u8>,
    #[serde(default = "component_id")]
    component_id: u8,
    target_system: Option<u8>,
    signing_key_file: Option<PathBuf>,
    #[serde(default)]
    require_signing: bool,
    signing_timestamp_file: Option<PathBuf>,
}

/// Stands in for a `[link]` that could not be read, so that the other
/// tables are still checked.
impl Default for LinkToml {
    fn default() -> Self {
        LinkToml {
            address: String::new(),
            system_id: None,
            component_id: COMPONENT_ID,
            target_system: None,
            signing_key_file: None,
            require_signing: false,
            signing_timestamp_file: None,
        }
    }
}

impl LinkToml {
    /// A signing key is configured.
    pub(super) fn is_signed(&self) -> bool {
        self.signing_key_file.is_some()
    }

    /// The typed link, relative paths taken from `base`.
    pub(super) fn into_config(self, base: &Path) -> LinkConfig {
        LinkConfig {
            address: self.address,
            system_id: self.system_id,
            component_id: self.component_id,
            target_system: self.target_system,
            signing_key_file: self.signing_key_file.as_deref().map(|p| rel(base, p)),
            require_signing: self.require_signing,
            signing_timestamp_file: self.signing_timestamp_file.as_deref().map(|p| rel(base, p)),
        }
    }
}

/// `[link] address`, as the connection will read it (when the table was read).
pub(super) fn check(c: &mut Check<'_>, link: &LinkToml) {
    if !c.read(&["link"]) {
        return;
    }
    let address = &link.address;
    let parsed = check_address(address).and_then(|()| {
        mavlink::ConnectionAddress::parse_address(address)
            .map(drop)
            .map_err(|e| e.to_string())
    });
    if let Err(why) = parsed {
        c.at("link", &["address"], format!("link address \"{address}\": {why}"));
    }
}

/// MAVLink link settings.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkConfig {
    /// mavlink address: serial:DEV:BAUD, udpin:, udpout:, tcpin:, tcpout:.
    pub address: String,
    /// Our system id (None: the autopilot's).
    pub system_id: Option<u8>,
    /// Our component id (191: onboard computer).
    pub component_id: u8,
    /// The autopilot to talk to (None: the first heard).
    pub target_system: Option<u8>,
    /// MAVLink 2 signing key file (32 bytes raw, or 64 hex digits).
    pub signing_key_file: Option<PathBuf>,
    /// Refuse unsigned incoming frames.
    pub require_signing: bool,
    /// Where the last signing timestamp is kept across restarts.
    pub signing_timestamp_file: Option<PathBuf>,
}

impl LinkConfig {
    /// The baud rate of a serial link (None for a network link).
    pub fn serial_baud(&self) -> Option<u32> {
        let rest = self.address.strip_prefix("serial:")?;
        rest.rsplit_once(':')?.1.parse().ok().filter(|&b| b > 0)
    }
}

/// Check a link address string the way the config does (also for
/// `--link`): one the connection will understand. mavlink's own parser
/// only splits off the protocol, so "udpout:nohostport" would pass it and
/// fail at every connect instead of at startup.
pub fn check_address(a: &str) -> Result<(), String> {
    const FORMS: &str =
        "serial:DEVICE:BAUD, udpin:ADDR:PORT, udpout:HOST:PORT, tcpin:ADDR:PORT or tcpout:HOST:PORT";
    let Some((proto, rest)) = a.split_once(':') else {
        return Err(format!("need one of {FORMS}"));
    };
    match proto {
        "serial" => match rest.rsplit_once(':') {
            Some((dev, baud)) if !dev.is_empty() && baud.parse::<u32>().is_ok_and(|b| b > 0) => Ok(()),
            _ => Err("need serial:DEVICE:BAUD, e.g. serial:/dev/serial0:921600".into()),
        },
        "udpbcast" => Err(
            "udpbcast would obey anyone on the network: use udpout:HOST:PORT to the autopilot's address"
                .into(),
        ),
        "udpin" | "udpout" | "tcpin" | "tcpout" => match rest.rsplit_once(':') {
            Some((host, port)) if !host.is_empty() && port.parse::<u16>().is_ok() => Ok(()),
            _ => Err(format!("need {proto}:HOST:PORT, e.g. {proto}:127.0.0.1:14550")),
        },
        "file" if !rest.is_empty() => Ok(()),
        _ => Err(format!("unknown protocol `{proto}`: need one of {FORMS}")),
    }
}
