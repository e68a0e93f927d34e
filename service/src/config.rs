//! Service configuration: a TOML file, overridden by command-line flags.

use cofinet_protocol::Preset;
use serde::Deserialize;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// A configuration that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not valid TOML for [`Config`].
    #[error("invalid config {path}: {source}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The parser's error.
        source: toml::de::Error,
    },
    /// A value is out of range.
    #[error("invalid config: {0}")]
    Invalid(String),
}

/// Request limits.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Limits {
    /// Most points per cloud; more is answered `TooLarge`.
    pub max_points: u32,
    /// Most connected clients (iceoryx2 ports are preallocated for this many).
    pub max_clients: usize,
    /// Most requests accepted but not yet answered (queued plus running); one more is answered `Busy`.
    pub queue_depth: usize,
}

impl Default for Limits {
    fn default() -> Self {
        Self { max_points: 500_000, max_clients: 64, queue_depth: 16 }
    }
}

/// Everything the service needs to start.
///
/// ```
/// let c: cofinet_daemon::Config = toml::from_str("engine = \"echo\"\n[limits]\nqueue_depth = 4").unwrap();
/// assert_eq!(c.limits.queue_depth, 4);
/// assert!(c.validate().is_ok());
/// ```
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// Engine: `model` (CoFiNet, the default), `echo` or `slow` (wiring tests).
    pub engine: String,
    /// Weights file of the model engine.
    pub weights: Option<PathBuf>,
    /// The preset of `weights` (`indoor_3dmatch`, `indoor_light`, `outdoor_kitti`); `None`: `indoor_3dmatch`
    /// with a weights file, `indoor_light` for the embedded weights (the only preset they are trained for).
    #[serde(deserialize_with = "preset_name")]
    pub preset: Option<Preset>,
    /// Device of the model engine: `auto` (the default: a hardware GPU adapter when the binary has the `gpu`
    /// feature and one exists, else the CPU; the log says which and why), `cpu`, or `gpu` (any wgpu adapter,
    /// software ones such as lavapipe included; an error when there is none).
    pub device: String,
    /// Service name prefix; `None`: `$COFINET_SERVICE_PREFIX` or `cofinet`.
    pub service_prefix: Option<String>,
    /// Exit after this many seconds without a request; 0: never.
    pub idle_timeout_s: u64,
    /// On SIGINT/SIGTERM, wait at most this long for in-flight requests.
    pub drain_timeout_s: u64,
    /// Interval of housekeeping (dead-peer cleanup, idle check), milliseconds.
    pub housekeeping_ms: u64,
    /// After handling anything, keep polling (yielding the core) this many microseconds before sleeping, so
    /// a request that follows soon skips a cross-process wake-up; 0 sleeps at once.
    pub spin_us: u64,
    /// Delay per request of the `slow` engine, milliseconds.
    pub slow_ms: u64,
    /// Limits.
    pub limits: Limits,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            engine: "model".into(),
            weights: None,
            preset: None,
            device: "auto".into(),
            service_prefix: None,
            idle_timeout_s: 0,
            drain_timeout_s: 30,
            housekeeping_ms: 1000,
            spin_us: 1000,
            slow_ms: 200,
            limits: Limits::default(),
        }
    }
}

/// A preset in the file by name (`preset = "indoor_light"`).
fn preset_name<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<Preset>, D::Error> {
    let name = Option::<String>::deserialize(d)?;
    name.map(|n| n.parse().map_err(serde::de::Error::custom)).transpose()
}

impl Config {
    /// Reads and validates a TOML file.
    pub fn from_file(path: &Path) -> Result<Self, ConfigError> {
        let text =
            std::fs::read_to_string(path).map_err(|source| ConfigError::Read { path: path.to_owned(), source })?;
        let config: Self =
            toml::from_str(&text).map_err(|source| ConfigError::Parse { path: path.to_owned(), source })?;
        config.validate()?;
        Ok(config)
    }

    /// Checks ranges.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |m: String| Err(ConfigError::Invalid(m));
        if self.limits.max_points < 3 {
            return bad(format!("limits.max_points = {} must be >= 3", self.limits.max_points));
        }
        if !(1..=4096).contains(&self.limits.max_clients) {
            return bad(format!("limits.max_clients = {} must be in 1..=4096", self.limits.max_clients));
        }
        if !(1..=4096).contains(&self.limits.queue_depth) {
            return bad(format!("limits.queue_depth = {} must be in 1..=4096", self.limits.queue_depth));
        }
        if let Err(e) = self.device.parse::<cofinet_network::backend::DeviceChoice>() {
            return bad(format!("device: {e}"));
        }
        if self.housekeeping_ms == 0 {
            return bad("housekeeping_ms must be > 0".into());
        }
        Ok(())
    }

    /// `idle_timeout_s` as a duration; `None` when 0.
    pub fn idle_timeout(&self) -> Option<Duration> {
        (self.idle_timeout_s > 0).then(|| Duration::from_secs(self.idle_timeout_s))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_unknown_keys_and_bad_limits() {
        assert!(toml::from_str::<Config>("engin = \"echo\"").is_err());
        let c: Config = toml::from_str("[limits]\nqueue_depth = 0").expect("parses");
        assert!(c.validate().is_err());
    }

    /// Every configuration the project ships parses and validates: the example file the images carry and the
    /// one in the DaemonSet's ConfigMap. Neither names a weights file, so a first start uses the embedded
    /// weights instead of exiting on a missing or empty volume.
    #[test]
    fn every_shipped_config_parses_and_validates() {
        let deploy = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy");
        let c = Config::from_file(&deploy.join("cofinet.toml")).expect("deploy/cofinet.toml is valid");
        assert!(c.limits.max_clients >= 32);
        assert_eq!((c.device.as_str(), c.weights.as_ref()), ("auto", None));
        let yaml = std::fs::read_to_string(deploy.join("daemonset.yaml")).expect("deploy/daemonset.yaml");
        let embedded = config_map_file(&yaml, "cofinet.toml").expect("the ConfigMap carries cofinet.toml");
        let c: Config = toml::from_str(&embedded).expect("the ConfigMap's cofinet.toml parses");
        c.validate().expect("the ConfigMap's cofinet.toml validates");
        assert_eq!((c.device.as_str(), c.weights.as_ref()), ("auto", None));
        let bad: Config = toml::from_str("device = \"tpu\"").expect("parses");
        assert!(bad.validate().expect_err("unknown device").to_string().contains("tpu"));
    }

    /// The block literal `key: |` of a YAML ConfigMap, de-indented.
    fn config_map_file(yaml: &str, key: &str) -> Option<String> {
        let mut lines = yaml.lines().skip_while(|l| l.trim() != format!("{key}: |"));
        let header = lines.next()?;
        let indent = header.len() - header.trim_start().len();
        let body: Vec<&str> =
            lines.take_while(|l| l.trim().is_empty() || l.len() - l.trim_start().len() > indent).collect();
        let strip = body.iter().filter(|l| !l.trim().is_empty()).map(|l| l.len() - l.trim_start().len()).min()?;
        Some(body.iter().map(|l| l.get(strip..).unwrap_or("")).collect::<Vec<_>>().join("\n"))
    }
}
