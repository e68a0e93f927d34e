//! What a Python interpreter runs, as it reports it: the bench reports name versions, not paths of the
//! machine that ran them.

use std::path::Path;
use std::process::Command;

/// `Python 3.11.7, numpy 2.1.0, ...`: the interpreter's version and each module's `__version__`
/// (`(import name, name shown)`), or `unknown versions` when the interpreter cannot say.
pub fn versions(python: &Path, modules: &[(&str, &str)]) -> String {
    let imports: String = modules.iter().map(|(m, _)| format!(", {m}")).collect();
    let shown: String = modules.iter().map(|(m, name)| format!(", {name} {{{m}.__version__}}")).collect();
    let script = format!("import sys{imports}; print(f'Python {{sys.version.split()[0]}}{shown}')");
    Command::new(python)
        .args(["-c", &script])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .and_then(|o| String::from_utf8(o.stdout).ok())
        .map(|s| s.trim().to_owned())
        .unwrap_or_else(|| "unknown versions".into())
}
