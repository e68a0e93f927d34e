//! The command line's parser for the protocol's named choices (presets, match sources, estimators).

use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};
use std::ffi::OsStr;
use std::str::FromStr;

/// Parses one of the choices `all` into its own type: `--help` lists the canonical names, the value
/// arrives typed (nothing is downcast at use), and an alias the choice accepts parses too.
///
/// ```
/// use clap::Parser;
/// use cofinet_ipc_client::{MatchSource, choice::choice};
/// #[derive(Parser)]
/// struct Args {
///     #[arg(long, value_parser = choice(MatchSource::ALL, MatchSource::name))]
///     matches: Option<MatchSource>,
/// }
/// let args = Args::try_parse_from(["x", "--matches", "geometric"]).expect("parses");
/// assert_eq!(args.matches, Some(MatchSource::Geometric));
/// assert!(Args::try_parse_from(["x", "--matches", "fpfh"]).is_err());
/// ```
pub fn choice<T>(all: &'static [T], name: fn(T) -> &'static str) -> Choice<T>
where
    T: FromStr + Copy + Send + Sync + 'static,
{
    Choice { all, name }
}

/// See [`choice`].
#[derive(Clone, Copy)]
pub struct Choice<T: 'static> {
    all: &'static [T],
    name: fn(T) -> &'static str,
}

impl<T> Choice<T>
where
    T: Copy + 'static,
{
    fn names(&self) -> PossibleValuesParser {
        PossibleValuesParser::new(self.all.iter().map(|&v| PossibleValue::new((self.name)(v))))
    }
}

impl<T> TypedValueParser for Choice<T>
where
    T: FromStr + Copy + Send + Sync + 'static,
{
    type Value = T;

    fn parse_ref(&self, cmd: &clap::Command, arg: Option<&clap::Arg>, value: &OsStr) -> Result<T, clap::Error> {
        if let Some(v) = value.to_str().and_then(|s| T::from_str(s).ok()) {
            return Ok(v);
        }
        // Not one of the names: clap's own message, which lists them.
        let name = self.names().parse_ref(cmd, arg, value)?;
        T::from_str(&name).map_err(|_| clap::Error::new(clap::error::ErrorKind::InvalidValue).with_cmd(cmd))
    }

    fn possible_values(&self) -> Option<Box<dyn Iterator<Item = PossibleValue> + '_>> {
        Some(Box::new(self.all.iter().map(|&v| PossibleValue::new((self.name)(v)))))
    }
}
