//! What a Python interpreter runs, as it reports it: the bench reports name versions, not paths of the
//! machine that ran them.

use crate::error::{BenchError, io};
use std::path::{Path, PathBuf};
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

/// The Python peers run in: `given`, else `$env_var`, else the virtual environment under
/// `~/.cache/cofinet/peers-venv`, made (`python3 -m venv`) and given the `packages` (`pip install`) when it
/// cannot import `modules` (Python names, comma-separated).
pub fn peers_venv(
    given: Option<PathBuf>,
    env_var: &str,
    modules: &str,
    packages: &[&str],
) -> Result<PathBuf, BenchError> {
    if let Some(p) = given.or_else(|| std::env::var_os(env_var).map(PathBuf::from)) {
        return Ok(p);
    }
    let home = std::env::var_os("HOME").map(PathBuf::from).unwrap_or_else(std::env::temp_dir);
    let venv = home.join(".cache/cofinet/peers-venv");
    let python = venv.join("bin/python");
    let ready =
        |p: &Path| Command::new(p).args(["-c", &format!("import {modules}")]).status().is_ok_and(|s| s.success());
    if python.is_file() && ready(&python) {
        return Ok(python);
    }
    eprintln!("installing {} into {} (once; several hundred MB)", packages.join(", "), venv.display());
    let run = |c: &mut Command, what: &str| -> Result<(), BenchError> {
        let s = c.status().map_err(io(what.to_owned()))?;
        s.success().then_some(()).ok_or_else(|| BenchError::Child(format!("{what} failed ({s})")))
    };
    if !python.is_file() {
        run(Command::new("python3").arg("-m").arg("venv").arg(&venv), "python3 -m venv")?;
    }
    run(Command::new(venv.join("bin/pip")).args(["install", "--quiet"]).args(packages), "pip install")?;
    Ok(python)
}
