//! The iceoryx2 configuration both sides use.

use crate::NameError;
use iceoryx2::prelude::{Config, FileName, SemanticString};

/// Environment variable that overrides iceoryx2's file prefix (default `iox2_`). Processes with different
/// prefixes never see each other's nodes, services or shared memory: the multi-process tests use it to
/// count exactly their own resources.
pub const IOX2_PREFIX_ENV: &str = "COFINET_IOX2_PREFIX";

/// iceoryx2's global configuration (from `iceoryx2.toml` if one is installed), with the file prefix
/// `prefix`, else `$COFINET_IOX2_PREFIX`, else iceoryx2's own.
pub fn iox_config(prefix: Option<&str>) -> Result<Config, NameError> {
    let mut config = Config::global_config().clone();
    if let Some(prefix) = prefix.map(str::to_owned).or_else(|| std::env::var(IOX2_PREFIX_ENV).ok()) {
        config.global.prefix = FileName::new(prefix.as_bytes())
            .map_err(|e| NameError { name: prefix.clone(), reason: format!("{e:?}") })?;
    }
    Ok(config)
}
